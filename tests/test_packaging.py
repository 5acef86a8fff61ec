"""A non-editable install carries every subpackage, the shipped model and the shipped
agent: ``gym.make("DreamerKitchen-v0")`` works from it with no repository in sight, and
the agent acts in it."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# What setuptools reads to build the project; a copy keeps build/ and *.egg-info out of
# the working tree.
BUILD_INPUTS = ("pyproject.toml", "README.md", "src", "checkpoints")

# Run in the installed copy, from a directory without src/: the shipped model must come
# from the package, and the env must make, reset and step with it.
CHECK_INSTALLED = """
import json, sys
import gymnasium as gym
import src.envs
from src.diffusion.predictor import SHIPPED_CHECKPOINT

env = gym.make("DreamerKitchen-v0")
observation, _ = env.reset(seed=0)
env.step(env.action_space.sample())

from src.rl.evaluate import SHIPPED_POLICY, load_policy

model, venv, _, _ = load_policy(SHIPPED_POLICY, seed=0)
action, _ = model.predict(venv.reset(), deterministic=True)
venv.step(action)
print(json.dumps({"src": src.__file__, "model": str(SHIPPED_CHECKPOINT),
                  "goal": list(observation["desired_goal"].shape),
                  "policy": str(SHIPPED_POLICY)}))
"""


def _packages(root: Path) -> set[str]:
    return {
        ".".join(init.parent.relative_to(root).parts)
        for init in root.glob("src/**/__init__.py")
        if "__pycache__" not in init.parts
    }


@pytest.mark.slow
def test_non_editable_install_finds_the_shipped_model(tmp_path):
    source = tmp_path / "source"
    source.mkdir()
    for name in BUILD_INPUTS:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, source / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(path, source / name)
    target = tmp_path / "site"
    # --no-deps and no build isolation: the dependencies and setuptools are this venv's,
    # so nothing is downloaded and the install takes seconds.
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps"]
        + ["--no-build-isolation", "--target", str(target), str(source)],
        check=True,
        timeout=300,
    )
    assert _packages(target) == _packages(REPO), "pyproject.toml's package list is stale"
    from src.diffusion.predictor import SHIPPED_MODEL_NAME, TEACHER_MODEL_NAME

    # The env's default model, and the one the shipped agent pins (it dreams with it).
    installed_model = target / "src" / "checkpoints" / SHIPPED_MODEL_NAME
    assert installed_model.is_file() and installed_model.with_suffix(".json").is_file()
    agents_model = target / "src" / "checkpoints" / TEACHER_MODEL_NAME
    assert agents_model.is_file() and agents_model.with_suffix(".json").is_file()

    workdir = tmp_path / "elsewhere"
    workdir.mkdir()
    # The target comes first on the path, ahead of this venv's editable install of the
    # repository (whose finder only answers for names the path did not resolve).
    env = {**os.environ, "PYTHONPATH": str(target)}
    result = subprocess.run(
        [sys.executable, "-c", CHECK_INSTALLED],
        cwd=workdir,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    report = json.loads(result.stdout.strip().splitlines()[-1])
    assert Path(report["src"]).is_relative_to(target)
    assert Path(report["model"]) == installed_model
    assert Path(report["policy"]) == target / "src" / "checkpoints" / "ppo_dreamer_kettle.zip"
    assert report["goal"][0] == 1
