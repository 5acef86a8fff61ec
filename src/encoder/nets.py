"""The encoder networks: float frames (B, 1, H, W) in [−1, 1] → z (B, d).

Each network keeps its constructor arguments as plain JSON values in ``config``, and
:func:`build_encoder_net` rebuilds the same network from them, so an exported file
(weights plus that config) names its own architecture, as the subgoal model's does.

- :class:`ConvEncoder`: stride-2 convolutions, then one linear map to z (or to the mean
  and log-variance of q(z | frame) for a β-VAE); trained by the autoencoder and the
  time-contrastive objectives.
- :class:`ConvDecoder`: its mirror image, z → frame, for the autoencoder's loss only;
  never exported.
- :class:`UNetPooledEncoder`: the subgoal UNet's own conv-in, down path and mid block,
  frozen, their output averaged over the image: the paper's shared embedding, with an
  optional fixed linear map to d.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from torch import nn

from src.diffusion.unet import ConditionalUNet

DEFAULT_CHANNELS = (32, 64, 128, 256)


def _check_conv_shape(image_size: int, channels: Sequence[int], norm_groups: int) -> int:
    """The side of the last feature map; every setting that cannot build is a ValueError."""
    if not channels:
        raise ValueError("channels must list at least one level, e.g. [32, 64, 128, 256]")
    levels = len(channels)
    if image_size % 2**levels or image_size // 2**levels < 1:
        raise ValueError(
            f"image_size {image_size} must be a multiple of 2**{levels} = {2**levels}: each "
            f"of the {levels} levels of channels {list(channels)} halves the frame"
        )
    bad = [c for c in channels if c % norm_groups]
    if bad:
        raise ValueError(
            f"channels {list(channels)}: {bad} not divisible by norm_groups={norm_groups}"
        )
    return image_size // 2**levels


class ConvEncoder(nn.Module):
    """Frame → z: a 3×3 convolution at full resolution, then per level a 4×4 stride-2
    convolution (GroupNorm, SiLU), then a linear map from the flattened last feature map.

    ``variational``: the linear map gives the mean and the log-variance of a diagonal
    Gaussian q(z | frame) (:meth:`distribution`); :meth:`forward` returns the mean, the
    deterministic code a distance is measured on (RIG encodes goals by the mean too).
    """

    def __init__(
        self,
        image_size: int = 64,
        latent_dim: int = 64,
        channels: Sequence[int] = DEFAULT_CHANNELS,
        norm_groups: int = 8,
        variational: bool = False,
    ) -> None:
        super().__init__()
        if latent_dim < 1:
            raise ValueError(f"latent_dim must be ≥ 1, got {latent_dim}")
        side = _check_conv_shape(image_size, channels, norm_groups)
        self.config: dict[str, Any] = {
            "kind": "conv",
            "image_size": image_size,
            "latent_dim": latent_dim,
            "channels": list(channels),
            "norm_groups": norm_groups,
            "variational": variational,
        }
        layers: list[nn.Module] = [
            nn.Conv2d(1, channels[0], 3, padding=1),
            nn.GroupNorm(norm_groups, channels[0]),
            nn.SiLU(),
        ]
        previous = channels[0]
        for width in channels:
            layers += [
                nn.Conv2d(previous, width, 4, stride=2, padding=1),
                nn.GroupNorm(norm_groups, width),
                nn.SiLU(),
            ]
            previous = width
        self.features = nn.Sequential(*layers, nn.Flatten())
        self.head = nn.Linear(previous * side * side, latent_dim * (2 if variational else 1))

    @property
    def image_size(self) -> int:
        return self.config["image_size"]

    @property
    def latent_dim(self) -> int:
        return self.config["latent_dim"]

    def distribution(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """(mean, log-variance) of q(z | frame); the log-variance is None unless
        ``variational``."""
        out = self.head(self.features(frames))
        if not self.config["variational"]:
            return out, None
        mean, log_variance = out.chunk(2, dim=-1)
        # Clamped: a log-variance that runs off early in training overflows exp().
        return mean, log_variance.clamp(-30.0, 20.0)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        return self.distribution(frames)[0]


class ConvDecoder(nn.Module):
    """z → frame, the mirror of :class:`ConvEncoder` (same ``channels``): a linear map to
    the last feature map, per level a 4×4 stride-2 transposed convolution, and a 3×3
    convolution to one channel, squashed by tanh into the frames' [−1, 1]."""

    def __init__(
        self,
        image_size: int = 64,
        latent_dim: int = 64,
        channels: Sequence[int] = DEFAULT_CHANNELS,
        norm_groups: int = 8,
    ) -> None:
        super().__init__()
        self.side = _check_conv_shape(image_size, channels, norm_groups)
        self.top = channels[-1]
        self.head = nn.Linear(latent_dim, self.top * self.side * self.side)
        widths = [*reversed(channels[:-1]), channels[0]]
        layers: list[nn.Module] = []
        previous = self.top
        for width in widths:
            layers += [
                nn.ConvTranspose2d(previous, width, 4, stride=2, padding=1),
                nn.GroupNorm(norm_groups, width),
                nn.SiLU(),
            ]
            previous = width
        layers += [nn.Conv2d(previous, 1, 3, padding=1), nn.Tanh()]
        self.body = nn.Sequential(*layers)

    def forward(self, z: torch.Tensor) -> torch.Tensor:
        return self.body(self.head(z).view(-1, self.top, self.side, self.side))


