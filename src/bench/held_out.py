"""The held-out pairs ``bench sampler`` scores: a data module's validation or test split,
spread evenly over all of its episodes, with, for kitchen frame pairs, each pair's task in
progress and the tasks still to do after its I_t (for the task-direction score).
"""

from __future__ import annotations

import importlib
import inspect
from typing import Any

import numpy as np
import torch


class HeldOutPairs:
    """Pairs of one held-out split, spread evenly over it: frames (B, 1, H, W) in
    [-1, 1], and for kitchen frame pairs the task in progress (names, None for none)
    and the tasks still to do after each pair's I_t, in the order they get done."""

    def __init__(self, current, future, tasks=None, remaining=None) -> None:
        self.current: torch.Tensor = current
        self.future: torch.Tensor = future
        self.tasks: list[str | None] | None = tasks
        self.remaining: list[list[str]] | None = remaining

    def __len__(self) -> int:
        return self.current.shape[0]


def spread(total: int, count: int) -> np.ndarray:
    """``count`` indices spread evenly over ``range(total)`` (all of them if fewer)."""
    if total <= count:
        return np.arange(total)
    return np.unique(np.linspace(0, total - 1, count).round().astype(int))


def _remaining_tasks(data, indices: np.ndarray) -> list[list[str]]:
    """For pairs ``indices`` of ``data.pairs``: the tasks completed after each pair's
    I_t in its episode, earliest first (read from the states, as the labels are)."""
    from src.data.episodes import iter_kitchen_episodes, load_minari_dataset
    from src.kitchen.tasks import first_completion_steps

    pairs = data.pairs
    tasks = pairs.header["tasks"]
    dataset = load_minari_dataset(pairs.header["dataset_id"])
    completions = {
        episode.episode_id: first_completion_steps(episode.observations, tasks)
        for episode in iter_kitchen_episodes(dataset, pairs.header["num_episodes"], tasks)
    }
    first_frame = {int(e): int(np.flatnonzero(pairs.frame_episode == e)[0]) for e in completions}
    remaining = []
    for index in indices:
        episode = int(pairs.pair_episode[index])
        step = int(pairs.current[index]) - first_frame[episode]
        later = {t: c for t, c in completions[episode].items() if c > step}
        remaining.append(sorted(later, key=later.get))
    return remaining


def load_held_out_pairs(
    datamodule: str, image_size: int, pairs: int, split: str, **data_config: Any
) -> HeldOutPairs:
    """``pairs`` pairs spread over the ``split`` ("val" or "test") of the data module."""
    module_name, class_name = datamodule.rsplit(".", 1)
    data_class = getattr(importlib.import_module(module_name), class_name)
    accepted = inspect.signature(data_class).parameters
    data = data_class(
        image_size=image_size, **{k: v for k, v in data_config.items() if k in accepted}
    )
    data.prepare_data()
    data.setup("test" if split == "test" else "validate")
    loader = data.test_dataloader() if split == "test" else data.val_dataloader()
    dataset = loader.dataset
    chosen = spread(len(dataset), pairs)
    if not len(chosen):
        raise ValueError(f"the {split} split of {data_config} has no pairs")
    items = [dataset[int(i)] for i in chosen]
    current = torch.stack([item[0] for item in items])
    future = torch.stack([item[1] for item in items])
    if not hasattr(data, "split_pair_indices") or len(items[0]) < 3:
        return HeldOutPairs(current, future)
    from src.kitchen.tasks import TASKS

    labels = [int(item[2]) for item in items]
    tasks = [TASKS[label] if label >= 0 else None for label in labels]
    indices = data.split_pair_indices(split)[chosen]
    return HeldOutPairs(current, future, tasks, _remaining_tasks(data, indices))
