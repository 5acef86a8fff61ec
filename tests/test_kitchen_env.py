"""The one FrankaKitchen-v1 factory: tasks, step limit and kwargs reach the env, and the
registered defaults hold where they are not given."""

from __future__ import annotations

import warnings

from gymnasium.wrappers import PassiveEnvChecker

from src.kitchen.env import FRANKA_KITCHEN_ID, make_franka_kitchen
from src.kitchen.tasks import TASKS


def _wrappers(env) -> list[type]:
    kinds = []
    while hasattr(env, "env"):
        kinds.append(type(env))
        env = env.env
    return kinds


def test_factory_passes_tasks_limit_and_kwargs_without_checker_warnings():
    env = make_franka_kitchen(["kettle"], 7, object_noise_ratio=0.0)
    try:
        assert env.spec.id == FRANKA_KITCHEN_ID
        assert env.spec.max_episode_steps == 7
        assert env.unwrapped.tasks_to_complete == {"kettle"}
        assert env.unwrapped.object_noise_ratio == 0.0
        assert PassiveEnvChecker not in _wrappers(env)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            env.reset(seed=0)
            env.step(env.action_space.sample())
    finally:
        env.close()


def test_factory_defaults_are_the_registered_ones():
    env = make_franka_kitchen(disable_env_checker=False)
    try:
        assert env.spec.max_episode_steps == 280
        assert set(env.unwrapped.tasks_to_complete) == set(TASKS)
        assert PassiveEnvChecker in _wrappers(env)
    finally:
        env.close()
