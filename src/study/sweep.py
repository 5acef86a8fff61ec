"""``python -m src.cli sweep --config configs/sweeps/<name>.yaml [--address ADDR | --runner serial]
[--status | --snapshot]``: a study of (variant × seed) training runs on Ray Tune, then ``compare``.

Read :func:`main` top to bottom. One YAML names the study, its variants (``rl`` configs)
and seeds, the step budget and the overrides. Each (variant, seed) is one Tune trial that
runs the ``rl`` command into ``<output_root>/<variant>/seed<k>/``, the same directory a
plain ``rl`` run uses, so ``tensorboard --logdir runs`` shows every variant side by side.

- **Rerunning is safe.** A trial whose run has reached ``total_timesteps`` (its latest
  checkpoint says so) is skipped; an interrupted one resumes from its last checkpoint
  (``rl --resume true``). A sweep can so span several sessions or machines.
- **Where it stands.** ``--status`` prints each trial's status (``finished``, ``resume``
  from the step of its last checkpoint, or ``new``) and exits before Ray starts, writing
  nothing: a sweep that spans sessions can be read without running it, or beside it;
  under the table, the time left at the pace of its finished runs (:mod:`src.study.progress`).
  A trial that another process trains now (its run directory's lock is held:
  :mod:`src.rl.runs.lock`) is ``running``, at its last checkpoint; a sweep does not
  start it, and names the process.
- **Where it runs.** By default the command starts a local Ray with one CPU per core and
  runs as many trials at once as ``cpus_per_trial`` allows. ``--address`` joins an
  existing cluster instead: ``ray start --head`` on one host, ``ray start --address
  HOST:6379`` on the others, then ``sweep --address HOST:6379`` on any of them;
  ``resources_per_trial`` keeps trials to the nodes started with that custom resource
  (``ray start --resources '{"kitchen": 1}'``). ``--runner serial`` runs the trials here
  without Ray instead, one after another, each an ``rl`` process of its own
  (:func:`src.study.trials.run_serially`): on a 2-core machine, which one trial fills,
  a trial ran at 0.79 of its serial speed as a Ray trial (docs/sweeps.md). On a
  cluster, every host needs this checkout at the same path with the same venv, and the
  files the variant configs name (subgoal models). No filesystem needs to be shared: a
  trial trains into ``output_root`` on the disk of the host that runs it and hands its
  results back in its Tune result
  (:func:`src.study.results.run_results`: the per-run CSV, the rollout success from its TensorBoard
  events included, its fingerprints and its commit line); the driver writes
  ``<results_dir>/<study>/`` from those alone. Shared storage still serves two things:
  ``ray_storage`` (Tune's ``storage_path``: its experiment state and every trial's logs
  in one place, not scattered over the nodes), as ``s3://bucket/prefix`` (credentials
  on every host) or a directory on an NFS mount at the same path on every host; and
  resuming: the driver plans from the checkpoints it sees, so a run interrupted on
  another host's disk counts as ``new`` (it starts over where it lands, and fails with
  "already holds a run" on that host); ``output_root`` on NFS resumes it.
- **What the driver needs locally.** The checkout and its venv (it parses every trial's
  config and computes the fingerprints it checks), the subgoal models of the trials to
  start (their hashes are part of a fingerprint), the study's earlier results in
  ``results_dir`` (a finished run is known by its per-run CSV) and a network route to
  the cluster. It reads ``output_root`` only while planning, for the checkpoints it can
  see, never after Ray starts.
- **What it leaves.** Each trial's output goes to ``rl.log`` in its run directory; Ray
  Tune's own experiment state to ``ray_storage`` (default ``~/ray_results/<study>``),
  out of the repository; Ray's session files to ``/tmp/ray``. The small results go to
  ``<results_dir>/<study>/``, rewritten after each trial that finishes: ``compare``'s
  outputs over the finished runs (``learning_curves.png``, ``summary.md``,
  ``summary.csv``, ``per_run.md``, ``runs/<variant>/seed<k>.csv``), the sweep config
  that ran, overrides included (``sweep.yaml``), and the commits each run was trained
  from (``commit.txt``).
  A run whose ``runs/<variant>/seed<k>.csv`` there reached the budget counts as
  finished, with or without its run directory, so neither a fresh clone nor a driver
  on another host trains it again. Under the YAML's ``verdict`` (the study's rule for
  "helps") ``summary.md`` gives each variant's verdict.
- **Every attempt kept.** ``--snapshot`` copies each run directory's evaluations and
  fingerprint into ``attempts/<variant>/seed<k>/attempt<N>.*`` there and exits
  (``scripts/commit_study_results.sh`` runs it every 2 minutes before it commits), so a
  lost machine loses no row; a run started over is a new attempt, and ``summary.md``
  lists them all. The YAML's ``attempts`` says which counts (:mod:`src.study.attempts`):
  an attempt that reached the budget counts though it never handed its results back.
- **One code per variant.** Before Ray starts, each trial to start or resume is checked
  against the fingerprints (:mod:`src.rl.records.fingerprint`) of its variant's finished runs
  and of its own earlier starts: its config, subgoal model, library versions and
  precisions as they would be here, and the bytes of each source file those runs
  trained with as they are in this checkout. A difference is an error naming the runs
  and the parts that differ, unless ``--allow_mixed`` (``compare`` then marks the
  variant). Finished runs that record no fingerprint cannot be checked, and are named
  in a note. Precisions are resolved on the driver's machine: a trial on a host with
  other bfloat16 units records its own, and ``compare`` shows it.
- **One CPU kind per study.** The CPU kind (vendor and the instruction-set features that
  pick float kernels: src/utils/cpu.py) is part of a fingerprint, and a study's trials
  must also match the kind of every finished run of the study, any variant's: a
  difference is an error unless ``--allow_mixed``. It is this machine's kind, the
  driver's: a trial on another host records its own, and ``compare`` marks a variant
  whose runs span kinds.

Paths in the YAML (variant configs, output_root, results_dir) are relative to the working
directory, as for ``rl --config``.
"""

