"""What the frame encoder trains on: the frames of the frame-pair cache, by episode.

:class:`EncoderFrameDataModule` is :class:`~src.data.FramePairDataModule` (same cache,
same seeded split by episode: with the subgoal model's settings, the encoder holds out
the very episodes the subgoal model holds out) whose datasets serve, instead of pairs,
:class:`EpisodeSegments`: per frame of the split, that frame and a segment of its episode
drawn as VIP draws them. The autoencoder learns from the frames, the time-contrastive
objective from the segments; one batch layout serves both.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.utils.data import Dataset

from src.data.datamodule import FramePairDataModule
from src.utils.frames import frames_to_unit_range

SEGMENT_KEYS = ("frame", "start", "current", "next", "goal")


class EpisodeSegments(Dataset):
    """Item ``i``: a dict of float32 (1, H, W) frames in [−1, 1]:

    - ``frame``: the split's i-th frame (every frame of the split once an epoch);
    - a segment of that frame's episode, drawn as VIP's code draws them: a start s and
      an end g > s uniformly, a step t in [s, g): ``start`` (I_s), ``current`` (I_t),
      ``next`` (I_{t+1}) and ``goal`` (I_g).

    ``seed`` None draws a new segment every time (training: from torch's generator, which
    ``seed_everything`` seeds and each DataLoader worker reseeds); an int fixes item i's
    segment, the same every epoch (validation and test).
    """

    def __init__(
        self,
        frames: np.ndarray,
        frame_indices: np.ndarray,
        episode_first: np.ndarray,
        episode_last: np.ndarray,
        seed: int | None,
    ) -> None:
        self.frames = torch.from_numpy(np.ascontiguousarray(frames))
        self.frame_indices = np.asarray(frame_indices, np.int64)
        self.first = np.asarray(episode_first, np.int64)
        self.last = np.asarray(episode_last, np.int64)
        if len({len(self.frame_indices), len(self.first), len(self.last)}) != 1:
            raise ValueError("frame_indices, episode_first and episode_last differ in length")
        if np.any(self.last - self.first < 1):
            raise ValueError("every episode of a segment dataset needs at least 2 frames")
        self.seed = seed

    def __len__(self) -> int:
        return len(self.frame_indices)

    def _rng(self, item: int) -> np.random.Generator:
        if self.seed is None:
            return np.random.default_rng(int(torch.randint(2**62, ())))
        return np.random.default_rng([self.seed, item])

    def _frame(self, index: int) -> torch.Tensor:
        return frames_to_unit_range(self.frames[index])

    def __getitem__(self, item: int) -> dict[str, torch.Tensor]:
        rng = self._rng(item)
        first, length = int(self.first[item]), int(self.last[item] - self.first[item] + 1)
        start = int(rng.integers(0, length - 1))  # [0, L − 2]
        end = int(rng.integers(start + 1, length))  # [s + 1, L − 1]
        step = int(rng.integers(start, end))  # [s, g − 1]: I_{t+1} is inside the segment
        return {
            "frame": self._frame(int(self.frame_indices[item])),
            "start": self._frame(first + start),
            "current": self._frame(first + step),
            "next": self._frame(first + step + 1),
            "goal": self._frame(first + end),
        }


class EncoderFrameDataModule(FramePairDataModule):
    """The frame-pair data module with :class:`EpisodeSegments` datasets: same arguments,
    same cache, same split (``k`` only names the cache here; keep the subgoal model's, 5,
    so both read one cache). Validation and test segments are seeded by ``split_seed``."""

    def setup(self, stage: str | None = None) -> None:
        super().setup(stage)
        if isinstance(self.train_dataset, EpisodeSegments):
            return
        self.train_dataset = self.segments("train", seed=None)
        self.val_dataset = self.segments("val", seed=self.split_seed)
        self.test_dataset = self.segments("test", seed=self.split_seed)

    def split_episode_ids(self, split: str) -> np.ndarray:
        """The episodes of ``split`` (the parent's split rule, read from its pairs)."""
        return np.unique(self.pairs.pair_episode[self.split_pair_indices(split)])

    def segments(self, split: str, seed: int | None) -> EpisodeSegments:
        """:class:`EpisodeSegments` over every frame of the ``split`` episodes."""
        pairs = self.pairs
        episodes = self.split_episode_ids(split)
        keep = np.flatnonzero(np.isin(pairs.frame_episode, episodes))
        first, last = np.empty(len(keep), np.int64), np.empty(len(keep), np.int64)
        for episode in episodes:
            # A cache holds each episode's frames contiguously, in step order.
            where = np.flatnonzero(pairs.frame_episode == episode)
            inside = np.isin(keep, where)
            first[inside], last[inside] = where[0], where[-1]
        return EpisodeSegments(pairs.frames, keep, first, last, seed)
