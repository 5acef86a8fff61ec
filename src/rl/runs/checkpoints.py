"""A run's checkpoints (``checkpoints/``: model, VecNormalize statistics, replay buffer,
the run's state for an exact resume (:mod:`src.rl.runs.resume_state`), episode window, and
``latest.json``/``previous.json`` pointing at them) and a shipped policy's zip: written
atomically, read without unpickling anything."""

from __future__ import annotations

import json
import pickle
import zipfile
import zlib
from collections import deque
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.save_util import (
    load_from_zip_file,
    recursive_setattr,
    save_to_zip_file,
)
from stable_baselines3.common.vec_env import VecNormalize

from src.rl.runs.replay_buffer import save_replay_buffer
from src.rl.runs.resume_state import run_state
from src.utils.io import atomic_path
from src.utils.state_file import save_state

CHECKPOINT_DIR = "checkpoints"
LATEST_CHECKPOINT = "latest.json"
# The checkpoint before the latest one, kept as the way back when the latest is damaged.
PREVIOUS_CHECKPOINT = "previous.json"
# What reading a damaged (truncated, overwritten) checkpoint file raises: the zip and npz
# readers, zlib, torch's weights-only unpickler, JSON.
UNREADABLE_FILE_ERRORS = (
    OSError,
    EOFError,
    ValueError,
    KeyError,
    RuntimeError,
    zipfile.BadZipFile,
    zlib.error,
    pickle.UnpicklingError,
)
# The step counters of an SB3 model that a resumed run continues from.
STEP_COUNTERS = ("num_timesteps", "_n_updates", "_episode_num")


def _running_stats(vec_normalize: VecNormalize) -> dict[str, RunningMeanStd]:
    """VecNormalize's running statistics by name: ``ret``, ``obs`` or ``obs.<key>``."""
    stats = {"ret": vec_normalize.ret_rms}
    if vec_normalize.norm_obs:
        obs_rms = vec_normalize.obs_rms
        if isinstance(obs_rms, dict):
            stats.update({f"obs.{key}": rms for key, rms in obs_rms.items()})
        else:
            stats["obs"] = obs_rms
    return stats


def save_normalization(vec_normalize: VecNormalize, path: Path) -> None:
    """VecNormalize's statistics as plain arrays in an ``.npz`` (atomically). Not
    ``VecNormalize.save``: that pickles, and resuming must never unpickle a file."""
    arrays = {}
    for name, rms in _running_stats(vec_normalize).items():
        arrays.update(
            {f"{name}.mean": rms.mean, f"{name}.var": rms.var, f"{name}.count": rms.count}
        )
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)


def load_normalization(vec_normalize: VecNormalize, path: Path) -> None:
    """Restore :func:`save_normalization`'s statistics into a VecNormalize built from the
    run's config; a file of another layout or a damaged one is a ``ValueError``."""
    try:
        with np.load(path, allow_pickle=False) as arrays:
            saved = {name: arrays[name] for name in arrays.files}
    except UNREADABLE_FILE_ERRORS as error:
        raise damaged_checkpoint_error(Path(path), error) from error
    for name, rms in _running_stats(vec_normalize).items():
        fields = {field: f"{name}.{field}" for field in ("mean", "var", "count")}
        if not set(fields.values()) <= set(saved) or saved[fields["mean"]].shape != rms.mean.shape:
            raise ValueError(
                f"{path} does not hold statistics for {name} of shape {rms.mean.shape} "
                f"(it has {sorted(saved)}); was it saved with another config?"
            )
        rms.mean = saved[fields["mean"]].copy()
        rms.var = saved[fields["var"]].copy()
        rms.count = float(saved[fields["count"]])


def damaged_checkpoint_error(path: Path, error: BaseException | str) -> ValueError:
    """The error for a checkpoint file that cannot be read, with the way back to the
    previous checkpoint when one is kept beside it."""
    previous_pointer = path.parent / PREVIOUS_CHECKPOINT
    try:
        previous = json.loads(previous_pointer.read_text())
    except UNREADABLE_FILE_ERRORS:  # none kept, or its pointer is damaged too
        previous = None
    if isinstance(previous, dict) and path.name not in previous.values():
        fix = (
            f"to use the previous checkpoint (step {previous.get('step')}), copy "
            f"{previous_pointer} over {path.parent / LATEST_CHECKPOINT} and run the command "
            "again (rl: with --resume true)"
        )
    elif path.parent.name == CHECKPOINT_DIR:
        fix = "no earlier checkpoint is kept (rl: start a new run, another --output_dir)"
    else:  # an exported policy, not a run's checkpoint
        fix = (
            "restore it, or export the policy again from its run (python -m src.cli export_policy)"
        )
    if "allow_pickle" in str(error):  # numpy's advice would be to unpickle it: never here
        error = "it holds pickled objects, which are never loaded"
    return ValueError(f"{path} is damaged and cannot be read ({error}); {fix}")


