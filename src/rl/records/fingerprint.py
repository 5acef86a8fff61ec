"""A run's fingerprint: what decides its learning, so that a study can show it compares
one experiment, not several.

Every ``rl`` run writes ``fingerprint.json`` into its run directory when training starts
(:func:`record_run_fingerprint`). Its five parts, each hashed, and their hash, the short
**fingerprint** (12 hex digits of a SHA-256):

- ``config``: the resolved config, the env's kwargs completed with the env class's
  defaults, less what decides neither the learning nor what is measured of it
  (:data:`CONFIG_NOT_LEARNING`): the seed (the axis a study repeats over, so a variant's
  seeds share a fingerprint), the variant's name, ``total_timesteps`` (a run's curve up
  to a step does not depend on where it will stop; ``compare`` cuts every run at a common
  budget), ``checkpoint_freq`` (saving reads the state, draws nothing), where the run
  goes and how it is shown (``output_dir``, ``resume``, ``progress_bar``), the paths of
  the subgoal model and of the frame encoder (their bytes are the ``model`` part) and
  the other algorithm's settings (``sac`` in a PPO run, ``ppo`` in a SAC run). The
  evaluation settings stay in, GIFs' included: they decide what is measured
  (evaluations draw from a generator of their own, so they no longer change what
  training draws).
- ``model``: the SHA-256 of the subgoal model the env loads (``env.kwargs.checkpoint``,
  resolved as the env resolves it: default the shipped model) and of the JSON config
  beside a ``.safetensors`` export, and for a variant that measures in a latent those
  of its frame encoder (``env.kwargs.encoder``, keys ``encoder_safetensors`` and
  ``encoder_json``); null for variants that read no model.
- ``source``: the SHA-256 of each of the project's modules (``src/``) loaded when training
  starts, less those that only launch, report or record (:data:`NOT_LEARNING`), so
  that ``python -m src.cli rl`` and a sweep's trial of the same code agree. A change that
  makes a run import another module changes a file it imported already, so a check that
  rehashes a recorded file list (the sweep's) sees it.
- ``versions``: Python and the libraries that compute the learning (:data:`PACKAGES`).
- ``precision``: the subgoal model's precision and SAC's/PPO's first layers' dtype as
  resolved ("auto" chosen on this machine), whether the CPU multiplies bfloat16
  natively (what "auto" chooses by, src/utils/precision.py), and the **CPU kind**: the
  CPU's vendor and the instruction-set features that pick the float kernels
  (``cpu_vendor``, ``cpu_features``: src/utils/cpu.py). The same seed and code train
  another run on another kind (docs/design.md, "CPUs differ"), so a kind is part of
  what decided a run. Fingerprints recorded before 2026-12-24 lack these two keys:
  their CPU kind is unknown (:func:`src.rl.records.run_fingerprints.cpu_kind_of`).
  Where a variable that picks other kernels on one machine is set (``MKL_CBWR``,
  ``ATEN_CPU_CAPABILITY``, …: :data:`src.utils.cpu.KERNEL_ENVIRONMENT`), the part holds
  them as ``kernel_environment``: set, they changed a run (the same docs section).

Beside the hash, each start of the run records its step, its commit, whether it was
**dirty** (git had uncommitted changes in a file the run read: a source file above, or
the subgoal model when it lies in the checkout, so the commit alone would not give the
run's code back), the CPU's model name, and when it started (UTC), which tells two
attempts of one seed apart (:mod:`src.study.attempts`). A resume that runs with another
fingerprint adds it: the run then has two, and ``compare`` marks it.

Reading a fingerprint file back, and describing a variant's runs by theirs, is
:mod:`src.rl.records.run_fingerprints`.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
import inspect
import json
import platform
import sys
from collections.abc import Callable, Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import src
from src.rl.config import _RESERVED_ENV_KWARGS, DREAMER_KITCHEN_ID, ExperimentConfig, env_class
from src.rl.records.git import git_commit, uncommitted_files
from src.rl.records.run_fingerprints import (
    FINGERPRINT_FILE,
    MOVED,
    differing_parts,
    digest,
    kept_starts,
)
from src.utils.cpu import kernel_environment, read_cpu_kind
from src.utils.io import atomic_path, file_sha256
from src.utils.precision import bfloat16_is_native

CONFIG_NOT_LEARNING = (
    "variant",
    "seed",
    "total_timesteps",
    "checkpoint_freq",
    "output_dir",
    "resume",
    "progress_bar",
)
# What cannot change learning follows from the layout: the entry points that hand their
# arguments on, the studies over runs, the benchmarks, and this package, which records a
# run without being read by it. One module of the bottom stage joins them: the tables
# and JSON lines that commands print for people (src/utils/report.py), which the studies
# load in the process where they start an `rl` run (replicate's rerun), so counting it
# would give that run another fingerprint than the same code run by `rl` itself.
# Everything else under src/ that a run loads is learning code; tests over the import
# graph keep the learning stages from importing these, report.py's printing aside.
NOT_LEARNING = (
    "src/cli.py",
    "src/quickstart.py",
    "src/study/",
    "src/bench/",
    "src/rl/records/",
    "src/utils/report.py",
)
# onnx and onnxruntime trace and run the subgoal network under runtime "onnx" (the
# env's default for float32 dreams on the CPU).
PACKAGES = (
    "torch",
    "stable-baselines3",
    "gymnasium",
    "gymnasium-robotics",
    "mujoco",
    "numpy",
    "onnx",
    "onnxruntime",
)
SOURCE_ROOT = Path(src.__file__).resolve().parent


def is_learning_source(relative: str) -> bool:
    """Whether ``src/…`` (a path relative to the repository, today's or one from before
    a move: :data:`MOVED`) counts as learning code."""
    relative = MOVED.get(relative, relative)
    return relative.startswith("src/") and not any(
        relative == place or (place.endswith("/") and relative.startswith(place))
        for place in NOT_LEARNING
    )


def loaded_learning_sources() -> list[str]:
    """The learning modules this process has loaded, as ``src/…`` paths, sorted."""
    paths = set()
    for module in list(sys.modules.values()):
        file = getattr(module, "__file__", None)
        if not file or not file.endswith(".py"):
            continue
        try:
            relative = Path(file).resolve().relative_to(SOURCE_ROOT.parent).as_posix()
        except ValueError:
            continue
        if is_learning_source(relative):
            paths.add(relative)
    return sorted(paths)


# The env kwargs that name a model file: its bytes are the model part, not its path.
MODEL_PATH_KWARGS = ("checkpoint", "encoder")


def _env_kwargs(config: ExperimentConfig) -> dict[str, Any]:
    """``env.kwargs`` completed with the env class's defaults, less the ones the training
    code sets and the model's path."""
    defaults = {
        name: parameter.default
        for name, parameter in inspect.signature(env_class(config.env.id)).parameters.items()
        if parameter.default is not inspect.Parameter.empty
        and name not in _RESERVED_ENV_KWARGS
        and name not in MODEL_PATH_KWARGS
    }
    given = {k: v for k, v in config.env.kwargs.items() if k not in MODEL_PATH_KWARGS}
    # Round-trip through JSON: tuples and lists of defaults read alike.
    return json.loads(json.dumps({**defaults, **given}, default=str))


