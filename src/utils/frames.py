"""Frame conventions shared by every stage.

Frames are stored and exchanged as grayscale uint8 (…, H, W); the diffusion model and
the pixel reward work on float32 (…, 1, H, W) in [−1, 1]: 0 → −1, 255 → +1. Both
helpers take NumPy arrays or torch tensors and return the same kind, so the data
loader, the predictor and the env share one map.
"""

from __future__ import annotations

import numpy as np
import torch


def frames_to_unit_range(frames: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """uint8 (…, H, W) → float32 (…, 1, H, W) in [−1, 1]."""
    if isinstance(frames, torch.Tensor):
        if frames.dtype != torch.uint8:
            raise TypeError(f"expected uint8 frames, got {frames.dtype}")
        return (frames.float() / 127.5 - 1.0).unsqueeze(-3)
    frames = np.asarray(frames)
    if frames.dtype != np.uint8:
        raise TypeError(f"expected uint8 frames, got {frames.dtype}")
    return (frames.astype(np.float32) / 127.5 - 1.0)[..., None, :, :]


def unit_range_to_frames(images: np.ndarray | torch.Tensor) -> np.ndarray | torch.Tensor:
    """float (…, 1, H, W) in [−1, 1] → uint8 (…, H, W), rounded and clipped."""
    if images.ndim < 3 or images.shape[-3] != 1:
        raise ValueError(f"expected (…, 1, H, W) images, got shape {tuple(images.shape)}")
    if isinstance(images, torch.Tensor):
        scaled = ((images.float().clamp(-1.0, 1.0) + 1.0) * 127.5).round()
        return scaled.squeeze(-3).to(torch.uint8)
    images = np.asarray(images, dtype=np.float32)
    scaled = np.rint((np.clip(images[..., 0, :, :], -1.0, 1.0) + 1.0) * 127.5)
    return scaled.astype(np.uint8)