# The files of a checkpoint besides its model, by their key in latest.json.
CHECKPOINT_EXTRAS = ("normalization", "replay_buffer", "run_state")


def _files(entry: Mapping[str, Any]) -> set[str]:
    return {entry["model"], *(entry[key] for key in CHECKPOINT_EXTRAS if key in entry)}


def _is_number(value: Any) -> bool:
    """An int or float (NumPy's too), not a bool: what an episode's Monitor info holds."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def episode_window(model: BaseAlgorithm) -> dict[str, list] | None:
    """SB3's window of the last episodes (``ep_info_buffer``: each one's Monitor return,
    length and time; ``ep_success_buffer``), what ``rollout/ep_rew_mean``, ``ep_len_mean``
    and ``success_rate`` average, as plain JSON; None before the first ``learn``. SB3 saves
    them in its zip only cloudpickled, which :func:`load_model_checkpoint` never reads."""
    if model.ep_info_buffer is None or model.ep_success_buffer is None:
        return None
    infos = [
        {str(key): value.item() if isinstance(value, np.generic) else value
         for key, value in info.items() if _is_number(value)}
        for info in model.ep_info_buffer
    ]  # fmt: skip
    return {"infos": infos, "successes": [bool(success) for success in model.ep_success_buffer]}


def restore_episode_window(model: BaseAlgorithm, window: Any, pointer: Path) -> None:
    """Put :func:`episode_window`'s lists back, so a resumed run's rollout statistics
    average over the same last episodes as an uninterrupted run's, not over the few since
    the resume; ``learn(reset_num_timesteps=False)`` keeps them. ``pointer``: the file
    they came from, named when they are damaged."""
    valid = (
        isinstance(window, dict)
        and isinstance(window.get("infos"), list)
        and isinstance(window.get("successes"), list)
        and all(
            isinstance(info, dict) and all(_is_number(value) for value in info.values())
            for info in window["infos"]
        )
        and all(isinstance(success, bool) for success in window["successes"])
    )
    if not valid:
        raise damaged_checkpoint_error(pointer, "its episode window is not lists of numbers")
    size = model._stats_window_size  # SB3's stats_window_size, not exposed otherwise
    model.ep_info_buffer = deque(window["infos"], maxlen=size)
    model.ep_success_buffer = deque(window["successes"], maxlen=size)


def save_checkpoint(model: BaseAlgorithm, run_dir: Path, elapsed_s: float) -> Path:
    """Model, VecNormalize statistics, an off-policy model's replay buffer
    (:mod:`src.rl.runs.replay_buffer`) and the run's state (:func:`run_state`: envs, random
    generators, next observation) at the current step, then ``latest.json``
    pointing at them and holding :func:`episode_window`: every file is written atomically
    and the pointer last, so a run killed at any moment leaves a complete previous
    checkpoint to resume from. The checkpoint before it stays too, ``previous.json``
    pointing at it: the way back when a file of the latest is damaged later (a full disk,
    a broken copy)."""
    directory = Path(run_dir) / CHECKPOINT_DIR
    step = model.num_timesteps
    model_path = directory / f"model_{step:09d}.zip"
    with atomic_path(model_path, suffix=".zip") as tmp:
        model.save(tmp)
    entry: dict[str, Any] = {"step": step, "elapsed_s": elapsed_s, "model": model_path.name}
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        stats_path = directory / f"normalization_{step:09d}.npz"
        save_normalization(vec_normalize, stats_path)
        entry["normalization"] = stats_path.name
    if isinstance(model, OffPolicyAlgorithm) and model.replay_buffer is not None:
        buffer_path = directory / f"replay_buffer_{step:09d}.npz"
        save_replay_buffer(model.replay_buffer, buffer_path)
        entry["replay_buffer"] = buffer_path.name
    state_path = directory / f"run_state_{step:09d}.npz"
    save_state(run_state(model), state_path)
    entry["run_state"] = state_path.name
    window = episode_window(model)
    if window is not None:
        entry["episodes"] = window
    latest, previous = directory / LATEST_CHECKPOINT, directory / PREVIOUS_CHECKPOINT
    if latest.is_file():
        last = json.loads(latest.read_text())
        if last["step"] != step:  # the end of training saves the last due step again
            with atomic_path(previous) as tmp:
                tmp.write_text(json.dumps(last, indent=2) + "\n")
    with atomic_path(latest) as tmp:
        tmp.write_text(json.dumps(entry, indent=2) + "\n")
    keep = {LATEST_CHECKPOINT, PREVIOUS_CHECKPOINT} | _files(entry)
    if previous.is_file():
        keep |= _files(json.loads(previous.read_text()))
    for old in directory.iterdir():
        if old.name not in keep and not old.name.startswith("."):
            old.unlink()
    return directory / LATEST_CHECKPOINT


def load_latest_checkpoint(run_dir: Path) -> dict[str, Any] | None:
    """``latest.json`` of a run with its file names made absolute, or None."""
    directory = Path(run_dir) / CHECKPOINT_DIR
    pointer = directory / LATEST_CHECKPOINT
    if not pointer.is_file():
        return None
    try:
        entry = json.loads(pointer.read_text())
    except UNREADABLE_FILE_ERRORS as error:
        raise damaged_checkpoint_error(pointer, error) from error
    if "vecnormalize" in entry:
        raise ValueError(
            f"{pointer} is from an older version that pickled VecNormalize over every flat "
            "feature, frame pixels included; it cannot be resumed: start a new run"
        )
    entry["model"] = directory / entry["model"]
    for key in CHECKPOINT_EXTRAS:
        if key in entry:
            entry[key] = directory / entry[key]
    return entry


def load_model_checkpoint(
    model: BaseAlgorithm, path: Path, policy_only: bool = False
) -> dict[str, Any]:
    """Restore into ``model``, built afresh from the run's config, what :func:`save_checkpoint`
    saved: the state dicts of its networks and optimizers, its other torch variables
    (SAC's entropy coefficient) and its step counters. Returns the zip's plain (JSON)
    class attributes, hyperparameters among them. ``policy_only`` restores the policy's
    networks and the counters alone, all that acting needs: it also reads what
    :func:`save_policy` wrote.

    Not ``model.load``: SB3 cloudpickles the code-like entries of its zip (schedules,
    spaces, classes) and unpickles them on load, so a crafted file in a run directory would
    run code. Here those come from the config; the zip's ``data`` is read as JSON only, and
    its tensors by torch with ``weights_only``."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            saved = json.loads(archive.read("data"))
        _, params, variables = load_from_zip_file(path, load_data=False, device=model.device)
    except UNREADABLE_FILE_ERRORS as error:
        raise damaged_checkpoint_error(path, error) from error
    counters = {key: saved.get(key) for key in STEP_COUNTERS}
    if not all(isinstance(value, int) for value in counters.values()):
        raise damaged_checkpoint_error(path, f"step counters {counters}")
    try:
        if policy_only:
            if "policy" not in params:
                raise ValueError(f"it holds no policy weights (policy.pth), only {sorted(params)}")
            # Not set_parameters(exact_match=False): that loads modules non-strictly,
            # and a policy missing some of its weights must not act half-initialised.
            model.policy.load_state_dict(params["policy"])
            variables = None
        else:
            model.set_parameters(params, exact_match=True, device=model.device)
    except (RuntimeError, ValueError) as error:
        raise ValueError(
            f"{path} does not fit the model its run's config builds ({error}); was it saved "
            "with another config?"
        ) from error
    for name, value in (variables or {}).items():
        if value is not None:  # SAC with a fixed entropy coefficient saves None
            recursive_setattr(model, f"{name}.data", value.data)
    for key, value in counters.items():
        setattr(model, key, value)
    return {
        key: value
        for key, value in saved.items()
        if not (isinstance(value, dict) and ":serialized:" in value)
    }


def save_policy(model: BaseAlgorithm, path: Path, source: Mapping[str, Any]) -> Path:
    """The policy's weights and step counters alone, as an SB3-layout zip (``data`` and
    ``policy.pth``) that :func:`load_model_checkpoint` reads with ``policy_only``: what
    a trained agent needs to act, without the optimizer state that makes a checkpoint
    three times as big (PPO's two Adam moments per weight) or the code-like entries SB3
    would pickle. ``source`` (plain
    JSON: where the weights come from) is kept in ``data``. Written atomically."""
    data: dict[str, Any] = {key: getattr(model, key) for key in STEP_COUNTERS}
    data["source"] = dict(source)
    json.dumps(data)  # plain JSON only: anything else SB3 would cloudpickle
    with atomic_path(Path(path), suffix=".zip") as tmp:
        save_to_zip_file(tmp, data=data, params={"policy": model.policy.state_dict()})
    return Path(path)