from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path
from typing import Any, Literal

import yaml
from jsonargparse import ActionConfigFile, ActionYesNo, ArgumentError, ArgumentParser, set_dumper

from src.rl.config import parse_config
from src.rl.evaluations import read_evaluations
from src.rl.records.fingerprint import cpu_kind_part, fingerprint_parts
from src.rl.records.run_fingerprints import (
    RunFingerprints,
    cpu_kind_of,
    differing_parts,
    fingerprint_path,
    read_fingerprints,
)
from src.rl.runs.checkpoints import load_latest_checkpoint
from src.rl.runs.lock import run_directory_holder
from src.study.progress import time_left
from src.study.results import committed_run_csv, held_back, store_run_results, write_results
from src.study.sweep_config import COMMITS, SweepConfig, Trial, VariantSpec  # noqa: F401
from src.study.trials import TRIAL_LOG, run_on_ray, run_serially  # noqa: F401
from src.utils.errors import exit_status
from src.utils.io import check_output_dir
from src.utils.report import format_table

# rl options that the sweep sets for each trial.
TRIAL_KEYS = ("config", "seed", "total_timesteps", "output_dir", "resume", "progress_bar")
# The format sweep.yaml is dumped in (_dump_sweep_yaml).
SWEEP_YAML_FORMAT = "sweep_yaml"


class _SweepYamlDumper(yaml.SafeDumper):
    """PyYAML's safe dumper that also quotes a string such as "1e-4": a float to
    jsonargparse's loader, which reads sweep.yaml back (replicate), though a string to
    PyYAML's own resolver (YAML 1.1 wants a dot), so jsonargparse's dump leaves it bare."""


