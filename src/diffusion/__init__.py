"""Diffusion stage: a conditional DDPM that imagines the frame k steps ahead.

Names resolve on first use, so ``from src.diffusion import SubgoalPredictor`` (what the
environment needs) does not import Lightning and the training stack.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ConditionalUNet": "src.diffusion.unet",
    "SubgoalDDPM": "src.diffusion.module",
    "SubgoalPredictor": "src.diffusion.predictor",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(_EXPORTS[name]), name)
