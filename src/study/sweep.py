"""``python -m src.cli sweep --config configs/sweeps/<name>.yaml [--address ADDR | --runner serial]
[--status]``: a study of (variant × seed) training runs on Ray Tune, then ``compare``.

Read :func:`main` top to bottom. One YAML names the study, its variants (``rl`` configs)
and seeds, the step budget and the overrides. Each (variant, seed) is one Tune trial that
runs the ``rl`` command into ``<output_root>/<variant>/seed<k>/``, the same directory a
plain ``rl`` run uses, so ``tensorboard --logdir runs`` shows every variant side by side.

- **Rerunning is safe.** A trial whose run has reached ``total_timesteps`` (its latest
  checkpoint says so) is skipped; an interrupted one resumes from its last checkpoint
  (``rl --resume true``). A sweep can so span several sessions or machines.
- **Where it stands.** ``--status`` prints each trial's status (``finished``, ``resume``
  from the step of its last checkpoint, or ``new``) and exits before Ray starts, writing
  nothing: a sweep that spans sessions can be read without running it, or beside it.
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
  (:func:`run_serially`): on a 2-core machine, which one trial fills, a trial ran at 0.79
  of its serial speed as a Ray trial (docs/sweeps.md). On a cluster, every host needs
  this checkout at the same path with the same venv, and the files the variant configs
  name (subgoal models). No filesystem needs to be shared: a trial trains into
  ``output_root`` on the disk of the host that runs it and hands its results back in its
  Tune result
  (:func:`run_results`: the per-run CSV, the rollout success from its TensorBoard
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
  on another host trains it again.
- **One code per variant.** Before Ray starts, each trial to start or resume is checked
  against the fingerprints (:mod:`src.rl.records.fingerprint`) of its variant's finished runs
  and of its own earlier starts: its config, subgoal model, library versions and
  precisions as they would be here, and the bytes of each source file those runs
  trained with as they are in this checkout. A difference is an error naming the runs
  and the parts that differ, unless ``--allow_mixed`` (``compare`` then marks the
  variant). Finished runs that record no fingerprint cannot be checked, and are named
  in a note. Precisions are resolved on the driver's machine: a trial on a host with
  other bfloat16 units records its own, and ``compare`` shows it.

Paths in the YAML (variant configs, output_root, results_dir) are relative to the working
directory, as for ``rl --config``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
from collections.abc import Callable
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml
from jsonargparse import ActionConfigFile, ActionYesNo, ArgumentError, ArgumentParser, set_dumper

from src.rl.runs.checkpoints import load_latest_checkpoint
from src.rl.config import parse_config
from src.rl.evaluations import read_evaluations
from src.rl.records.fingerprint import (
    RunFingerprints,
    differing_parts,
    fingerprint_parts,
    fingerprint_path,
    read_fingerprints,
)
from src.rl.runs.lock import run_directory_holder
from src.rl.records.commits import describe_run_starts, read_run_starts
from src.utils.io import atomic_path
from src.utils.report import format_table

TRIAL_LOG = "rl.log"
# In <results_dir>/<study>/: "<variant>/seed<k> <commit>" for every finished run.
COMMITS = "commit.txt"
# rl options that the sweep sets for each trial.
TRIAL_KEYS = ("config", "seed", "total_timesteps", "output_dir", "resume", "progress_bar")
# The key of a trial's reported result that carries its run's results (run_results).
RESULTS_KEY = "run_results"
# An override's value, as its YAML wrote it. Not Any: jsonargparse reads a str under Any
# as YAML again, so a quoted "32" or "1e-4" would reach the rl command as a number; in a
# union a str stays a str, and numbers, bools, lists, mappings and null keep their types.
OverrideValue = str | bool | int | float | list | dict | None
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


@dataclass
class VariantSpec:
    """One variant of a study: an ``rl`` config and the seeds to run it with."""

    config: str
    seeds: list[int]
    # rl options for this variant only, by dotted key: {"env.n_envs": 2}.
    overrides: dict[str, OverrideValue] = field(default_factory=dict)
    # Trials of stage 0 run before any of stage 1, and so on: a study says which of its
    # questions must be answered first (the main comparison before costly extras).
    stage: int = 0


@dataclass
class SweepConfig:
    study: str
    variants: list[VariantSpec]
    total_timesteps: int
    # rl options for every trial, by dotted key (a variant's own overrides win).
    overrides: dict[str, OverrideValue] = field(default_factory=dict)
    # Ray CPUs each trial holds: with n cores, n / cpus_per_trial trials run at once.
    cpus_per_trial: float = 1.0
    # Custom Ray resources each trial holds besides its CPUs, e.g. {"kitchen_host": 1}:
    # trials run only on the nodes that ``ray start --resources`` gave them (needs
    # --address: the local Ray that the command starts has none).
    resources_per_trial: dict[str, float] = field(default_factory=dict)
    output_root: str = "runs"
    results_dir: str = "results"
    # compare's options. ``metric``: the headline one (compare's --metric), whose
    # comparison lands in <results_dir>/<study>/; sparse_return for the four tasks (tasks
    # completed per evaluation episode), whose threshold is then a number of tasks. The
    # success rates are compared too, each in a folder of its own, at threshold 0.9 when
    # the headline's threshold is not a rate. ``threshold``: a success rate's is 0.9
    # unless given; sparse_return needs one (compare's check_threshold).
    metric: str = "success_rate"
    threshold: float | None = None
    baseline: str = "ppo_state"
    bootstrap_reps: int = 2000
    # Ray Tune's storage_path, its own experiment state and trial logs: a local path
    # (default ~/ray_results), an NFS mount, or a URI (s3://bucket/prefix) on a cluster.
    ray_storage: str | None = None


@dataclass
class Trial:
    variant: str
    seed: int
    run_dir: Path
    argv: list[str]
    # "finished" (skipped), "resume", "new" or "running" (another process trains in its
    # run directory: not started); after the sweep "finished", "unfinished" (the sweep
    # stopped before the trial ended), "failed" or "running".
    status: str
    step: int = 0
    # Position of the seed in its variant's list: within a stage, trials run in order
    # of rank.
    rank: int = 0
    # Where its results are: the run directory (a run finished here before the sweep
    # looked), or its per-run CSV in <results_dir>/<study>/runs/, written from what its
    # trial handed back or committed in an earlier session. compare reads only the CSVs.
    source: Path | None = None
    # The variant's stage: trials run stage by stage, 0 first.
    stage: int = 0
    # The process that trains in its run directory (status "running"): pid, host, since.
    holder: str | None = None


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
        help="start trials whose fingerprint differs from their variant's finished runs "
        "(refused by default; compare marks such a variant)",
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
                committed_step = max((row["step"] for row in rows), default=0)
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
    return trials


def _recorded(trial: Trial) -> RunFingerprints | None:
    source = trial.source if trial.status == "finished" else trial.run_dir
    return read_fingerprints(fingerprint_path(source)) if source is not None else None


def _first_layer_dtype(config) -> str:
    """What a trial's first layers would run in here (imports the training stack)."""
    import torch

    from src.rl.train import first_layer_dtype_of

    return first_layer_dtype_of(config, torch.device(config.device))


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


