"""``python -m src.cli compare RUNS... --out DIR``: learning curves and a table, at a common
step budget, with the interval estimates of rliable (Agarwal et al. 2021).

A run is a training run directory (its ``evaluations.csv``, or failing that its
TensorBoard events) or a committed per-run CSV ``<variant>/seed<k>.csv``. Runs group into
variants (``runs/<variant>/seed<k>/`` → ``<variant>``). Every figure is taken over the
same steps for every run, the **common budget**: from the latest first evaluation to the
earliest last evaluation of all runs, so a seed that trained longer does not look better
for it. Per run:

- ``auc``: mean success over the budget (trapezoids between evaluations ÷ its length);
- ``final_success``: success at the end of the budget (``final_sparse_return`` with
  ``--metric sparse_return``, below);
- ``steps_to_threshold``: the first evaluated step within the budget with success ≥ the
  threshold (``--threshold``; for a success rate 0.9 unless given). A run that never gets
  there is **censored at the budget**: it counts as the budget itself, so a variant's
  figure is then a lower bound, and ``reached`` says how many of its runs did get there.

Success is the evaluations' (``--metric success_rate``, the default: the kitchen's
success test on the evaluation episodes, with the config's ``eval.deterministic``
actions), or the training rollouts' (``--metric rollout_success_rate``: SB3's
``rollout/success_rate``, the same test over the last 100 training episodes, with the
sampled actions the agent trains with; lagging, since 100 episodes span up to 28k steps).
Both are rates, in [0, 1], and so is the threshold. ``--metric sparse_return`` takes the
figures over the evaluations' mean sparse return instead: the kitchen's sparse reward pays
1 for each task when it is done, so it is the tasks completed per evaluation episode, 0 to
the number of tasks (0–4 in the four-task study: ``--threshold 4``, all four done). Its
threshold is then a number of tasks, which no default fits (a rate's 0.9 would be less
than one task per episode): ``--threshold`` must be given. The figures are then in tasks
(the AUC the mean tasks completed over the budget), and so are the figure's axis, the
tables' words and the final value's columns in ``summary.csv``:
``final_sparse_return_iqm`` (``_low``, ``_high``, ``_mean``) where a success rate's are
``final_success_iqm`` and so on (both rates keep that name, as every committed
``summary.csv`` has it); ``auc_*`` and ``steps_to_threshold_*`` are named alike for every
metric.

Per variant each figure is given as the interquartile mean (IQM) with a 95 %
stratified-bootstrap interval, beside the plain mean, and the probability of improvement
P(AUC of a run of the variant > AUC of a run of the baseline, ``ppo_state``) with its
interval. Written to ``--out``:

- ``learning_curves.png``: one panel per variant with each run's success against env
  steps and the IQM over its runs with the 95 % band (as far as all of its runs reach),
  the baseline's IQM in every other panel, the common budget marked;
- ``summary.md`` and ``summary.csv``: one row per variant;
- ``runs/<variant>/<run>.csv``: every evaluation of every run (step, success rate, sparse
  return, episode length, wall-clock, and the training-rollout success at that step),
  small enough to commit and to compare again;
- ``tensorboard/<variant>/<run>/``: the same evaluations as TensorBoard event files, with
  the variant and seed as hparams (:mod:`src.study.tensorboard_export`), small enough to
  commit: ``tensorboard --logdir DIR/tensorboard`` shows every run at once.

Each run's fingerprint (what decided its learning, :mod:`src.rl.records.fingerprint`: its
run directory's ``fingerprint.json``, or ``runs/<variant>/<run>.fingerprint.json``
beside a committed CSV, where compare writes it too) groups the runs: every table marks
each variant as one fingerprint, ``MIXED`` where its seeds (or a resumed seed's starts)
have several, or ``unknown`` where runs record none (runs from before fingerprints: one
code is then not shown, nor is a mix), and ``(dirty)`` where a run started with
uncommitted changes to its code. ``summary.csv`` has it in its ``fingerprint`` column,
``per_run.md`` each run's own; after the summary compare prints each run's fingerprint
and, for a mixed variant, the parts that differ. ``--strict`` refuses to compare a
variant that is not one fingerprint, mixed or unknown.

Its last printed line names the files it wrote.
"""

