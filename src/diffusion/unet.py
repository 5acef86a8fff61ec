"""The subgoal network: a UNet that predicts the noise in I_{t+k}, conditioned on I_t
and, optionally, on the task in progress.

The paper's network (base 32 channels, multipliers (1, 2, 3), GroupNorm 32, SiLU,
dropout 0.1, sinusoidal time embedding of width 128, 8-head self-attention at the
lowest resolution) is diffusers' ``UNet2DModel`` with the defaults below. This module
owns the conditioning convention (noisy future ++ current frame on channels) so the
LightningModule, the samplers and the predictor never repeat it. The task enters as
diffusers' class embedding (added to the time embedding), with one extra "null" class
for "no task given": trained by dropping the task now and then, it serves
unconditioned prediction and classifier-free guidance from the same weights.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from torch import nn


class ConditionalUNet(nn.Module):
    """ε-prediction UNet for ``image_channels``-channel frames of ``sample_size`` pixels.

    ``config`` holds the constructor arguments as plain JSON-able values: checkpoints and
    exported weights store it, and :meth:`from_config` rebuilds the same network.
    ``attention_head_dim`` is diffusers' per-head width: 12 at 96 channels = 8 heads.
    The paper does not say how many residual blocks a level has; one per level (1.8 M
    parameters) is the network whose CPU speed ``docs/design.md`` records.

    ``task_vocabulary`` (task names) makes the network task-conditioned: class
    ``i`` is ``task_vocabulary[i]`` and class ``len(task_vocabulary)`` is the null task.
    Without it (and in configs from before it existed) the network sees no task.
    """

    def __init__(
        self,
        sample_size: int = 120,
        image_channels: int = 1,
        block_out_channels: Sequence[int] = (32, 64, 96),
        down_block_types: Sequence[str] = ("DownBlock2D", "DownBlock2D", "AttnDownBlock2D"),
        up_block_types: Sequence[str] = ("AttnUpBlock2D", "UpBlock2D", "UpBlock2D"),
        layers_per_block: int = 1,
        mid_block_attention: bool = True,
        attention_head_dim: int = 12,
        norm_num_groups: int = 32,
        dropout: float = 0.1,
        time_embedding_dim: int | None = 128,
        act_fn: str = "silu",
        task_vocabulary: Sequence[str] | None = None,
        patch_size: int = 1,
    ) -> None:
        super().__init__()
        if task_vocabulary is not None and (
            not task_vocabulary or len(set(task_vocabulary)) != len(task_vocabulary)
        ):
            raise ValueError(
                f"task_vocabulary must list distinct task names, got {task_vocabulary!r}"
            )
        if patch_size < 1:
            raise ValueError(f"patch_size must be ≥ 1, got {patch_size}")
        downsamplings = len(block_out_channels) - 1
        divisor = patch_size * 2**downsamplings
        if sample_size % divisor:
            raise ValueError(
                f"sample_size {sample_size} must be divisible by patch_size × 2**{downsamplings}"
                f" = {divisor}: the UNet folds {patch_size}×{patch_size} patches into channels, "
                f"then halves the resolution {downsamplings} times"
            )
        bad_groups = [c for c in block_out_channels if c % norm_num_groups]
        if bad_groups:
            raise ValueError(
                f"block_out_channels {list(block_out_channels)}: {bad_groups} not divisible by "
                f"norm_num_groups={norm_num_groups}"
            )
        self.config: dict[str, Any] = {
            "sample_size": sample_size,
            "image_channels": image_channels,
            "block_out_channels": list(block_out_channels),
            "down_block_types": list(down_block_types),
            "up_block_types": list(up_block_types),
            "layers_per_block": layers_per_block,
            "mid_block_attention": mid_block_attention,
            "attention_head_dim": attention_head_dim,
            "norm_num_groups": norm_num_groups,
            "dropout": dropout,
            "time_embedding_dim": time_embedding_dim,
            "act_fn": act_fn,
            "task_vocabulary": list(task_vocabulary) if task_vocabulary is not None else None,
            "patch_size": patch_size,
        }
        from diffusers import UNet2DModel  # on first use, as src.diffusion.sampling says why

        folded = patch_size * patch_size
        self.unet = UNet2DModel(
            sample_size=sample_size // patch_size,
            in_channels=2 * image_channels * folded,
            out_channels=image_channels * folded,
            block_out_channels=tuple(block_out_channels),
            down_block_types=tuple(down_block_types),
            up_block_types=tuple(up_block_types),
            layers_per_block=layers_per_block,
            add_attention=mid_block_attention,
            attention_head_dim=attention_head_dim,
            norm_num_groups=norm_num_groups,
            dropout=dropout,
            time_embedding_type="positional",
            time_embedding_dim=time_embedding_dim,
            act_fn=act_fn,
            num_class_embeds=len(task_vocabulary) + 1 if task_vocabulary is not None else None,
        )

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> ConditionalUNet:
        return cls(**config)

    @property
    def sample_size(self) -> int:
        return self.config["sample_size"]

    @property
    def image_channels(self) -> int:
        return self.config["image_channels"]

    @property
    def task_vocabulary(self) -> list[str] | None:
        return self.config["task_vocabulary"]

    @property
    def null_task(self) -> int:
        """The class id of "no task given" (only for a task-conditioned network)."""
        if self.task_vocabulary is None:
            raise ValueError("this network is not task-conditioned")
        return len(self.task_vocabulary)

    def task_ids(self, tasks: Sequence[str | None], device: torch.device | None = None):
        """Class ids (B,) of task names; None is the null task."""
        vocabulary = self.task_vocabulary
        if vocabulary is None:
            raise ValueError(
                "this subgoal model is not task-conditioned (it was trained without tasks); "
                "predict without tasks"
            )
        unknown = sorted({t for t in tasks if t is not None and t not in vocabulary})
        if unknown:
            raise ValueError(f"unknown task(s) {unknown}; this model knows {vocabulary}")
        ids = [self.null_task if t is None else vocabulary.index(t) for t in tasks]
        return torch.tensor(ids, dtype=torch.long, device=device)

    def class_labels(
        self, task: torch.Tensor | None, batch: int, device: torch.device | None = None
    ) -> torch.Tensor | None:
        """What the network is conditioned on for ``task`` (class ids or None): the null
        task's ids for None on a task-conditioned network; an unconditioned network takes
        only None, and gets None."""
        if self.task_vocabulary is None:
            if task is not None:
                raise ValueError("this network is not task-conditioned; pass task=None")
            return None
        if task is None:
            return torch.full((batch,), self.null_task, dtype=torch.long, device=device)
        return task

    def enable_gradient_checkpointing(self) -> None:
        """Recompute block activations in backward: less memory for about 30% more time."""
        self.unet.enable_gradient_checkpointing()

    def forward(
        self,
        noisy_future: torch.Tensor,
        timestep: torch.Tensor | int,
        current: torch.Tensor,
        task: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Predicted noise ε (or x0), shaped like ``noisy_future`` (B, C, H, W).

        ``task``: class ids (B,) from :meth:`task_ids`; None means the null task for a
        task-conditioned network. An unconditioned network accepts only None."""
        task = self.class_labels(task, noisy_future.shape[0], current.device)
        inputs = torch.cat([noisy_future, current], dim=1)
        patch = self.config["patch_size"]
        if patch == 1:
            return self.unet(inputs, timestep, class_labels=task).sample
        # Space-to-depth: each patch of pixels becomes channels of one position, so every
        # layer runs at 1/patch² of the positions (≈ 1/patch² of the FLOPs); the output
        # channels fold back into the patch's pixels. The reshapes lose nothing.
        folded = nn.functional.pixel_unshuffle(inputs, patch)
        output = self.unet(folded, timestep, class_labels=task).sample
        return nn.functional.pixel_shuffle(output, patch)
