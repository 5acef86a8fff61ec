"""``python -m src.cli compare RUN_DIRS... --out DIR``: learning curves and a table.

Reads the TensorBoard event files of training runs with TensorBoard's own reader, groups
runs into variants (``runs/<variant>/seed<k>/`` → variant ``<variant>``), aligns the
seeds of a variant on env steps, and writes

- ``learning_curves.png``: success rate against env steps, the mean over seeds with a
  95 % bootstrap band, one colour per variant;
- ``summary.md`` and ``summary.csv``: per variant the number of seeds, final success,
  area under the curve, env steps to first reach the threshold (median and range over
  the seeds that reach it) and wall-clock per 100k env steps.

Its last printed line names the files it wrote.
"""

from __future__ import annotations

import csv
import math
import re
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from jsonargparse import ArgumentParser
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from src.utils.io import atomic_path
from src.utils.report import format_table

SUCCESS_TAG = "eval/success_rate"
ELAPSED_TAG = "time/elapsed_s"
FLOAT32_TOLERANCE = 1e-6
SEED_DIR = re.compile(r"seed\d+")
COLUMNS = (
    "variant",
    "seeds",
    "final_success",
    "final_success_std",
    "auc",
    "threshold",
    "reached",
    "steps_to_threshold",
    "steps_to_threshold_min",
    "steps_to_threshold_max",
    "wall_clock_s_per_100k",
)


@dataclass
class Run:
    """One training run's success curve: steps ascending, one value per step."""

    path: Path
    variant: str
    steps: np.ndarray
    success: np.ndarray
    wall_clock_s_per_100k: float

    @property
    def final_success(self) -> float:
        return float(self.success[-1])

    @property
    def auc(self) -> float:
        """Mean success over the evaluated range (trapezoids ÷ step range), in [0, 1]."""
        if len(self.steps) == 1:
            return float(self.success[0])
        area = np.sum(np.diff(self.steps) * (self.success[1:] + self.success[:-1]) / 2)
        return float(area / (self.steps[-1] - self.steps[0]))

    def steps_to(self, threshold: float) -> float:
        """The first evaluated env step with success ≥ threshold, or NaN if none."""
        # TensorBoard stores float32: 19/20 episodes is read back as 0.9499999881.
        reached = np.flatnonzero(self.success >= threshold - FLOAT32_TOLERANCE)
        return float(self.steps[reached[0]]) if reached.size else math.nan


def find_run_dirs(paths: list[Path]) -> list[Path]:
    """Every directory under ``paths`` that directly holds TensorBoard event files."""
    found = set()
    for path in paths:
        if not path.exists():
            raise FileNotFoundError(f"{path} does not exist")
        candidates = [path] if path.is_file() else [path, *path.rglob("*")]
        for candidate in candidates:
            if candidate.is_file() and candidate.name.startswith("events.out.tfevents"):
                found.add(candidate.parent)
    return sorted(found)


def variant_of(run_dir: Path) -> str:
    """``runs/<variant>/seed<k>`` → ``<variant>``; any other directory names itself."""
    return run_dir.parent.name if SEED_DIR.fullmatch(run_dir.name) else run_dir.name


def _scalars(accumulator: EventAccumulator, tag: str) -> tuple[np.ndarray, np.ndarray]:
    """(steps, values) of a tag; a step logged twice (a resumed run repeating the steps
    after its last checkpoint) keeps its latest value."""
    by_step: dict[int, tuple[float, float]] = {}
    for event in accumulator.Scalars(tag):
        if event.step not in by_step or event.wall_time >= by_step[event.step][0]:
            by_step[event.step] = (event.wall_time, event.value)
    steps = np.array(sorted(by_step), dtype=np.int64)
    return steps, np.array([by_step[s][1] for s in steps], dtype=np.float64)


def load_run(run_dir: Path) -> Run | None:
    """The run's success curve, or None when it has no ``eval/success_rate`` yet."""
    accumulator = EventAccumulator(str(run_dir), size_guidance={"scalars": 0})
    accumulator.Reload()
    if SUCCESS_TAG not in accumulator.Tags()["scalars"]:
        return None
    steps, success = _scalars(accumulator, SUCCESS_TAG)
    wall_clock = math.nan
    if ELAPSED_TAG in accumulator.Tags()["scalars"]:
        elapsed_steps, elapsed = _scalars(accumulator, ELAPSED_TAG)
        if elapsed_steps[-1] > 0:
            wall_clock = float(elapsed[-1] / elapsed_steps[-1] * 100_000)
    return Run(run_dir, variant_of(run_dir), steps, success, wall_clock)