from __future__ import annotations

import csv
import math
import re
import warnings
from collections.abc import Collection
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from jsonargparse import ArgumentParser
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from src.rl.evaluations import EVALUATION_COLUMNS, EVALUATIONS_CSV, read_evaluations
from src.utils.io import atomic_path
from src.utils.report import format_table

# src.rl.records.fingerprint (through src.utils.precision) and src.study.tensorboard_export (through
# torch.utils.tensorboard) import torch, which reading curves does not need: they are
# imported where they are used, so that importing this module (the sweep's planning,
# scripts that want its constants) does not pay for torch.
if TYPE_CHECKING:
    from src.rl.records.fingerprint import RunFingerprints
    from src.study.tensorboard_export import RunScalars

# TensorBoard tag of each per-run CSV column (compare reads runs that predate the CSV).
TAGS = {
    "success_rate": "eval/success_rate",
    "sparse_return": "eval/sparse_return",
    "episode_length": "eval/episode_length",
    "wall_clock_s": "time/elapsed_s",
}
# The second success measure: SB3's training-rollout success (``rollout/success_rate``:
# the kitchen's success test over the last 100 training episodes, actions sampled as PPO
# and SAC train with them), at each evaluation step the latest value logged by then.
# Read from the run's TensorBoard events, kept in its per-run CSV beside the evaluations.
ROLLOUT_SUCCESS = "rollout_success_rate"
ROLLOUT_SUCCESS_TAG = "rollout/success_rate"
RUN_CSV_COLUMNS = (*EVALUATION_COLUMNS, ROLLOUT_SUCCESS)
SPARSE_RETURN = "sparse_return"
# Each metric compare can take its figures over (``--metric``, a per-run CSV column) → its
# label. The first two are success rates, in [0, 1] (RATE_METRICS); the sparse return is
# the tasks completed per evaluation episode, 0 to the number of tasks.
SUCCESS_METRICS = {
    "success_rate": "eval success rate (sparse)",
    ROLLOUT_SUCCESS: "training-rollout success (last 100 episodes)",
    SPARSE_RETURN: "tasks completed per evaluation episode (sparse return)",
}
RATE_METRICS = ("success_rate", ROLLOUT_SUCCESS)
# steps_to_threshold's threshold for a success rate when none is given; the sparse return
# has none (a number of tasks is the study's choice).
RATE_THRESHOLD = 0.9
FLOAT32_TOLERANCE = 1e-6
SEED_DIR = re.compile(r"seed\d+")
RUN_CSV = re.compile(r"seed\d+\.csv")
# The per-run figures (run_scores' keys); summary.csv holds <name>_iqm, _low, _high and
# _mean of each, the name of "final" being final_column(metric).
FIGURES = ("steps_to_threshold", "auc", "final")
PER_RUN_TABLE = "per_run.md"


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
    evaluations: dict[str, np.ndarray]  # RUN_CSV_COLUMNS → (T,), NaN where not logged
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
    from src.study.tensorboard_export import EVENT_FILE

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
    """A run's evaluations, or None when it has none yet. A training run's rollout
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
    if not rows:
        return None
    rows.sort(key=lambda row: row["step"])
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
        for column in RUN_CSV_COLUMNS
    }
    return Run(variant, name, evaluations)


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


def _interval_estimates(scores, func, reps: int, seed: int):
    """rliable's stratified bootstrap: (point estimate, (low, high)), reproducible."""
    from rliable import library as rly

    # rliable 1.2's stratified bootstraps draw their resamples from NumPy's global
    # generator (np.random.choice in update_indices), not from the RandomState they are
    # handed: seeded here for the call and put back after, or the intervals would depend
    # on whatever drew from it before (measured: 4 different CIs in 30 repeats).
    global_state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():
            # rliable hands arch the RandomState through a keyword arch has deprecated.
            warnings.filterwarnings("ignore", "random_state is deprecated", FutureWarning)
            points, intervals = rly.get_interval_estimates(
                {"x": scores}, func, reps=reps, random_state=np.random.RandomState(seed)
            )
    finally:
        np.random.set_state(global_state)
    return points["x"], intervals["x"]