_SweepYamlDumper.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _dump_sweep_yaml(data: Any) -> str:
    """jsonargparse's YAML dump (its keyword arguments), strings quoted as they must be
    for its loader to read them back as strings."""
    return yaml.dump(
        data,
        Dumper=_SweepYamlDumper,
        default_flow_style=False,
        allow_unicode=True,
        sort_keys=False,
    )


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(
        prog="python -m src.cli sweep",
        description="(variant × seed) rl runs on Ray Tune, then compare.",
        exit_on_error=False,
        allow_abbrev=False,
    )
    parser.add_argument("--config", action=ActionConfigFile, help="a sweep YAML file")
    parser.add_class_arguments(SweepConfig)
    parser.add_argument(
        "--address", type=str | None, default=None, help="an existing Ray cluster to join"
    )
    parser.add_argument(
        "--runner",
        type=Literal["ray", "serial"],
        default="ray",
        help="ray: trials as Ray Tune trials (here, or on --address); serial: here without "
        "Ray, one trial after another, each an rl process of its own (faster on a machine "
        "whose cores one trial fills)",
    )
    parser.add_argument(
        "--status",
        action=ActionYesNo,
        default=False,
        help="print each trial's status and the step of its last checkpoint, then exit: "
        "nothing runs and nothing is written (safe beside a running sweep)",
    )
    parser.add_argument(
        "--allow_mixed",
        action=ActionYesNo,
        default=False,
        help="start trials whose fingerprint differs from their variant's finished runs, "
        "or whose CPU kind differs from the study's finished runs (refused by default; "
        "compare marks such a variant)",
    )
    parser.add_argument(
        "--snapshot",
        action=ActionYesNo,
        default=False,
        help="copy each started run's evaluations and fingerprint into its attempt under "
        "<results_dir>/<study>/attempts/, then exit: nothing runs (safe beside a running "
        "sweep; scripts/commit_study_results.sh runs it before each commit)",
    )
    parser.add_argument(
        "--results_only",
        action=ActionYesNo,
        default=False,
        help="write <results_dir>/<study>/ from the finished runs (every comparison, those "
        "of comparisons: included), then exit: no trial starts, so a study run from a "
        "pinned checkout gets its tables from today's code without training at it",
    )
    return parser


def _option(key: str, value: Any) -> list[str]:
    # jsonargparse reads each value as YAML, and JSON is YAML: lists, bools and numbers
    # arrive typed. Strings go as they are: a key typed str (or a union with str, or a
    # Literal) takes the text as it is, "32" and "1e-4" included, where a JSON-quoted
    # '"32"' would keep its quotes; a key of a dict[str, Any] (env.kwargs.*) reads it as
    # YAML, as it does a config file's "32" (no text reaches it as the string "32").
    return [f"--{key}", value if isinstance(value, str) else json.dumps(value)]


def trial_options(config: SweepConfig, spec: VariantSpec, seed: int) -> tuple[list[str], str]:
    """The ``rl`` options that make a trial of ``spec`` this seed's run (its config, seed
    and overrides, parsed: ``ValueError`` naming a bad key) and its variant's name; the
    sweep adds where the run goes and how far (``replicate`` reruns a trial from them)."""
    overrides = {**config.overrides, **spec.overrides}
    for key in overrides:
        if key in TRIAL_KEYS:
            raise ValueError(f"overrides: {key} is set by the sweep (study settings)")
    argv = ["--config", str(Path(spec.config).resolve()), "--seed", str(seed)]
    for key, value in overrides.items():
        argv += _option(key, value)
    try:
        variant = parse_config(argv)[0].variant
    except ValueError as error:
        raise ValueError(f"{spec.config} (seed {seed}): {error}") from error
    return argv, variant


