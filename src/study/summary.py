"""compare's tables: one row of figures per variant (``summary.md``, ``summary.csv``) with
their intervals (:mod:`src.study.stats`) and, under a study's rule, the verdict of each
comparison with the baseline; every run's own figures (``per_run.md``)."""

from __future__ import annotations

import csv
import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from src.rl.records.run_fingerprints import describe_cpu_kinds, describe_variant
from src.study.curves import (
    SUCCESS_METRICS,
    Run,
    _round,
    final_column,
    metric_noun,
    run_scores,
)
from src.study.stats import (
    EXACT,
    MC_STANDARD_ERROR,
    MONTE_CARLO,
    Interval,
    VerdictRule,
    improvement_interval,
    iqm_interval,
    probability_of_improvement,
    verdict,
)
from src.utils.io import atomic_path
from src.utils.report import format_table

# The per-run figures (run_scores' keys); summary.csv holds <name>_iqm, _low, _high and
# _mean of each, the name of "final" being final_column(metric).
FIGURES = ("steps_to_threshold", "auc", "final")
PER_RUN_TABLE = "per_run.md"
BASELINE_VERDICT = "baseline"


@dataclass
class Baseline:
    """The variant every other is compared with: its runs' AUCs over the common budget,
    and over the rule's confirming metric where the rule has one."""

    name: str
    auc: np.ndarray
    confirm_auc: np.ndarray | None = None


def with_metric(runs: list[Run], metric: str) -> list[Run]:
    """The same runs, their figures taken over another column."""
    return [dataclasses.replace(run, metric=metric) for run in runs]


def summarise(
    variant: str,
    runs: list[Run],
    threshold: float,
    budget: tuple[float, float],
    baseline: Baseline | None,
    reps: int,
    seed: int = 0,
    rule: VerdictRule | None = None,
) -> dict:
    """The variant's row: its figures' IQMs, intervals and means, P(AUC > baseline) with
    its interval and, under ``rule``, the verdict; how the intervals were found
    (``bootstrap``: exact, or Monte Carlo with the larger standard error of its bounds)."""

    scores = run_scores(runs, threshold, budget)
    row: dict = {
        "variant": variant,
        "seeds": len(runs),
        "budget_start_steps": budget[0],
        "budget_steps": budget[1],
        "threshold": threshold,
        "reached": f"{scores['reached']}/{len(runs)}",
    }
    intervals: list[Interval] = []
    for figure in FIGURES:
        values = scores[figure]
        column = final_column(runs[0].metric) if figure == "final" else figure
        interval = iqm_interval(values, reps, seed)
        intervals.append(interval)
        row.update(
            {
                f"{column}_iqm": interval.point,
                f"{column}_low": interval.low,
                f"{column}_high": interval.high,
                f"{column}_mean": float(values.mean()),
            }
        )
    judged = None
    if baseline is not None:
        judged = improvement_interval(scores["auc"], baseline.auc, reps, seed)
        intervals.append(judged)
        key = f"p_improvement_vs_{baseline.name}"
        row.update({key: judged.point, f"{key}_low": judged.low, f"{key}_high": judged.high})
    wall_clock = np.array([run.wall_clock_s_per_100k for run in runs])
    row["wall_clock_s_per_100k"] = (
        float(np.nanmean(wall_clock)) if not np.isnan(wall_clock).all() else math.nan
    )
    recorded = [run.fingerprints for run in runs]
    row["fingerprint"] = describe_variant(recorded)[1]
    row["cpu_kind"] = describe_cpu_kinds(recorded)[1]
    if rule is not None and baseline is not None and judged is not None:
        row.update(_verdict_columns(variant, runs, threshold, budget, baseline, rule, judged))
    row["bootstrap"] = EXACT if all(i.method == EXACT for i in intervals) else MONTE_CARLO
    row["bootstrap_resamples"] = max(interval.resamples for interval in intervals)
    row["bootstrap_mc_se"] = max(interval.mc_se for interval in intervals)
    return row


def _verdict_columns(
    variant: str,
    runs: list[Run],
    threshold: float,
    budget: tuple[float, float],
    baseline: Baseline,
    rule: VerdictRule,
    judged: Interval,
) -> dict:
    key = f"verdict_vs_{baseline.name}"
    columns: dict = {}
    confirm = None
    if rule.confirm_metric is not None:
        assert baseline.confirm_auc is not None  # compare computes it with the rule
        auc = run_scores(with_metric(runs, rule.confirm_metric), threshold, budget)["auc"]
        confirm = probability_of_improvement(auc, baseline.confirm_auc)
        columns[f"p_improvement_vs_{baseline.name}_{rule.confirm_metric}"] = confirm
    if variant == baseline.name:
        columns.update({key: BASELINE_VERDICT, f"{key}_borderline": ""})
        return columns
    word, close = verdict(rule, judged, confirm)
    if variant in rule.exploratory:
        word += " (exploratory)"
    columns.update({key: word, f"{key}_borderline": "; ".join(close)})
    return columns


def _with_interval(row: dict, key: str, digits: str, point: str = "_iqm") -> str:
    """``point [low, high]`` of the figure ``key`` of a summary row."""
    point, low, high = row[key + point], row[f"{key}_low"], row[f"{key}_high"]
    return f"{point:{digits}} [{low:{digits}}, {high:{digits}}]"


