"""The tree stays as ``ruff`` (pinned in constraints.txt, configured in pyproject.toml)
wants it: no lint finding, nothing its formatter would change. A second each, so the
house rules hold without anyone remembering to run them."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    "command", [["check", "--output-format", "concise"], ["format", "--check"]]
)
def test_ruff_finds_nothing(command):
    done = subprocess.run(
        [sys.executable, "-m", "ruff", *command, "."],
        cwd=REPO,
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, f"ruff {' '.join(command)} .:\n{done.stdout}{done.stderr}"