def plan(config: SweepConfig) -> list[Trial]:
    """Every trial of the study with its ``rl`` argv and what it owes; each argv is
    parsed here, so a bad key fails before Ray starts (``ValueError`` naming it).

    Trials come stage by stage (each variant's ``stage``, 0 first), and within a stage
    seed by seed: every variant's first seed, then every variant's second, and so on.
    Tune starts them in this order, so a sweep cut short (a session's end, a machine
    given back) leaves the same number of seeds of each variant of a stage, not five
    seeds of the first variant and none of the last, and an earlier stage's question
    is answered before a later stage's trials take the machine."""
    trials = []
    for spec in config.variants:
        for rank, seed in enumerate(spec.seeds):
            argv, variant = trial_options(config, spec, seed)
            run_dir = (Path(config.output_root) / variant / f"seed{seed}").resolve()
            checkpoint = load_latest_checkpoint(run_dir)
            step = checkpoint["step"] if checkpoint else 0
            source = run_dir
            committed = committed_run_csv(config, variant, seed)
            if (checkpoint is None or step >= config.total_timesteps) and committed.is_file():
                # Finished, its results handed back by its trial or committed: they are
                # here whether its run directory is (a shared or local output_root) or
                # not (another host's disk, a fresh clone).
                rows = read_evaluations(committed)
                if not rows:
                    # Only a finished run's CSV is ever written there: one without rows
                    # is damaged, and taken as "not trained yet" it would be held back
                    # from every table (and trained over) without a word, as compare
                    # refuses it too.
                    raise ValueError(
                        f"{committed} is a per-run CSV with no evaluation rows: a damaged "
                        f"file; restore it (git checkout -- {committed}), or remove it and "
                        "its fingerprint to train the seed again"
                    )
                committed_step = max(row["step"] for row in rows)
                if committed_step >= config.total_timesteps:
                    source, step = committed, committed_step
            if source == committed:
                status = "finished"
            elif checkpoint is None:
                status, step = "new", 0
            else:
                status = "finished" if step >= config.total_timesteps else "resume"
            holder = run_directory_holder(run_dir) if status != "finished" else None
            if holder is not None:
                status = "running"
            # Resume exactly what was found: a run that appears or vanishes between plan
            # and trial is an error of that trial, not a silent restart or overwrite.
            argv += [
                "--total_timesteps", str(config.total_timesteps),
                "--output_dir", str(run_dir),
                "--resume", "true" if status == "resume" else "false",
                "--progress_bar", "false",
            ]  # fmt: skip
            trials.append(
                Trial(variant, seed, run_dir, argv, status, step, rank, source, spec.stage, holder)
            )
    # Stable: within a stage and rank, variants keep the YAML's order.
    trials.sort(key=lambda trial: (trial.stage, trial.rank))
    names = [(trial.variant, trial.seed) for trial in trials]
    if len(set(names)) != len(names):
        raise ValueError("a (variant, seed) appears twice in the study")
    # A seed whose kept attempt reached the budget counts (the study's attempts rule),
    # though its machine was lost before it handed its results back.
    from src.study.attempts import count_finished_attempts

    count_finished_attempts(config, trials)
    return trials


def _recorded(trial: Trial) -> RunFingerprints | None:
    source = trial.source if trial.status == "finished" else trial.run_dir
    return read_fingerprints(fingerprint_path(source)) if source is not None else None


def _first_layer_dtype(config) -> str:
    """What a trial's first layers would run in here (imports the training stack)."""
    import torch

    from src.rl.factories import first_layer_dtype_of

    return first_layer_dtype_of(config, torch.device(config.device))


def check_comparisons(config: SweepConfig, trials: list[Trial]) -> None:
    """``ValueError`` for a headline ``baseline`` or a comparison that names a variant
    the study does not run, or compares a variant with itself: before any trial starts,
    not after the last (a headline without its baseline has no P and no verdict)."""
    planned = dict.fromkeys(trial.variant for trial in trials)
    if config.baseline not in planned:
        raise ValueError(
            f"baseline: {config.baseline} is not a variant of the study "
            f"(its variants: {', '.join(planned)})"
        )
    for comparison in config.comparisons:
        named = [comparison.baseline, *comparison.variants]
        unknown = [name for name in named if name not in planned]
        if unknown:
            raise ValueError(
                f"comparisons: {', '.join(unknown)} is not a variant of the study "
                f"(its variants: {', '.join(planned)})"
            )
        if not comparison.variants or comparison.baseline in comparison.variants:
            raise ValueError(
                f"comparisons: against {comparison.baseline}: name one or more other "
                f"variants (got {comparison.variants})"
            )


