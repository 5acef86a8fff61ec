"""A run's learning curve as ``compare`` reads it: its evaluations, from a run directory
(``evaluations.csv``, or TensorBoard events) or a committed per-run CSV, the metrics and
thresholds compare takes its figures over, and the per-run figures over a common budget
(:mod:`src.study.compare` says what each means)."""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from src.rl.evaluations import (
    EVALUATION_COLUMNS,
    EVALUATIONS_CSV,
    SAMPLED_COLUMNS,
    read_evaluations,
)
from src.rl.records.run_fingerprints import RunFingerprints, fingerprint_path, write_fingerprints
from src.study.tensorboard_export import EVENT_FILE
from src.utils.io import atomic_path

# TensorBoard tag of each per-run CSV column (compare reads runs that predate the CSV).
TAGS = {
    "success_rate": "eval/success_rate",
    "sparse_return": "eval/sparse_return",
    "episode_length": "eval/episode_length",
    "wall_clock_s": "time/elapsed_s",
    "sampled_success_rate": "eval_sampled/success_rate",
    "sampled_sparse_return": "eval_sampled/sparse_return",
}
# The second success measure: SB3's training-rollout success (``rollout/success_rate``:
# the kitchen's success test over the last 100 training episodes, actions sampled as PPO
# and SAC train with them), at each evaluation step the latest value logged by then.
# Read from the run's TensorBoard events, kept in its per-run CSV beside the evaluations.
ROLLOUT_SUCCESS = "rollout_success_rate"
ROLLOUT_SUCCESS_TAG = "rollout/success_rate"
RUN_CSV_COLUMNS = (*EVALUATION_COLUMNS, ROLLOUT_SUCCESS)
# What a Run holds: the per-run CSV's columns and the sampled-action ones (eval.sampled),
# which a per-run CSV has only where its run played them (run_columns), so the CSVs of
# runs from before them read and write as they were.
RUN_COLUMNS = (*RUN_CSV_COLUMNS, *SAMPLED_COLUMNS)
SPARSE_RETURN = "sparse_return"
SAMPLED_SUCCESS = "sampled_success_rate"
# Each metric compare can take its figures over (``--metric``, a per-run CSV column) → its
# label. Three are success rates, in [0, 1] (RATE_METRICS); the sparse return is
# the tasks completed per evaluation episode, 0 to the number of tasks.
SUCCESS_METRICS = {
    "success_rate": "eval success rate (sparse)",
    ROLLOUT_SUCCESS: "training-rollout success (last 100 episodes)",
    SPARSE_RETURN: "tasks completed per evaluation episode (sparse return)",
    SAMPLED_SUCCESS: "eval success rate, sampled actions (sparse)",
}
RATE_METRICS = ("success_rate", ROLLOUT_SUCCESS, SAMPLED_SUCCESS)
# steps_to_threshold's threshold for a success rate when none is given; the sparse return
# has none (a number of tasks is the study's choice).
RATE_THRESHOLD = 0.9
FLOAT32_TOLERANCE = 1e-6
SEED_DIR = re.compile(r"seed\d+")
RUN_CSV = re.compile(r"seed\d+\.csv")


def metric_noun(metric: str) -> str:
    """What the tables call the metric's values: "success" for a success rate."""
    return "success" if metric in RATE_METRICS else metric.replace("_", " ")


def final_column(metric: str) -> str:
    """summary.csv's name of the final value: ``final_success`` for a success rate,
    ``final_sparse_return`` for the sparse return."""
    return "final_" + metric_noun(metric).replace(" ", "_")


