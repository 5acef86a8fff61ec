"""Encoder stage: the frame encoder φ (frame → z ∈ R^d) whose latent distance can stand in
for pixel distance between a frame and the dream. It owns the encoder networks, their
training as one LightningModule (:class:`~src.encoder.module.FrameEncoder`, objectives
autoencoder / β-VAE, time-contrastive (VIP) and the frozen subgoal UNet pooled), the
episode-segment data they train on, the exported file (``.safetensors`` + ``.json``) and
its inference API (:class:`~src.encoder.encoder.FrameEncoderModel`), and the scores a
benchmark ranks them by (rank correlation, linear probe, pixel PCA).

Names resolve on first use, so ``from src.encoder import FrameEncoderModel`` (what an env
needs) does not import Lightning and the training stack.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "FrameEncoder": "src.encoder.module",
    "FrameEncoderModel": "src.encoder.encoder",
    "EncoderFrameDataModule": "src.encoder.data",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