def fingerprint_conflicts(trials: list[Trial]) -> list[str]:
    """One line per (trial to start or resume, fingerprint it would differ from): the
    runs of its variant that have that fingerprint (finished ones, and its own earlier
    starts) and the parts that differ. Notes on stderr the finished runs without one."""
    references: dict[str, dict[str, tuple[dict, list[str]]]] = {}  # variant → hash → …
    unknown: dict[str, list[str]] = {}
    for trial in trials:
        if trial.status != "finished":
            continue
        recorded = _recorded(trial)
        if recorded is None:
            unknown.setdefault(trial.variant, []).append(f"seed{trial.seed}")
            continue
        for fingerprint in recorded.hashes:
            entry = references.setdefault(trial.variant, {}).setdefault(
                fingerprint, (recorded.parts[fingerprint], [])
            )
            entry[1].append(f"seed{trial.seed}")
    for variant, seeds in unknown.items():
        print(
            f"note: {variant} {', '.join(seeds)} record no fingerprint (runs from before "
            "fingerprints): new trials cannot be checked against them",
            file=sys.stderr,
        )
    conflicts = []
    for trial in trials:
        if trial.status in ("finished", "running"):  # not to be started
            continue
        against = dict(references.get(trial.variant, {}))
        own = _recorded(trial) if trial.status == "resume" else None
        for fingerprint in own.hashes if own else []:
            parts, runs = against.get(fingerprint, (own.parts[fingerprint], []))
            against[fingerprint] = (parts, [*runs, f"seed{trial.seed} (its own start)"])
        if not against:
            continue
        config = parse_config(trial.argv)[0]
        dtype = _first_layer_dtype(config)
        for fingerprint, (parts, runs) in against.items():
            current = fingerprint_parts(config, dtype, sorted(parts["source"]))
            differing = differing_parts(parts, current)
            if differing:
                conflicts.append(
                    f"{trial.variant}/seed{trial.seed} differs from {', '.join(runs)} "
                    f"(fingerprint {fingerprint}) in {'; '.join(differing)}"
                )
    return conflicts


def cpu_kind_conflicts(trials: list[Trial]) -> list[str]:
    """One line per CPU kind of the study's finished runs (any variant's, and a trial's
    own earlier starts) that differs from this machine's, naming those runs and the
    trials that would start here. Notes on stderr the finished runs of unknown kind."""
    here = cpu_kind_of({"precision": cpu_kind_part()})
    kinds: dict[str, list[str]] = {}
    unknown = []
    for trial in trials:
        if trial.status not in ("finished", "resume"):
            continue
        recorded = _recorded(trial)
        name = f"{trial.variant}/seed{trial.seed}"
        for kind in recorded.cpu_kinds if recorded is not None else [None]:
            if kind is None:
                unknown.append(name)
            else:
                kinds.setdefault(kind, []).append(name)
    starting = [
        f"{t.variant}/seed{t.seed}" for t in trials if t.status not in ("finished", "running")
    ]
    if unknown and starting:
        print(
            f"note: {', '.join(dict.fromkeys(unknown))} record no CPU kind (fingerprints "
            "from before kinds were recorded): new trials cannot be checked against them",
            file=sys.stderr,
        )
    if not starting:
        return []
    return [
        f"{', '.join(starting)} would train on this machine's CPU kind "
        f"{here or 'unknown'}, not {kind}, that of {', '.join(runs)}"
        for kind, runs in kinds.items()
        if kind != here
    ]


