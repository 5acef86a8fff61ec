"""``scripts/pinned_sweep.sh``: a study's sweep from a checkout pinned at its commit, with
links to this checkout's results, runs and venv, and the watcher; run in a checkout of its
own whose ``.venv/bin/python`` and watcher are stand-ins that record how they were called."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "pinned_sweep.sh"
STUDY = "pinned_probe"
CONFIG = f"configs/sweeps/{STUDY}.yaml"

# The sweep's stand-in: records its directory, environment and arguments, then exits with
# FAKE_EXIT (a refusal) or runs for FAKE_SLEEP seconds (a sweep that trains).
FAKE_PYTHON = """#!/usr/bin/env bash
echo "$PWD|$PYTHONPATH|$MUJOCO_GL|$*" >> "$FAKE_RECORD"
if [ -n "${FAKE_EXIT:-}" ]; then
  echo "error: refused, as a sweep on another kind" >&2
  exit "$FAKE_EXIT"
fi
trap 'kill $! 2> /dev/null; exit 0' TERM  # a child, so that the command line stays the sweep's
sleep "${FAKE_SLEEP:-30}" & wait $!
"""
# Written whole, then renamed: a test that sees the file sees all of it (`>` alone made
# the file empty for an instant, and a test under load once read it so).
FAKE_WATCHER = """#!/usr/bin/env bash
echo "$*" > "$FAKE_RECORD.watcher.part" && mv "$FAKE_RECORD.watcher.part" "$FAKE_RECORD.watcher"
"""


def _git(repo: Path, *args: str) -> str:
    command = ["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@t", *args]
    return subprocess.run(command, check=True, capture_output=True, text=True).stdout.strip()


@pytest.fixture
def checkout(tmp_path):
    main = tmp_path / "main"
    (main / "scripts").mkdir(parents=True)
    shutil.copy(SCRIPT, main / "scripts" / SCRIPT.name)
    (main / "scripts" / "commit_study_results.sh").write_text(FAKE_WATCHER)
    (main / "results" / STUDY).mkdir(parents=True)
    (main / "results" / STUDY / "PLAN.md").write_text("plan\n")
    (main / CONFIG).parent.mkdir(parents=True)
    (main / CONFIG).write_text(f"study: {STUDY}\n")
    (main / ".gitignore").write_text(".venv/\n/runs/\n")
    _git(main, "init", "-q")
    _git(main, "add", ".")
    _git(main, "commit", "-q", "-m", "study")
    python = main / ".venv" / "bin" / "python"
    python.parent.mkdir(parents=True)
    python.write_text(FAKE_PYTHON)
    python.chmod(0o755)
    return main


def _run(main: Path, *args: str, **env: str) -> subprocess.CompletedProcess:
    environment = {**os.environ, "FAKE_RECORD": str(main.parent / "record"), **env}
    environment.pop("MUJOCO_GL", None)
    return subprocess.run(
        ["bash", str(main / "scripts" / SCRIPT.name), *args],
        capture_output=True, text=True, env=environment, timeout=60,
    )  # fmt: skip


def _wait_for(path: Path) -> str:
    deadline = time.monotonic() + 20
    while not path.is_file():
        assert time.monotonic() < deadline, f"{path} never appeared"
        time.sleep(0.1)
    return path.read_text()


def test_a_refused_sweep_is_reported_and_starts_no_watcher(checkout):
    commit = _git(checkout, "rev-parse", "HEAD")
    log = checkout / "runs" / "logs" / f"{STUDY}_sweep.log"
    log.parent.mkdir(parents=True)
    log.write_text("an earlier session's start\nerror: an earlier refusal\n")
    result = _run(checkout, STUDY, commit[:7], FAKE_EXIT="2")
    assert result.returncode == 1
    assert "the sweep exited with status 2" in result.stderr
    assert "error: refused, as a sweep on another kind" in result.stderr  # this start's
    assert "pinned_sweep: " in result.stderr
    assert "earlier" not in result.stderr  # the log is kept, its earlier lines not reported
    assert log.read_text().startswith("an earlier session's start\n")
    pinned = checkout.parent / f"{STUDY}_code"
    assert _git(pinned, "rev-parse", "HEAD") == commit
    for name, target in [(f"results/{STUDY}", f"results/{STUDY}"), ("runs", "runs"),
                         (".venv", ".venv")]:  # fmt: skip
        assert (pinned / name).is_symlink() and os.readlink(pinned / name) == str(checkout / target)
    # From the pinned checkout, its src/ first, headless GL, the study's config.
    (call,) = (checkout.parent / "record").read_text().splitlines()
    assert call == f"{pinned}|{pinned}|egl|-m src.cli sweep --config {CONFIG}"
    assert not (checkout.parent / "record.watcher").exists()


def test_a_running_sweep_gets_its_watcher_and_a_second_start_is_refused(checkout):
    commit = _git(checkout, "rev-parse", "HEAD")
    # A config named third (main's, its budget changed after the pin) reaches both.
    config = str(checkout / CONFIG)
    result = _run(checkout, STUDY, commit, config, WAIT_S="2")
    assert result.returncode == 0, result.stderr
    pid = int(result.stdout.split("(pid ")[1].split(")")[0])
    try:
        assert _wait_for(checkout.parent / "record.watcher") == f"{STUDY} {config}\n"
        (call,) = (checkout.parent / "record").read_text().splitlines()
        assert call.endswith(f"|-m src.cli sweep --config {config}")
        again = _run(checkout, STUDY, commit, config, WAIT_S="2")
        assert again.returncode == 2 and "is already running" in again.stderr
        # The links made by the first start are taken as they are.
        assert len((checkout.parent / "record").read_text().splitlines()) == 1
    finally:
        os.kill(pid, signal.SIGTERM)


def test_a_pinned_checkout_at_another_commit_is_refused(checkout):
    first = _git(checkout, "rev-parse", "HEAD")
    assert _run(checkout, STUDY, first, FAKE_EXIT="2").returncode == 1
    (checkout / "results" / STUDY / "PLAN.md").write_text("plan, with an addition\n")
    _git(checkout, "commit", "-q", "-am", "addition")
    result = _run(checkout, STUDY, "HEAD", FAKE_EXIT="2")
    assert result.returncode == 2
    assert f"stands at {first[:7]}, not at the study's" in result.stderr


def test_results_a_run_wrote_into_the_pinned_checkout_are_never_replaced(checkout):
    commit = _git(checkout, "rev-parse", "HEAD")
    pinned = checkout.parent / "elsewhere"
    _git(checkout, "worktree", "add", "-q", "--detach", str(pinned), commit)
    own = pinned / "results" / STUDY / "runs.csv"
    own.write_text("step\n16384\n")
    result = _run(checkout, STUDY, commit, PINNED_DIR=str(pinned), FAKE_EXIT="2")
    assert result.returncode == 2
    assert "holds files of its own" in result.stderr
    assert own.read_text() == "step\n16384\n"
    assert not (checkout.parent / "record").exists()  # no sweep started


@pytest.mark.parametrize(
    ("setup", "args", "message"),
    [
        (lambda main: shutil.rmtree(main / ".venv"), [STUDY, "HEAD"], "run bash scripts/setup.sh"),
        (lambda main: None, ["nosuch", "HEAD"], "no results/nosuch here"),
        (lambda main: None, [STUDY, "0" * 12], "no commit 000000000000"),
    ],
)
def test_bad_input_names_the_fix(checkout, setup, args, message):
    setup(checkout)
    result = _run(checkout, *args)
    assert result.returncode == 2 and message in result.stderr
    assert "Traceback" not in result.stderr
    assert not (checkout.parent / f"{STUDY}_code").exists()


def test_low_priority_runs_a_command_in_a_session_of_its_own_at_nice_19():
    """``scripts/low_priority.sh``: what runs beside a study's training gets the CPU the
    training leaves, where the kernel shares it between sessions first (autogroup)."""
    script = REPO / "scripts" / "low_priority.sh"
    probe = "nice; echo $PROBE; cat /proc/self/autogroup 2> /dev/null || echo none"
    completed = subprocess.run(
        ["bash", str(script), "PROBE=given", "sh", "-c", probe],
        capture_output=True, text=True, check=True, timeout=30,
    )  # fmt: skip
    niceness, value, *group_line = completed.stdout.splitlines()
    assert (niceness, value) == ("19", "given")
    group = group_line[0] if group_line else ""  # empty where the kernel shows no group
    # Its own group, at nice 19 (not this test's), where the kernel has groups at all. A
    # process left in the kernel's root group (as CI's harness left this test) reads an
    # empty file: the kernel shows only groups that setsid made.
    mine = Path("/proc/self/autogroup")
    own = mine.read_text().split() if mine.exists() else []
    if group not in ("", "none"):
        assert group.endswith("nice 19")
        if own:
            assert group.split()[0] != own[0]
    completed = subprocess.run(["bash", str(script)], capture_output=True, text=True, timeout=30)
    assert completed.returncode == 2 and "usage: scripts/low_priority.sh" in completed.stderr
