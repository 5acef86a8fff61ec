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
interval. The intervals are exact where the runs are few enough to enumerate every
resample (up to 12 runs for an IQM, 7 against 7 for P), else Monte Carlo with enough
resamples that each bound's standard error is below 0.005, which the tables print
(:mod:`src.study.stats`). ``--reps`` is the least Monte-Carlo resamples, and the most
for each step of the figure's band.

**Verdicts.** Given a study's rule (``--helps_above``, ``--hurts_below``,
``--confirm_metric``, ``--exploratory``; the sweep passes its YAML's ``verdict``), each
variant's comparison with the baseline gets its word: **helps** (the lower bound of
P's interval above ``helps_above``, and, with ``--confirm_metric``, P over that metric's
AUC pointing the same way: its point estimate above ``helps_above``), **hurts** (the upper
bound below ``hurts_below``) or **no evidence either way**, marked **borderline** where a
bound lies within 0.01 of its threshold. Without a rule no word is printed.

Written to ``--out`` (by default ``outputs/compare``, ignored by git; a study's own is
``results/<study>``):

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

An ``--out`` that holds an earlier comparison's tables is refused unless ``--overwrite``
is given; its per-run CSVs of runs not compared now are then kept, and named.

Each run's fingerprint (what decided its learning, :mod:`src.rl.records.fingerprint`: its
run directory's ``fingerprint.json``, or ``runs/<variant>/<run>.fingerprint.json``
beside a committed CSV, where compare writes it too) groups the runs: every table marks
each variant as one fingerprint, ``MIXED`` where its seeds (or a resumed seed's starts)
have several, or ``unknown`` where runs record none (runs from before fingerprints: one
code is then not shown, nor is a mix), and ``(dirty)`` where a run started with
uncommitted changes to its code. ``summary.csv`` has it in its ``fingerprint`` column,
``per_run.md`` each run's own; after the summary compare prints each run's fingerprint
and, for a mixed variant, the parts that differ. The **CPU kind** (vendor and the
instruction-set features that pick the float kernels, part of the fingerprint) is a
column of its own, ``MIXED`` with each kind named where a variant's runs span several,
``unknown`` for fingerprints recorded before kinds were. ``--strict`` refuses to compare
a variant that is not one fingerprint, mixed or unknown.

Its last printed line names the files it wrote.
"""

from __future__ import annotations

import sys
from collections.abc import Collection
from pathlib import Path

import numpy as np
from jsonargparse import ActionYesNo, ArgumentParser

from src.rl.records.run_fingerprints import (
    describe_cpu_kinds,
    describe_variant,
    differing_parts,
    fingerprint_path,
    read_fingerprints,
)

# What the analysis scripts and the sweep take from compare, defined where they belong.
from src.study.curves import (  # noqa: F401
    FLOAT32_TOLERANCE,
    RATE_METRICS,
    RATE_THRESHOLD,
    ROLLOUT_SUCCESS,
    ROLLOUT_SUCCESS_TAG,
    RUN_CSV,
    RUN_CSV_COLUMNS,
    SEED_DIR,
    SPARSE_RETURN,
    SUCCESS_METRICS,
    TAGS,
    Run,
    _round,
    check_threshold,
    common_budget,
    final_column,
    find_runs,
    load_run,
    metric_noun,
    run_columns,
    run_csv_path,
    run_directory,
    run_scores,
    scalars_by_step,
    write_run_csv,
)
from src.study.figure import plot_learning_curves
from src.study.stats import VerdictRule
from src.study.summary import (
    PER_RUN_TABLE,
    Baseline,
    summarise,
    with_metric,
    write_run_table,
    write_tables,
)
from src.study.tensorboard_export import TENSORBOARD_DIR, RunScalars, write_tensorboard


def print_fingerprints(variants: dict[str, list[Run]]) -> None:
    """Each run's fingerprints and CPU; for a variant that mixes them, what differs from
    the first, and the CPU kinds its runs span."""

    print("\nfingerprints (what decided each run's learning):")
    for variant, runs in variants.items():
        for run in runs:
            described = run.fingerprints.describe() if run.fingerprints else "unknown"
            cpu = run.fingerprints.describe_cpu() if run.fingerprints else "unknown"
            print(f"  {variant}/{run.name}: {described} on CPU {cpu}")
        known = [run.fingerprints for run in runs if run.fingerprints is not None]
        parts = {h: fp.parts[h] for fp in known for h in fp.hashes}
        first, *others = list(parts) or [None]
        for other in others:
            differing = "; ".join(differing_parts(parts[first], parts[other]))
            print(f"  MIXED {variant}: {other} differs from {first} in {differing}")
        kind, text = describe_cpu_kinds([run.fingerprints for run in runs])
        if kind == "mixed":
            print(f"  MIXED CPU {variant}: {text.removeprefix('MIXED: ')}")


def tensorboard_run(run: Run) -> RunScalars:
    """A run as :mod:`src.study.tensorboard_export` writes it: ``<variant>/<run>``, every
    column under the tag training logs it with, its variant and its seed (from its name
    ``seed<k>``) as hparams. Values as its per-run CSV holds them, so the export is the
    same whether compare read the run's directory or its CSV."""
    hyperparameters: dict[str, str | int] = {"variant": run.variant}
    if SEED_DIR.fullmatch(run.name):
        hyperparameters["seed"] = int(run.name.removeprefix("seed"))
    # The columns its per-run CSV has: no sampled-action tags for a run without them.
    columns = run_columns([run.evaluations])
    tags = {**TAGS, ROLLOUT_SUCCESS: ROLLOUT_SUCCESS_TAG}
    tags = {column: tag for column, tag in tags.items() if column in columns}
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


# What a comparison writes at the top of its --out: one of them there means an earlier
# comparison's tables, which a new one would replace.
TABLES = ("summary.md", "summary.csv", "learning_curves.png", PER_RUN_TABLE)


def _check_settings(
    metric: str,
    threshold: float | None,
    reps: int,
    rule: VerdictRule | None,
    out: Path,
    overwrite: bool,
) -> float:
    """The threshold to use (:func:`check_threshold`); ``ValueError`` for a setting out of
    range, or an ``out`` that holds an earlier comparison without ``overwrite``, before
    any run is read."""
    if metric not in SUCCESS_METRICS:
        raise ValueError(f"--metric {metric!r}: expected one of {', '.join(SUCCESS_METRICS)}")
    threshold = check_threshold(metric, threshold)
    if reps < 1:
        raise ValueError(f"--reps {reps}: at least 1 bootstrap resample")
    if rule is not None:
        rule.check()
        if rule.confirm_metric is not None and rule.confirm_metric not in SUCCESS_METRICS:
            raise ValueError(
                f"--confirm_metric {rule.confirm_metric!r}: expected one of "
                + ", ".join(SUCCESS_METRICS)
            )
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file, not a directory")
    earlier = [name for name in TABLES if (out / name).exists()]
    if earlier and not overwrite:
        raise ValueError(
            f"--out {out} holds an earlier comparison ({', '.join(earlier)}): pass "
            "--overwrite to replace its tables, or name another --out"
        )
    return threshold


def load_runs(
    paths: list[Path], metric: str, held_back: Collection[str]
) -> tuple[list[Run], dict[str, list[Run]]]:
    """(every run found under ``paths``, with its fingerprints; the compared ones by
    variant, those ``held_back`` left out); ``ValueError`` when nothing is left."""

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
    return every_run, variants


def _check_runs(variants: dict[str, list[Run]], metrics: list[str], strict: bool) -> None:
    """``ValueError`` when a compared run lacks one of ``metrics`` at an evaluation, or
    (``strict``) a variant's runs are not one fingerprint: before anything is written."""

    compared = [run for runs in variants.values() for run in runs]
    for needed in dict.fromkeys(metrics):
        lacking = [
            f"{run.variant}/{run.name}"
            for run in compared
            if np.isnan(run.evaluations[needed]).any()
        ]
        if lacking:
            tag = {**TAGS, ROLLOUT_SUCCESS: ROLLOUT_SUCCESS_TAG}[needed]
            raise ValueError(
                f"no {needed} at every evaluation of {', '.join(lacking)}: a per-run CSV "
                f"from before the column, or a run whose events lack {tag}; compare "
                "their run directories, or leave them out"
            )
    if strict:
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
    rule: VerdictRule | None = None,
    seed: int = 0,
    appendix: str = "",
    budget: tuple[float, float] | None = None,
    overwrite: bool = False,
) -> list[Path]:
    """Everything ``main`` writes, as a function (the sweep calls it); ``ValueError`` when
    there is nothing to compare, a run lacks ``metric`` or a setting is out of range
    (``threshold`` None: a success rate's default, none for the sparse return:
    :func:`check_threshold`). ``write_runs`` False leaves the per-run CSVs and their
    TensorBoard export out (a second comparison of runs whose CSVs are written already).
    ``held_back`` names runs (``variant/seedN``) that are written as per-run CSVs and to
    TensorBoard but left out of the curves and tables, and named under ``summary.md``:
    the sweep's finished runs of a seed that not every variant of their stage has yet.
    ``rule``: the study's verdict rule (no verdicts without one); ``seed``: the
    bootstrap's, where it draws at random; ``appendix``: Markdown after summary.md's notes.
    ``budget``: the (start, end) steps to take the figures over, within every compared
    run's evaluations (a study's further comparisons take its headline's, so that all its
    hypotheses are read over one budget); default the compared runs' common budget.
    ``overwrite``: replace an earlier comparison's tables in ``out`` (a sweep rewrites its
    own results folder after each trial); without it such an ``out`` is refused."""
    threshold = _check_settings(metric, threshold, reps, rule, out, overwrite)
    every_run, variants = load_runs(paths, metric, held_back)
    compared = [run for runs in variants.values() for run in runs]
    confirm = rule.confirm_metric if rule is not None and baseline in variants else None
    _check_runs(variants, [m for m in (metric, confirm) if m is not None], strict)
    own = common_budget(compared)
    if budget is None:
        budget = own
    elif not own[0] <= budget[0] < budget[1] <= own[1]:
        raise ValueError(
            f"the budget {budget[0]:.0f}–{budget[1]:.0f} is not a range within these runs' "
            f"common evaluations, {own[0]:.0f}–{own[1]:.0f}: give a start below its end, "
            "within that range (a sweep config's budget, compare's --budget)"
        )
    reference = None
    if baseline in variants:
        baseline_runs = variants[baseline]
        reference = Baseline(baseline, run_scores(baseline_runs, threshold, budget)["auc"])
        if confirm is not None:
            confirming = run_scores(with_metric(baseline_runs, confirm), threshold, budget)
            reference.confirm_auc = confirming["auc"]
    else:
        # Said with or without a rule: a misspelt --baseline would drop P(improvement)
        # from every table without a word.
        what = "no P(improvement) and no verdicts" if rule is not None else "no P(improvement)"
        print(
            f"note: {what}: the baseline {baseline} is not among the runs "
            f"({', '.join(variants)}); pass --baseline with one of them",
            file=sys.stderr,  # a diagnostic: said where a sweep's summary takes stdout
        )
    absent = [name for name in rule.exploratory if name not in variants] if rule else []
    if absent:
        # A plan's exploratory arm not yet run, or a misspelt name: said, not an error, so
        # that a study's comparison of its first stages still reads.
        print(
            f"note: --exploratory names {', '.join(absent)}, not among the compared runs",
            file=sys.stderr,
        )
    rows = [
        summarise(variant, runs, threshold, budget, reference, reps, seed, rule)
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
        rows,
        baseline if reference else None,
        written[1],
        written[2],
        metric,
        sorted(held_back),
        rule,
        appendix,
        list(
            dict.fromkeys(
                k for run in compared if run.fingerprints for k in run.fingerprints.cpu_kinds if k
            )
        ),
    )
    write_run_table(variants, threshold, budget, out / PER_RUN_TABLE)
    written.append(out / PER_RUN_TABLE)
    if write_runs:
        for run in every_run:
            path = run_csv_path(out, run.variant, run.name)
            write_run_csv(run, path)
            written.append(path)
        # Per-run CSVs of an earlier comparison into the same --out stay (a study's
        # results folder holds its only copy of them), but a later compare of --out
        # would read them with these: said, not removed.
        stale = sorted(
            str(path.relative_to(out / "runs"))
            for path in (out / "runs").glob("*/seed*.csv")
            if path not in written
        )
        if stale:
            print(
                f"note: {out / 'runs'} also holds {', '.join(stale)}, not compared now; "
                "a compare of that folder reads them too",
                file=sys.stderr,
            )
        tensorboard = [tensorboard_run(run) for run in every_run]
        written += write_tensorboard(tensorboard, out / TENSORBOARD_DIR)
    print((out / "summary.md").read_text(), end="")
    print_fingerprints(variants)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(
        prog="python -m src.cli compare",
        description="Learning curves and a summary table of runs at a common step budget.",
    )
    # "*", not "+": with no runs left (--exploratory a b runs/ takes runs/ as a name), the
    # error below can say where they went, which argparse's "required" cannot.
    parser.add_argument(
        "runs", nargs="*", type=Path, help="run directories, per-run CSVs, or folders above them"
    )
    # Not results/, which holds the project's committed studies, nor under runs/, where
    # `compare runs/*/*` would read its per-run CSVs back as runs: outputs/, as the
    # quickstart's and the galleries'.
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("outputs") / "compare",
        help="where the tables, curves and per-run CSVs go; a study's is results/<study>",
    )
    parser.add_argument(
        "--overwrite",
        action=ActionYesNo,
        default=False,
        help="replace the tables of an earlier comparison in --out (its per-run CSVs of "
        "runs not compared now are kept, and named)",
    )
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
    parser.add_argument(
        "--reps",
        type=int,
        default=2000,
        help="bootstrap resamples where they cannot all be enumerated: the least for the "
        "tables (more are drawn until each bound's standard error is below 0.005), the most "
        "for each step of the figure's band",
    )
    parser.add_argument(
        "--bootstrap_seed", type=int, default=0, help="the seed of Monte-Carlo resamples"
    )
    parser.add_argument(
        "--helps_above",
        type=float | None,
        default=None,
        help="a study's rule (each PLAN.md's 'What counts as helps'): a variant helps when "
        "the lower bound of P(AUC > baseline)'s 95 %% interval is above this; with "
        "--hurts_below, compare prints each comparison's verdict",
    )
    parser.add_argument(
        "--hurts_below",
        type=float | None,
        default=None,
        help="the rule's other half: a variant hurts when the upper bound is below this",
    )
    parser.add_argument(
        "--confirm_metric",
        type=str | None,
        default=None,
        help="with the rule: helps also needs P(AUC > baseline) over this metric's AUC "
        "(such as rollout_success_rate), its point estimate, above --helps_above",
    )
    parser.add_argument(
        "--exploratory",
        nargs="+",
        type=str,
        default=[],
        help="with the rule: variants whose verdict is printed but decides nothing, "
        "space-separated, after the run paths (compare runs/ --exploratory a b)",
    )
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
    parser.add_argument(
        "--budget",
        nargs=2,
        type=float,
        default=None,
        metavar=("START", "END"),
        help="the env steps to read every figure over, within every run's evaluations (a "
        "study's sweep config's budget); default the runs' common budget",
    )
    args = parser.parse_args(argv)
    # A user's error (no runs, a bad value) goes up to src.cli: "error: ...", status 2.
    if not args.runs:
        paths = [name for name in args.exploratory if Path(name).exists()]
        if paths:
            raise ValueError(
                f"--exploratory took {', '.join(paths)} as a variant's name, so no runs are "
                "left to compare: put --exploratory after the run paths "
                "(compare runs/ --exploratory a b)"
            )
        raise ValueError("no runs given: name run directories, per-run CSVs, or folders above them")
    rule = None
    if (args.helps_above is None) != (args.hurts_below is None):
        raise ValueError("a verdict rule needs both --helps_above and --hurts_below")
    if args.helps_above is not None:
        rule = VerdictRule(
            args.helps_above, args.hurts_below, args.confirm_metric, list(args.exploratory)
        )
    elif args.confirm_metric is not None or args.exploratory:
        raise ValueError(
            "--confirm_metric and --exploratory belong to a rule: give --helps_above and "
            "--hurts_below too"
        )
    written = compare(
        args.runs,
        args.out,
        args.threshold,
        args.baseline,
        args.reps,
        args.metric,
        strict=args.strict,
        rule=rule,
        seed=args.bootstrap_seed,
        budget=tuple(args.budget) if args.budget else None,
        overwrite=args.overwrite,
    )
    runs = sum(path.parent.parent == args.out / "runs" for path in written)
    print(
        "wrote "
        + " ".join(map(str, written[:4]))
        + f", {runs} per-run CSVs in {args.out / 'runs'} and their TensorBoard runs in "
        + str(args.out / TENSORBOARD_DIR)
    )
    return 0
