"""``FramePairDataModule``: cached kitchen frame pairs for the diffusion model."""

from __future__ import annotations

import numpy as np
import torch
from lightning import LightningDataModule
from torch.utils.data import DataLoader, Dataset

from src.data.frame_pairs import FramePairs, FramePairSpec, load_or_build_frame_pairs


class FramePairDataset(Dataset):
    """Pairs ``(current, future)`` as float32 (1, H, W) tensors in [−1, 1].

    Holds the uint8 frames once and converts per item, so memory stays at one byte a
    pixel however many pairs share a frame.
    """

    def __init__(self, frames: np.ndarray, current: np.ndarray, future: np.ndarray) -> None:
        self.frames = torch.from_numpy(np.ascontiguousarray(frames))
        self.current = torch.from_numpy(np.ascontiguousarray(current))
        self.future = torch.from_numpy(np.ascontiguousarray(future))

    def __len__(self) -> int:
        return len(self.current)

    def _image(self, index: torch.Tensor) -> torch.Tensor:
        return (self.frames[index].float() / 127.5 - 1.0).unsqueeze(0)

    def __getitem__(self, item: int) -> tuple[torch.Tensor, torch.Tensor]:
        return self._image(self.current[item]), self._image(self.future[item])


def split_episodes(
    episode_ids: np.ndarray, val_fraction: float, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Seeded split of whole episodes: no val episode contributes a training pair.

    At least one episode goes to each side when there are two or more.
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"val_fraction must be in [0, 1), got {val_fraction}")
    episode_ids = np.sort(np.asarray(episode_ids))
    order = np.random.default_rng(seed).permutation(len(episode_ids))
    n_val = int(round(val_fraction * len(episode_ids)))
    if val_fraction > 0 and len(episode_ids) >= 2:
        n_val = min(max(n_val, 1), len(episode_ids) - 1)
    val = np.sort(episode_ids[order[:n_val]])
    train = np.sort(episode_ids[order[n_val:]])
    return train, val


class FramePairDataModule(LightningDataModule):
    """Frame pairs (I_t, I_{t+k}) from a Minari kitchen dataset.

    ``prepare_data`` renders and caches the pairs (disk work only); ``setup`` loads the
    cache and splits it by episode, seeded. Validation, test and predict all use the
    validation episodes, which training never sees.
    """

    def __init__(
        self,
        dataset_id: str = "dreamer/kitchen-expert-v0",
        k: int = 5,
        num_episodes: int | None = 5,
        image_size: int = 120,
        render_preset: str = "fast",
        tasks: list[str] | None = None,
        val_fraction: float = 0.2,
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
        split_episodes(np.arange(2), val_fraction, split_seed)  # validate early
        self.image_size = image_size
        self.batch_size = batch_size
        self.num_workers = num_workers
        self.pin_memory = pin_memory
        self.val_fraction = val_fraction
        self.split_seed = split_seed
        self.cache_dir = cache_dir
        self.pairs: FramePairs | None = None
        self.train_episodes: np.ndarray | None = None
        self.val_episodes: np.ndarray | None = None
        self.train_dataset: FramePairDataset | None = None
        self.val_dataset: FramePairDataset | None = None

    def prepare_data(self) -> None:
        load_or_build_frame_pairs(self.spec, self.cache_dir)

    def setup(self, stage: str | None = None) -> None:
        if self.pairs is not None:
            return
        self.pairs, _ = load_or_build_frame_pairs(self.spec, self.cache_dir)
        self.train_episodes, self.val_episodes = split_episodes(
            self.pairs.episode_ids, self.val_fraction, self.split_seed
        )
        pair_episode = self.pairs.pair_episode
        train = np.isin(pair_episode, self.train_episodes)
        val = np.isin(pair_episode, self.val_episodes)
        frames = self.pairs.frames
        self.train_dataset = FramePairDataset(
            frames, self.pairs.current[train], self.pairs.future[train]
        )
        self.val_dataset = FramePairDataset(frames, self.pairs.current[val], self.pairs.future[val])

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
        return self._loader(self.val_dataset, shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        return self._loader(self.val_dataset, shuffle=False)
