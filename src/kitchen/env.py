"""The one way the project builds FrankaKitchen-v1: collection, the benches, RL, tests."""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import gymnasium_robotics

FRANKA_KITCHEN_ID = "FrankaKitchen-v1"


def make_franka_kitchen(
    tasks: Sequence[str] | None = None,
    max_episode_steps: int | None = None,
    **kwargs,
) -> gym.Env:
    """``gym.make("FrankaKitchen-v1")`` with ``tasks`` to complete and a step limit, each
    the registered default when None; ``kwargs`` go to ``gym.make`` (KitchenEnv's own:
    noise ratios, ``render_mode``, ``width``, ``height``).

    Gymnasium's passive checker is off unless ``disable_env_checker=False`` is passed:
    FrankaKitchen-v1 hands out the same ``desired_goal`` arrays (constant task goals) from
    reset and every step, which the checker reports as a warning on every env; the
    ``observation`` state is a fresh array each step."""
    # Gymnasium 1.x loads no plugin entry points: the robotics ids exist once this runs.
    gym.register_envs(gymnasium_robotics)
    if tasks is not None:
        kwargs["tasks_to_complete"] = list(tasks)
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    kwargs.setdefault("disable_env_checker", True)
    return gym.make(FRANKA_KITCHEN_ID, **kwargs)
