"""A run's ``evaluations.csv``: one row per evaluation (written by
:class:`src.rl.callbacks.SuccessEvalCallback`), what compare reads and what a study commits."""

from __future__ import annotations

import csv
import os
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


def set_aside_evaluations(run_dir: Path, started_at: str) -> Path | None:
    """Move the ``evaluations.csv`` of a run directory's earlier life out of the way of a
    start from step 0 there (a run that stopped before its first checkpoint, which a
    config that evaluates before it can leave with rows), and return where it went: None
    when there was none. The evaluation callback would drop those rows only at its first
    evaluation, so until then the new life would read as holding the earlier one's. The
    file is kept, not removed, as ``evaluations.until_<started_at>.csv``, the new start's
    time as ``fingerprint.json`` records it (colons, which some file systems refuse, as
    hyphens); nothing reads it as a run's evaluations."""
    path = Path(run_dir) / EVALUATIONS_CSV
    if not path.is_file():
        return None
    stamp = started_at.replace("+00:00", "Z").replace(":", "-")
    aside = path.with_name(f"evaluations.until_{stamp}.csv")
    os.replace(path, aside)  # one rename: a reader sees the file here or there, whole
    return aside
