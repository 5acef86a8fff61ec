"""Where a run came from: the commit of each start (``commits.txt``) and its wall clock
across resumes."""

from __future__ import annotations

import math
import time
from pathlib import Path

from src.rl.records.git import git_commit
from src.utils.io import atomic_path

# The code each start of a run ran: "<step it started from> <git commit>" per line.
RUN_COMMITS = "commits.txt"


def record_run_commit(run_dir: Path, step: int) -> None:
    """Append this checkout's commit to the run's :data:`RUN_COMMITS`, as the code of the
    run from ``step`` on (a resumed run may continue on newer code)."""
    path = run_dir / RUN_COMMITS
    before = path.read_text() if path.is_file() else ""
    with atomic_path(path) as tmp:
        tmp.write_text(f"{before}{step} {git_commit()}\n")


def read_run_starts(run_dir: Path) -> list[tuple[int, str]]:
    """The starts of the run whose training was kept, in order: (the step it started
    from, its commit); [] when it recorded none. A start that a later start replaced, by
    resuming from a step at or before its own (a run killed before its first checkpoint
    starts again from 0), trained nothing that was kept, and is left out."""
    path = run_dir / RUN_COMMITS
    if not path.is_file():
        return []
    starts = [line.split(" ", 1) for line in path.read_text().splitlines() if " " in line]
    kept, replaced_from = [], math.inf
    for step, commit in reversed(starts):
        if int(step) < replaced_from:
            kept.append((int(step), commit))
            replaced_from = int(step)
    return kept[::-1]


def read_run_commits(run_dir: Path) -> list[str]:
    """The distinct commits the run's kept training comes from, in order."""
    return list(dict.fromkeys(commit for _, commit in read_run_starts(run_dir)))


def describe_run_starts(starts: list[tuple[int, str]]) -> str:
    """One line for a run's provenance: its commit, and for each resume the commit it
    went on with and the step it resumed from, so a resumed run shows as one even when
    it went on with the same code ("<a> then <a> from step 8192")."""
    return " then ".join(
        commit if index == 0 and step == 0 else f"{commit} from step {step}"
        for index, (step, commit) in enumerate(starts)
    )


class RunClock:
    """Training wall-clock that survives resumes: seconds spent before + this process's."""

    def __init__(self, elapsed_before: float = 0.0) -> None:
        self.elapsed_before = elapsed_before
        self._start = time.perf_counter()

    def elapsed(self) -> float:
        return self.elapsed_before + time.perf_counter() - self._start
