"""Frames side by side (current | subgoal | …) and looping GIFs of them.

The env's ``render``, the evaluation image, the rollout GIFs and the quickstart GIF all
come from here, so they lay out and scale frames the same way.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import imageio.v3 as iio
import numpy as np

from src.utils.io import atomic_path


def side_by_side(*frames: np.ndarray) -> np.ndarray:
    """Frames of one height and kind, grayscale (H, W) or RGB (H, W, 3), left to right."""
    return np.concatenate(frames, axis=1)


def gray_to_rgb(gray: np.ndarray) -> np.ndarray:
    """Grayscale (H, W) → RGB (H, W, 3), the layout Gymnasium's ``rgb_array`` promises."""
    return np.repeat(gray[:, :, None], 3, axis=2)


def write_gif(
    frames: Sequence[np.ndarray], path: str | os.PathLike, upscale: int = 2, fps: float = 12
) -> None:
    """Grayscale or RGB uint8 frames as a looping GIF, written atomically. Frames are
    32-120 px: nearest-neighbour upscaling keeps their pixels visible."""
    clip = np.stack(frames).repeat(upscale, axis=1).repeat(upscale, axis=2)
    with atomic_path(path, suffix=".gif") as tmp:
        iio.imwrite(tmp, clip, duration=1000 / fps, loop=0)
