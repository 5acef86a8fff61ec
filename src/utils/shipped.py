"""Where the files that ship with the project (``checkpoints/`` in the repository) are."""

from __future__ import annotations

import importlib.resources
from pathlib import Path


def shipped_file(name: str) -> Path:
    """The path of the shipped file ``name``. An installed package holds it as package
    data, ``src/checkpoints/`` (pyproject.toml maps the repository's ``checkpoints/``
    there); a clone or an editable install reads the repository's ``checkpoints/``
    itself, the one copy of the files."""
    packaged = importlib.resources.files("src") / "checkpoints" / name
    if packaged.is_file():
        return Path(str(packaged))
    return Path(__file__).resolve().parents[2] / "checkpoints" / name