def committed_run_csv(config: SweepConfig, variant: str, seed: int) -> Path:
    """The per-run CSV that ``compare`` writes for a run, under the study's results."""
    from src.study.compare import run_csv_path

    return run_csv_path(Path(config.results_dir) / config.study, variant, f"seed{seed}")


def run_results(run_dir: Path) -> dict[str, Any]:
    """What a finished run hands to the driver, small and as text: its per-run CSV as
    ``compare`` writes it (its evaluations, and its training-rollout success from its
    TensorBoard events), its fingerprints (None for a run from before them), the line
    of ``commit.txt`` for it, and the step of its last checkpoint. Read where the run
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
    :func:`plan` skips) is the last thing written."""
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
    written and a note says so. Raises ValueError when no trial has finished."""
    from src.study.compare import RATE_METRICS, compare

    finished = [trial for trial in trials if trial.step >= config.total_timesteps]
    if not finished:
        raise ValueError("no finished runs to compare")
    out = Path(config.results_dir) / config.study
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "sweep.yaml") as tmp:
        tmp.write_text(sweep_yaml)
    for trial in finished:
        if trial.source != committed_run_csv(config, trial.variant, trial.seed):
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
    with contextlib.redirect_stdout(io.StringIO()):  # the sweep prints its own summary
        written = compare(
            sources,
            out,
            config.threshold,
            config.baseline,
            config.bootstrap_reps,
            metric=config.metric,
            held_back=held,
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
                )
            except ValueError as error:
                print(f"note: no {metric} comparison: {error}", file=sys.stderr)
    return [*written, out / "sweep.yaml", out / COMMITS]


def _read_commits(path: Path) -> dict[str, str]:
    if not path.is_file():
        return {}
    lines = (line.split(" ", 1) for line in path.read_text().splitlines() if " " in line)
    return {name: commit for name, commit in lines}


def run_trial(config: dict) -> None:
    """One Tune trial: the ``rl`` command in the driver's working directory (Tune starts
    trials in their own log directory), so relative paths in overrides resolve as typed.
    Its output goes to ``rl.log`` in the run directory, not to the sweep's console, which
    would interleave every trial's training tables. It reports its run's results
    (:func:`run_results`) to Tune, which carries them to the driver from any host."""
    from ray import tune

    from src.rl.train import main as rl_main

    params = config["trial"]
    os.chdir(params["cwd"])
    run_dir = Path(params["run_dir"])
    run_dir.mkdir(parents=True, exist_ok=True)
    log = run_dir / TRIAL_LOG
    with log.open("a") as handle, redirect_stdout(handle), redirect_stderr(handle):
        code = rl_main(params["argv"])
    if code != 0:
        raise RuntimeError(f"rl exited with status {code}; its output is in {log}")
    handed = run_results(run_dir)
    # One string: Tune's loggers flatten nested results and drop or split what is not a
    # number; a string reaches the driver as it was sent.
    tune.report({"env_steps": handed["step"], RESULTS_KEY: json.dumps(handed)})


def run_on_ray(
    trials: list[Trial],
    config: SweepConfig,
    address: str | None,
    on_trial_done: Callable[[str, dict[str, Any]], None] | None = None,
) -> dict[str, str]:
    """Run ``trials`` as Tune trials; returns the error of each failed one by name.
    ``on_trial_done(name, handed)`` is called in this process as each trial finishes,
    with the results it handed back (:func:`run_results`). ``ValueError`` before any
    trial starts when the cluster lacks a resource that each trial needs."""
    import ray
    from ray import tune

    if address is None:
        ray.init(address="local", num_cpus=os.cpu_count(), include_dashboard=False)
    else:
        ray.init(address=address)
    needed = {"CPU": config.cpus_per_trial, **config.resources_per_trial}
    available = ray.cluster_resources()
    # Tune would wait forever for a trial that no node can hold.
    lacking = [f"{key} {amount:g} (it has {available.get(key, 0):g})"
               for key, amount in needed.items() if available.get(key, 0) < amount]  # fmt: skip
    if lacking:
        ray.shutdown()
        raise ValueError(f"each trial needs what the Ray cluster lacks: {', '.join(lacking)}")
    by_name = {f"{trial.variant}_seed{trial.seed}": trial for trial in trials}
    params = [
        {"name": name, "argv": trial.argv, "run_dir": str(trial.run_dir), "cwd": os.getcwd()}
        for name, trial in by_name.items()
    ]
    storage = config.ray_storage
    if storage is not None and "://" not in storage:  # a URI (s3://…) goes to Tune as it is
        storage = str(Path(storage).expanduser().resolve())
    callbacks = []
    if on_trial_done is not None:

        class TrialDone(tune.Callback):
            """The sweep's hook after each trial, so a finished seed's results are on
            disk (to commit) while the rest of the sweep still runs."""

            def on_trial_complete(self, iteration, trials, trial, **info) -> None:
                handed = json.loads(trial.last_result[RESULTS_KEY])
                on_trial_done(trial.config["trial"]["name"], handed)

        callbacks.append(TrialDone())
    try:
        tuner = tune.Tuner(
            tune.with_resources(run_trial, needed),
            param_space={"trial": tune.grid_search(params)},
            tune_config=tune.TuneConfig(
                trial_name_creator=_trial_name,
                trial_dirname_creator=_trial_name,
                # A fresh worker process per trial: it imports the code as it is when the
                # trial starts (what its run records as its commit) and inherits no torch
                # thread count or module state from the trial before.
                reuse_actors=False,
            ),
            run_config=tune.RunConfig(
                name=config.study, storage_path=storage, verbose=1, callbacks=callbacks
            ),
        )
        results = tuner.fit()
    finally:
        ray.shutdown()
    # Ray's error carries the trial's whole traceback, which its log holds already.
    return {
        result.config["trial"]["name"]: str(result.error).strip().splitlines()[-1]
        for result in results
        if result.error is not None
    }


def rl_command(argv: list[str]) -> list[str]:
    """The ``rl`` command of a trial with options ``argv``, in this interpreter."""
    return [sys.executable, "-m", "src.cli", "rl", *argv]


def run_serially(
    trials: list[Trial], on_trial_done: Callable[[str, dict[str, Any]], None] | None = None
) -> dict[str, str]:
    """Run ``trials`` here, one after another, each as an ``rl`` process of its own (as a
    Tune trial gets a fresh worker: no torch thread count or module state carries over),
    its output appended to ``rl.log`` in its run directory; returns the error of each
    failed one by name, and calls ``on_trial_done`` as :func:`run_on_ray` does.

    Ctrl-C (or SIGINT to this process alone, which is passed on to the running trial)
    stops the trial where it is, to resume from its last checkpoint, and starts no other."""
    errors = {}
    # A driver started in the background (nohup … &) inherits SIGINT ignored, and so
    # would its trials: with a handler of its own here, kill -INT stops it, and each
    # trial starts with SIGINT's default (exec resets a handler, not an ignore).
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        for trial in trials:
            name = f"{trial.variant}_seed{trial.seed}"
            trial.run_dir.mkdir(parents=True, exist_ok=True)
            log = trial.run_dir / TRIAL_LOG
            with log.open("a") as handle:
                process = subprocess.Popen(rl_command(trial.argv), stdout=handle, stderr=handle)
                try:
                    code = process.wait()
                except KeyboardInterrupt:
                    # A terminal's Ctrl-C reached the trial too; a kill -INT of the
                    # driver did not.
                    try:
                        process.wait(timeout=2)
                    except subprocess.TimeoutExpired:
                        process.send_signal(signal.SIGINT)
                    process.wait()
                    print(f"stopped during {name}; the next sweep resumes it", file=sys.stderr)
                    return errors
            if code != 0:
                errors[name] = f"rl exited with status {code}; its output is in {log}"
            elif on_trial_done is not None:
                on_trial_done(name, run_results(trial.run_dir))
        return errors
    finally:
        signal.signal(signal.SIGINT, previous)


def _trial_name(trial) -> str:
    return trial.config["trial"]["name"]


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


def parse(argv: list[str] | None) -> tuple[SweepConfig, str, dict[str, Any]]:
    """(the sweep config, its YAML for ``sweep.yaml``, and the command's own options:
    ``address``, ``runner``, ``status`` and ``allow_mixed``); ``ArgumentError`` on a bad
    key."""
    parser = build_parser()
    namespace = parser.parse_args(argv)
    namespace.pop("config", None)
    options = {key: namespace.pop(key) for key in ("address", "runner", "status", "allow_mixed")}
    config = SweepConfig(**vars(parser.instantiate(namespace)))
    set_dumper(SWEEP_YAML_FORMAT, _dump_sweep_yaml)
    return config, parser.dump(namespace, format=SWEEP_YAML_FORMAT), options


def main(argv: list[str] | None = None) -> int:
    try:
        config, sweep_yaml, options = parse(argv)
        address, status_only = options["address"], options["status"]
        serial = options["runner"] == "serial"
        if serial and address is not None:
            raise ValueError("--address joins a Ray cluster; --runner serial runs without Ray")
        cores = os.cpu_count() or 1
        # Tune would wait forever for a trial that the local Ray cannot hold.
        if config.cpus_per_trial <= 0 or (address is None and config.cpus_per_trial > cores):
            raise ValueError(f"cpus_per_trial must be in (0, {cores}], got {config.cpus_per_trial}")
        for key, amount in config.resources_per_trial.items():
            if key.lower() in ("cpu", "gpu", "memory") or amount <= 0:
                raise ValueError(
                    f"resources_per_trial: {key}: {amount:g}: custom resources only (CPUs "
                    "are cpus_per_trial), each a positive amount"
                )
        from src.study.compare import SUCCESS_METRICS, check_threshold

        if config.metric not in SUCCESS_METRICS:
            raise ValueError(
                f"metric {config.metric!r}: expected one of {', '.join(SUCCESS_METRICS)}"
            )
        # compare would refuse it only after the trials, in write_results.
        check_threshold(config.metric, config.threshold, option="threshold")
        if config.resources_per_trial and address is None:
            raise ValueError(
                "resources_per_trial needs --address: the local Ray that the sweep starts "
                "has no custom resources"
            )
        trials = plan(config)
        conflicts = [] if status_only else fingerprint_conflicts(trials)
        if conflicts and not options["allow_mixed"]:
            raise ValueError(
                "trials would mix fingerprints within a variant:\n  "
                + "\n  ".join(conflicts)
                + "\npass --allow_mixed to run them anyway (compare then marks the variant)"
            )
    except (ArgumentError, ValueError) as error:  # a bad sweep key, or a bad key of a trial
        print(f"error: {error}", file=sys.stderr)
        return 2
    for conflict in conflicts:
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

    try:
        if not pending:
            errors = {}
        elif serial:
            errors = run_serially(pending, trial_done)
        else:
            errors = run_on_ray(pending, config, address, trial_done)
    except ValueError as error:  # the cluster cannot hold a trial
        print(f"error: {error}", file=sys.stderr)
        return 2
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
