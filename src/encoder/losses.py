"""The training objectives of the frame encoder, as functions of embeddings and frames.

- :func:`vae_loss`: the negative ELBO of a β-VAE with a Gaussian decoder (β = 0: a
  plain autoencoder's squared error), per pixel.
- :func:`vip_loss`: Value-Implicit Pre-training (Ma et al., 2023, "VIP: Towards
  Universal Visual Reward and Representation via Value-Implicit Pre-Training"): the
  embedding distance is trained as the negative goal-conditioned value of the expert's
  episodes, V(o; g) = −‖φ(o) − φ(g)‖, with reward −1 per step, so the distance to a goal
  frame falls as the expert approaches it.
"""

from __future__ import annotations

import math

import torch

# Inside the square root: the distance's gradient is finite where two embeddings meet
# (two identical frames of a robot at rest), and the distance moves by < 1e-4.
DISTANCE_EPSILON = 1e-8


def latent_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Euclidean distance between embeddings (…, d) → (…)."""
    return torch.sqrt((a - b).square().sum(dim=-1) + DISTANCE_EPSILON)


def _log_mean_exp(values: torch.Tensor) -> torch.Tensor:
    # logsumexp − log n: VIP's log E[exp(·)] without exp overflowing for large values.
    return torch.logsumexp(values.flatten(), dim=0) - math.log(values.numel())


def vip_loss(
    start: torch.Tensor,
    current: torch.Tensor,
    following: torch.Tensor,
    goal: torch.Tensor,
    gamma: float = 0.98,
    negatives: int = 0,
    generator: torch.Generator | None = None,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """VIP's loss on a batch of episode segments, embeddings (B, d) each: the segment's
    first frame ``start``, a frame inside it ``current``, the frame after that
    ``following`` and its last frame ``goal``:

        (1 − γ) E[−V(start; g)] + log E[exp(V(o; g) − r − γ V(o′; g))],  r = −1,

    as VIP's paper and code write it. The first term pulls each segment's start toward
    its goal; the second, a soft maximum of the TD errors, pushes the distance to the goal
    to fall by at least one unit per expert step, and most where it falls least.
    ``negatives`` adds, as VIP's own code does, the same term over that many shufflings of
    the batch, where (o, o′) are another segment's frames, usually of another episode or
    time, against this goal.
    """
    if not 0.0 < gamma < 1.0:
        raise ValueError(f"gamma must be in (0, 1), got {gamma}")
    reward = -1.0
    value_start = -latent_distance(start, goal)
    value = -latent_distance(current, goal)
    value_next = -latent_distance(following, goal)
    alignment = (1.0 - gamma) * (-value_start).mean()
    temporal = _log_mean_exp(value - reward - gamma * value_next)
    loss = alignment + temporal
    stats = {"alignment": alignment.detach(), "temporal": temporal.detach()}
    if negatives > 0:
        batch = current.shape[0]
        device = generator.device if generator is not None else current.device
        shuffled = []
        for _ in range(negatives):
            order = torch.randperm(batch, generator=generator, device=device).to(current.device)
            value_other = -latent_distance(current[order], goal)
            value_other_next = -latent_distance(following[order], goal)
            shuffled.append(value_other - reward - gamma * value_other_next)
        negative = _log_mean_exp(torch.cat(shuffled))
        loss = loss + negative
        stats["negative"] = negative.detach()
    return loss, stats


def vae_loss(
    reconstruction: torch.Tensor,
    frames: torch.Tensor,
    mean: torch.Tensor,
    log_variance: torch.Tensor | None,
    beta: float,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """(Σ_pixels (x̂ − x)² + β KL(q(z | x) ‖ N(0, I))) per frame, divided by the pixel
    count and averaged over the batch: the negative ELBO of a Gaussian decoder of variance
    1/2 when β = 1, a β-VAE (Higgins et al., 2017) otherwise, and the mean squared error
    of a plain autoencoder when β = 0 (or there is no ``log_variance``). Dividing by the
    pixel count keeps the loss on the scale of an MSE whatever the frame size, and leaves
    β's meaning as it is."""
    pixels = frames[0].numel()
    squared = (reconstruction.float() - frames.float()).square().flatten(1).sum(dim=1)
    stats = {"mse": squared.mean().detach() / pixels}
    if log_variance is None or beta == 0.0:
        return squared.mean() / pixels, stats
    kl = -0.5 * (1.0 + log_variance - mean.square() - log_variance.exp()).sum(dim=1)
    stats["kl"] = kl.mean().detach()
    return (squared + beta * kl).mean() / pixels, stats