def fixed_projection(inputs: int, outputs: int, seed: int) -> torch.Tensor:
    """A seeded (inputs, outputs) matrix with orthonormal rows or columns: onto a random
    ``outputs``-dim subspace when ``outputs < inputs``, an isometry into R^outputs when
    ``outputs > inputs`` (every distance kept)."""
    generator = torch.Generator().manual_seed(seed)
    gaussian = torch.randn(max(inputs, outputs), min(inputs, outputs), generator=generator)
    orthonormal, _ = torch.linalg.qr(gaussian)  # orthonormal columns
    return orthonormal if inputs >= outputs else orthonormal.T.contiguous()


class UNetPooledEncoder(nn.Module):
    """The subgoal UNet's conv-in, down path and mid block, frozen; their output averaged
    over the image is z (the mid block's width, 96 for the shipped model), then mapped to
    ``latent_dim`` by :func:`fixed_projection` when that differs.

    The network was trained on (noisy future ++ current frame, diffusion time, task). To
    embed one frame it sees the frame as the current one, zeros as the noisy future (the
    mean of the pure noise its one-step dream starts from), ``timestep`` (default the last
    training time, where that dream runs) and the null task, so z is what the network
    makes of the frame before it is told a task. Always in evaluation mode (the UNet's
    dropout off): it is a fixed feature extractor, never trained here.
    """

    def __init__(
        self,
        unet: ConditionalUNet,
        timestep: int,
        latent_dim: int | None = None,
        projection_seed: int = 0,
    ) -> None:
        super().__init__()
        inner = unet.unet
        blocks = [*inner.down_blocks, inner.mid_block]
        if any(hasattr(block, "skip_conv") for block in blocks) or inner.mid_block is None:
            raise ValueError(
                "UNetPooledEncoder reads down blocks without skip connections to the input "
                "and a mid block (the project's ConditionalUNet); this network has others"
            )
        pooled = unet.config["block_out_channels"][-1]
        latent_dim = pooled if latent_dim is None else latent_dim
        if latent_dim < 1:
            raise ValueError(f"latent_dim must be ≥ 1, got {latent_dim}")
        self.config: dict[str, Any] = {
            "kind": "unet_pooled",
            "unet": unet.config,
            "timestep": int(timestep),
            "latent_dim": latent_dim,
            "projection_seed": projection_seed,
        }
        self.conv_in = inner.conv_in
        self.time_proj = inner.time_proj
        self.time_embedding = inner.time_embedding
        self.class_embedding = inner.class_embedding
        self.down_blocks = inner.down_blocks
        self.mid_block = inner.mid_block
        self.patch_size = unet.config["patch_size"]
        vocabulary = unet.task_vocabulary
        self.null_task = None if vocabulary is None else len(vocabulary)
        projection = None
        if latent_dim != pooled:
            projection = fixed_projection(pooled, latent_dim, projection_seed)
        self.register_buffer("projection", projection)
        self.requires_grad_(False)
        self.train(False)

    @property
    def image_size(self) -> int:
        return self.config["unet"]["sample_size"]

    @property
    def latent_dim(self) -> int:
        return self.config["latent_dim"]

    def train(self, mode: bool = True) -> UNetPooledEncoder:
        # A frozen feature extractor: dropout stays off whatever a caller asks.
        return super().train(False)

    def pooled_features(self, frames: torch.Tensor) -> torch.Tensor:
        """The mid block's output (B, C, h, w) for ``frames`` (B, 1, H, W)."""
        batch = frames.shape[0]
        inputs = torch.cat([torch.zeros_like(frames), frames], dim=1)
        if self.patch_size > 1:
            inputs = nn.functional.pixel_unshuffle(inputs, self.patch_size)
        times = torch.full((batch,), self.config["timestep"], device=frames.device)
        embedding = self.time_embedding(self.time_proj(times).to(frames.dtype))
        if self.class_embedding is not None:
            null = torch.full((batch,), self.null_task, dtype=torch.long, device=frames.device)
            embedding = embedding + self.class_embedding(null).to(frames.dtype)
        hidden = self.conv_in(inputs)
        for block in self.down_blocks:
            hidden, _ = block(hidden_states=hidden, temb=embedding)
        return self.mid_block(hidden, embedding)

    def forward(self, frames: torch.Tensor) -> torch.Tensor:
        pooled = self.pooled_features(frames).mean(dim=(2, 3))
        return pooled if self.projection is None else pooled @ self.projection


def build_encoder_net(config: Mapping[str, Any]) -> nn.Module:
    """The (untrained) network an encoder ``config`` describes (``config["kind"]``)."""
    settings = dict(config)
    kind = settings.pop("kind", None)
    if kind == "conv":
        return ConvEncoder(**settings)
    if kind == "unet_pooled":
        unet = ConditionalUNet.from_config(settings.pop("unet"))
        return UNetPooledEncoder(unet, **settings)
    raise ValueError(f"unknown encoder network kind {kind!r}; known: 'conv', 'unet_pooled'")