def check_threshold(metric: str, threshold: float | None, option: str = "--threshold") -> float:
    """The threshold of steps_to_threshold for ``metric``: a success rate's is in (0, 1],
    0.9 unless given; the sparse return's a number of tasks above 0, with no default.
    ``ValueError`` naming ``option`` otherwise."""
    if threshold is None:
        if metric in RATE_METRICS:
            return RATE_THRESHOLD
        metric_option = option.replace("threshold", "metric")  # --metric, or metric
        raise ValueError(
            f"{metric_option} {metric} needs {option}: a number of tasks completed per "
            "evaluation episode (such as 4, all four of the four-task study); a success "
            f"rate's default {RATE_THRESHOLD:g} would be less than one task per episode"
        )
    if metric in RATE_METRICS and not 0 < threshold <= 1:
        raise ValueError(
            f"{option} {threshold:g}: a success rate, in (0, 1], for --metric {metric} "
            f"(a number of tasks completed, such as 4, is a threshold for --metric {SPARSE_RETURN})"
        )
    if metric not in RATE_METRICS and not 0 < threshold < math.inf:
        raise ValueError(f"{option} {threshold:g}: tasks completed per episode, above 0")
    return threshold


@dataclass
class Run:
    """One training run's evaluations: steps ascending, one row per step. ``metric`` is
    the column its figures are taken over (a key of ``SUCCESS_METRICS``)."""

    variant: str
    name: str
    evaluations: dict[str, np.ndarray]  # RUN_COLUMNS → (T,), NaN where not logged
    metric: str = "success_rate"
    # None for a run that records none.
    fingerprints: RunFingerprints | None = None

    @property
    def steps(self) -> np.ndarray:
        return self.evaluations["step"]

    @property
    def success(self) -> np.ndarray:
        return self.evaluations[self.metric]

    def success_at(self, steps: np.ndarray | float) -> np.ndarray:
        """Success interpolated linearly between evaluations."""
        return np.interp(steps, self.steps, self.success)

    def auc(self, start: float, end: float) -> float:
        """Mean success over [start, end] (trapezoids ÷ length), in the metric's unit."""
        if end == start:
            return float(self.success_at(start))
        inside = self.steps[(self.steps > start) & (self.steps < end)]
        steps = np.concatenate([[start], inside, [end]])
        success = self.success_at(steps)
        area = np.sum(np.diff(steps) * (success[1:] + success[:-1]) / 2)
        return float(area / (end - start))

    def steps_to(self, threshold: float, budget: float) -> float:
        """The first evaluated step ≤ ``budget`` with success ≥ threshold, or NaN."""
        # TensorBoard stores float32: 19/20 episodes is read back as 0.9499999881.
        hit = (self.success >= threshold - FLOAT32_TOLERANCE) & (self.steps <= budget)
        reached = np.flatnonzero(hit)
        return float(self.steps[reached[0]]) if reached.size else math.nan

    @property
    def wall_clock_s_per_100k(self) -> float:
        elapsed, steps = self.evaluations["wall_clock_s"][-1], self.steps[-1]
        return float(elapsed / steps * 100_000) if steps > 0 else math.nan


def find_runs(paths: list[Path]) -> list[tuple[str, str, Path]]:
    """(variant, run name, source) of every run under ``paths``: run directories with an
    ``evaluations.csv`` or TensorBoard events, and per-run CSVs ``<variant>/seed<k>.csv``.
    compare's own TensorBoard export of a run holds the evaluations of its per-run CSV:
    it is read only where that CSV is not among the runs (the export given alone), so a
    study's folder (``runs/`` beside ``tensorboard/``) compares as its CSVs."""
    sources: dict[Path, Path] = {}  # run directory or CSV → the file to read
    exports: dict[Path, Path] = {}
    for path in paths:
        if not path.exists():
            raise FileNotFoundError(f"{path} does not exist")
        for candidate in [path] if path.is_file() else [path, *sorted(path.rglob("*"))]:
            if not candidate.is_file():
                continue
            if candidate.name == EVALUATIONS_CSV:
                sources[candidate.parent] = candidate
            elif candidate.name == EVENT_FILE:
                exports[candidate.parent] = candidate.parent
            elif candidate.name.startswith("events.out.tfevents"):
                sources.setdefault(candidate.parent, candidate.parent)
            elif RUN_CSV.fullmatch(candidate.name):
                sources[candidate] = candidate
    runs = {}
    for key, source in sorted(sources.items()):
        variant, name = _run_name(key)
        if (variant, name) in runs:
            raise ValueError(
                f"run {variant}/{name} given twice: {runs[variant, name]} and {source}"
            )
        runs[variant, name] = source
    for key, source in sorted(exports.items()):
        runs.setdefault(_run_name(key), source)
    return [(variant, name, source) for (variant, name), source in runs.items()]


