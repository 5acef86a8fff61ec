"""What a study is (:class:`SweepConfig`, the sweep YAML's keys) and what the sweep plans
of it (:class:`Trial`), apart from the code that plans, runs and writes them, which all
read these (:mod:`src.study.sweep`, :mod:`src.study.trials`, :mod:`src.study.results`,
:mod:`src.study.attempts`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from src.study.stats import VerdictRule

# In <results_dir>/<study>/: "<variant>/seed<k> <commit>" for every finished run.
COMMITS = "commit.txt"
# An override's value, as its YAML wrote it. Not Any: jsonargparse reads a str under Any
# as YAML again, so a quoted "32" or "1e-4" would reach the rl command as a number; in a
# union a str stays a str, and numbers, bools, lists, mappings and null keep their types.
OverrideValue = str | bool | int | float | list | dict | None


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
class Comparison:
    """A hypothesis of the study against another baseline than its own: ``variants``
    against ``baseline``, by the study's verdict rule, written beside the headline
    comparison in ``<results_dir>/<study>/vs_<baseline>/<metric>/`` (each PLAN.md's
    "compare --baseline ..." line, made by the sweep instead of by hand)."""

    baseline: str
    variants: list[str]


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
    # compare's --reps: the least Monte-Carlo resamples where the bootstrap cannot be
    # enumerated (more are drawn until each bound's standard error is below 0.005), the
    # most for each step of the figure's band.
    bootstrap_reps: int = 2000
    # The study's rule for "helps" (its PLAN.md's), which compare applies to P(AUC >
    # baseline) on the headline metric and prints as a verdict per variant; None: the
    # study pre-registered none, and no verdict is printed.
    verdict: VerdictRule | None = None
    # Further comparisons, each against a baseline of its own (PLAN.md's hypotheses that
    # read the rule against another variant than ``baseline``).
    comparisons: list[Comparison] = field(default_factory=list)
    # (start, end) env steps that every table of the study is read over, as its PLAN.md
    # fixed them; None: the headline's finished runs' common budget, which moves as runs
    # come in (a stage's runs join the tables once every variant of it has their seed).
    budget: tuple[int, int] | None = None
    # Which attempt of a seed counts (:mod:`src.study.attempts`): first_to_budget, the
    # first attempt that reaches total_timesteps at the study's code and CPU kind.
    attempts: Literal["first_to_budget"] = "first_to_budget"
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
