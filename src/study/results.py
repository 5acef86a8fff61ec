"""What a trial hands back and what the sweep writes: a run's results as text
(:func:`run_results`, from wherever it trained), stored into ``<results_dir>/<study>/``
(:func:`store_run_results`), and the study's comparison over its finished runs
(:func:`write_results`), with every attempt of every seed listed
(:mod:`src.study.attempts`)."""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path
from typing import Any

from src.rl.records.commits import describe_run_starts, read_run_starts
from src.rl.records.run_fingerprints import FINGERPRINT_FILE, fingerprint_path, read_fingerprints
from src.rl.runs.checkpoints import load_latest_checkpoint
from src.study.sweep_config import COMMITS, SweepConfig, Trial
from src.utils.io import atomic_path


def committed_run_csv(config: SweepConfig, variant: str, seed: int) -> Path:
    """The per-run CSV that ``compare`` writes for a run, under the study's results."""
    from src.study.compare import run_csv_path

    return run_csv_path(Path(config.results_dir) / config.study, variant, f"seed{seed}")


def run_results(run_dir: Path) -> dict[str, Any]:
    """What a finished run hands to the driver, small and as text: its per-run CSV as
    ``compare`` writes it (its evaluations, and its training-rollout success from its
    TensorBoard events), its fingerprints (None for a run from before them) and its
    ``fingerprint.json`` as it is (every start, which names its attempt), the line of
    ``commit.txt`` for it, and the step of its last checkpoint. Read where the run
    trained, so the driver needs no filesystem in common with the trial's host."""
    from src.study.compare import find_runs, load_run, write_run_csv

    ((variant, name, source),) = find_runs([run_dir])
    run = load_run(variant, name, source)
    if run is None:
        raise ValueError(f"{run_dir} holds no evaluations")
    run.fingerprints = read_fingerprints(fingerprint_path(source))
    with tempfile.TemporaryDirectory() as directory:
        csv_path = Path(directory) / f"{name}.csv"
        write_run_csv(run, csv_path)
        fingerprints = fingerprint_path(csv_path)
        handed = {
            "csv": csv_path.read_text(),
            "fingerprints": fingerprints.read_text() if fingerprints.is_file() else None,
        }
    # The run's fingerprint.json as it is, every start: its first names the attempt.
    recorded = run_dir / FINGERPRINT_FILE
    handed["raw_fingerprints"] = json.loads(recorded.read_text()) if recorded.is_file() else None
    starts = read_run_starts(run_dir)
    # None recorded: a run from before runs recorded their code.
    handed["commit"] = describe_run_starts(starts) or "unknown (the run did not record it)"
    checkpoint = load_latest_checkpoint(run_dir)
    handed["step"] = checkpoint["step"] if checkpoint else 0
    return handed


def store_run_results(config: SweepConfig, trial: Trial, handed: dict[str, Any]) -> None:
    """Write a run's handed-back results (:func:`run_results`) into the study's results,
    where ``compare`` and a later sweep read them: its line of ``commit.txt`` first, then
    its fingerprints, then its per-run CSV, so a sweep killed between these writes never
    leaves a result without its commit, and a CSV that shows the run finished (what
    :func:`src.study.sweep.plan` skips) is the last thing written. Its attempt is kept
    first (:mod:`src.study.attempts`): on a cluster the only snapshot of a run that
    trained on another host's disk."""
    from src.study.attempts import attempts_directory, record_attempt, rows_of_csv_text

    if handed.get("raw_fingerprints"):
        directory = attempts_directory(config, trial.variant, trial.seed)
        record_attempt(directory, rows_of_csv_text(handed["csv"]), handed["raw_fingerprints"])
    path = committed_run_csv(config, trial.variant, trial.seed)
    commits_path = path.parents[2] / COMMITS
    commits = _read_commits(commits_path)
    commits[f"{trial.variant}/seed{trial.seed}"] = handed["commit"]
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(commits_path) as tmp:
        tmp.write_text("".join(f"{name} {commits[name]}\n" for name in sorted(commits)))
    fingerprints = fingerprint_path(path)
    if handed["fingerprints"] is None:
        fingerprints.unlink(missing_ok=True)
    else:
        with atomic_path(fingerprints) as tmp:
            tmp.write_text(handed["fingerprints"])
    with atomic_path(path, suffix=".csv") as tmp:
        tmp.write_text(handed["csv"])
    trial.source, trial.step = path, handed["step"]


