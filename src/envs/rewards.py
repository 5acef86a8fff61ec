"""The paper's dense reward: how far the camera view is from the imagined subgoal, in
pixels (the paper's) or in a frame encoder's latent space."""

from __future__ import annotations

import numpy as np


def pixel_distance(achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """‖I − Î‖₂ / √(H·W) between frames, on float frames in [−1, 1].

    Takes uint8 frames (…, 1, H, W) — one observation or a batch — and converts them to
    float *before* subtracting: uint8 subtraction wraps around (3 − 5 = 254), which is
    the defect of the paper's public code. Returns (…) float32 in [0, 2]: 0 for equal
    frames, 2 for black against white.
    """
    achieved = np.asarray(achieved)
    desired = np.asarray(desired)
    if achieved.shape != desired.shape:
        raise ValueError(f"frames differ in shape: {achieved.shape} vs {desired.shape}")
    if achieved.dtype != np.uint8 or desired.dtype != np.uint8:
        raise TypeError(f"expected uint8 frames, got {achieved.dtype} and {desired.dtype}")
    if achieved.ndim < 3 or achieved.shape[-3] != 1:
        raise ValueError(f"expected frames of shape (…, 1, H, W), got {achieved.shape}")
    height, width = achieved.shape[-2:]
    difference = (achieved.astype(np.float32) - desired.astype(np.float32)) / 127.5
    flat = difference.reshape(*difference.shape[:-3], -1)
    return np.linalg.norm(flat, axis=-1) / np.float32(np.sqrt(height * width))


def pixel_distance_reward(
    achieved: np.ndarray, desired: np.ndarray, scale: float = 1.0
) -> np.ndarray:
    """−scale · :func:`pixel_distance`: 0 at the subgoal, most negative at its opposite."""
    return -np.float32(scale) * pixel_distance(achieved, desired)


def latent_distance(achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
    """‖z − ẑ‖₂ / √d between latent vectors (…, d) of a frame encoder: the latent analogue
    of :func:`pixel_distance` (a root mean square over the d numbers, as that one is over
    the H·W pixels), so that a reward scale means the same at any d. Returns (…) float32:
    0 for equal codes."""
    achieved = np.asarray(achieved, dtype=np.float32)
    desired = np.asarray(desired, dtype=np.float32)
    if achieved.shape != desired.shape:
        raise ValueError(f"latents differ in shape: {achieved.shape} vs {desired.shape}")
    if achieved.ndim < 1:
        raise ValueError(f"expected latents of shape (…, d), got {achieved.shape}")
    dim = achieved.shape[-1]
    return np.linalg.norm(achieved - desired, axis=-1) / np.float32(np.sqrt(dim))
