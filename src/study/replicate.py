"""``python -m src.cli replicate results/<study>/runs/<variant>/seed<k>.csv --steps N``:
rerun a committed run of a study from its recorded config to N env steps, and say
whether its evaluations come back row for row.

- **The run's config** is what the study recorded: its ``sweep.yaml`` (the sweep as it
  ran, overrides included) names the variant's ``rl`` config and seeds; the trial's
  options are built by the sweep's own code (:func:`src.study.sweep.trial_options`), then
  ``--total_timesteps N`` and a run directory of the rerun's own,
  ``<output_root>/replicate/<study>/<variant>_seed<k>/`` (replaced by the next rerun of
  that run; not ``<variant>/seed<k>``, which ``compare runs/*/*`` would take for the run
  itself). ``output_root`` is ``--output_root``, default the sweep's (relative to the
  working directory, as the sweep's own runs are). ``rl``'s output goes to ``rl.log``
  there, the rerun's per-run CSV (compare's format, rounded as the committed one is) to
  ``rerun.csv``.
- **What is compared**: every evaluation row of the committed CSV at or before step N,
  column by column, the values as the CSV holds them (a NaN matches a NaN): success
  rate, sparse return, episode length and training-rollout success
  (:data:`COMPARED`), not the wall clock. The rerun's end-of-training evaluation, at a
  step the committed run trained past without evaluating, is left out. The first row
  that differs is named: its step, the column, both values.
- **Whether the code is the run's**: a mismatch is expected, not a bug, when the
  current code is not the code the run trained with. A run that records a fingerprint
  (``seed<k>.fingerprint.json`` beside its CSV) is checked part by part against the
  rerun's own (:mod:`src.rl.records.fingerprint`: config, subgoal model, source bytes, library
  versions, precisions). A run from before fingerprints (Figure 4's) is checked from
  git with ``src/study/code_versions.py``: the learning files, the
  variant's config and the subgoal model at each commit it trained from (``commit.txt``)
  against HEAD, and the files the rerun read with uncommitted changes; its library
  versions and precisions were not recorded. A start with uncommitted changes ran code
  git does not hold: unknown. A run resumed before step N may differ after its resume
  whatever the code (resumes of its time did not restore every state).

Prints a table (one row per evaluation compared), what it found, then one JSON line.
Exits 0 when the rerun ran, match or not; 2 on a user's error (no such CSV, a path
that is not a study's per-run CSV, a run the study's sweep does not hold, N past the
run's evaluations); 1 when ``rl`` itself fails (its log is named).
"""

from __future__ import annotations

import math
import re
import shutil
import subprocess
import sys
import time
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from jsonargparse import ArgumentParser

from src.rl.evaluations import EVALUATIONS_CSV, read_evaluations
from src.rl.records.fingerprint import SOURCE_ROOT
from src.rl.records.git import git_commit
from src.rl.records.run_fingerprints import (
    FINGERPRINT_FILE,
    differing_parts,
    fingerprint_path,
    read_fingerprints,
)
from src.rl.runs.checkpoints import load_latest_checkpoint
from src.study.compare import ROLLOUT_SUCCESS, load_run, write_run_csv
from src.study.sweep import parse as parse_sweep
from src.study.sweep import trial_options
from src.study.sweep_config import COMMITS, SweepConfig, VariantSpec
from src.study.trials import TRIAL_LOG
from src.utils.io import check_output_dir
from src.utils.report import emit_report

REPO = SOURCE_ROOT.parent
COMPARED = ("success_rate", "sparse_return", "episode_length", ROLLOUT_SUCCESS)
REPLICATE_DIR = "replicate"
RERUN_CSV = "rerun.csv"
RUN_CSV = re.compile(r"seed(\d+)\.csv")


@dataclass
class CommittedRun:
    """A study's committed per-run CSV and what the study recorded of its run."""

    csv: Path
    study: str
    variant: str
    seed: int
    sweep: SweepConfig
    spec: VariantSpec
    options: list[str]  # the trial's own rl options, as the sweep builds them
    rows: list[dict[str, float]]
    columns: list[str]  # the CSV's header


