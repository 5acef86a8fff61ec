"""A run's fingerprint file read back, torch-free: its kept starts and their parts
(:class:`RunFingerprints`), the short hash of a part (:func:`digest`), what differs
between two fingerprints (:func:`differing_parts`), the copy beside a committed per-run
CSV, and how a variant's runs are described (one code, one CPU kind, or mixed).

What each part holds, and recording it when a run starts, is
:mod:`src.rl.records.fingerprint`, which needs the config and the precision (so torch);
what only reads runs (compare, its curves and tables) imports this module alone.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from src.rl.evaluations import EVALUATIONS_CSV
from src.utils.cpu import describe_kind
from src.utils.io import atomic_path

FINGERPRINT_FILE = "fingerprint.json"
# Beside a committed per-run CSV seed<k>.csv: seed<k>.fingerprint.json.
FINGERPRINT_SUFFIX = ".fingerprint.json"
PARTS = ("config", "model", "source", "versions", "precision")
HASH_DIGITS = 12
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


def digest(value: Any) -> str:
    """The short hash of a JSON value, keys sorted."""
    text = json.dumps(value, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:HASH_DIGITS]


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
    # What rl writes (record_run_fingerprint): lost or edited, the run's code is unknown.
    fix = (
        "it is not the file rl wrote; put the run's own back, or move it aside (the run's "
        "code then reads as unknown)"
    )
    try:
        data = json.loads(path.read_text())
        if not isinstance(data, dict):
            raise TypeError(f"a JSON {type(data).__name__}, not a mapping")
        starts = kept_starts(list(data["starts"]))
        parts = dict(data["fingerprints"])
        missing = [start["fingerprint"] for start in starts if start["fingerprint"] not in parts]
    except KeyError as error:
        raise ValueError(f"{path} is not a readable run fingerprint (no {error}): {fix}") from None
    except (ValueError, TypeError) as error:
        raise ValueError(f"{path} is not a readable run fingerprint ({error}): {fix}") from error
    if not starts:
        raise ValueError(f"{path} is not a readable run fingerprint (no starts): {fix}")
    if missing:
        raise ValueError(
            f"{path} is not a readable run fingerprint (no parts of {', '.join(missing)}): {fix}"
        )
    return RunFingerprints(starts, parts)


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