def _print_trials(trials: list[Trial], total: int) -> None:
    waiting = [(trial.variant, trial.seed) for trial in held_back(trials, total)]
    rows = [
        {
            "variant": trial.variant,
            "seed": trial.seed,
            "status": trial.status,
            "env_steps": f"{trial.step}/{total}",
            # A finished run waits outside the tables until every variant of its stage
            # has its seed (held_back).
            "in tables": ""
            if trial.step < total
            else ("waits" if (trial.variant, trial.seed) in waiting else "yes"),
            "run": trial.run_dir,
        }
        for trial in trials
    ]
    print(format_table(rows, list(rows[0])), flush=True)
    print(time_left(trials, total), flush=True)


def parse(argv: list[str] | None) -> tuple[SweepConfig, str, dict[str, Any]]:
    """(the sweep config, its YAML for ``sweep.yaml``, and the command's own options:
    ``address``, ``runner``, ``status``, ``allow_mixed``, ``snapshot`` and
    ``results_only``);
    ``ValueError`` on a bad key (jsonargparse's message) or a bad verdict rule."""
    parser = build_parser()
    try:
        namespace = parser.parse_args(argv)
    except ArgumentError as error:  # jsonargparse's wording, which names the key
        raise ValueError(str(error)) from None
    namespace.pop("config", None)
    keys = ("address", "runner", "status", "allow_mixed", "snapshot", "results_only")
    options = {key: namespace.pop(key) for key in keys}
    config = SweepConfig(**vars(parser.instantiate(namespace)))
    if config.verdict is not None:
        config.verdict.check()
    set_dumper(SWEEP_YAML_FORMAT, _dump_sweep_yaml)
    return config, parser.dump(namespace, format=SWEEP_YAML_FORMAT), options


def main(argv: list[str] | None = None) -> int:
    """``python -m src.cli sweep``, with the project's one error mapping
    (:func:`src.utils.errors.exit_status`): a bad sweep key, a bad key of a trial, trials
    that would mix fingerprints or CPU kinds, a cluster that cannot hold a trial: one
    ``error:`` line and status 2. Status 1: trials failed, or the results could not be
    written."""
    return exit_status(lambda: _sweep(argv))