def _bootstrap_note(rows: list[dict]) -> str:
    exact = [row["variant"] for row in rows if row["bootstrap"] == EXACT]
    if len(exact) == len(rows):
        return (
            "intervals: 95 % stratified bootstrap, exact (every distinct resample of each "
            "variant's runs, weighted by its probability: the limit of rliable's percentile "
            "interval; src/study/stats.py)."
        )
    drawn = [row for row in rows if row["bootstrap"] != EXACT]
    listed = ", ".join(
        f"{row['variant']} ({row['bootstrap_resamples']} resamples, standard error of the "
        f"bounds ≤ {row['bootstrap_mc_se']:.4f})"
        for row in drawn
    )
    note = (
        "intervals: 95 % stratified bootstrap (src/study/stats.py); Monte Carlo, too many "
        f"runs to enumerate their resamples, for {listed}"
    )
    if any(row["bootstrap_mc_se"] >= MC_STANDARD_ERROR for row in drawn):
        note += f" (above the {MC_STANDARD_ERROR:g} aimed at: the resamples' limit was reached)"
    return note + (f"; exact for the others ({', '.join(exact)})." if exact else ".")


def write_tables(
    rows: list[dict],
    baseline: str | None,
    markdown_path,
    csv_path,
    metric: str = "success_rate",
    held_back: list[str] | None = None,
    rule: VerdictRule | None = None,
    appendix: str = "",
    cpu_kinds: list[str] | None = None,
) -> None:
    """``summary.csv`` (every column, 6 significant digits) and ``summary.md`` (the
    figures with their intervals, the verdicts under ``rule``, notes on what they are,
    and on the CPU kinds the runs recorded where there are several; ``appendix`` after
    them)."""
    with atomic_path(csv_path) as tmp, tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows({key: _round(value) for key, value in row.items()} for row in rows)

    threshold, budget = rows[0]["threshold"], rows[0]["budget_steps"]
    noun, final = metric_noun(metric), final_column(metric)
    readable = []
    verdict_key = f"verdict_vs_{baseline}"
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
            "CPU kind": row["cpu_kind"],
        }
        key = f"p_improvement_vs_{baseline}"
        if key in row:
            cells[f"P(AUC > {baseline}) [95% CI]"] = _with_interval(row, key, ".2f", point="")
        if verdict_key in row:
            borderline = " (borderline)" * bool(row[f"{verdict_key}_borderline"])
            cells["verdict"] = row[verdict_key] + borderline
        readable.append(cells)
    notes = (
        f"{noun.capitalize()}: {SUCCESS_METRICS[metric]}. "
        f"Common budget: env steps {rows[0]['budget_start_steps']:.0f}–{budget:.0f}, the steps "
        f"every run reached; AUC (mean {noun}) and final {noun} are taken over it. A run that "
        f"never reaches {threshold:g} within it counts as {budget:.0f} steps (censored: the "
        "figure is then a lower bound). IQM: interquartile mean over seeds; "
        + _bootstrap_note(rows)
    )
    if cpu_kinds and len(cpu_kinds) > 1:
        notes += (
            f" The runs trained on {len(cpu_kinds)} CPU kinds ({', '.join(cpu_kinds)}; the "
            "CPU kind column): the same seed and code can train another run on another kind."
        )
    if held_back:
        notes += (
            " Finished, but held back from this comparison so that its variants are "
            f"compared over the same seeds: {', '.join(held_back)}."
        )
    if rule is not None and baseline is not None and verdict_key in rows[0]:
        notes += f"\n\nVerdict, by the study's rule: {rule.describe(baseline, metric)}."
        for row in rows:
            if row[f"{verdict_key}_borderline"]:
                notes += f" Borderline: {row['variant']}, {row[f'{verdict_key}_borderline']}."
    with atomic_path(markdown_path) as tmp:
        text = format_table(readable, list(readable[0])) + "\n\n" + notes + "\n"
        tmp.write_text(text + (f"\n{appendix.rstrip()}\n" if appendix else ""))


def write_run_table(
    variants: dict[str, list[Run]], threshold: float, budget: tuple[float, float], path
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
                    "CPU": run.fingerprints.describe_cpu() if run.fingerprints else "unknown",
                }
            )
    notes = (
        f"Over the common budget, env steps {budget[0]:.0f}–{budget[1]:.0f}, as in "
        f"summary.md; max {noun} over every evaluation, past the budget too; wall-clock "
        "at the last evaluation."
    )
    with atomic_path(path) as tmp:
        tmp.write_text(format_table(rows, list(rows[0])) + "\n\n" + notes + "\n")


def read_summary(path) -> dict[str, dict[str, str]]:
    """A ``summary.csv`` that :func:`write_tables` wrote, by variant, for the scripts that
    quote it; ``ValueError`` for a table of another kind."""
    with open(path, newline="", encoding="utf-8") as handle:
        reader = csv.DictReader(handle)
        if "variant" not in (reader.fieldnames or []):
            raise ValueError(
                f"{path} has no variant column: not a table of compare's; write it again "
                "with `sweep --results_only`"
            )
        return {row["variant"]: row for row in reader}


def summary_cell(row: dict[str, str], key: str, table, kind: type = float):
    """``row[key]`` of a :func:`read_summary` table as ``kind``; ``ValueError`` naming the
    table, the variant and the column where it is missing or not one."""
    try:
        return kind(row[key])
    except (KeyError, TypeError, ValueError):
        noun = {float: "number", int: "whole number"}.get(kind, kind.__name__)
        raise ValueError(
            f"{table}: {row.get('variant')}'s {key} is missing or not a {noun}: write the "
            "table again (`sweep --results_only`)"
        ) from None
