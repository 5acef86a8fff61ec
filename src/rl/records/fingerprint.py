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
  their CPU kind is unknown (:func:`cpu_kind_of`).

Beside the hash, each start of the run records its step, its commit, whether it was
**dirty** (git had uncommitted changes in a file the run read: a source file above, or
the subgoal model when it lies in the checkout, so the commit alone would not give the
run's code back), the CPU's model name, and when it started (UTC), which tells two
attempts of one seed apart (:mod:`src.study.attempts`). A resume that runs with another
fingerprint adds it: the run then has two, and ``compare`` marks it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import inspect
import json
import math
import platform
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import src
from src.rl.config import _RESERVED_ENV_KWARGS, DREAMER_KITCHEN_ID, ExperimentConfig, env_class
from src.rl.evaluations import EVALUATIONS_CSV
from src.rl.records.git import git_commit, uncommitted_files
from src.utils.cpu import describe_kind, read_cpu_kind
from src.utils.io import atomic_path, file_sha256
from src.utils.precision import bfloat16_is_native

FINGERPRINT_FILE = "fingerprint.json"
# Beside a committed per-run CSV seed<k>.csv: seed<k>.fingerprint.json.
FINGERPRINT_SUFFIX = ".fingerprint.json"
PARTS = ("config", "model", "source", "versions", "precision")
HASH_DIGITS = 12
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
# Where the restructuring of 2026-12-23 moved files: runs recorded before it name the
# old paths. A recorded file that moved is "code moved since", not a file that vanished,
# and the code of commits before the move is judged by where each file now lives.
MOVED = {
    "src/rl/checkpoints.py": "src/rl/runs/checkpoints.py",
    "src/rl/resume_state.py": "src/rl/runs/resume_state.py",
    "src/rl/replay_buffer.py": "src/rl/runs/replay_buffer.py",
    "src/rl/run_lock.py": "src/rl/runs/lock.py",
    "src/rl/fingerprint.py": "src/rl/records/fingerprint.py",
    "src/rl/run_provenance.py": "src/rl/records/commits.py",
    "src/utils/provenance.py": "src/rl/records/git.py",
    "src/rl/sweep.py": "src/study/sweep.py",
    "src/rl/compare.py": "src/study/compare.py",
    "src/rl/replicate.py": "src/study/replicate.py",
    "src/rl/code_versions.py": "src/study/code_versions.py",
    "src/rl/tensorboard_export.py": "src/study/tensorboard_export.py",
    "src/kitchen/bench_render.py": "src/bench/render.py",
    "src/kitchen/bench_expert.py": "src/bench/expert.py",
    "src/diffusion/bench_sampler.py": "src/bench/sampler.py",
    "src/diffusion/bench_nets.py": "src/bench/subgoal_nets.py",
    "src/envs/bench.py": "src/bench/env.py",
    "src/rl/bench_train.py": "src/bench/train.py",
    "src/rl/bench_precision.py": "src/bench/precision.py",
    "src/rl/bench_sac_update.py": "src/bench/sac_update.py",
}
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


def digest(value: Any) -> str:
    """The short hash of a JSON value, keys sorted."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:HASH_DIGITS]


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
    """This machine's CPU kind as the ``precision`` part holds it."""
    kind = read_cpu_kind()
    features = list(kind.features) if kind.features is not None else None
    return {"cpu_vendor": kind.vendor, "cpu_features": features}


def cpu_kind_of(parts: Mapping[str, Any]) -> str | None:
    """The CPU kind a fingerprint's parts record (``AuthenticAMD avx2``), None for a
    fingerprint from before kinds were recorded or one whose features were unreadable."""
    precision = parts.get("precision") or {}
    if precision.get("cpu_features") is None:
        return None
    return describe_kind(precision.get("cpu_vendor") or "unknown", precision["cpu_features"])


def flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    """A nested mapping as {dotted key: leaf}, to name what differs between two."""
    if isinstance(value, Mapping) and value:
        flat = {}
        for key, item in value.items():
            flat.update(flatten(item, f"{prefix}.{key}" if prefix else str(key)))
        return flat
    return {prefix: value}


def flat_differences(old: Any, new: Any) -> list[tuple[str, Any, Any]]:
    """(dotted key, old leaf, new leaf) for every leaf of two nested mappings that
    differs, keys sorted; a leaf one side lacks is None there."""
    old_flat, new_flat = flatten(old), flatten(new)
    return [
        (key, old_flat.get(key), new_flat.get(key))
        for key in sorted(set(old_flat) | set(new_flat))
        if old_flat.get(key) != new_flat.get(key)
    ]


def _change(old: Mapping[str, Any], new: Mapping[str, Any], path: str) -> str:
    if old.get(path) is None:
        return "added"
    return "removed" if new.get(path) is None else "changed"


def differing_parts(recorded: Mapping[str, Any], current: Mapping[str, Any]) -> list[str]:
    """What differs between two sets of parts, one phrase per differing part, naming the
    keys, files or versions: ``source (src/envs/rewards.py changed)``."""
    phrases = []
    for part in PARTS:
        old, new = recorded.get(part), current.get(part)
        if digest(old) == digest(new):
            continue
        if part == "source":
            old, new = old or {}, new or {}
            moved = {
                path: MOVED[path]
                for path in old
                if path in MOVED and new.get(path) is None and new.get(MOVED[path]) is not None
            }
            changes = [f"code moved since: {path} → {moved[path]}" for path in sorted(moved)]
            changes += [
                f"{path} {_change(old, new, path)}"
                for path in sorted(set(old) | set(new))
                if old.get(path) != new.get(path)
                and path not in moved
                and path not in moved.values()
            ]
        else:
            changes = [
                f"{key or part} {before!r} → {after!r}"
                for key, before, after in flat_differences(old, new)
            ]
        phrases.append(f"{part} ({'; '.join(changes)})")
    return phrases


@dataclass
class RunFingerprints:
    """A run's ``fingerprint.json``: its kept starts (step, fingerprint, dirty, commit)
    in order, and the parts of each fingerprint."""

    starts: list[dict[str, Any]]
    parts: dict[str, dict[str, Any]]

    @property
    def hashes(self) -> list[str]:
        """The distinct fingerprints of the run's kept training, in order."""
        return list(dict.fromkeys(start["fingerprint"] for start in self.starts))

    @property
    def dirty(self) -> bool:
        return any(start["dirty"] for start in self.starts)

    @property
    def cpu_kinds(self) -> list[str | None]:
        """The distinct CPU kinds of the run's kept starts, in order (None: unknown)."""
        return list(dict.fromkeys(cpu_kind_of(self.parts[h]) for h in self.hashes))

    def describe_cpu(self) -> str:
        """``AuthenticAMD avx2 (AMD EPYC)``: each kept start's CPU kind and model name,
        in order, the same once; ``unknown`` for a start from before kinds were kept."""
        words = []
        for start in self.starts:
            kind = cpu_kind_of(self.parts[start["fingerprint"]])
            model = start.get("cpu_model")
            word = "unknown" if kind is None else kind + f" ({model})" * bool(model)
            if not words or words[-1] != word:
                words.append(word)
        return " then ".join(words)

    def describe(self) -> str:
        """``ab12… then cd34… from step 8192``, each marked ``(dirty)`` where it was."""
        words, last = [], None
        for start in self.starts:
            if start["fingerprint"] == last:
                continue
            word = start["fingerprint"] + " (dirty)" * bool(start["dirty"])
            words.append(word if last is None else f"{word} from step {start['step']}")
            last = start["fingerprint"]
        return " then ".join(words)


def kept_starts(starts: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The starts whose training the run kept: a start that a later one replaced, by
    resuming from a step at or before its own, trained nothing that was kept (as the
    run's ``commits.txt`` is read)."""
    kept, replaced_from = [], math.inf
    for start in reversed(starts):
        if start["step"] < replaced_from:
            kept.append(start)
            replaced_from = start["step"]
    return kept[::-1]


def fingerprint_path(source: Path) -> Path:
    """Where the fingerprint of a run read from ``source`` is: a run directory's
    ``fingerprint.json`` (for its directory or its ``evaluations.csv``), or the file
    beside a committed per-run CSV."""
    if source.is_dir():
        return source / FINGERPRINT_FILE
    if source.name == EVALUATIONS_CSV:
        return source.parent / FINGERPRINT_FILE
    return source.with_name(source.stem + FINGERPRINT_SUFFIX)


def read_fingerprints(path: Path) -> RunFingerprints | None:
    """The run fingerprints in ``path``; None when there is no file (a run from before
    runs recorded one). ``ValueError`` when it is not one of ours."""
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
        starts = kept_starts(list(data["starts"]))
        parts = dict(data["fingerprints"])
        missing = [start["fingerprint"] for start in starts if start["fingerprint"] not in parts]
    except (ValueError, KeyError, TypeError) as error:
        raise ValueError(f"{path} is not a readable run fingerprint ({error!r})") from error
    if missing or not starts:
        raise ValueError(f"{path} is not a readable run fingerprint (no parts of {missing})")
    return RunFingerprints(starts, parts)


def record_run_fingerprint(
    run_dir: Path, config: ExperimentConfig, first_layer_dtype: str, step: int
) -> dict[str, Any]:
    """Add this start's fingerprint to the run's ``fingerprint.json`` (written
    atomically) and return the start's entry; call it when training is about to start,
    with every module the run uses loaded. A resume with another fingerprint than the
    run's last says which parts differ."""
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
    data["starts"].append(start)
    data["fingerprints"][fingerprint] = parts
    _write(path, data)
    return start


def _write(path: Path, data: Mapping[str, Any]) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")


def fingerprints_text(recorded: RunFingerprints) -> str:
    """``recorded`` (its kept starts and their parts) as a fingerprint file's text."""
    parts = {fingerprint: recorded.parts[fingerprint] for fingerprint in recorded.hashes}
    return (
        json.dumps({"starts": recorded.starts, "fingerprints": parts}, indent=1, sort_keys=True)
        + "\n"
    )


def write_fingerprints(recorded: RunFingerprints, path: Path) -> None:
    """``recorded`` as a fingerprint file at ``path``: beside a committed per-run CSV, so
    the results keep what their runs ran."""
    with atomic_path(path) as tmp:
        tmp.write_text(fingerprints_text(recorded))


def describe_variant(recorded: list[RunFingerprints | None]) -> tuple[str, str]:
    """Whether a variant's runs are one code: ("one", its fingerprint), ("mixed", the
    fingerprints) where two or more are recorded, else ("unknown", how many runs record
    none), never "one" unless every run records that same fingerprint. Marked
    ``(dirty)`` where a run's start was."""
    hashes = list(dict.fromkeys(h for run in recorded if run is not None for h in run.hashes))
    missing = sum(run is None for run in recorded)
    dirty = " (dirty)" * any(run is not None and run.dirty for run in recorded)
    of = f"{missing} of {len(recorded)} runs record none"
    if len(hashes) > 1:
        return "mixed", f"MIXED: {', '.join(hashes)}{dirty}" + f"; {of}" * bool(missing)
    if missing == len(recorded):
        return "unknown", f"unknown: {of}"
    if missing:
        return "unknown", f"unknown: {of}, the others {hashes[0]}{dirty}"
    return "one", hashes[0] + dirty


def describe_cpu_kinds(recorded: list[RunFingerprints | None]) -> tuple[str, str]:
    """Whether a variant's runs ran on one CPU kind: ("one", the kind), ("mixed", each
    kind with the number of runs that trained on it) where two or more are recorded,
    else ("unknown", how many runs record none: no fingerprint, or one from before
    kinds were recorded). As :func:`describe_variant`, never "one" unless every run
    records that same kind."""
    counts: dict[str, int] = {}
    missing = 0
    for run in recorded:
        kinds = run.cpu_kinds if run is not None else [None]
        missing += None in kinds
        for kind in kinds:
            if kind is not None:
                counts[kind] = counts.get(kind, 0) + 1
    of = f"{missing} of {len(recorded)} runs record none"
    if len(counts) > 1:
        listed = ", ".join(f"{kind} ({count} runs)" for kind, count in counts.items())
        return "mixed", f"MIXED: {listed}" + f"; {of}" * bool(missing)
    # Fingerprints from before kinds were kept still say whether the CPU had bfloat16
    # units: runs that differ in that ran on two kinds, whatever else is unknown.
    units = _bfloat16_units(recorded)
    if len(units) > 1:
        listed = ", ".join(f"{word} ({count} runs)" for word, count in units.items())
        return "mixed", f"MIXED: {listed}; the kinds themselves not recorded"
    if missing == len(recorded) or not counts:
        return "unknown", f"unknown: {of}"
    (kind,) = counts
    if missing:
        return "unknown", f"unknown: {of}, the others {kind}"
    return "one", kind


def _bfloat16_units(recorded: list[RunFingerprints | None]) -> dict[str, int]:
    """How many runs trained on a CPU with bfloat16 units and how many without, by
    ``precision.cpu_bfloat16_native`` (which every fingerprint records); a run whose
    starts differ in it counts under each."""
    counts: dict[str, int] = {}
    for run in recorded:
        if run is None:
            continue
        precisions = [run.parts[h].get("precision") or {} for h in run.hashes]
        native = {precision.get("cpu_bfloat16_native") for precision in precisions}
        for value in native - {None}:
            word = "bfloat16 units" if value else "no bfloat16 units"
            counts[word] = counts.get(word, 0) + 1
    return counts