def _sweep(argv: list[str] | None) -> int:
    config, sweep_yaml, options = parse(argv)
    address, status_only = options["address"], options["status"]
    serial = options["runner"] == "serial"
    if serial and address is not None:
        raise ValueError("--address joins a Ray cluster; --runner serial runs without Ray")
    cores = os.cpu_count() or 1
    # Tune would wait forever for a trial that the local Ray cannot hold.
    if config.cpus_per_trial <= 0 or (address is None and config.cpus_per_trial > cores):
        raise ValueError(f"cpus_per_trial must be in (0, {cores}], got {config.cpus_per_trial}")
    if config.total_timesteps < 1:
        raise ValueError(f"total_timesteps must be ≥ 1, got {config.total_timesteps}")
    if not config.variants:
        raise ValueError("variants is empty: list each variant's rl config and its seeds")
    for spec in config.variants:
        if not spec.seeds:
            raise ValueError(f"{spec.config}: its seeds are empty; list the seeds to run it with")
    for key, amount in config.resources_per_trial.items():
        if key.lower() in ("cpu", "gpu", "memory") or amount <= 0:
            raise ValueError(
                f"resources_per_trial: {key}: {amount:g}: custom resources only (CPUs "
                "are cpus_per_trial), each a positive amount"
            )
    # Where the runs and the study's tables go: a file in the way is named now, not
    # taken for "no runs yet" (output_root) or found after the last trial (results_dir).
    # --status only reads (a read-only checkout may ask it).
    if not status_only:
        check_output_dir(config.output_root, "output_root")
        check_output_dir(Path(config.results_dir) / config.study, "results_dir")
    from src.study.compare import SUCCESS_METRICS, check_threshold

    if config.metric not in SUCCESS_METRICS:
        raise ValueError(f"metric {config.metric!r}: expected one of {', '.join(SUCCESS_METRICS)}")
    # compare would refuse it only after the trials, in write_results.
    check_threshold(config.metric, config.threshold, option="threshold")
    if config.budget is not None and not 0 <= config.budget[0] < config.budget[1] <= (
        config.total_timesteps
    ):
        raise ValueError(
            f"budget {list(config.budget)}: give [start, end] env steps with "
            f"0 <= start < end <= total_timesteps ({config.total_timesteps}), the steps "
            "every table is read over"
        )
    if config.resources_per_trial and address is None:
        raise ValueError(
            "resources_per_trial needs --address: the local Ray that the sweep starts "
            "has no custom resources"
        )
    trials = plan(config)
    check_comparisons(config, trials)
    if options["snapshot"]:
        from src.study.attempts import snapshot

        written = snapshot(config, trials)
        out = Path(config.results_dir) / config.study
        print(f"snapshot: {len(written)} attempts kept in {out}")
        return 0
    if options["results_only"]:
        _print_trials(trials, config.total_timesteps)
        written = write_results(trials, config, sweep_yaml)
        print(f"wrote {len(written)} files in {written[0].parent}; no trial started")
        return 0
    checked = not status_only
    conflicts = fingerprint_conflicts(trials) if checked else []
    kinds = cpu_kind_conflicts(trials) if checked else []
    if (conflicts or kinds) and not options["allow_mixed"]:
        lines = []
        if conflicts:
            lines += ["trials would mix fingerprints within a variant:", *conflicts]
        if kinds:
            lines += ["trials would mix CPU kinds within the study:", *kinds]
        raise ValueError(
            "\n  ".join(lines).replace("\n  trials would", "\ntrials would")
            + "\npass --allow_mixed to run them anyway (compare then marks the variant)"
        )
    for conflict in [*conflicts, *kinds]:
        print(f"note: --allow_mixed: {conflict}", file=sys.stderr)
    _print_trials(trials, config.total_timesteps)
    for trial in trials:
        if trial.status == "running":
            print(
                f"note: {trial.variant}/seed{trial.seed}: another process trains in "
                f"{trial.run_dir} ({trial.holder}); the sweep leaves it alone: run the sweep "
                "again once that process has ended",
                file=sys.stderr,
            )
    if status_only:
        return 0

    pending = [trial for trial in trials if trial.status not in ("finished", "running")]
    by_name = {f"{trial.variant}_seed{trial.seed}": trial for trial in pending}

    def trial_done(name: str, handed: dict[str, Any]) -> None:
        trial = by_name[name]
        store_run_results(config, trial, handed)
        if trial.step >= config.total_timesteps:
            try:
                written = write_results(trials, config, sweep_yaml)
            except ValueError as error:  # compare found nothing it can read
                print(f"error: results not written after {name}: {error}", file=sys.stderr)
            else:
                print(f"{name} finished; results updated in {written[0].parent}", flush=True)

    if not pending:
        errors = {}
    elif serial:
        errors = run_serially(pending, trial_done)
    else:
        errors = run_on_ray(pending, config, address, trial_done)
    for name, trial in by_name.items():
        if name in errors:
            trial.status = "failed"
        else:  # a sweep stopped early (Ctrl-C) leaves trials unstarted or part-done
            # (their steps as planned: the driver reads no run directory after Ray)
            trial.status = "finished" if trial.step >= config.total_timesteps else "unfinished"
    _print_trials(trials, config.total_timesteps)
    for name, error in errors.items():
        print(f"error: trial {name} failed: {error}", file=sys.stderr)

    try:
        written = write_results(trials, config, sweep_yaml)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    finished = sum(trial.step >= config.total_timesteps for trial in trials)
    out = written[0].parent
    print(f"{finished}/{len(trials)} runs finished; wrote {len(written)} files in {out}")
    return 1 if errors else 0
