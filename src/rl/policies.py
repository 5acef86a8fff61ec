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


class _InputProduct(torch.autograd.Function):
    """``F.linear`` in ``dtype`` whose input gradient skips the first ``grad_free``
    columns (zero there): :class:`InputLinear`'s product."""

    @staticmethod
    def forward(ctx, input, weight, bias, dtype, grad_free):
        # Saved cast, as autograd saves the operands of a bfloat16 product: the backward
        # products then need no second cast.
        x, w = input.to(dtype), weight.to(dtype)
        ctx.save_for_backward(x, w)
        ctx.grad_free, ctx.has_bias = grad_free, bias is not None
        ctx.input_dtype, ctx.weight_dtype = input.dtype, weight.dtype
        product = F.linear(x, w, None if bias is None else bias.to(dtype))
        return product.to(input.dtype)

    @staticmethod
    def backward(ctx, grad):
        x, w = ctx.saved_tensors
        grad = grad.to(w.dtype)
        grad_input = grad_weight = grad_bias = None
        if ctx.needs_input_grad[0]:
            grad_input = grad.new_zeros(x.shape, dtype=ctx.input_dtype)
            columns = slice(ctx.grad_free, None)
            grad_input[..., columns] = (grad @ w[:, columns]).to(ctx.input_dtype)
        if ctx.needs_input_grad[1]:
            rows = grad.reshape(-1, grad.shape[-1])
            grad_weight = (rows.T @ x.reshape(-1, x.shape[-1])).to(ctx.weight_dtype)
        if ctx.has_bias and ctx.needs_input_grad[2]:
            grad_bias = grad.reshape(-1, grad.shape[-1]).sum(0).to(ctx.weight_dtype)
        return grad_input, grad_weight, grad_bias, None, None


class InputLinear(nn.Linear):
    """The ``nn.Linear`` that reads an MLP's features, with two savings:

    - ``dtype`` bfloat16 multiplies in bfloat16, as Lightning's "bf16-mixed" does: its
      input and weights are rounded to bfloat16 for the product (accumulated in float32
      by the matmul kernels), which is rounded to bfloat16 and handed on as float32. Its
      weights, their gradients and the optimizer's state stay float32, and so do the
      layers after it.
    - ``grad_free`` > 0: the first ``grad_free`` input columns never need a gradient, so
      the input's gradient is computed for the others only (zero for these). A SAC
      critic's input is the features, then the actions; with a parameter-free features
      extractor only the actions' gradient is used (the actor's update), and it is
      9 columns of the 8,260 of sac_her_dreamer.

    With float32 and no grad-free columns it is ``nn.Linear``."""

    def __init__(self, *args, dtype: torch.dtype = torch.float32, grad_free: int = 0, **kwargs):
        super().__init__(*args, **kwargs)
        self.compute_dtype, self.grad_free = dtype, grad_free

    def forward(self, input: torch.Tensor) -> torch.Tensor:
        return _InputProduct.apply(
            input, self.weight, self.bias, self.compute_dtype, self.grad_free
        )

    def extra_repr(self) -> str:
        return f"{super().extra_repr()}, dtype={self.compute_dtype}, grad_free={self.grad_free}"


def _swap_first_linear(module: nn.Sequential, dtype: torch.dtype, grad_free: int) -> None:
    first = module[0]
    layer = InputLinear(
        first.in_features,
        first.out_features,
        bias=first.bias is not None,
        device="meta",
        dtype=dtype,
        grad_free=grad_free,
    )
    # The same parameter objects: optimizers built before keep working, and the state
    # dict (names and float32 values) is nn.Linear's, so checkpoints load either way.
    layer.weight, layer.bias = first.weight, first.bias
    module[0] = layer


def first_layers_in_bfloat16(policy: nn.Module) -> list[str]:
    """Make the first ``nn.Linear`` of every ``nn.Sequential`` in ``policy`` an
    :class:`InputLinear` in bfloat16 holding the same parameters, and return their names.

    In SB3's MLP policies those are the layers that read the features: SAC's actor, its
    critics and their targets, PPO's policy and value nets. With frames flattened into
    the input they hold nearly all of an update's multiply-adds (sac_her_dreamer: 8,251
    or 8,260 inputs, against 256 for the next layer). Checkpoints and exported policies
    load into either precision."""
    swapped = []
    for name, module in list(policy.named_modules()):  # a list: the loop swaps modules
        if not isinstance(module, nn.Sequential) or len(module) == 0:
            continue
        first = module[0]
        if isinstance(first, InputLinear):
            first.compute_dtype = torch.bfloat16
        elif type(first) is nn.Linear:
            _swap_first_linear(module, torch.bfloat16, 0)
        else:
            continue
        swapped.append(f"{name}.0")
    return swapped


def lean_actor_update(model) -> None:
    """Spare SAC's actor update the gradients it does not use.

    SB3's ``SAC.train`` backpropagates the actor's loss through the critic, and so also
    computes the critic's weight gradients (which the critic's next update zeroes before
    use) and the gradient of the critic's whole input (of which the actor uses the action
    columns). Here:

    - the critic optimizer's parameters stop requiring gradients once it has stepped, and
      start again once the actor's optimizer has: between the two lies exactly the actor's
      loss (Spinning Up freezes its Q-networks there for the same reason);
    - where the critic's features extractor has no parameters (the features are the
      observation), its first layers skip the features' columns of the input gradient.

    Every update is SB3's: the same values, computed with fewer products."""
    critic = model.critic
    held = [p for group in critic.optimizer.param_groups for p in group["params"]]

    def freeze(*_) -> None:
        for parameter in held:
            parameter.requires_grad_(False)

    def thaw(*_) -> None:
        for parameter in held:
            parameter.requires_grad_(True)

    critic.optimizer.register_step_post_hook(freeze)
    model.actor.optimizer.register_step_post_hook(thaw)
    if any(True for _ in critic.features_extractor.parameters()):
        return  # its features carry gradients of their own
    features = critic.features_extractor.features_dim
    for q_net in critic.q_networks:
        first = q_net[0]
        if isinstance(first, InputLinear):
            first.grad_free = features
        elif type(first) is nn.Linear:
            _swap_first_linear(q_net, torch.float32, features)