def find_committed_run(csv_path: Path) -> CommittedRun:
    """The run behind ``results/<study>/runs/<variant>/seed<k>.csv``; ``FileNotFoundError``
    or ``ValueError`` saying what is wrong with the path or the study."""
    match = RUN_CSV.fullmatch(csv_path.name)
    if match is None or csv_path.parent.parent.name != "runs":
        raise ValueError(
            f"{csv_path} is not a study's per-run CSV (results/<study>/runs/<variant>/seed<k>.csv)"
        )
    if not csv_path.is_file():
        raise FileNotFoundError(f"{csv_path} does not exist")
    study_dir = csv_path.parents[2]
    sweep_yaml = study_dir / "sweep.yaml"
    if not sweep_yaml.is_file():
        raise FileNotFoundError(
            f"{sweep_yaml} does not exist: {study_dir} is not the results of a sweep"
        )
    try:
        sweep = parse_sweep(["--config", str(sweep_yaml)])[0]
    except ValueError as error:  # a bad key (jsonargparse's message) or verdict rule
        raise ValueError(f"{sweep_yaml} is not a readable sweep config: {error}") from error
    variant, seed = csv_path.parent.name, int(match[1])
    found = []
    for spec in sweep.variants:
        options, name = trial_options(sweep, spec, seed)
        found.append(name)
        if name == variant and seed in spec.seeds:
            break
    else:
        raise ValueError(
            f"{sweep_yaml} runs no {variant} seed {seed} (its variants: {', '.join(found)})"
        )
    rows = read_evaluations(csv_path)
    columns = list(rows[0]) if rows else []
    study = study_dir.name
    return CommittedRun(csv_path, study, variant, seed, sweep, spec, options, rows, columns)


def rerun_path(output_root: Path, study: str, variant: str, seed: int) -> Path:
    """Where a study's run is trained again under ``output_root`` (also what
    ``scripts/analysis/median_run.py`` names, for a run to ship that a machine took)."""
    return output_root / REPLICATE_DIR / study / f"{variant}_seed{seed}"


def rerun_dir(run: CommittedRun, output_root: Path | None = None) -> Path:
    """Where the run is trained again: under ``output_root``, default the sweep's."""
    root = Path(run.sweep.output_root) if output_root is None else output_root
    return rerun_path(root, run.study, run.variant, run.seed)


def rerun(run: CommittedRun, steps: int, output_root: Path | None = None) -> tuple[Path, float]:
    """Train the run again to ``steps`` into its rerun directory (:func:`rerun_dir`); (the
    directory, seconds). ``RuntimeError`` naming the log when ``rl`` fails.

    An earlier rerun there is moved aside, not deleted, until this one has finished: a
    rerun that fails (or is stopped) gives it back and is kept beside it as
    ``<dir>.failed``, so nothing finished is lost; one killed outright gets it back at
    the next ``replicate``."""
    run_dir = rerun_dir(run, output_root)
    previous = run_dir.with_name(run_dir.name + ".previous")
    failed = run_dir.with_name(run_dir.name + ".failed")
    if previous.exists():  # a rerun killed before it could give the earlier one back
        if run_dir.exists():
            shutil.rmtree(run_dir)
        previous.rename(run_dir)
    if run_dir.exists():  # rl would refuse to start over it
        run_dir.rename(previous)
    run_dir.mkdir(parents=True)
    try:
        code, elapsed = _train_rerun(run, steps, run_dir)
    except BaseException:
        _set_aside_failed(run_dir, previous, failed)
        raise
    if code != 0:
        log = _set_aside_failed(run_dir, previous, failed) / TRIAL_LOG
        last = (log.read_text().strip().splitlines() or [""])[-1]
        raise RuntimeError(f"rl exited with status {code} ({last}); its output is in {log}")
    if previous.exists():
        shutil.rmtree(previous)
    return run_dir, elapsed


def _set_aside_failed(run_dir: Path, previous: Path, failed: Path) -> Path:
    """Give an earlier rerun back after this one failed; where the failed one now is."""
    if not previous.exists():
        return run_dir
    if failed.exists():
        shutil.rmtree(failed)
    run_dir.rename(failed)
    previous.rename(run_dir)
    print(f"note: the earlier rerun in {run_dir} is kept; the failed one is in {failed}")
    return failed


def _train_rerun(run: CommittedRun, steps: int, run_dir: Path) -> tuple[int, float]:
    """``rl`` to ``steps`` in ``run_dir`` (made, empty), its output in the trial log; (its
    exit status, seconds)."""
    from src.rl.train import main as rl_main

    argv = [
        *run.options,
        "--total_timesteps", str(steps),
        "--output_dir", str(run_dir),
        "--resume", "false",
        "--progress_bar", "false",
    ]  # fmt: skip
    log = run_dir / TRIAL_LOG
    print(f"rerunning {run.variant} seed {run.seed} to {steps} steps in {run_dir} (log: {log})")
    start = time.perf_counter()
    with log.open("w") as handle, redirect_stdout(handle), redirect_stderr(handle):
        code = rl_main(argv)
    return code, time.perf_counter() - start


