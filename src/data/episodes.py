"""Kitchen episodes from a Minari dataset: load, pick, truncate, pair.

Works with any Minari dataset whose observations carry FrankaKitchen's 59-dim
``observation`` (the D4RL kitchen datasets, or the expert dataset ``collect`` writes).
Task completions are read from the states with the kitchen's own success test, so a
dataset without task infos is truncated the same way as one with them.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import minari
import numpy as np

from src.kitchen.dataset_id import check_dataset_id
from src.kitchen.state import OBS_DIM
from src.kitchen.tasks import TASKS, last_completion_step, validate_tasks


class DatasetNotFoundError(FileNotFoundError):
    """A Minari dataset id that is not on this machine, with how to make it."""


def missing_dataset_message(dataset_id: str) -> str:
    return (
        f"Minari dataset {dataset_id!r} is not in the local Minari store "
        f"(MINARI_DATASETS_PATH, default ~/.minari/datasets). Make it here with "
        f"`python -m src.cli collect --config configs/data/kitchen_expert.yaml` "
        f"(the scripted expert, id dreamer/kitchen-expert-v1), or on a machine with "
        f"internet run `minari download {dataset_id}` and copy the folder into the store."
    )


def load_minari_dataset(dataset_id: str) -> minari.MinariDataset:
    """``minari.load_dataset`` with an error that says how to get a missing dataset."""
    check_dataset_id(dataset_id)
    try:
        return minari.load_dataset(dataset_id)
    except FileNotFoundError as error:
        raise DatasetNotFoundError(missing_dataset_message(dataset_id)) from error


@dataclass(frozen=True)
class KitchenEpisode:
    """One episode's states, already truncated at its last task completion."""

    episode_id: int
    observations: np.ndarray  # (L, 59) float64: the states whose frames are used
    original_length: int  # states in the episode before truncation
    last_completion: int | None  # step of the last task completion, None if none


def episode_tasks(dataset: minari.MinariDataset) -> list[str]:
    """The tasks the dataset's episodes aim for: the keys of its ``desired_goal`` when
    the observation space has one (FrankaKitchen's), else every kitchen task."""
    space = dataset.observation_space
    spaces = getattr(space, "spaces", None)
    if spaces and "desired_goal" in spaces and hasattr(spaces["desired_goal"], "spaces"):
        return validate_tasks(spaces["desired_goal"].spaces.keys())
    return list(TASKS)


def _kitchen_observations(raw, dataset_id: str) -> np.ndarray:
    observations = raw["observation"] if isinstance(raw, dict) else raw
    observations = np.asarray(observations, dtype=np.float64)
    if observations.ndim != 2 or observations.shape[1] != OBS_DIM:
        raise ValueError(
            f"dataset {dataset_id!r} has observations of shape {observations.shape}; "
            f"frame pairs need FrankaKitchen's {OBS_DIM}-dim `observation` per step"
        )
    return observations


def truncate_at_last_completion(
    observations: np.ndarray, tasks: Sequence[str]
) -> tuple[np.ndarray, int | None]:
    """States up to and including the last task completion; all of them if no task is
    ever completed (an episode that never succeeds still shows how the scene moves)."""
    last = last_completion_step(observations, tasks)
    if last is None:
        return observations, None
    return observations[: last + 1], last


def iter_kitchen_episodes(
    dataset: minari.MinariDataset,
    num_episodes: int | None,
    tasks: Sequence[str] | None = None,
) -> Iterator[KitchenEpisode]:
    """The first ``num_episodes`` episodes (all when None), truncated.

    ``tasks`` selects whose completions count for truncation; default
    :func:`episode_tasks` of the dataset.
    """
    total = dataset.total_episodes
    if num_episodes is not None and not 1 <= num_episodes:
        raise ValueError(f"num_episodes must be ≥ 1 or None (all), got {num_episodes}")
    count = total if num_episodes is None else min(num_episodes, total)
    tasks = episode_tasks(dataset) if tasks is None else validate_tasks(tasks)
    dataset_id = dataset.spec.dataset_id
    for episode in dataset.iterate_episodes(episode_indices=list(range(count))):
        observations = _kitchen_observations(episode.observations, dataset_id)
        kept, last = truncate_at_last_completion(observations, tasks)
        yield KitchenEpisode(int(episode.id), kept, len(observations), last)


def pair_offsets(length: int, k: int) -> np.ndarray:
    """Start indices t of the pairs (t, t + k) inside an episode of ``length`` frames."""
    if k < 1:
        raise ValueError(f"pair offset k must be ≥ 1, got {k}")
    return np.arange(max(length - k, 0), dtype=np.int64)