def seeds_not_in_tables(trials: list[Trial], total_timesteps: int) -> dict[str, tuple[int, int]]:
    """(seeds in the tables, seeds planned) of each variant that has fewer in than its
    study plans: not finished yet, or finished and :func:`held_back`."""
    held = {(trial.variant, trial.seed) for trial in held_back(trials, total_timesteps)}
    counts: dict[str, list[int]] = {}
    for trial in trials:
        tabled = trial.step >= total_timesteps and (trial.variant, trial.seed) not in held
        count = counts.setdefault(trial.variant, [0, 0])
        count[0] += tabled
        count[1] += 1
    return {
        variant: (tabled, planned)
        for variant, (tabled, planned) in counts.items()
        if tabled < planned
    }


def held_back(trials: list[Trial], total_timesteps: int) -> list[Trial]:
    """The finished trials left out of the comparison: those of a stage's seed (a rank,
    the n-th seed of each variant of the stage) that not every variant has finished.
    So the variants are compared over the same seeds while a study runs, and a variant
    whose trials ran first (a cheap baseline) does not enter with more seeds."""
    unfinished = {(trial.stage, trial.rank) for trial in trials if trial.step < total_timesteps}
    return [
        trial
        for trial in trials
        if trial.step >= total_timesteps and (trial.stage, trial.rank) in unfinished
    ]


def write_results(trials: list[Trial], config: SweepConfig, sweep_yaml: str) -> list[Path]:
    """``compare`` over the finished trials' per-run CSVs into ``<results_dir>/<study>/``,
    beside the sweep config and the commits each run was trained from (``commit.txt``:
    one line per run, each start of a resumed run in turn; a run committed as a CSV
    keeps its line). A run that finished in this host's ``output_root`` before the sweep
    looked is first stored as its trial would hand it back. The runs of a seed that not
    every variant of its stage has finished are stored but held back from the tables
    (:func:`held_back`); while every finished run is held back, no comparison is
    written and a note says so. A run counted from its kept attempt (its machine lost
    before it handed its results back) is stored from the attempt's files. Under the
    study's ``verdict`` rule the headline comparison prints each variant's verdict;
    ``summary.md`` ends with every attempt of every seed. Raises ValueError when no
    trial has finished."""
    from src.study.attempts import ATTEMPT_CSV, attempts_table, handed_from_attempt, read_attempts
    from src.study.compare import RATE_METRICS, compare, load_runs
    from src.study.curves import common_budget

    finished = [trial for trial in trials if trial.step >= config.total_timesteps]
    if not finished:
        raise ValueError("no finished runs to compare")
    out = Path(config.results_dir) / config.study
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "sweep.yaml") as tmp:
        tmp.write_text(sweep_yaml)
    for trial in finished:
        committed = committed_run_csv(config, trial.variant, trial.seed)
        if trial.source == committed:
            continue
        if trial.source is not None and ATTEMPT_CSV.fullmatch(trial.source.name):
            (attempt,) = [a for a in read_attempts(trial.source.parent) if a.csv == trial.source]
            store_run_results(config, trial, handed_from_attempt(attempt))
        else:
            store_run_results(config, trial, run_results(trial.run_dir))
    sources = [trial.source for trial in finished]
    held = [
        f"{trial.variant}/seed{trial.seed}" for trial in held_back(trials, config.total_timesteps)
    ]
    if len(held) == len(finished):
        print(
            "note: no comparison yet: no seed is finished by every variant of its stage "
            f"(finished: {', '.join(held)})",
            file=sys.stderr,
        )
        return [out / "sweep.yaml", out / COMMITS]
    # None: compare's default for a success rate.
    rate_threshold = config.threshold if config.metric in RATE_METRICS else None
    appendix = attempts_table(config, trials)
    # As floats, the type of the budget compare finds itself (its CSVs write 16384.0).
    budget = None if config.budget is None else (float(config.budget[0]), float(config.budget[1]))
    if config.budget is not None:
        appendix = (
            f"The common budget, env steps {config.budget[0]}–{config.budget[1]}, is the "
            "study's own (its sweep config's `budget`), whichever of its runs are in the "
            "tables yet; some were evaluated further.\n\n" + appendix
        )
    missing = seeds_not_in_tables(trials, config.total_timesteps)
    if missing:
        appendix = (
            "Not every planned seed is in these tables yet: "
            + ", ".join(
                f"{variant} {tabled} of {planned}" for variant, (tabled, planned) in missing.items()
            )
            + " (a stage's finished runs wait outside them until every variant of the stage "
            "has their seed). A variant's word is its plan's verdict only once all its seeds "
            "and its baseline's are in.\n\n" + appendix
        )
    with contextlib.redirect_stdout(io.StringIO()):  # the sweep prints its own summary
        written = compare(
            sources,
            out,
            config.threshold,
            config.baseline,
            config.bootstrap_reps,
            metric=config.metric,
            held_back=held,
            rule=config.verdict,
            overwrite=True,
            appendix=appendix,
            budget=budget,
        )
        # The same runs by the other measures (the training rollouts' success, sampled
        # actions; the evaluations' success under a headline sparse return), each in a
        # folder of its own; the per-run CSVs above carry their columns already.
        for metric in RATE_METRICS:
            if metric == config.metric:
                continue
            try:
                written += compare(
                    sources,
                    out / metric,
                    rate_threshold,
                    config.baseline,
                    config.bootstrap_reps,
                    metric=metric,
                    write_runs=False,
                    held_back=held,
                    overwrite=True,
                    budget=budget,
                )
            except ValueError as error:
                print(f"note: no {metric} comparison: {error}", file=sys.stderr)
        # One budget for all of a study's hypotheses, whichever of its variants each
        # compares: the study's own where its config fixes one, else the headline's,
        # over every run in it (SAC's last evaluation at 150,000 ends the latent study's;
        # its PPO-only comparisons' own would run to 151,552).
        if budget is None:
            _, headline = load_runs(sources, config.metric, held)
            budget = common_budget([run for runs in headline.values() for run in runs])
        written += _write_comparisons(finished, config, held, rate_threshold, budget)
    return [*written, out / "sweep.yaml", out / COMMITS]


