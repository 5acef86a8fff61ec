"""Inference API of a frame encoder: uint8 frames in, latent vectors z ∈ R^d out.

An exported encoder is two files side by side, as the shipped subgoal model is: the
network's weights as ``.safetensors`` (tensors only: nothing runs on load) and a ``.json``
with the network's config, the objective it was trained with, the data it was trained
on and where it came from. :meth:`FrameEncoderModel.from_file` reads those and nothing
else; :mod:`src.encoder.export` writes them from a training checkpoint.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file
from torch import nn

from src.encoder.nets import build_encoder_net
from src.utils.frames import frames_to_unit_range
from src.utils.io import atomic_paths, missing_file

ENCODER_FORMAT = "dreamer-frame-encoder/1"
# The entry of a FrameEncoder training checkpoint that the export reads (with the EMA
# weights); defined here so that exporting never imports Lightning.
CHECKPOINT_KEY = "frame_encoder"
# The candidates, by what they are (FrameEncoder.kind). If no candidate meets the
# ranking target of `bench encoder`, the first of this order that was measured is
# chosen; the reasons are in docs/encoder.md, written before any measurement.
PREFERENCE_ORDER = ("time_contrastive", "beta_vae", "autoencoder", "unet_pooled")
# Frames encoded per forward pass: bounds the memory of encoding a whole episode.
ENCODE_BATCH = 256


def config_path(weights_path: str | Path) -> Path:
    return Path(weights_path).with_suffix(".json")


class FrameEncoderModel:
    """A frame encoder for inference: :meth:`encode` maps frames to z (float32, (B, d)).

    ``meta`` is the exported JSON: ``format``, ``net`` (the network's config), ``kind``
    (one of :data:`PREFERENCE_ORDER`), ``objective``, ``data`` (the frame-pair settings
    it was trained on, the split included) and ``source``.
    """

    def __init__(self, net: nn.Module, meta: Mapping[str, Any], device: str = "cpu") -> None:
        self.device = torch.device(device)
        self.net = net.to(self.device).eval().requires_grad_(False)
        self.meta = dict(meta)

    @property
    def image_size(self) -> int:
        return int(self.net.image_size)

    @property
    def latent_dim(self) -> int:
        return int(self.net.latent_dim)

    @property
    def kind(self) -> str:
        return str(self.meta.get("kind"))

    @property
    def data_config(self) -> dict[str, Any]:
        return dict(self.meta.get("data") or {})

    # -- files -------------------------------------------------------------------------

    @classmethod
    def from_file(cls, path: str | Path, device: str = "cpu") -> FrameEncoderModel:
        """Load an exported encoder: ``path`` (.safetensors) and its .json beside it."""
        path = Path(path)
        if path.suffix != ".safetensors":
            raise ValueError(
                f"{path}: a frame encoder is loaded from its .safetensors export (a .ckpt from "
                "fit is exported first: python -m src.cli export_encoder --checkpoint ...)"
            )
        if not path.is_file():
            raise FileNotFoundError(missing_file(path, "frame encoder"))
        meta_path = config_path(path)
        if not meta_path.is_file():
            raise FileNotFoundError(f"{path} needs its config {meta_path.name} beside it")
        try:
            meta = json.loads(meta_path.read_text())
        except ValueError as error:
            raise ValueError(
                f"{meta_path} is not valid JSON ({error}): export the encoder again"
            ) from error
        if not isinstance(meta, Mapping) or meta.get("format") != ENCODER_FORMAT:
            found = meta.get("format") if isinstance(meta, Mapping) else type(meta).__name__
            raise ValueError(
                f"{meta_path} is not a frame encoder's config: expected format "
                f"{ENCODER_FORMAT!r}, found {found!r}"
            )
        try:
            state_dict = load_file(str(path))
        except SafetensorError as error:
            raise ValueError(
                f"{path} is not a readable safetensors file ({error}): export it again"
            ) from error
        try:
            net = build_encoder_net(meta["net"])
        except (KeyError, TypeError, ValueError) as error:
            raise ValueError(f"{meta_path}: its net config builds no network ({error})") from error
        expected = net.state_dict()
        missing = sorted(set(expected) - set(state_dict))
        unexpected = sorted(set(state_dict) - set(expected))
        reshaped = sorted(
            key
            for key in set(expected) & set(state_dict)
            if expected[key].shape != state_dict[key].shape
        )
        if missing or unexpected or reshaped:
            raise ValueError(
                f"{path}: its weights do not fit the network {meta_path.name} describes "
                f"(missing {missing[:2]}, unexpected {unexpected[:2]}, other shapes "
                f"{reshaped[:2]}); export the encoder again"
            )
        net.load_state_dict(state_dict)
        return cls(net, meta, device=device)

    def save(self, path: str | Path) -> Path:
        """Write the weights to ``path`` (.safetensors) and the config beside it, together
        and atomically (a reader sees the old pair or the whole new one)."""
        path = Path(path)
        if path.suffix != ".safetensors":
            raise ValueError(f"an encoder is saved to a .safetensors file, got {path}")
        state_dict = {k: v.detach().cpu().contiguous() for k, v in self.net.state_dict().items()}
        meta = {**self.meta, "format": ENCODER_FORMAT, "net": self.net.config}
        with atomic_paths([path, config_path(path)]) as (weights, config):
            save_file(state_dict, str(weights))
            config.write_text(json.dumps(meta, indent=2) + "\n")
        return path

    # -- inference ---------------------------------------------------------------------

    def _unit_frames(self, frames: torch.Tensor) -> torch.Tensor:
        """Frames as float32 (B, 1, H, W) in [−1, 1], every way they can be wrong an error."""
        if frames.dtype == torch.uint8:
            if frames.ndim == 4 and frames.shape[1] == 1:
                frames = frames[:, 0]
            if frames.ndim != 3:
                raise ValueError(
                    f"uint8 frames must be (B, H, W) or (B, 1, H, W), got {tuple(frames.shape)}"
                )
            self._check_size(frames.shape[-2:])
            return frames_to_unit_range(frames)
        if not frames.is_floating_point():
            raise TypeError(
                f"frames must be uint8 (B, H, W) / (B, 1, H, W) or float (B, 1, H, W) in "
                f"[-1, 1], got dtype {frames.dtype}"
            )
        if frames.ndim != 4 or frames.shape[1] != 1:
            raise ValueError(
                f"float frames must be (B, 1, H, W) in [-1, 1], got {tuple(frames.shape)}"
            )
        self._check_size(frames.shape[-2:])
        if not torch.isfinite(frames).all():
            raise ValueError("float frames contain NaN or infinite values")
        if frames.numel() and (frames.min() < -1.001 or frames.max() > 1.001):
            raise ValueError(
                f"float frames must lie in [-1, 1], got [{frames.min().item():.3g}, "
                f"{frames.max().item():.3g}] (uint8 frames go in as uint8)"
            )
        return frames.float()

    def _check_size(self, size: Sequence[int]) -> None:
        if tuple(size) != (self.image_size, self.image_size):
            raise ValueError(
                f"frames are {size[0]}x{size[1]} but this encoder takes "
                f"{self.image_size}x{self.image_size} frames; render at {self.image_size} px"
            )

    @torch.inference_mode()
    def encode(
        self, frames: np.ndarray | torch.Tensor, batch_size: int = ENCODE_BATCH
    ) -> np.ndarray | torch.Tensor:
        """z (B, d) float32 of ``frames``: uint8 (B, H, W) or (B, 1, H, W), or float
        (B, 1, H, W) in [−1, 1]; NumPy in, NumPy out, torch in, torch out (on the
        frames' device). Encoded ``batch_size`` frames at a time."""
        as_numpy = isinstance(frames, np.ndarray)
        tensor = torch.from_numpy(frames) if as_numpy else frames
        unit = self._unit_frames(tensor)
        outputs = [
            self.net(unit[i : i + batch_size].to(self.device)).float()
            for i in range(0, unit.shape[0], batch_size)
        ]
        z = torch.cat(outputs) if outputs else torch.zeros(0, self.latent_dim)
        return z.cpu().numpy() if as_numpy else z.to(tensor.device)