def _iqm(scores: np.ndarray) -> np.ndarray:
    from rliable import metrics

    return np.array([metrics.aggregate_iqm(scores)])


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


def summarise(
    variant: str,
    runs: list[Run],
    threshold: float,
    budget: tuple[float, float],
    baseline: tuple[str, np.ndarray] | None,
    reps: int,
    seed: int = 0,
) -> dict:
    from src.rl.records.fingerprint import describe_variant

    scores = run_scores(runs, threshold, budget)
    row: dict = {
        "variant": variant,
        "seeds": len(runs),
        "budget_start_steps": budget[0],
        "budget_steps": budget[1],
        "threshold": threshold,
        "reached": f"{scores['reached']}/{len(runs)}",
    }
    for figure in FIGURES:
        values = scores[figure]
        column = final_column(runs[0].metric) if figure == "final" else figure
        point, (low, high) = _interval_estimates(values[:, None], _iqm, reps, seed)
        row.update(
            {
                f"{column}_iqm": float(point[0]),
                f"{column}_low": float(low[0]),
                f"{column}_high": float(high[0]),
                f"{column}_mean": float(values.mean()),
            }
        )
    if baseline is not None:
        from rliable import metrics

        name, baseline_auc = baseline
        point, (low, high) = _interval_estimates(
            (scores["auc"][:, None], baseline_auc[:, None]),
            metrics.probability_of_improvement,
            reps,
            seed,
        )
        row.update(
            {
                f"p_improvement_vs_{name}": float(point),
                f"p_improvement_vs_{name}_low": float(low[0]),
                f"p_improvement_vs_{name}_high": float(high[0]),
            }
        )
    wall_clock = np.array([run.wall_clock_s_per_100k for run in runs])
    row["wall_clock_s_per_100k"] = (
        float(np.nanmean(wall_clock)) if not np.isnan(wall_clock).all() else math.nan
    )
    row["fingerprint"] = describe_variant([run.fingerprints for run in runs])[1]
    return row


def iqm_curve(runs: list[Run], reps: int, seed: int = 0):
    """(steps, IQM, low, high) of success over the evaluated steps that all ``runs`` reach,
    each run interpolated between its own evaluations."""
    start, end = common_budget(runs)
    steps = np.unique(np.concatenate([run.steps for run in runs]))
    steps = steps[(steps >= start) & (steps <= end)]
    values = np.stack([run.success_at(steps) for run in runs])

    def per_step(scores: np.ndarray) -> np.ndarray:
        return np.array([_iqm(scores[:, column])[0] for column in range(scores.shape[1])])

    point, (low, high) = _interval_estimates(values, per_step, reps, seed)
    return steps, point, low, high