def _write_comparisons(
    finished: list[Trial],
    config: SweepConfig,
    held: list[str],
    rate_threshold: float | None,
    budget: tuple[float, float],
) -> list[Path]:
    """The study's further comparisons (its ``comparisons``), each in
    ``vs_<baseline>/<metric>/``: the headline metric under the study's rule, the other
    success rates beside it without one, as the headline comparison's folders are. A
    comparison whose runs are not in yet (its baseline, or every run held back) is noted
    and left for a later trial. Each is taken over ``budget``, the headline's, and says so."""
    from src.study.compare import RATE_METRICS, compare

    out = Path(config.results_dir) / config.study
    written: list[Path] = []
    note = (
        f"The common budget, env steps {budget[0]:.0f}–{budget[1]:.0f}, is the study's "
        "headline table's ("
        + (
            "its sweep config's `budget`"
            if config.budget is not None
            else "over every variant of the study"
        )
        + "), so that all its hypotheses are read over the same steps; these runs alone "
        "may have been evaluated further."
    )
    for comparison in config.comparisons:
        names = {comparison.baseline, *comparison.variants}
        sources = [trial.source for trial in finished if trial.variant in names]
        held_here = [run for run in held if run.split("/")[0] in names]
        if not any(trial.variant == comparison.baseline for trial in finished):
            print(
                f"note: no comparison against {comparison.baseline} yet: none of its runs "
                "has finished",
                file=sys.stderr,
            )
            continue
        for metric in dict.fromkeys([config.metric, *RATE_METRICS]):
            headline = metric == config.metric
            try:
                written += compare(
                    sources,
                    out / f"vs_{comparison.baseline}" / metric,
                    config.threshold if headline else rate_threshold,
                    comparison.baseline,
                    config.bootstrap_reps,
                    metric=metric,
                    write_runs=False,
                    held_back=held_here,
                    overwrite=True,
                    rule=config.verdict if headline else None,
                    appendix=note,
                    budget=budget,
                )
            except ValueError as error:  # nothing of it finished yet, or all held back
                print(
                    f"note: no {metric} comparison against {comparison.baseline}: {error}",
                    file=sys.stderr,
                )
    return written


def _read_commits(path: Path) -> dict[str, str]:
    if not path.is_file():
        return {}
    lines = (line.split(" ", 1) for line in path.read_text().splitlines() if " " in line)
    return {name: commit for name, commit in lines}
