"""constraints.txt, the versions scripts/setup.sh installs, pins every library a run's
fingerprint records, and satisfies every requirement pyproject.toml states, so that a
new machine gets the libraries a study's earlier seeds ran with."""

from __future__ import annotations

from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

from src.rl.records import fingerprint

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

REPO = Path(__file__).resolve().parents[1]


def pins() -> dict[str, Version]:
    """constraints.txt as {canonical name: pinned version}; every line must be name==version."""
    found = {}
    for number, line in enumerate((REPO / "constraints.txt").read_text().splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        requirement = Requirement(line)
        specifiers = list(requirement.specifier)
        assert len(specifiers) == 1 and specifiers[0].operator == "==", (
            f"constraints.txt:{number}: {line!r} is not an exact pin (name==version)"
        )
        found[canonicalize_name(requirement.name)] = Version(specifiers[0].version)
    return found


def test_every_fingerprinted_library_is_pinned():
    pinned = pins()
    missing = [name for name in fingerprint.PACKAGES if canonicalize_name(name) not in pinned]
    assert not missing, f"fingerprinted but not pinned in constraints.txt: {missing}"


def test_the_pins_satisfy_every_requirement_of_the_project():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    requirements = list(project["dependencies"])
    for extra in project["optional-dependencies"].values():
        requirements += extra
    pinned = pins()
    for text in requirements:
        requirement = Requirement(text)
        name = canonicalize_name(requirement.name)
        assert name in pinned, f"pyproject.toml requires {text!r}; constraints.txt has no pin"
        assert requirement.specifier.contains(pinned[name], prereleases=True), (
            f"constraints.txt pins {name}=={pinned[name]}, outside pyproject.toml's {text!r}"
        )