def learning_curves_figure(
    variants: dict[str, list[Run]],
    threshold: float,
    budget: float,
    reps: int,
    metric: str = "success_rate",
    baseline: str | None = None,
):
    """A matplotlib figure, one panel per variant (the baseline's first): each run's own
    curve (thin), the IQM over its runs with the 95 % band (bold), and the baseline's IQM
    repeated in every other panel. Runs, not only the IQM: with a handful of seeds that
    either learn or never do, the band alone hides which did."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter

    columns = min(4, len(variants))
    rows = math.ceil(len(variants) / columns)
    figure, axes = plt.subplots(
        rows,
        columns,
        figsize=(3.4 * columns, 2.9 * rows),
        dpi=110,
        sharex=True,
        sharey=True,
        squeeze=False,
    )
    colours = plt.get_cmap("tab10")
    # A rate's axis is [0, 1]; tasks completed go up to the most any run or the threshold has.
    top = 1.0
    if metric not in RATE_METRICS:
        highest = max(float(np.nanmax(run.success)) for runs in variants.values() for run in runs)
        top = max(1.0, float(math.ceil(max(highest, threshold))))
    # The baseline's panel first, the others in their (sorted) order, colours kept.
    order = sorted(variants, key=lambda variant: variant != baseline)
    curves = {variant: iqm_curve(variants[variant], reps) for variant in order}
    for panel, variant in enumerate(order):
        runs, axis = variants[variant], axes.flat[panel]
        colour = colours(list(variants).index(variant) % 10)
        steps, iqm, low, high = curves[variant]
        axis.fill_between(steps, low, high, color=colour, alpha=0.12, linewidth=0)
        for run in runs:
            label = "each seed" if run is runs[0] else None
            axis.plot(
                run.steps,
                run.success,
                color=colour,
                alpha=0.7,
                lw=0.9,
                label=label,
                gid=f"run {run.name}",
            )
        axis.plot(steps, iqm, color=colour, lw=2.2, label="IQM, 95 % band", gid="iqm")
        if baseline in curves and baseline != variant:
            axis.plot(
                curves[baseline][0],
                curves[baseline][1],
                color="black",
                linewidth=1.2,
                linestyle="--",
                label=f"{baseline} IQM",
                gid="baseline iqm",
            )
        reached = sum(not math.isnan(run.steps_to(threshold, budget)) for run in runs)
        seeds = "1 seed" if len(runs) == 1 else f"{len(runs)} seeds"
        axis.set_title(f"{variant}\n{seeds}, {reached} reached {threshold:g}", fontsize=9)
        axis.axhline(threshold, color="grey", linestyle=":", linewidth=1)
        axis.axvline(budget, color="grey", linestyle="--", linewidth=0.8)
        axis.set_ylim(-0.03 * top, 1.03 * top)
        axis.grid(alpha=0.3)
        axis.tick_params(labelsize=8)
        axis.xaxis.set_major_formatter(FuncFormatter(lambda step, _: f"{step / 1000:g}k"))
        axis.legend(loc="upper left", fontsize=7)
    for axis in axes.flat[len(variants) :]:
        axis.set_visible(False)
    for axis in axes[:, 0]:
        axis.set_ylabel(SUCCESS_METRICS[metric], fontsize=8)
    for axis in axes.flat[max(0, len(variants) - columns) : len(variants)]:
        axis.set_xlabel("env steps", fontsize=8)
        axis.xaxis.set_tick_params(labelbottom=True)
    figure.suptitle(
        "each seed (thin) and the IQM over seeds with its 95 % stratified-bootstrap band "
        f"(bold); dotted: {threshold:g}; dashed grey: the common budget",
        fontsize=9,
    )
    figure.tight_layout()
    return figure


def plot_learning_curves(
    variants: dict[str, list[Run]],
    threshold: float,
    budget: float,
    path: Path,
    reps: int,
    metric: str = "success_rate",
    baseline: str | None = None,
) -> None:
    """:func:`learning_curves_figure`, written to ``path`` (PNG)."""
    import matplotlib.pyplot as plt

    figure = learning_curves_figure(variants, threshold, budget, reps, metric, baseline)
    with atomic_path(path, suffix=".png") as tmp:
        figure.savefig(tmp)
    plt.close(figure)


def _round(value):
    # Scalars from TensorBoard are float32: 6 significant digits is all they hold.
    return float(f"{value:.6g}") if isinstance(value, float) else value


def _with_interval(row: dict, key: str, digits: str, point: str = "_iqm") -> str:
    """``point [low, high]`` of the figure ``key`` of a summary row."""
    point, low, high = row[key + point], row[f"{key}_low"], row[f"{key}_high"]
    return f"{point:{digits}} [{low:{digits}}, {high:{digits}}]"


def write_tables(
    rows: list[dict],
    baseline: str | None,
    markdown_path: Path,
    csv_path: Path,
    metric: str = "success_rate",
    held_back: list[str] | None = None,
) -> None:
    with atomic_path(csv_path) as tmp, tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows({key: _round(value) for key, value in row.items()} for row in rows)

    threshold, budget = rows[0]["threshold"], rows[0]["budget_steps"]
    noun, final = metric_noun(metric), final_column(metric)
    readable = []
    for row in rows:
        cells = {
            "variant": row["variant"],
            "seeds": row["seeds"],
            f"reached {threshold:g}": row["reached"],
            f"steps to {threshold:g}, IQM [95% CI]": _with_interval(
                row, "steps_to_threshold", ".0f"
            ),
            "mean": f"{row['steps_to_threshold_mean']:.0f}",
            "AUC, IQM [95% CI]": _with_interval(row, "auc", ".3f"),
            "AUC mean": f"{row['auc_mean']:.3f}",
            f"final {noun}, IQM [95% CI]": _with_interval(row, final, ".2f"),
            "final mean": f"{row[final + '_mean']:.2f}",
            "s per 100k": row["wall_clock_s_per_100k"],
            "fingerprint": row["fingerprint"],
        }
        key = f"p_improvement_vs_{baseline}"
        if key in row:
            cells[f"P(AUC > {baseline}) [95% CI]"] = _with_interval(row, key, ".2f", point="")
        readable.append(cells)
    notes = (
        f"{noun.capitalize()}: {SUCCESS_METRICS[metric]}. "
        f"Common budget: env steps {rows[0]['budget_start_steps']:.0f}–{budget:.0f}, the steps "
        f"every run reached; AUC (mean {noun}) and final {noun} are taken over it. A run that "
        f"never reaches {threshold:g} within it counts as {budget:.0f} steps (censored: the "
        "figure is then a lower bound). IQM: interquartile mean over seeds; intervals: 95 % "
        "stratified bootstrap (rliable)."
    )
    if held_back:
        notes += (
            " Finished, but held back from this comparison so that its variants are "
            f"compared over the same seeds: {', '.join(held_back)}."
        )
    with atomic_path(markdown_path) as tmp:
        tmp.write_text(format_table(readable, list(readable[0])) + "\n\n" + notes + "\n")


def write_run_table(
    variants: dict[str, list[Run]], threshold: float, budget: tuple[float, float], path: Path
) -> None:
    """``per_run.md``: every run's own figures over the common budget, the numbers the
    summary aggregates, so no seed hides inside an IQM."""
    noun = metric_noun(next(iter(variants.values()))[0].metric)
    rows = []
    for variant, runs in variants.items():
        scores = run_scores(runs, threshold, budget)
        for index, run in enumerate(runs):
            reached = run.steps_to(threshold, budget[1])
            rows.append(
                {
                    "variant": variant,
                    "run": run.name,
                    f"first ≥ {threshold:g}": "never" if math.isnan(reached) else f"{reached:.0f}",
                    "AUC": f"{scores['auc'][index]:.3f}",
                    f"final {noun}": f"{scores['final'][index]:.2f}",
                    f"max {noun}": f"{np.nanmax(run.success):.2f}",
                    "last step": f"{run.steps[-1]}",
                    "wall-clock s": f"{run.evaluations['wall_clock_s'][-1]:.0f}",
                    "fingerprint": run.fingerprints.describe() if run.fingerprints else "unknown",
                }
            )
    notes = (
        f"Over the common budget, env steps {budget[0]:.0f}–{budget[1]:.0f}, as in "
        f"summary.md; max {noun} over every evaluation, past the budget too; wall-clock "
        "at the last evaluation."
    )
    with atomic_path(path) as tmp:
        tmp.write_text(format_table(rows, list(rows[0])) + "\n\n" + notes + "\n")


def write_run_csv(run: Run, path: Path) -> None:
    """The run's evaluations at ``path``, and its fingerprint beside them (none left
    there when the run records none)."""
    from src.rl.records.fingerprint import fingerprint_path, write_fingerprints

    with atomic_path(path, suffix=".csv") as tmp, tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=RUN_CSV_COLUMNS)
        writer.writeheader()
        for index in range(len(run.steps)):
            writer.writerow(
                {
                    column: int(values[index]) if column == "step" else _round(float(values[index]))
                    for column, values in run.evaluations.items()
                }
            )
    if run.fingerprints is not None:
        write_fingerprints(run.fingerprints, fingerprint_path(path))
    else:
        fingerprint_path(path).unlink(missing_ok=True)


def print_fingerprints(variants: dict[str, list[Run]]) -> None:
    """Each run's fingerprints; for a variant that mixes them, what differs from the
    first."""
    from src.rl.records.fingerprint import differing_parts

    print("\nfingerprints (what decided each run's learning):")
    for variant, runs in variants.items():
        for run in runs:
            described = run.fingerprints.describe() if run.fingerprints else "unknown"
            print(f"  {variant}/{run.name}: {described}")
        known = [run.fingerprints for run in runs if run.fingerprints is not None]
        parts = {h: fp.parts[h] for fp in known for h in fp.hashes}
        first, *others = list(parts) or [None]
        for other in others:
            differing = "; ".join(differing_parts(parts[first], parts[other]))
            print(f"  MIXED {variant}: {other} differs from {first} in {differing}")


def tensorboard_run(run: Run) -> RunScalars:
    """A run as :mod:`src.study.tensorboard_export` writes it: ``<variant>/<run>``, every
    column under the tag training logs it with, its variant and its seed (from its name
    ``seed<k>``) as hparams. Values as its per-run CSV holds them, so the export is the
    same whether compare read the run's directory or its CSV."""
    from src.study.tensorboard_export import RunScalars

    hyperparameters: dict[str, str | int] = {"variant": run.variant}
    if SEED_DIR.fullmatch(run.name):
        hyperparameters["seed"] = int(run.name.removeprefix("seed"))
    tags = {**TAGS, ROLLOUT_SUCCESS: ROLLOUT_SUCCESS_TAG}
    return RunScalars(
        name=f"{run.variant}/{run.name}",
        hparams=hyperparameters,
        steps=[int(step) for step in run.steps],
        wall_clock_s=[_round(float(value)) for value in run.evaluations["wall_clock_s"]],
        scalars={
            tag: [_round(float(value)) for value in run.evaluations[column]]
            for column, tag in tags.items()
        },
    )


