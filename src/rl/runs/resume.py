"""A run resumed from its latest checkpoint: the model in the checkpoint's state
(:func:`resume_model`), then the envs, next observation and random generators as they
were (:func:`load_run_state`, :func:`resume_run_state`), so that the run goes on as if it
had never stopped (:mod:`src.rl.runs.resume_state`). Each refuses, with a ``ValueError``
naming the file, a checkpoint that is damaged or of another config."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from src.rl.config import ExperimentConfig
from src.rl.factories import build_model
from src.rl.runs.checkpoints import (
    LATEST_CHECKPOINT,
    UNREADABLE_FILE_ERRORS,
    damaged_checkpoint_error,
    load_model_checkpoint,
    restore_episode_window,
)
from src.rl.runs.replay_buffer import ReplayBufferMismatch, load_replay_buffer
from src.rl.runs.resume_state import restore_run_state
from src.utils.state_file import load_state


def resume_model(
    config: ExperimentConfig, venv: VecEnv, checkpoint: Mapping[str, Any]
) -> BaseAlgorithm:
    """The run's model, built from ``config``, in the state of ``checkpoint``
    (``load_latest_checkpoint``'s entry; :func:`load_model_checkpoint`: nothing is
    unpickled), with the window of last episodes that its rollout statistics average,
    an off-policy model with its replay buffer. The algorithm's
    hyperparameters must be the checkpoint's: a run trained half with one setting and
    half with another is no run of either. The envs, the next observation and the random
    generators are put back last, by :func:`resume_run_state` just before ``learn``.

    A checkpoint of a version that kept less (no run state; SAC without its replay
    buffer) is refused: resumed from it, the run would go on as some other run, and its
    curve would not be the curve of one run."""
    path = checkpoint["model"]
    missing = [
        what
        for key, what in (
            ("run_state", "the envs' and random generators' state"),
            ("replay_buffer", "the replay buffer"),
        )
        if key not in checkpoint and (key != "replay_buffer" or config.algo == "sac")
    ]
    if missing:
        raise ValueError(
            f"{path.parent / LATEST_CHECKPOINT} is from an older version that did not save "
            f"{' or '.join(missing)}, so the run cannot go on exactly as it would have: it "
            "cannot be resumed; start a new run (another --output_dir)"
        )
    model = build_model(config, venv)
    saved = load_model_checkpoint(model, path)
    changed = [
        f"{config.algo}.{key} {saved[key]!r} in the checkpoint, {value!r} in the config"
        for key, value in dataclasses.asdict(config.algo_config).items()
        if key in saved and saved[key] != value
    ]
    # Absent from checkpoints of versions without the setting: they ran float32.
    saved_dtype = saved.get("first_layer_dtype", "float32")
    if saved_dtype != model.first_layer_dtype:
        auto = f" ('auto' on this {model.device.type})" * (
            config.policy.first_layer_dtype == "auto"
        )
        changed.append(
            f"policy.first_layer_dtype {saved_dtype!r} in the checkpoint, "
            f"{model.first_layer_dtype!r} in the config{auto}"
        )
    if changed:
        raise ValueError(
            f"{path} was trained with other hyperparameters ({'; '.join(changed)}); resume "
            "with the run's own settings, or start a new run with another --output_dir"
        )
    if "episodes" in checkpoint:  # absent from checkpoints of older versions
        restore_episode_window(model, checkpoint["episodes"], path.parent / LATEST_CHECKPOINT)
    if config.algo == "sac":
        try:
            load_replay_buffer(model.replay_buffer, checkpoint["replay_buffer"])
        except ReplayBufferMismatch:
            raise  # read, but of another config: not damage
        except UNREADABLE_FILE_ERRORS as error:
            raise damaged_checkpoint_error(checkpoint["replay_buffer"], error) from error
    return model


def load_run_state(checkpoint: Mapping[str, Any]) -> dict[str, Any]:
    """The checkpoint's run state, read from its file; ``ValueError`` for a damaged one."""
    path = checkpoint["run_state"]
    try:
        return load_state(path)
    except UNREADABLE_FILE_ERRORS as error:
        raise damaged_checkpoint_error(path, error) from error


def resume_run_state(
    model: BaseAlgorithm, checkpoint: Mapping[str, Any], state: dict[str, Any]
) -> None:
    """:func:`restore_run_state` of ``state``, the checkpoint's run state
    (:func:`load_run_state`); ``ValueError`` for a damaged one or one of another config.
    Putting a state back twice puts it back once: the first time checks it."""
    try:
        restore_run_state(model, state)
    except (KeyError, TypeError) as error:
        path = checkpoint["run_state"]
        raise damaged_checkpoint_error(path, f"{type(error).__name__}: {error}") from error