def rerun_rows(run: CommittedRun, run_dir: Path, steps: int) -> list[dict[str, float]]:
    """The rerun's evaluations at or before ``steps``, as its per-run CSV holds them,
    less its end-of-training evaluation where the committed run trained on past it."""
    loaded = load_run(run.variant, f"seed{run.seed}", run_dir / EVALUATIONS_CSV)
    if loaded is None:
        return []
    write_run_csv(loaded, run_dir / RERUN_CSV)
    rows = [row for row in read_evaluations(run_dir / RERUN_CSV) if row["step"] <= steps]
    last = load_latest_checkpoint(run_dir)["step"]
    committed = {row["step"] for row in run.rows}
    if rows and rows[-1]["step"] == last and last not in committed and max(committed) > last:
        rows.pop()
    return rows


def _same(committed: float, rerun: float) -> bool:
    return committed == rerun or (math.isnan(committed) and math.isnan(rerun))


def first_difference(
    committed: list[dict[str, float]], rerun: list[dict[str, float]], columns: list[str]
) -> dict[str, Any] | None:
    """The first (step, column, committed value, rerun value) where the rows differ, a
    missing row as None; None when they match row for row."""
    for index in range(max(len(committed), len(rerun))):
        old = committed[index] if index < len(committed) else None
        new = rerun[index] if index < len(rerun) else None
        if old is None or new is None or old["step"] != new["step"]:
            step = (old or new)["step"]
            return {"step": step, "column": "step", "committed": old and old["step"],
                    "rerun": new and new["step"]}  # fmt: skip
        for column in columns:
            if not _same(old[column], new[column]):
                return {"step": old["step"], "column": column, "committed": old[column],
                        "rerun": new[column]}  # fmt: skip
    return None


def code_by_fingerprint(recorded, rerun_parts: dict, steps: int) -> dict[str, Any]:
    """The run's fingerprints (those of its starts before ``steps``) against the rerun's."""
    starts = [start for start in recorded.starts if start["step"] < steps]
    differences = []
    for fingerprint in dict.fromkeys(start["fingerprint"] for start in starts):
        for phrase in differing_parts(recorded.parts[fingerprint], rerun_parts):
            differences.append(f"fingerprint {fingerprint}: {phrase}")
    return {
        "basis": "fingerprint",
        "same": not differences,
        "trained_from": [
            f"{start['commit']} from step {start['step']}" + " (dirty)" * bool(start["dirty"])
            for start in starts
        ],
        "differences": differences,
        "resumed_at": [start["step"] for start in starts if start["step"] > 0],
    }


def code_by_git(run: CommittedRun, uncommitted: list[str] | None, steps: int) -> dict[str, Any]:
    """The run's commits (``commit.txt``, the starts before ``steps``) against HEAD, and
    the files the rerun read that HEAD does not hold (``uncommitted``)."""
    from src.study import code_versions as versions

    line = f"{run.variant}/seed{run.seed}"
    commits_file = run.csv.parents[2] / COMMITS
    text = commits_file.read_text() if commits_file.is_file() else ""
    segments = [s for s in versions.parse_commits(text).get(line, []) if s.step < steps]
    result: dict[str, Any] = {
        "basis": "git",
        "trained_from": [f"{s.commit} from step {s.step}" + " (dirty)" * s.dirty for s in segments],
        "differences": [],
        "unknown": [],
        "resumed_at": [s.step for s in segments if s.step > 0],
    }
    if not segments:
        result["unknown"].append(f"{commits_file} records no commit for {line}")
    git = versions.Git(REPO)
    try:
        config_path = Path(run.spec.config).resolve().relative_to(REPO).as_posix()
    except ValueError:
        config_path = None
        result["unknown"].append(f"{run.spec.config} is outside the repository: not in git")
    overrides = {**run.sweep.overrides, **run.spec.overrides}
    try:
        head = versions.learning_source(git, "HEAD")
        head_config = config_path and versions.variant_config(git, "HEAD", config_path, overrides)
        for segment in segments:
            commit = segment.commit[:7]
            if segment.dirty:
                result["unknown"].append(f"{commit} had uncommitted changes: git lacks its code")
                continue
            changed = versions.changed_files(versions.learning_source(git, segment.commit), head)
            if changed:
                result["differences"].append(f"{commit} → HEAD: {'; '.join(changed)}")
            if config_path is None:
                continue
            config = versions.variant_config(git, segment.commit, config_path, overrides)
            if config != head_config:
                result["differences"].append(f"{commit} → HEAD: config of {config_path}")
            before = versions.model_blobs(git, segment.commit, config)
            if before != versions.model_blobs(git, "HEAD", head_config):
                result["differences"].append(f"{commit} → HEAD: subgoal model files")
    except (subprocess.CalledProcessError, ValueError) as error:
        result["unknown"].append(f"git could not read the run's code ({error})")
    if uncommitted is None:
        result["unknown"].append("the rerun's code is not in a git checkout")
    elif uncommitted:
        result["unknown"].append(
            f"the rerun read files with uncommitted changes: {', '.join(uncommitted)}"
        )
    result["unknown"].append("library versions and precisions: the run recorded none")
    only_unknowable = len(result["unknown"]) == 1
    result["same"] = False if result["differences"] else (True if only_unknowable else None)
    return result