def run_csv_path(out: Path, variant: str, name: str) -> Path:
    """Where :func:`compare` writes a run's evaluations under ``out``: what a study
    commits, and what a later sweep reads back as a finished run."""
    return out / "runs" / variant / f"{name}.csv"


def compare(
    paths: list[Path],
    out: Path,
    threshold: float | None = None,
    baseline: str = "ppo_state",
    reps: int = 2000,
    metric: str = "success_rate",
    write_runs: bool = True,
    strict: bool = False,
    held_back: Collection[str] = (),
) -> list[Path]:
    """Everything ``main`` writes, as a function (the sweep calls it); ``ValueError`` when
    there is nothing to compare, a run lacks ``metric`` or a setting is out of range
    (``threshold`` None: a success rate's default, none for the sparse return:
    :func:`check_threshold`). ``write_runs`` False leaves the per-run CSVs and their
    TensorBoard export out (a second comparison of runs whose CSVs are written already).
    ``held_back`` names runs (``variant/seedN``) that are written as per-run CSVs and to
    TensorBoard but left out of the curves and tables, and named under ``summary.md``:
    the sweep's finished runs of a seed that not every variant of their stage has yet."""
    from src.rl.records.fingerprint import describe_variant, fingerprint_path, read_fingerprints
    from src.study.tensorboard_export import TENSORBOARD_DIR, write_tensorboard

    if metric not in SUCCESS_METRICS:
        raise ValueError(f"--metric {metric!r}: expected one of {', '.join(SUCCESS_METRICS)}")
    threshold = check_threshold(metric, threshold)
    if reps < 1:
        raise ValueError(f"--reps {reps}: at least 1 bootstrap resample")
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a directory")
    every_run: list[Run] = []
    for variant, name, source in find_runs(paths):
        run = load_run(variant, name, source)
        if run is not None:
            run.metric = metric
            run.fingerprints = read_fingerprints(fingerprint_path(source))
            every_run.append(run)
    if not every_run:
        raise ValueError(f"no runs with evaluations under {' '.join(map(str, paths))}")
    unknown = set(held_back) - {f"{run.variant}/{run.name}" for run in every_run}
    if unknown:
        raise ValueError(f"held back, but not among the runs: {', '.join(sorted(unknown))}")
    variants: dict[str, list[Run]] = {}
    for run in every_run:
        if f"{run.variant}/{run.name}" not in held_back:
            variants.setdefault(run.variant, []).append(run)
    if not variants:
        raise ValueError(f"every run is held back: {', '.join(sorted(held_back))}")
    compared = [run for runs in variants.values() for run in runs]
    lacking = [f"{run.variant}/{run.name}" for run in compared if np.isnan(run.success).any()]
    if lacking:
        tag = {**TAGS, ROLLOUT_SUCCESS: ROLLOUT_SUCCESS_TAG}[metric]
        raise ValueError(
            f"no {metric} at every evaluation of {', '.join(lacking)}: a per-run CSV from "
            f"before the column, or a run whose events lack {tag}; compare "
            "their run directories, or leave them out"
        )
    if strict:  # before anything is written
        refused = [
            f"{variant} ({text})"
            for variant, runs in variants.items()
            for kind, text in [describe_variant([run.fingerprints for run in runs])]
            if kind != "one"
        ]
        if refused:
            raise ValueError(
                f"--strict: not one fingerprint per variant: {'; '.join(refused)}; compare "
                "without --strict to see them marked"
            )
    budget = common_budget(compared)
    reference = None
    if baseline in variants:
        reference = (baseline, run_scores(variants[baseline], threshold, budget)["auc"])
    rows = [
        summarise(variant, runs, threshold, budget, reference, reps)
        for variant, runs in variants.items()
    ]
    written = [out / "learning_curves.png", out / "summary.md", out / "summary.csv"]
    plot_learning_curves(
        variants,
        threshold,
        budget[1],
        written[0],
        reps,
        metric,
        baseline if reference else None,
    )
    write_tables(
        rows, baseline if reference else None, written[1], written[2], metric, sorted(held_back)
    )
    write_run_table(variants, threshold, budget, out / PER_RUN_TABLE)
    written.append(out / PER_RUN_TABLE)
    if write_runs:
        for run in every_run:
            path = run_csv_path(out, run.variant, run.name)
            write_run_csv(run, path)
            written.append(path)
        tensorboard = [tensorboard_run(run) for run in every_run]
        written += write_tensorboard(tensorboard, out / TENSORBOARD_DIR)
    print((out / "summary.md").read_text(), end="")
    print_fingerprints(variants)
    return written


