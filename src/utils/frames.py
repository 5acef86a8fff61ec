"""Frame conventions shared by every stage.

Frames are stored and exchanged as grayscale uint8 (…, H, W); the diffusion model and
the pixel reward work on float32 (…, 1, H, W) in [−1, 1]: 0 → −1, 255 → +1. These are
the NumPy forms; the data loader and the predictor apply the same map to torch tensors.
"""

from __future__ import annotations

import numpy as np


def frames_to_unit_range(frames: np.ndarray) -> np.ndarray:
    """uint8 (…, H, W) → float32 (…, 1, H, W) in [−1, 1]."""
    frames = np.asarray(frames)
    if frames.dtype != np.uint8:
        raise TypeError(f"expected uint8 frames, got {frames.dtype}")
    return (frames.astype(np.float32) / 127.5 - 1.0)[..., None, :, :]


def unit_range_to_frames(images: np.ndarray) -> np.ndarray:
    """float (…, 1, H, W) in [−1, 1] → uint8 (…, H, W), rounded and clipped."""
    images = np.asarray(images, dtype=np.float32)
    if images.ndim < 3 or images.shape[-3] != 1:
        raise ValueError(f"expected (…, 1, H, W) images, got shape {images.shape}")
    scaled = np.rint((np.clip(images[..., 0, :, :], -1.0, 1.0) + 1.0) * 127.5)
    return scaled.astype(np.uint8)
