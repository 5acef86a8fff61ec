"""A run's ``evaluations.csv``: one row per evaluation (written by
:class:`src.rl.callbacks.SuccessEvalCallback`), what compare reads and what a study commits."""

from __future__ import annotations

import csv
from pathlib import Path

EVALUATIONS_CSV = "evaluations.csv"
EVALUATION_COLUMNS = ("step", "success_rate", "sparse_return", "episode_length", "wall_clock_s")
# Written after those by a run that also plays its evaluation episodes with sampled actions
# (eval.sampled); a run that does not has no such columns.
SAMPLED_COLUMNS = ("sampled_success_rate", "sampled_sparse_return")


def read_evaluations(path: Path) -> list[dict[str, float]]:
    """The rows of an ``evaluations.csv`` (or of a per-run CSV, which adds columns), as
    numbers, in file order. ``ValueError`` naming the file, and the line, when it is not
    one: no ``step`` column, a row of another length, a cell that is not a number."""
    path = Path(path)
    rows = []
    try:
        with path.open(newline="", encoding="utf-8") as handle:
            reader = csv.DictReader(handle)
            if "step" not in (reader.fieldnames or []):
                raise ValueError(f"{path} is not an evaluations CSV: it has no step column")
            for row in reader:
                # DictReader files a long row's extra cells under None, a short row's
                # missing ones as None.
                if None in row or None in row.values():
                    raise ValueError(
                        f"{path}, line {reader.line_num}: the header names {len(reader.fieldnames)}"
                        " columns and this row has another number of cells"
                    )
                try:
                    numbers = {key: float(value) for key, value in row.items()}
                    numbers["step"] = int(numbers["step"])
                except (ValueError, OverflowError) as error:  # not a number; an infinite step
                    raise ValueError(f"{path}, line {reader.line_num}: {error}") from error
                rows.append(numbers)
    except (UnicodeDecodeError, csv.Error) as error:
        raise ValueError(f"{path} is not a CSV text file ({error})") from error
    return rows