def main(argv: list[str] | None = None) -> int:
    from src.study.tensorboard_export import TENSORBOARD_DIR

    parser = ArgumentParser(
        prog="python -m src.cli compare",
        description="Learning curves and a summary table of runs at a common step budget.",
    )
    parser.add_argument(
        "runs", nargs="+", type=Path, help="run directories, per-run CSVs, or folders above them"
    )
    parser.add_argument("--out", type=Path, default=Path("results"))
    parser.add_argument(
        "--threshold",
        type=float | None,
        default=None,
        help="for steps to threshold: a success rate in (0, 1] (0.9 unless given), or "
        "with --metric sparse_return a number of tasks completed, which it needs (4: all "
        "four of the four-task study)",
    )
    parser.add_argument(
        "--baseline", type=str, default="ppo_state", help="variant for P(improvement)"
    )
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    parser.add_argument(
        "--metric",
        default="success_rate",
        choices=list(SUCCESS_METRICS),
        help="success_rate: the evaluations; rollout_success_rate: the training rollouts; "
        "sparse_return: tasks completed per evaluation episode",
    )
    parser.add_argument(
        "--strict",
        action="store_true",
        help="refuse (error, status 2) when a variant's runs are not one fingerprint: mixed "
        "(seeds, or a resumed seed's starts, of different config, subgoal model, source, "
        "library versions or precisions), or unknown (runs from before fingerprints, such "
        "as results/figure4's). Without it such variants are marked MIXED or unknown in "
        "every table",
    )
    args = parser.parse_args(argv)
    # A user's error (no runs, a bad value) goes up to src.cli: "error: ...", status 2.
    written = compare(
        args.runs,
        args.out,
        args.threshold,
        args.baseline,
        args.reps,
        args.metric,
        strict=args.strict,
    )
    runs = sum(path.parent.parent == args.out / "runs" for path in written)
    print(
        "wrote "
        + " ".join(map(str, written[:4]))
        + f", {runs} per-run CSVs in {args.out / 'runs'} and their TensorBoard runs in "
        + str(args.out / TENSORBOARD_DIR)
    )
    return 0
