"""Kitchen task success, read from states with FrankaKitchen's own test.

FrankaKitchen-v1 counts a task as done when the L2 distance between the task's joints
(``OBS_ELEMENT_INDICES``, sim qpos indices) and its goal (``OBS_ELEMENT_GOALS``) is
below ``BONUS_THRESH`` (0.3). Reading it from states means datasets without task infos
(or with other info keys) can be truncated and scored the same way.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import (
    BONUS_THRESH,
    OBS_ELEMENT_GOALS,
    OBS_ELEMENT_INDICES,
)

from src.kitchen.state import observation_to_qpos

TASKS: tuple[str, ...] = tuple(OBS_ELEMENT_GOALS)
SUCCESS_THRESHOLD: float = float(BONUS_THRESH)


def validate_tasks(tasks: Iterable[str]) -> list[str]:
    """The tasks as a list; an unknown name raises with the list of known ones."""
    tasks = list(tasks)
    unknown = [t for t in tasks if t not in OBS_ELEMENT_GOALS]
    if unknown:
        raise ValueError(f"unknown kitchen task(s) {unknown}; known tasks: {list(TASKS)}")
    if not tasks:
        raise ValueError(f"at least one kitchen task is needed; known tasks: {list(TASKS)}")
    return tasks


def task_distances(observations: np.ndarray, task: str) -> np.ndarray:
    """Distance of ``task``'s joints to its goal, for observations (…, 59) → (…)."""
    validate_tasks([task])
    qpos = observation_to_qpos(observations)
    return np.linalg.norm(qpos[..., OBS_ELEMENT_INDICES[task]] - OBS_ELEMENT_GOALS[task], axis=-1)


def task_completed(observations: np.ndarray, task: str) -> np.ndarray:
    """Boolean (…): is ``task`` done in each state, by the kitchen's own threshold."""
    return task_distances(observations, task) < SUCCESS_THRESHOLD


def first_completion_steps(observations: np.ndarray, tasks: Sequence[str]) -> dict[str, int]:
    """For an episode's observations (T, 59): the first step index at which each task is
    done, for the tasks that get done at all."""
    steps = {}
    for task in validate_tasks(tasks):
        done = np.flatnonzero(task_completed(observations, task))
        if done.size:
            steps[task] = int(done[0])
    return steps


def last_completion_step(
    observations: np.ndarray, tasks: Sequence[str] | None = None
) -> int | None:
    """The step at which the episode's last task completion happens (the latest of the
    first completions), or None when no task in ``tasks`` (default: all) is ever done."""
    steps = first_completion_steps(observations, TASKS if tasks is None else tasks)
    return max(steps.values()) if steps else None


# The label of a state after which no task of the episode is left to complete.
NO_TASK = -1


def tasks_in_progress(observations: np.ndarray, tasks: Sequence[str] = TASKS) -> np.ndarray:
    """For an episode's observations (T, 59): the task in progress at each step, as an
    index into ``tasks`` — the task whose first completion comes next after that step —
    or :data:`NO_TASK` where none of ``tasks`` is completed later in the episode.

    Read from the states with the kitchen's own test, so it labels any kitchen episode
    (the expert's or D4RL's) the same way, whatever order its tasks were done in.
    """
    tasks = validate_tasks(tasks)
    labels = np.full(len(observations), NO_TASK, np.int64)
    completions = first_completion_steps(observations, tasks)
    # Latest completion first, so each earlier one overwrites the steps before it.
    for task, step in sorted(completions.items(), key=lambda item: -item[1]):
        labels[:step] = tasks.index(task)
    return labels
