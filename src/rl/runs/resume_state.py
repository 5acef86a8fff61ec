"""What a checkpoint holds beyond the weights, so that a resumed run is *the same run*:
bit for bit the evaluations, rollout statistics and weights of the run had it never
stopped (on the same machine and library versions).

Saved at a rollout boundary after its update (:class:`src.rl.callbacks.CheckpointCallback`),
as one state file (:mod:`src.utils.state_file`, no pickle):

- every training env's state (:mod:`src.envs.env_state`: physics, episode progress,
  generators, frame and dream), read in its worker;
- the VecEnv wrappers' own: VecNormalize's running discounted returns (the statistics
  themselves are the checkpoint's ``normalization`` file), BatchedImagination's generator;
- the model's next observation ``_last_obs`` (and SAC's unnormalised
  ``_last_original_obs``) and ``_last_episode_starts``, which ``learn`` would otherwise
  replace by a reset;
- the random generators SB3 draws from: torch's (actions), NumPy's (PPO's minibatches,
  the replay buffer's samples), Python's, and the action space's (SAC's first random
  actions);
- the logger's values recorded but not written yet (the last update's ``train/*``).

The evaluation env needs nothing: every evaluation reseeds it, and runs with torch's
generator forked (:mod:`src.rl.callbacks`), so it draws nothing from training's.
"""

from __future__ import annotations

import random
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    SubprocVecEnv,
    VecEnv,
    VecEnvWrapper,
    VecNormalize,
    VecTransposeImage,
)

from src.envs.env_state import check_saved_layers, layer_stack
from src.envs.kitchen_state import generator_state, restored_generator
from src.envs.wrappers import BatchedImagination, VecFlattenGoalObservation

STATELESS_VEC_WRAPPERS = (VecFlattenGoalObservation, VecTransposeImage)
RESUME_STATE_VERSION = 1


def _python_random_state() -> list:
    version, internal, gauss = random.getstate()
    return [version, list(internal), gauss]


def _numpy_global_state() -> dict[str, Any]:
    name, keys, position, has_gauss, cached = np.random.get_state()
    return {
        "name": name,
        "keys": keys,
        "pos": position,
        "has_gauss": has_gauss,
        "cached_gaussian": cached,
    }


def random_state(model: BaseAlgorithm) -> dict[str, Any]:
    return {
        "torch": torch.get_rng_state().numpy(),
        "numpy": _numpy_global_state(),
        "python": _python_random_state(),
        "action_space": generator_state(model.action_space._np_random),
    }


def restore_random_state(model: BaseAlgorithm, state: dict[str, Any]) -> None:
    torch.set_rng_state(torch.from_numpy(np.array(state["torch"], dtype=np.uint8)))
    saved = state["numpy"]
    np.random.set_state(
        (
            saved["name"],
            np.asarray(saved["keys"], dtype=np.uint32),
            saved["pos"],
            saved["has_gauss"],
            saved["cached_gaussian"],
        )
    )
    version, internal, gauss = state["python"]
    random.setstate((version, tuple(internal), gauss))
    model.action_space._np_random = restored_generator(state["action_space"])


def _vec_layers(venv: VecEnv) -> list[VecEnv]:
    return layer_stack(venv, VecEnvWrapper, "venv")


def vec_env_state(venv: VecEnv) -> list[dict[str, Any]]:
    """Each VecEnv layer's state, outermost first; the innermost holds its envs' states."""
    states = []
    for layer in _vec_layers(venv):
        if isinstance(layer, VecNormalize):
            state: dict[str, Any] = {"returns": layer.returns.copy()}
        elif isinstance(layer, BatchedImagination):
            state = {
                "generator": layer.generator.get_state().numpy(),
                "charged": layer.charged.copy(),
            }
        elif isinstance(layer, DummyVecEnv | SubprocVecEnv):
            state = {"envs": layer.env_method("get_resume_state")}
        elif isinstance(layer, STATELESS_VEC_WRAPPERS):
            state = {}
        else:
            raise TypeError(
                f"cannot read the state of {type(layer).__name__}: add what it carries "
                "between steps to src/rl/runs/resume_state.py"
            )
        states.append({"type": type(layer).__name__, "state": state})
    return states


