"""``FramePairDataModule``: cached kitchen frame pairs for the diffusion model."""

from __future__ import annotations

import numpy as np
import torch
from lightning import LightningDataModule
from torch.utils.data import DataLoader, Dataset

from src.data.frame_pairs import (
    DEFAULT_DATASET_ID,
    FramePairs,
    FramePairSpec,
    load_or_build_frame_pairs,
)
from src.kitchen.render import DEFAULT_RENDER_PRESET
from src.utils.frames import frames_to_unit_range


class FramePairDataset(Dataset):
    """Pairs ``(current, future, task)``: float32 (1, H, W) tensors in [−1, 1] and the
    task in progress at ``current`` as an int64 index into the kitchen's task list
    (:data:`~src.kitchen.tasks.TASKS`; −1 for none).

    Holds the uint8 frames once and converts per item, so memory stays at one byte a
    pixel however many pairs share a frame.
    """

    def __init__(
        self, frames: np.ndarray, current: np.ndarray, future: np.ndarray, task: np.ndarray
    ) -> None:
        self.frames = torch.from_numpy(np.ascontiguousarray(frames))
        self.current = torch.from_numpy(np.ascontiguousarray(current))
        self.future = torch.from_numpy(np.ascontiguousarray(future))
        self.task = torch.from_numpy(np.ascontiguousarray(task))

    def __len__(self) -> int:
        return len(self.current)

    def __getitem__(self, item: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return (
            frames_to_unit_range(self.frames[self.current[item]]),
            frames_to_unit_range(self.frames[self.future[item]]),
            self.task[item],
        )


def split_episodes(
    episode_ids: np.ndarray, val_fraction: float, seed: int, test_fraction: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Seeded split of whole episodes into train / val / test: no held-out episode
    contributes a training pair.

    Each non-zero fraction gets at least one episode while at least one is left for
    training.
    """
    for name, fraction in (("val_fraction", val_fraction), ("test_fraction", test_fraction)):
        if not 0.0 <= fraction < 1.0:
            raise ValueError(f"{name} must be in [0, 1), got {fraction}")
    if val_fraction + test_fraction >= 1.0:
        raise ValueError(
            f"val_fraction + test_fraction must be < 1 (episodes are left to train on), "
            f"got {val_fraction} + {test_fraction}"
        )
    episode_ids = np.sort(np.asarray(episode_ids))
    total = len(episode_ids)
    order = np.random.default_rng(seed).permutation(total)
    counts = []
    for fraction in (val_fraction, test_fraction):
        count = int(round(fraction * total))
        if fraction > 0 and total - sum(counts) >= 2:
            count = min(max(count, 1), total - sum(counts) - 1)
        counts.append(count)
    n_val, n_test = counts
    val = np.sort(episode_ids[order[:n_val]])
    test = np.sort(episode_ids[order[n_val : n_val + n_test]])
    train = np.sort(episode_ids[order[n_val + n_test :]])
    return train, val, test


class FramePairDataModule(LightningDataModule):
    """Frame pairs (I_t, I_{t+k}) and the task in progress at I_t, from a Minari kitchen
    dataset.

    ``prepare_data`` renders and caches the pairs (disk work only); ``setup`` loads the
    cache and splits it by episode, seeded, into train / val / test. Validation (and
    ``predict``) use the validation episodes, ``test`` the test episodes; training sees
    neither. With ``test_fraction`` 0 there are no test episodes and ``test`` falls back
    to the validation ones.
    """

    def __init__(
        self,
        dataset_id: str = DEFAULT_DATASET_ID,
        k: int = 5,
        num_episodes: int | None = 5,
        image_size: int = 120,
        render_preset: str = DEFAULT_RENDER_PRESET,
        tasks: list[str] | None = None,
        val_fraction: float = 0.2,
        test_fraction: float = 0.0,
        split_seed: int = 0,
        batch_size: int = 2,
        num_workers: int = 0,
        pin_memory: bool = False,
        cache_dir: str = ".cache/frame_pairs",
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        self.spec = FramePairSpec(
            dataset_id=dataset_id,
            k=k,
            num_episodes=num_episodes,
            image_size=image_size,
            render_preset=render_preset,
            tasks=tuple(tasks) if tasks is not None else None,
        )
        split_episodes(np.arange(3), val_fraction, split_seed, test_fraction)  # validate early
        self.image_size = image_size
        self.batch_size = batch_size
        self.num_workers = num_workers
        self.pin_memory = pin_memory
        self.val_fraction = val_fraction
        self.test_fraction = test_fraction
        self.split_seed = split_seed
        self.cache_dir = cache_dir
        self.pairs: FramePairs | None = None
        self.train_episodes: np.ndarray | None = None
        self.val_episodes: np.ndarray | None = None
        self.test_episodes: np.ndarray | None = None
        self.train_dataset: FramePairDataset | None = None
        self.val_dataset: FramePairDataset | None = None
        self.test_dataset: FramePairDataset | None = None

    def prepare_data(self) -> None:
        load_or_build_frame_pairs(self.spec, self.cache_dir)

    def setup(self, stage: str | None = None) -> None:
        if self.pairs is not None:
            return
        self.pairs, _ = load_or_build_frame_pairs(self.spec, self.cache_dir)
        self.train_episodes, self.val_episodes, self.test_episodes = split_episodes(
            self.pairs.episode_ids, self.val_fraction, self.split_seed, self.test_fraction
        )
        self.train_dataset = self._subset("train")
        self.val_dataset = self._subset("val")
        self.test_dataset = self._subset("test")

    def split_pair_indices(self, split: str) -> np.ndarray:
        """Indices into :attr:`pairs` of the pairs of ``split`` ("train", "val" or
        "test"; "test" is "val" when there are no test episodes), in dataset order: item
        i of that split's dataset is pair ``split_pair_indices(split)[i]``."""
        if self.pairs is None:
            raise RuntimeError("call setup() before asking for a split")
        episodes = {"train": self.train_episodes, "val": self.val_episodes}
        episodes["test"] = self.test_episodes if len(self.test_episodes) else self.val_episodes
        if split not in episodes:
            raise ValueError(f"split must be one of {list(episodes)}, got {split!r}")
        return np.flatnonzero(np.isin(self.pairs.pair_episode, episodes[split]))

    def _subset(self, split: str) -> FramePairDataset:
        keep = self.split_pair_indices(split)
        pairs = self.pairs
        return FramePairDataset(
            pairs.frames, pairs.current[keep], pairs.future[keep], pairs.task[keep]
        )

    def _loader(self, dataset: FramePairDataset, shuffle: bool) -> DataLoader:
        if dataset is None:
            raise RuntimeError("call setup() before asking for a dataloader")
        return DataLoader(
            dataset,
            batch_size=self.batch_size,
            shuffle=shuffle,
            num_workers=self.num_workers,
            pin_memory=self.pin_memory,
            persistent_workers=self.num_workers > 0,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader(self.train_dataset, shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self.val_dataset, shuffle=False)

    def test_dataloader(self) -> DataLoader:
        return self._loader(self.test_dataset, shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        return self._loader(self.val_dataset, shuffle=False)
