"""Which code produced a result: the git commit of this checkout."""

from __future__ import annotations

import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[3]  # the checkout: src/rl/records/git.py
# Tracked files no run executes or reads: committed results (a sweep rewrites them after
# each trial, just before it starts the next, so they would mark every later trial),
# notebooks and Markdown prose. A change anywhere else marks the commit.
NOT_CODE = ("results", "notebooks", "*.md")


# git status refreshes the index and writes it back under .git/index.lock. These only
# read, and without that refresh a commit made beside a run's start (a study's watcher
# commits as its runs go) never finds the index locked.
STATUS = ("git", "--no-optional-locks")


def git_commit(repo: Path = REPO) -> str:
    """The commit the code runs from, marked when the tree had uncommitted changes to
    anything but :data:`NOT_CODE`."""
    try:
        commit = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            [*STATUS, "-C", str(repo), "status", "--porcelain", "--untracked-files=no", "--", "."]
            + [f":(exclude){path}" for path in NOT_CODE],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return "unknown (not a git checkout)"
    return commit + (" (with uncommitted changes)" if status.strip() else "")


def uncommitted_files(paths: list[Path], repo: Path = REPO) -> list[str] | None:
    """Those of ``paths`` (files) whose bytes the checkout's commit does not hold: changed,
    staged, new or untracked, as paths relative to ``repo``, sorted. Paths outside
    ``repo`` are not its to judge and are left out. None outside a git checkout."""
    repo = repo.resolve()
    inside = []
    for path in paths:
        try:
            inside.append(str(Path(path).resolve().relative_to(repo)))
        except ValueError:
            continue
    if not inside:
        return []
    try:
        # -z: paths as they are, without quoting; a rename or copy puts its source after.
        command = [*STATUS, "-C", str(repo), "status", "--porcelain", "-z", "--untracked-files=all"]
        status = subprocess.run(
            [*command, "--", *inside],
            capture_output=True,
            text=True,
            check=True,
        ).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    changed, entries = set(), iter(status.split("\0"))
    for entry in entries:
        if not entry:
            continue
        changed.add(entry[3:])
        if entry[0] in "RC":
            source = next(entries, "")
            if entry[0] == "R":  # gone from where the commit has it
                changed.add(source)
    return sorted(changed & set(inside))