def restore_vec_env_state(venv: VecEnv, states: list[dict[str, Any]]) -> None:
    layers = _vec_layers(venv)
    check_saved_layers(states, layers, "VecEnv layers")
    for layer, entry in zip(layers, states, strict=True):
        state = entry["state"]
        if isinstance(layer, VecNormalize):
            layer.returns = np.asarray(state["returns"], dtype=np.float64).copy()
        elif isinstance(layer, BatchedImagination):
            generator = torch.from_numpy(np.array(state["generator"], dtype=np.uint8))
            layer.generator.set_state(generator)
            # Checkpoints from before the episode returns carried the charges have none:
            # the episodes under way then count none, as the run did before its stop.
            charged = np.array(state.get("charged", np.zeros(layer.num_envs)), np.float64)
            if charged.shape != (layer.num_envs,):
                raise ValueError(
                    f"the saved state holds refresh charges of {charged.size} envs, this run "
                    f"has {layer.num_envs}: saved with another env.n_envs"
                )
            layer.charged = charged
        elif isinstance(layer, DummyVecEnv | SubprocVecEnv):
            if len(state["envs"]) != layer.num_envs:
                raise ValueError(
                    f"the saved state holds {len(state['envs'])} envs, this run has "
                    f"{layer.num_envs}: saved with another env.n_envs"
                )
            for index, env_state in enumerate(state["envs"]):
                layer.env_method("set_resume_state", env_state, indices=[index])


def _copy(observation: Any) -> Any:
    if isinstance(observation, dict):
        return {key: np.array(value) for key, value in observation.items()}
    return None if observation is None else np.array(observation)


def _pending_log_values(model: BaseAlgorithm) -> dict[str, Any]:
    """The logger's recorded, not yet written, numbers (text and images are left out:
    they are recorded and written in one go)."""
    logger = model.logger
    numbers = {
        key: float(value)
        for key, value in logger.name_to_value.items()
        if isinstance(value, int | float | np.number) and not isinstance(value, bool)
    }
    return {
        "values": numbers,
        "counts": {key: int(logger.name_to_count[key]) for key in numbers},
        "excluded": {key: list(logger.name_to_excluded.get(key, ())) for key in numbers},
    }


def run_state(model: BaseAlgorithm) -> dict[str, Any]:
    """Everything :func:`restore_run_state` puts back, read from a model between rollouts."""
    state = {
        "version": RESUME_STATE_VERSION,
        "vec_env": vec_env_state(model.get_env()),
        "last_obs": _copy(model._last_obs),
        "last_episode_starts": _copy(model._last_episode_starts),
        "random": random_state(model),
        "logger": _pending_log_values(model),
    }
    if getattr(model, "_last_original_obs", None) is not None:
        state["last_original_obs"] = _copy(model._last_original_obs)
    return state


def restore_run_state(model: BaseAlgorithm, state: dict[str, Any]) -> None:
    """Put :func:`run_state` back into a model built from the run's config and loaded from
    the same checkpoint, with its logger set: call it last before ``learn``, since the
    random generators must not be drawn from in between."""
    if state.get("version") != RESUME_STATE_VERSION:
        raise ValueError(f"resume state version {state.get('version')!r}, expected 1")
    restore_vec_env_state(model.get_env(), state["vec_env"])
    model._last_obs = _copy(state["last_obs"])
    model._last_episode_starts = np.asarray(state["last_episode_starts"], dtype=bool).copy()
    if "last_original_obs" in state:
        model._last_original_obs = _copy(state["last_original_obs"])
    logger = model.logger
    pending = state["logger"]
    for key, value in pending["values"].items():
        logger.name_to_value[key] = value
        logger.name_to_count[key] = pending["counts"][key]
        logger.name_to_excluded[key] = tuple(pending["excluded"][key])
    restore_random_state(model, state["random"])