def _run_name(key: Path) -> tuple[str, str]:
    """(variant, run name) of a run's CSV or directory."""
    if key.is_file():  # results/<study>/runs/<variant>/seed<k>.csv
        return key.parent.name, key.stem
    if SEED_DIR.fullmatch(key.name):  # runs/<variant>/seed<k>/
        return key.parent.name, key.name
    return key.name, key.name


def scalars_by_step(accumulator: EventAccumulator, tag: str) -> dict[int, float]:
    """step → value of a tag; a step logged twice (a resumed run repeating the steps after
    its last checkpoint) keeps its latest value."""
    by_step: dict[int, tuple[float, float]] = {}
    for event in accumulator.Scalars(tag):
        if event.step not in by_step or event.wall_time >= by_step[event.step][0]:
            by_step[event.step] = (event.wall_time, event.value)
    return {step: value for step, (_, value) in by_step.items()}


def _latest_at(logged: dict[int, float], steps: list[int]) -> list[float]:
    """The latest value logged at or before each of ``steps`` (NaN before the first)."""
    logged_steps = np.array(sorted(logged), dtype=np.int64)
    values = [logged[int(step)] for step in logged_steps]
    at = np.searchsorted(logged_steps, steps, side="right") - 1
    return [values[index] if index >= 0 else math.nan for index in at]


def run_directory(source: Path) -> Path | None:
    """The directory of the run behind a :func:`find_runs` source, which holds its event
    files (and a training run's checkpoints); None for a committed per-run CSV, which
    stands alone."""
    if source.is_file():  # a run's evaluations.csv, or a committed per-run CSV
        return source.parent if source.name == EVALUATIONS_CSV else None
    return source


def load_run(variant: str, name: str, source: Path) -> Run | None:
    """A run's evaluations, or None when a run directory has none yet (a per-run CSV
    without rows is a ``ValueError``). A training run's rollout
    success comes from its TensorBoard events; a committed CSV carries it as a column
    (NaN where a CSV from before the column has none)."""
    run_dir = run_directory(source)
    accumulator, present = None, []
    if run_dir is not None:
        accumulator = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
        accumulator.Reload()
        present = accumulator.Tags()["scalars"]
    if source.is_file():
        rows = read_evaluations(source)
    else:
        if TAGS["success_rate"] not in present:
            return None
        columns = {
            column: scalars_by_step(accumulator, tag) if tag in present else {}
            for column, tag in TAGS.items()
        }
        rows = [
            {
                "step": step,
                **{column: values.get(step, math.nan) for column, values in columns.items()},
            }
            for step in sorted(columns["success_rate"])
        ]
    if not rows and run_dir is None:
        # compare writes a per-run CSV only for a run with evaluations: one without rows
        # was cut short or emptied, and dropping it would compare fewer seeds unsaid.
        raise ValueError(
            f"{source} is a per-run CSV with no evaluation rows, only its header: restore it "
            "(git checkout, or compare its run directory again), or move it out of the runs"
        )
    if not rows:
        return None
    rows.sort(key=lambda row: row["step"])
    if source.is_file():
        _check_rows(rows, source)
    if ROLLOUT_SUCCESS_TAG in present:
        steps = [row["step"] for row in rows]
        rollout = _latest_at(scalars_by_step(accumulator, ROLLOUT_SUCCESS_TAG), steps)
        for row, value in zip(rows, rollout, strict=True):
            row[ROLLOUT_SUCCESS] = value
    evaluations = {
        column: np.array(
            [row.get(column, math.nan) for row in rows],
            dtype=np.int64 if column == "step" else float,
        )
        for column in RUN_COLUMNS
    }
    return Run(variant, name, evaluations)