def verdict(difference: dict[str, Any] | None, code: dict[str, Any]) -> str:
    if difference is None:
        found = "the evaluations match row for row"
    else:
        found = (
            f"first difference at step {difference['step']}, {difference['column']}: "
            f"committed {difference['committed']}, rerun {difference['rerun']}"
        )
    if code["same"] is False:
        why = "the current code differs from the run's"
        why += ", so a mismatch is expected, not a bug" if difference else ""
    elif code["same"]:
        why = "the same code as the run's"
        why += ": not explained by a code change" if difference else ""
    else:
        why = "whether the code is the run's is unknown"
    if code["resumed_at"] and difference is not None:
        steps = ", ".join(map(str, code["resumed_at"]))
        why += f"; the run was resumed at step {steps}, and its resume may have changed it"
    return f"{found} ({why})"


def _cell(old: float, new: float) -> str:
    return f"{old:g}" if _same(old, new) else f"{old:g} ≠ {new:g}"


def table_rows(committed, rerun, columns) -> list[dict[str, Any]]:
    by_step = {row["step"]: row for row in rerun}
    rows = []
    for old in committed:
        new = by_step.get(old["step"])
        row: dict[str, Any] = {"step": old["step"]}
        for column in columns:
            row[column] = _cell(old[column], new[column]) if new else f"{old[column]:g} ≠ (none)"
        row["match"] = new is not None and all(_same(old[c], new[c]) for c in columns)
        rows.append(row)
    return rows


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog="python -m src.cli replicate",
        description="Rerun a study's committed run from its recorded config to N steps; "
        "say whether its evaluations come back row for row.",
    )
    parser.add_argument("csv", type=Path, help="results/<study>/runs/<variant>/seed<k>.csv")
    parser.add_argument("--steps", type=int, required=True, help="env steps to rerun")
    parser.add_argument(
        "--output_root",
        type=Path | None,
        default=None,
        help="the rerun goes to <output_root>/replicate/<study>/<variant>_seed<k>/ "
        "(default: the study's sweep's output_root)",
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    # A user's error goes up to src.cli: "error: ...", status 2.
    if args.steps <= 0:
        raise ValueError(f"--steps must be positive, got {args.steps}")
    if args.output_root is not None:
        check_output_dir(args.output_root, "--output_root")
    run = find_committed_run(args.csv)
    if not run.rows:
        raise ValueError(f"{run.csv} holds no evaluations")
    last = run.rows[-1]["step"]
    if args.steps > last:
        raise ValueError(f"{run.csv} ends at step {last}: --steps must be at most {last}")
    committed = [row for row in run.rows if row["step"] <= args.steps]
    if not committed:
        first = run.rows[0]["step"]
        raise ValueError(f"{run.csv} has no evaluation before step {first}: --steps {args.steps}")
    columns = [column for column in COMPARED if column in run.columns]

    try:
        run_dir, elapsed = rerun(run, args.steps, args.output_root)
    except RuntimeError as error:
        print(f"error: the rerun failed: {error}", file=sys.stderr)
        return 1
    rows = rerun_rows(run, run_dir, args.steps)
    difference = first_difference(committed, rows, columns)
    own = read_fingerprints(run_dir / FINGERPRINT_FILE)
    (own_fingerprint,) = own.hashes  # one start: a fresh run
    recorded = read_fingerprints(fingerprint_path(run.csv))
    if recorded is not None:
        code = code_by_fingerprint(recorded, own.parts[own_fingerprint], args.steps)
    else:
        code = code_by_git(run, own.starts[0]["uncommitted"], args.steps)

    summary = {
        "run": f"{run.study}/{run.variant}/seed{run.seed}",
        "csv": str(run.csv),
        "steps": args.steps,
        "rows_compared": len(committed),
        "columns": columns,
        "match": difference is None,
        "first_difference": difference,
        "code": {**code, "current": git_commit(REPO), "rerun_fingerprint": own_fingerprint},
        "rerun_dir": str(run_dir),
        "rerun_wall_s": round(elapsed, 1),
    }
    print(f"{summary['run']}, committed evaluations against a rerun to {args.steps} steps:")
    print(f"replicate: {verdict(difference, code)}")
    print(f"the run trained from: {'; then '.join(code['trained_from']) or 'unknown'}")
    print(f"the rerun: {summary['code']['current']}, fingerprint {own_fingerprint}")
    for line in code["differences"]:
        print(f"  differs: {line}")
    for line in code.get("unknown", []):
        print(f"  unknown: {line}")
    emit_report(summary, table_rows(committed, rows, columns), ["step", *columns, "match"])
    return 0
