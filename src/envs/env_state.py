"""The exact state of a project env in the middle of an episode, read out and put back,
so that a training run resumed from a checkpoint steps its envs exactly as the run that
was stopped would have: same physics, same noise, same dreams, same episode ends.

An env is a stack of wrappers over a base env. Every layer that carries something from
one step to the next is listed here with what it carries:

- SB3's ``Monitor``: the episode's rewards so far (its return and length when it ends);
- Gymnasium's ``TimeLimit`` (steps taken) and ``OrderEnforcing`` (whether reset was
  seen); its ``PassiveEnvChecker`` only warns about what the first reset and steps
  return, so a resumed env's is marked as done checking (it has not seen the reset it
  would compare the first step with);
- ``DreamerKitchen-v0``: what its own :meth:`~DreamerKitchenEnv.get_state` returns (its
  generators, the episode in progress, the kitchen it steps), put back by its
  :meth:`~DreamerKitchenEnv.set_state`;
- FrankaKitchen's ``KitchenEnv``: its physics, tasks and generators
  (:mod:`src.envs.kitchen_state`).

A layer of any other type is an error, not a state silently left out: a wrapper added
later must say here what it carries (``STATELESS_WRAPPERS`` for those that carry nothing).

:class:`ResumableEnv`, the outermost wrapper of a training env, makes this reachable
through a VecEnv's ``env_method`` in subprocess workers too.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import KitchenEnv
from stable_baselines3.common.monitor import Monitor

from src.envs.dreamer_kitchen import DreamerKitchenEnv
from src.envs.kitchen_state import kitchen_state, set_kitchen_state
from src.envs.wrappers import FlattenGoalObservation, KitchenStateObservation

# What each wrapper type carries between steps.
WRAPPER_STATE: dict[type, tuple[str, ...]] = {
    Monitor: ("rewards", "needs_reset", "total_steps"),
    TimeLimit: ("_elapsed_steps",),
    OrderEnforcing: ("_has_reset",),
}
STATELESS_WRAPPERS: tuple[type, ...] = (KitchenStateObservation, FlattenGoalObservation)


def _base_state(env: gym.Env) -> dict[str, Any]:
    if isinstance(env, DreamerKitchenEnv):
        return env.get_state()
    if isinstance(env, KitchenEnv):
        return kitchen_state(env)
    raise TypeError(f"cannot read the state of a {type(env).__name__} env")


def _set_base_state(env: gym.Env, state: dict[str, Any]) -> None:
    if isinstance(env, DreamerKitchenEnv):
        env.set_state(state)
    elif isinstance(env, KitchenEnv):
        set_kitchen_state(env, state)
    else:
        raise TypeError(f"cannot restore the state of a {type(env).__name__} env")


def layer_stack(outer: Any, wrapper: type, inner: str) -> list[Any]:
    """``outer`` and every layer below it, outermost first: gym's wrappers
    (``gym.Wrapper``, ``"env"``) or SB3's VecEnv wrappers (``VecEnvWrapper``, ``"venv"``)."""
    layers = [outer]
    while isinstance(layers[-1], wrapper):
        layers.append(getattr(layers[-1], inner))
    return layers


def check_saved_layers(states: list[dict[str, Any]], layers: list[Any], what: str) -> None:
    """Refuses a saved state whose layer types (``states``' ``"type"``) are not the
    stack's, before any of it is put back: a checkpoint of another config."""
    saved = [entry["type"] for entry in states]
    found = [type(layer).__name__ for layer in layers]
    if saved != found:
        raise ValueError(
            f"the saved state is of the {what} {saved}, this run's env has {found}: "
            "saved with another config"
        )


def _layers(env: gym.Env) -> list[gym.Env]:
    return layer_stack(env, gym.Wrapper, "env")


def get_env_state(env: gym.Env) -> list[dict[str, Any]]:
    """Every layer's state, outermost first, each with its type's name."""
    states = []
    for layer in _layers(env):
        kind = type(layer)
        if not isinstance(layer, gym.Wrapper):
            state = _base_state(layer)
        elif kind in WRAPPER_STATE:
            state = {name: getattr(layer, name) for name in WRAPPER_STATE[kind]}
            if kind is Monitor:
                state["rewards"] = [float(reward) for reward in state["rewards"]]
        elif isinstance(layer, (ResumableEnv, PassiveEnvChecker, *STATELESS_WRAPPERS)):
            state = {}
        else:
            raise TypeError(
                f"cannot read the state of wrapper {kind.__name__}: add what it carries "
                "between steps to src/envs/env_state.py"
            )
        states.append({"type": kind.__name__, "state": state})
    return states


def set_env_state(env: gym.Env, states: list[dict[str, Any]]) -> None:
    """Put :func:`get_env_state`'s states back into an env of the same stack."""
    layers = _layers(env)
    check_saved_layers(states, layers, "wrappers")
    for layer, entry in zip(layers, states, strict=True):
        state = entry["state"]
        if not isinstance(layer, gym.Wrapper):
            _set_base_state(layer, state)
        elif type(layer) in WRAPPER_STATE:
            for name, value in state.items():
                setattr(layer, name, list(value) if isinstance(value, list) else value)
        elif isinstance(layer, PassiveEnvChecker):
            layer.checked_reset = layer.checked_step = layer.checked_data_reuse = True
            layer._previous_data = None


class ResumableEnv(gym.Wrapper):
    """The outermost wrapper of a training env: passes everything through, and gives a
    VecEnv's ``env_method`` (which reaches only methods of the outermost layers, in
    subprocess workers too) the env's whole state, :func:`get_env_state`."""

    def get_resume_state(self) -> list[dict[str, Any]]:
        return get_env_state(self)

    def set_resume_state(self, states: list[dict[str, Any]]) -> None:
        set_env_state(self, states)