def learning_config(config: ExperimentConfig) -> dict[str, Any]:
    """The ``config`` part: the resolved config less :data:`CONFIG_NOT_LEARNING` and the
    settings of the algorithm the run does not use."""
    resolved = dataclasses.asdict(config)
    for key in (*CONFIG_NOT_LEARNING, "sac" if config.algo == "ppo" else "ppo"):
        resolved.pop(key)
    resolved["env"]["kwargs"] = _env_kwargs(config)
    return json.loads(json.dumps(resolved, default=str))


def model_files(config: ExperimentConfig) -> list[Path]:
    """The subgoal-model files the env of ``config`` reads: the weights, and the JSON
    config beside a ``.safetensors`` export; [] for a variant that imagines nothing."""
    kwargs = config.env.kwargs
    if config.env.id != DREAMER_KITCHEN_ID or _env_kwargs(config)["goal_source"] != "diffusion":
        return []
    from src.envs.frame_models import subgoal_checkpoint_path

    path = subgoal_checkpoint_path(kwargs.get("checkpoint") or None)
    return [path, path.with_suffix(".json")] if path.suffix == ".safetensors" else [path]


def encoder_files(config: ExperimentConfig) -> list[Path]:
    """The frame-encoder files (weights and JSON) the env of ``config`` reads: [] for a
    variant that measures nothing in a latent."""
    if config.env.id != DREAMER_KITCHEN_ID:
        return []
    kwargs = _env_kwargs(config)
    if "latent" not in (kwargs["goal_representation"], kwargs["potential"]):
        return []
    from src.envs.frame_models import encoder_path

    path = encoder_path(config.env.kwargs.get("encoder") or None)
    return [path, path.with_suffix(".json")]


def model_part(config: ExperimentConfig) -> dict[str, str | None] | None:
    """The ``model`` part: the SHA-256 of each model file the env reads, by suffix for the
    subgoal model (as runs recorded it before there was an encoder) and ``encoder_<suffix>``
    for the frame encoder; None for a variant that reads none."""
    part = {path.suffix.lstrip("."): file_sha256(path) for path in model_files(config)}
    for path in encoder_files(config):
        part[f"encoder_{path.suffix.lstrip('.')}"] = file_sha256(path)
    return part or None