def align(runs: list[Run]) -> tuple[np.ndarray, np.ndarray]:
    """Success of each run on the union of their eval steps: (steps (T,), values (R, T)).

    Between a run's own evaluations its curve is interpolated linearly; outside its
    range it is NaN, so a shorter seed does not pretend to have been evaluated later."""
    steps = np.unique(np.concatenate([run.steps for run in runs]))
    values = np.full((len(runs), len(steps)), np.nan)
    for row, run in enumerate(runs):
        inside = (steps >= run.steps[0]) & (steps <= run.steps[-1])
        values[row, inside] = np.interp(steps[inside], run.steps, run.success)
    return steps, values


def bootstrap_band(
    values: np.ndarray, confidence: float = 0.95, resamples: int = 2000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean over runs (axis 0) and a percentile-bootstrap band over resampled runs,
    per column, ignoring NaN (runs not evaluated at that step)."""
    rng = np.random.default_rng(seed)
    mean = np.full(values.shape[1], np.nan)
    low, high = mean.copy(), mean.copy()
    tail = (1 - confidence) / 2 * 100
    for column in range(values.shape[1]):
        present = values[~np.isnan(values[:, column]), column]
        if not present.size:
            continue
        mean[column] = present.mean()
        picks = rng.integers(0, present.size, (resamples, present.size))
        means = present[picks].mean(axis=1)
        low[column], high[column] = np.percentile(means, [tail, 100 - tail])
    return mean, low, high


def summarise(variant: str, runs: list[Run], threshold: float) -> dict:
    reach = np.array([run.steps_to(threshold) for run in runs])
    reached = reach[~np.isnan(reach)]
    finals = np.array([run.final_success for run in runs])
    wall_clock = np.array([run.wall_clock_s_per_100k for run in runs])
    return {
        "variant": variant,
        "seeds": len(runs),
        "final_success": float(finals.mean()),
        "final_success_std": float(finals.std(ddof=1)) if len(runs) > 1 else 0.0,
        "auc": float(np.mean([run.auc for run in runs])),
        "threshold": threshold,
        "reached": f"{reached.size}/{len(runs)}",
        "steps_to_threshold": float(np.median(reached)) if reached.size else math.nan,
        "steps_to_threshold_min": float(reached.min()) if reached.size else math.nan,
        "steps_to_threshold_max": float(reached.max()) if reached.size else math.nan,
        "wall_clock_s_per_100k": (
            float(np.nanmean(wall_clock)) if not np.isnan(wall_clock).all() else math.nan
        ),
    }


def plot_learning_curves(
    variants: dict[str, list[Run]], threshold: float, path: Path, confidence: float
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(7, 4.5), dpi=120)
    colours = plt.get_cmap("tab10")
    for index, (variant, runs) in enumerate(variants.items()):
        steps, values = align(runs)
        mean, low, high = bootstrap_band(values, confidence)
        colour = colours(index % 10)
        axes.plot(steps, mean, color=colour, label=f"{variant} ({len(runs)} seeds)")
        axes.fill_between(steps, low, high, color=colour, alpha=0.2, linewidth=0)
    axes.axhline(threshold, color="grey", linestyle=":", linewidth=1)
    axes.set_xlabel("env steps")
    axes.set_ylabel("eval success rate (sparse)")
    axes.set_ylim(-0.02, 1.02)
    axes.set_title(f"mean and {confidence:.0%} bootstrap band over seeds")
    axes.grid(alpha=0.3)
    axes.legend(loc="lower right")
    figure.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        figure.savefig(tmp)
    plt.close(figure)


def write_tables(rows: list[dict], markdown_path: Path, csv_path: Path) -> None:
    with atomic_path(markdown_path) as tmp:
        tmp.write_text(format_table(rows, COLUMNS) + "\n")
    with atomic_path(csv_path) as tmp, tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS)
        writer.writeheader()
        # Scalars come back from TensorBoard as float32; 6 digits is all they hold.
        writer.writerows(
            {
                key: round(value, 6) if isinstance(value, float) else value
                for key, value in row.items()
            }
            for row in rows
        )


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(
        prog="python -m src.cli compare",
        description="Learning curves and a summary table from TensorBoard runs.",
    )
    parser.add_argument("runs", nargs="+", type=Path, help="run directories, or folders above them")
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument("--threshold", type=float, default=0.95)
    parser.add_argument("--confidence", type=float, default=0.95)
    args = parser.parse_args(argv)

    variants: dict[str, list[Run]] = {}
    for run_dir in find_run_dirs(args.runs):
        run = load_run(run_dir)
        if run is not None:
            variants.setdefault(run.variant, []).append(run)
    if not variants:
        print(f"error: no runs with {SUCCESS_TAG} under {args.runs}", file=sys.stderr)
        return 1

    rows = [summarise(variant, runs, args.threshold) for variant, runs in variants.items()]
    out = args.out
    written = [out / "learning_curves.png", out / "summary.md", out / "summary.csv"]
    plot_learning_curves(variants, args.threshold, written[0], args.confidence)
    write_tables(rows, written[1], written[2])
    print(format_table(rows, COLUMNS))
    print("wrote " + " ".join(str(path) for path in written))
    return 0
