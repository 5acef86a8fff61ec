"""The exact state of FrankaKitchen's ``KitchenEnv`` and of a Gymnasium env's generators,
read out and put back: what :meth:`DreamerKitchenEnv.get_state` saves of the kitchen it
steps, and what :mod:`src.envs.env_state` saves of a bare FrankaKitchen-v1.

The kitchen carries the tasks done and to do, its generators, the MuJoCo integration
state (``mj_getState`` with ``mjSTATE_INTEGRATION``: time, qpos, qvel, act, controls,
applied forces, mocap and the solver's warm start, which the next step's contact
solution starts from) and the robot's last noisy joint reading (``_last_robot_qpos``),
which the next action's position target is built on.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import KitchenEnv

MUJOCO_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def generator_state(generator: np.random.Generator | None) -> dict[str, Any] | None:
    """A NumPy generator's bit generator state (plain JSON: its big ints included)."""
    return None if generator is None else generator.bit_generator.state


def restored_generator(state: dict[str, Any] | None) -> np.random.Generator | None:
    """A NumPy generator in ``state`` (:func:`generator_state`)."""
    if state is None:
        return None
    bit_generator = getattr(np.random, state["bit_generator"])()
    bit_generator.state = state
    return np.random.Generator(bit_generator)


def env_random_state(env: gym.Env) -> dict[str, Any]:
    """A Gymnasium env's ``np_random`` and its seed."""
    # Gymnasium makes np_random lazily: None until the first reset or seed.
    return {"np_random": generator_state(env._np_random), "np_random_seed": env._np_random_seed}


def set_env_random_state(env: gym.Env, state: dict[str, Any]) -> None:
    """Put :func:`env_random_state`'s generator back."""
    env._np_random = restored_generator(state["np_random"])
    env._np_random_seed = state["np_random_seed"]


def kitchen_state(kitchen: KitchenEnv) -> dict[str, Any]:
    robot = kitchen.robot_env
    physics = np.empty(mujoco.mj_stateSize(robot.model, MUJOCO_STATE))
    mujoco.mj_getState(robot.model, robot.data, physics, MUJOCO_STATE)
    return {
        **env_random_state(kitchen),
        "robot_random": env_random_state(robot),
        "physics": physics,
        "last_robot_qpos": np.array(robot._last_robot_qpos),
        # A set: sorted here, since its order is not part of what the kitchen does.
        "tasks_to_complete": sorted(kitchen.tasks_to_complete),
        "episode_task_completions": list(kitchen.episode_task_completions),
        "step_task_completions": list(kitchen.step_task_completions),
    }


def set_kitchen_state(kitchen: KitchenEnv, state: dict[str, Any]) -> None:
    robot = kitchen.robot_env
    physics = np.asarray(state["physics"], dtype=np.float64)
    if physics.shape != (mujoco.mj_stateSize(robot.model, MUJOCO_STATE),):
        raise ValueError(
            f"the saved physics state has {physics.size} numbers and this kitchen's model "
            f"{mujoco.mj_stateSize(robot.model, MUJOCO_STATE)}: saved with another kitchen"
        )
    mujoco.mj_setState(robot.model, robot.data, physics, MUJOCO_STATE)
    set_env_random_state(kitchen, state)
    set_env_random_state(robot, state["robot_random"])
    robot._last_robot_qpos = np.array(state["last_robot_qpos"], dtype=np.float64)
    kitchen.tasks_to_complete = set(state["tasks_to_complete"])
    # In place: the kitchen hands this very list out in its infos.
    kitchen.episode_task_completions[:] = state["episode_task_completions"]
    kitchen.step_task_completions = list(state["step_task_completions"])
