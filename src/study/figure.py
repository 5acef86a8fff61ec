"""``learning_curves.png``: one panel per variant, each run's curve beside the IQM over
its runs with the 95 % band of :mod:`src.study.stats` (exact where it can be), the
baseline's IQM in every other panel."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from src.study.curves import RATE_METRICS, SUCCESS_METRICS, Run, common_budget
from src.study.stats import iqm_interval
from src.utils.io import atomic_path


def iqm_curve(runs: list[Run], reps: int, seed: int = 0):
    """(steps, IQM, low, high) of success over the evaluated steps that all ``runs`` reach,
    each run interpolated between its own evaluations; each step's band is that step's
    own bootstrap interval (as rliable's stratified bootstrap gives it, a step per task),
    drawn with at most ``reps`` resamples where it is not exact."""
    start, end = common_budget(runs)
    steps = np.unique(np.concatenate([run.steps for run in runs]))
    steps = steps[(steps >= start) & (steps <= end)]
    values = np.stack([run.success_at(steps) for run in runs])
    intervals = [
        iqm_interval(values[:, column], reps, seed, max_reps=reps)
        for column in range(values.shape[1])
    ]
    point, low, high = (
        np.array([getattr(interval, key) for interval in intervals])
        for key in ("point", "low", "high")
    )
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
