"""A run's ``evaluations.csv``: one row per evaluation (written by
:class:`src.rl.callbacks.SuccessEvalCallback`), what compare reads and what a study commits."""

from __future__ import annotations

import csv
from pathlib import Path

EVALUATIONS_CSV = "evaluations.csv"
EVALUATION_COLUMNS = ("step", "success_rate", "sparse_return", "episode_length", "wall_clock_s")


def read_evaluations(path: Path) -> list[dict[str, float]]:
    """The rows of an ``evaluations.csv``, as numbers, in file order."""
    with Path(path).open(newline="") as handle:
        rows = [{key: float(value) for key, value in row.items()} for row in csv.DictReader(handle)]
    for row in rows:
        row["step"] = int(row["step"])
    return rows
