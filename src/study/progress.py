"""How long a sweep has left, for ``sweep --status``: an estimate at the pace of the
study's own finished runs, so that a study spread over sessions can be planned from it.

Each variant's pace is the mean wall-clock of its finished runs (the last evaluation's
``wall_clock_s``: training, evaluations and checkpoints, across resumes; of a run trained
past the budget, the budget's share of it). A trial not started counts one such run, a
trial under way the share of its budget not yet trained. A variant with no finished run
has no pace and is named instead of guessed. The pace is that of the machines the
finished runs ran on, beside whatever else ran there.
"""

from __future__ import annotations

import math
from pathlib import Path

from src.rl.evaluations import EVALUATIONS_CSV, read_evaluations
from src.study.sweep_config import Trial


def _wall_clock(trial: Trial, total: int) -> float:
    """The finished trial's wall-clock in seconds for ``total`` env steps, NaN where none
    is on record. A run that trained past ``total`` (to an earlier, longer budget) counts
    the share of its clock up to ``total``."""
    source = trial.source if trial.source is not None and trial.source.is_file() else None
    path = source or Path(trial.run_dir) / EVALUATIONS_CSV
    try:
        rows = read_evaluations(path) if path.is_file() else []
    except ValueError:  # an unreadable CSV: the sweep names it where it matters, not here
        rows = []
    last = max(rows, key=lambda row: row["step"], default=None)
    if last is None or last["step"] <= 0:
        return math.nan
    return float(last.get("wall_clock_s", math.nan)) * min(1.0, total / last["step"])


def time_left(trials: list[Trial], total: int) -> str:
    """One line: the hours the unfinished trials need at their variants' pace, and the
    variants that cannot be estimated yet."""
    finished: dict[str, list[float]] = {}
    for trial in trials:
        if trial.status == "finished":
            seconds = _wall_clock(trial, total)
            if math.isfinite(seconds):
                finished.setdefault(trial.variant, []).append(seconds)
    pace = {variant: sum(times) / len(times) for variant, times in finished.items()}
    left = [trial for trial in trials if trial.status != "finished"]
    if not left:
        return "time left: none, every trial is finished"
    seconds, unknown, paced = 0.0, [], {}
    for trial in left:
        if trial.variant in pace:
            seconds += pace[trial.variant] * max(0.0, 1 - trial.step / total)
            paced[trial.variant] = pace[trial.variant]
        elif trial.variant not in unknown:
            unknown.append(trial.variant)
    # Only the variants with trials left: the pace of a finished variant estimates nothing.
    estimated = len(left) - sum(trial.variant in unknown for trial in left)
    if not estimated:
        why = f"no finished run with a wall-clock yet of {', '.join(unknown)}"
        return f"time left: not estimated, {why} ({len(left)} trials left)"
    line = (
        f"time left: about {seconds / 3600:.1f} h for {estimated} of the {len(left)} "
        "unfinished trials, at the mean wall-clock of each variant's finished runs ("
        + ", ".join(f"{variant} {paced[variant]:.0f} s" for variant in paced)
        + ")"
    )
    if unknown:
        line += f"; not estimated, no finished run with a wall-clock yet: {', '.join(unknown)}"
    return line
