"""SAC's replay buffer in a checkpoint, as plain arrays in an ``.npz``.

A SAC run resumed with an empty buffer is another run: its networks, trained on 100k
steps, go on from ``learning_starts`` fresh ones. A Figure-4 SAC trial takes hours here
and so spans sessions; without this, each session would restart its buffer. Not SB3's
``save_replay_buffer``: that pickles the buffer object, and resuming must never unpickle
a file. Only the filled rows are written (the buffer is allocated at ``buffer_size``,
mostly untouched), so the file grows with the run: 2.6 GB at 150k steps of
``sac_her_dreamer`` (64 px frames), 149 MB of ``sac_state`` (arithmetic in the configs).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.buffers import ReplayBuffer

from src.utils.io import atomic_path

# The per-row arrays of SB3's ReplayBuffer / DictReplayBuffer (``next_observations`` is
# None with ``optimize_memory_usage``), then HerReplayBuffer's episode bookkeeping.
ROW_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
HER_ROW_ARRAYS = ("ep_start", "ep_length")


class ReplayBufferMismatch(ValueError):
    """A replay-buffer file that reads well but does not fit the config's buffer."""


def _arrays(buffer: ReplayBuffer) -> dict[str, np.ndarray]:
    """The buffer's per-row arrays by name, a Dict observation's as ``<name>.<key>``."""
    names = ROW_ARRAYS + (HER_ROW_ARRAYS if isinstance(buffer, HerReplayBuffer) else ())
    arrays = {}
    for name in names:
        value = getattr(buffer, name)
        if isinstance(value, dict):
            arrays.update({f"{name}.{key}": array for key, array in value.items()})
        elif value is not None:
            arrays[name] = value
    return arrays


def _json_default(value):
    # Infos hold numpy scalars and arrays (SB3's terminal_observation among them).
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} in an info dict cannot be checkpointed")


def save_replay_buffer(buffer: ReplayBuffer, path: Path) -> None:
    """The filled rows of ``buffer`` and where it writes next, atomically. A
    HerReplayBuffer also keeps its episodes' starts and lengths, and, with
    ``copy_info_dict``, its infos (as JSON: relabelled rewards read their sparse term)."""
    rows = buffer.buffer_size if buffer.full else buffer.pos
    arrays = {name: array[:rows] for name, array in _arrays(buffer).items()}
    arrays["pos"] = np.asarray(buffer.pos)
    arrays["full"] = np.asarray(buffer.full)
    if isinstance(buffer, HerReplayBuffer):
        arrays["current_ep_start"] = buffer._current_ep_start
        if buffer.copy_info_dict:
            infos = json.dumps(buffer.infos[:rows].tolist(), default=_json_default)
            arrays["infos_json"] = np.frombuffer(infos.encode(), dtype=np.uint8)
    with atomic_path(Path(path), suffix=".npz") as tmp:
        np.savez(tmp, **arrays)


def load_replay_buffer(buffer: ReplayBuffer, path: Path) -> None:
    """Restore :func:`save_replay_buffer`'s rows into ``buffer``, built afresh from the
    run's config. A file that does not fit it (another observation, a smaller
    ``buffer_size``) is a :class:`ReplayBufferMismatch` naming what differs; reading
    errors propagate, for the caller to report as a damaged checkpoint.

    A HerReplayBuffer's episode in progress stays open, as the env's episode does (the
    run's state file restores it, :mod:`src.rl.runs.resume_state`): the resumed run goes on
    filling it, and HER samples it once it ends, as the uninterrupted run would.
    (SB3's own loader closes it as a truncation, for a run whose env starts afresh.)"""
    with np.load(path, allow_pickle=False) as saved:
        files = set(saved.files)
        expected = _arrays(buffer)
        missing = sorted(set(expected) - files)
        if missing:
            raise ReplayBufferMismatch(
                f"{path} holds no {', '.join(missing)} (it has {sorted(files)}); was it "
                "saved with another config?"
            )
        rows = int(saved["actions"].shape[0])
        if rows > buffer.buffer_size:
            raise ReplayBufferMismatch(
                f"{path} holds {rows} transitions, more than this config's "
                f"sac.buffer_size {buffer.buffer_size}; resume with the run's own settings"
            )
        # Each array is read once (a 150k-step sac_her_dreamer buffer is GBs) and
        # copied as it is checked: a misfit leaves a half-filled buffer, but the
        # model built for this resume is then discarded with the error.
        for name, array in expected.items():
            stored = saved[name]
            if stored.shape != (rows, *array.shape[1:]) or stored.dtype != array.dtype:
                raise ReplayBufferMismatch(
                    f"{path}: {name} is {stored.dtype} {stored.shape[1:]} per transition, "
                    f"the config's buffer {array.dtype} {array.shape[1:]}; was it saved "
                    "with another config?"
                )
            array[:rows] = stored
            del stored
        buffer.pos = int(saved["pos"])
        buffer.full = bool(saved["full"])
        if isinstance(buffer, HerReplayBuffer):
            buffer._current_ep_start[:] = saved["current_ep_start"]
            if buffer.copy_info_dict:
                if "infos_json" not in files:
                    raise ReplayBufferMismatch(
                        f"{path} holds no infos, but this config's buffer keeps them "
                        "(copy_info_dict, for a pixel+sparse reward); was it saved with "
                        "another reward_type?"
                    )
                infos = json.loads(saved["infos_json"].tobytes())
                for row, row_infos in enumerate(infos):
                    buffer.infos[row] = row_infos
