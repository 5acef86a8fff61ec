"""gymnasium-robotics' Adroit reward notice is silenced where the project imports it;
its other notices, and warnings, still show."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _stderr_of(code: str) -> str:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
        timeout=120, check=True,
    )  # fmt: skip
    return result.stderr


def test_gymnasium_robotics_alone_prints_the_adroit_notice():
    # What the filter is for: without the project's import first, the notice prints.
    assert "AdroitHand" in _stderr_of("import gymnasium_robotics")


def test_project_imports_print_no_adroit_notice_but_other_notices_and_warnings():
    code = (
        "import src.kitchen.env, src.kitchen.render\n"
        "import warnings; warnings.warn('a warning of ours')\n"
    )
    stderr = _stderr_of(code)
    assert "AdroitHand" not in stderr
    assert "a warning of ours" in stderr


def test_a_different_notice_for_the_version_still_prints():
    code = (
        "from importlib.metadata import version; import farama_notifications as f\n"
        "f.notifications['gymnasium_robotics'][version('gymnasium-robotics')] = 'other news'\n"
        "import src.kitchen.env\n"
    )
    assert "other news" in _stderr_of(code)