def _check_rows(rows: list[dict[str, Any]], source: Path) -> None:
    """``ValueError`` for a CSV no run writes: a step twice (two runs' rows in one file)
    or a success rate outside [0, 1]; either would be compared as if it were a run."""
    steps = [row["step"] for row in rows]
    twice = sorted({step for step in steps if steps.count(step) > 1})
    if twice:
        raise ValueError(
            f"{source} holds step {int(twice[0])} twice: one run evaluates each step once, so "
            "it is not one run's rows; restore it (git checkout, or compare its run "
            "directory again)"
        )
    for row in rows:
        for column in RATE_METRICS:
            value = row.get(column, math.nan)
            if not (math.isnan(value) or 0.0 <= value <= 1.0):
                raise ValueError(
                    f"{source}: {column} {value} at step {int(row['step'])} is no success rate "
                    "(in [0, 1]); restore the file"
                )


def run_columns(tables: list[dict[str, Any]]) -> list[str]:
    """The columns of a per-run CSV of ``tables`` (its rows, or a Run's evaluations):
    :data:`RUN_CSV_COLUMNS`, and the sampled-action ones where any table has a value in
    them (NaN is none)."""

    def has(column: str) -> bool:
        return any(not np.isnan(np.asarray(t.get(column, math.nan), float)).all() for t in tables)

    return [*RUN_CSV_COLUMNS, *(column for column in SAMPLED_COLUMNS if has(column))]


def common_budget(runs: list[Run]) -> tuple[float, float]:
    """(start, end): the steps every run has been evaluated over."""
    start = max(float(run.steps[0]) for run in runs)
    end = min(float(run.steps[-1]) for run in runs)
    if start > end:
        raise ValueError(
            f"the runs share no evaluated steps (latest first evaluation {start:.0f}, "
            f"earliest last evaluation {end:.0f})"
        )
    return start, end


def run_scores(runs: list[Run], threshold: float, budget: tuple[float, float]) -> dict:
    """Per-run figures over the common budget, (R,) each; censored steps count as its end."""
    start, end = budget
    reach = np.array([run.steps_to(threshold, end) for run in runs])
    return {
        "steps_to_threshold": np.where(np.isnan(reach), end, reach),
        "reached": int(np.sum(~np.isnan(reach))),
        "auc": np.array([run.auc(start, end) for run in runs]),
        "final": np.array([float(run.success_at(end)) for run in runs]),
    }


def _round(value):
    # Scalars from TensorBoard are float32: 6 significant digits is all they hold.
    return float(f"{value:.6g}") if isinstance(value, float) else value


def write_run_csv(run: Run, path: Path) -> None:
    """The run's evaluations at ``path``, and its fingerprint beside them (none left
    there when the run records none)."""

    columns = run_columns([run.evaluations])
    with atomic_path(path, suffix=".csv") as tmp, tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        for index in range(len(run.steps)):
            writer.writerow(
                {
                    column: int(values[index]) if column == "step" else _round(float(values[index]))
                    for column, values in run.evaluations.items()
                    if column in columns
                }
            )
    if run.fingerprints is not None:
        write_fingerprints(run.fingerprints, fingerprint_path(path))
    else:
        fingerprint_path(path).unlink(missing_ok=True)


def run_csv_path(out: Path, variant: str, name: str) -> Path:
    """Where :func:`compare` writes a run's evaluations under ``out``: what a study
    commits, and what a later sweep reads back as a finished run."""
    return out / "runs" / variant / f"{name}.csv"
