"""Policy parts that SB3 does not ship, chosen by ``policy.features_extractor`` in a config."""

from __future__ import annotations

import torch
from gymnasium import spaces
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class FlattenDictExtractor(BaseFeaturesExtractor):
    """Every key of a Dict observation flattened into one vector: the paper's MLP input
    for a Dict policy (HER needs Dict observations). SB3 has already scaled uint8 frames
    to [0, 1]. Unlike NatureCNN, it works at any frame size."""

    def __init__(self, observation_space: spaces.Dict) -> None:
        super().__init__(observation_space, features_dim=spaces.flatdim(observation_space))
        self.keys = list(observation_space.spaces)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        return torch.cat([torch.flatten(observations[key], 1) for key in self.keys], dim=1)
