"""Frame pairs from Minari kitchen episodes: cache and LightningDataModule."""

from src.data.datamodule import FramePairDataModule, FramePairDataset, split_episodes
from src.data.episodes import DatasetNotFoundError, load_minari_dataset
from src.data.frame_pairs import FramePairs, FramePairSpec, load_or_build_frame_pairs

__all__ = [
    "DatasetNotFoundError",
    "FramePairDataModule",
    "FramePairDataset",
    "FramePairSpec",
    "FramePairs",
    "load_minari_dataset",
    "load_or_build_frame_pairs",
    "split_episodes",
]