def imagination_precision(config: ExperimentConfig) -> str | None:
    """The precision the env's subgoal model runs in, "auto" resolved as
    ``SubgoalPredictor`` resolves it; None for a variant that imagines nothing."""
    if not model_files(config):
        return None
    from src.diffusion.predictor import resolve_device

    kwargs = _env_kwargs(config)
    precision = kwargs["sampler_precision"]
    if precision == "auto":
        precision = "bf16" if bfloat16_is_native(resolve_device(kwargs["device"])) else "32"
    return str(precision)  # a config's 32 is the precision "32"


def versions() -> dict[str, str | None]:
    found: dict[str, str | None] = {"python": platform.python_version()}
    for package in PACKAGES:
        try:
            found[package] = importlib.metadata.version(package)
        except importlib.metadata.PackageNotFoundError:
            found[package] = None
    return found


def fingerprint_parts(
    config: ExperimentConfig, first_layer_dtype: str, sources: list[str]
) -> dict[str, Any]:
    """The five parts for a run of ``config`` whose first layers run in
    ``first_layer_dtype`` (as resolved), with the bytes of ``sources`` (``src/…`` paths)
    as they are now in this checkout."""
    return {
        "config": learning_config(config),
        "model": model_part(config),
        "source": {path: file_sha256(SOURCE_ROOT.parent / path) for path in sources},
        "versions": versions(),
        "precision": {
            "imagination": imagination_precision(config),
            "first_layer_dtype": first_layer_dtype,
            "cpu_bfloat16_native": bfloat16_is_native("cpu"),
            **cpu_kind_part(),
        },
    }


def cpu_kind_part() -> dict[str, Any]:
    """This machine's CPU kind as the ``precision`` part holds it, and the variables set
    that pick other kernels on it (``kernel_environment``), only where any is set: a run
    without them keeps the fingerprint it had before they were recorded."""
    kind = read_cpu_kind()
    features = list(kind.features) if kind.features is not None else None
    part: dict[str, Any] = {"cpu_vendor": kind.vendor, "cpu_features": features}
    if environment := kernel_environment():
        part["kernel_environment"] = environment
    return part


def record_run_fingerprint(
    run_dir: Path,
    config: ExperimentConfig,
    first_layer_dtype: str,
    step: int,
    before_write: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Add this start's fingerprint to the run's ``fingerprint.json`` (written
    atomically) and return the start's entry; call it when training is about to start,
    with every module the run uses loaded. A resume with another fingerprint than the
    run's last says which parts differ. ``before_write(start)`` runs once the file has
    been read (an unreadable one refuses the start first) and before the start is in it:
    what the run directory must no longer hold once a reader sees the start."""
    sources = loaded_learning_sources()
    parts = fingerprint_parts(config, first_layer_dtype, sources)
    fingerprint = digest(parts)
    checkout = SOURCE_ROOT.parent
    read = [checkout / path for path in sources] + model_files(config) + encoder_files(config)
    uncommitted = uncommitted_files(read, checkout)
    start = {
        "step": step,
        "fingerprint": fingerprint,
        # Unknown outside a git checkout (an installed package): counted as dirty, since
        # no commit gives the code back.
        "dirty": uncommitted is None or bool(uncommitted),
        "uncommitted": uncommitted,
        "commit": git_commit(checkout),
        # Where and when, beside the kind in the parts: the model name the kind leaves
        # out, and the time that makes each attempt's first start its own.
        "cpu_model": read_cpu_kind().model,
        "started_at": datetime.now(timezone.utc).isoformat(timespec="microseconds"),
    }
    path = run_dir / FINGERPRINT_FILE
    data = {"starts": [], "fingerprints": {}}
    if path.is_file():
        try:
            data = json.loads(path.read_text())
            # Valid JSON of another shape ({} or a list) is as unreadable as bad JSON.
            previous = kept_starts([entry for entry in data["starts"] if entry["step"] < step])
            if not isinstance(data["fingerprints"], dict):
                raise TypeError("its fingerprints are not a mapping")
        except (ValueError, KeyError, TypeError) as error:
            raise ValueError(
                f"{path} is not a readable run fingerprint ({error!r}); move it aside to "
                "continue the run (its earlier fingerprints are then lost)"
            ) from error
    else:
        previous = []
    if previous and previous[-1]["fingerprint"] != fingerprint:
        before = previous[-1]["fingerprint"]
        changed = differing_parts(data["fingerprints"][before], parts)
        print(
            f"note: {run_dir} resumes from step {step} with fingerprint {fingerprint}, not its "
            f"{before}: {'; '.join(changed)}; the run now has both"
        )
    if before_write is not None:
        before_write(start)
    data["starts"].append(start)
    data["fingerprints"][fingerprint] = parts
    _write(path, data)
    return start


def _write(path: Path, data: Mapping[str, Any]) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
