"""Policy parts that SB3 does not ship, chosen by the ``policy`` section of a config."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn


class FlattenDictExtractor(BaseFeaturesExtractor):
    """Every key of a Dict observation flattened into one vector: the paper's MLP input
    for a Dict policy (HER needs Dict observations). SB3 has already scaled uint8 frames
    to [0, 1]. Unlike NatureCNN, it works at any frame size."""

    def __init__(self, observation_space: spaces.Dict) -> None:
        super().__init__(observation_space, features_dim=spaces.flatdim(observation_space))
        self.keys = list(observation_space.spaces)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.cat([torch.flatten(observations[key], 1) for key in self.keys], dim=1)


class BFloat16Linear(nn.Linear):
    """``nn.Linear`` whose multiply runs in bfloat16, as in Lightning's "bf16-mixed": its
    input and weights are rounded to bfloat16 for the product (accumulated in float32 by
    the matmul kernels), which is rounded to bfloat16 and handed on as float32. Its
    weights, their gradients and the optimizer's state stay float32, and so do the layers
    after it."""

    def forward(self, input: torch.Tensor) -> torch.Tensor:
        bias = None if self.bias is None else self.bias.to(torch.bfloat16)
        product = F.linear(input.to(torch.bfloat16), self.weight.to(torch.bfloat16), bias)
        return product.to(input.dtype)


def first_layers_in_bfloat16(policy: nn.Module) -> list[str]:
    """Make the first ``nn.Linear`` of every ``nn.Sequential`` in ``policy`` a
    :class:`BFloat16Linear` holding the same parameters, and return their names.

    In SB3's MLP policies those are the layers that read the features: SAC's actor, its
    critics and their targets, PPO's policy and value nets. With frames flattened into
    the input they hold nearly all of an update's multiply-adds (sac_her_dreamer: 8,251
    or 8,260 inputs, against 256 for the next layer). The parameters are the same
    objects, so optimizers built before keep working, and the state dict (its names and
    float32 values) is the one a float32 policy has: checkpoints and exported policies
    load into either."""
    swapped = []
    for name, module in list(policy.named_modules()):  # a list: the loop swaps modules
        if not isinstance(module, nn.Sequential) or len(module) == 0:
            continue
        first = module[0]
        if type(first) is not nn.Linear:
            continue
        layer = BFloat16Linear(
            first.in_features, first.out_features, bias=first.bias is not None, device="meta"
        )
        layer.weight, layer.bias = first.weight, first.bias
        module[0] = layer
        swapped.append(f"{name}.0")
    return swapped
