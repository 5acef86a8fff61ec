"""Samplers: diffusers schedulers built from the training schedule, and the sampling loop.

Training fixes one noise schedule (a ``DDPMScheduler`` config: T, betas, clipping,
prediction type). Every sampler is built from that same config, so DDPM, DDIM and
DPM-Solver++ walk the schedule the network was trained on and differ only in how
many steps they take and how they step.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import torch
from torch import nn

# diffusers is imported where a scheduler is made or a sample drawn, not with this
# module: importing it loads torch._dynamo and scipy.stats, seconds that every process
# importing the env would pay, those that never dream included (ppo_state's workers,
# a sweep's trials, the commands that only read results).
if TYPE_CHECKING:
    from diffusers import DDPMScheduler
    from diffusers.schedulers.scheduling_utils import SchedulerMixin

SAMPLERS = ("ddpm", "ddim", "dpmsolver")
# What the diffusion process generates: the future frame itself (the paper), or the
# change from the current frame, halved into [-1, 1]. With "residual", a model that
# has learnt nothing yet imagines "nothing moves" (copy-current) instead of noise, and
# its capacity goes to the few pixels that do move (about 6% at k = 5 here).
PREDICTION_TARGETS = ("frame", "residual")


def check_prediction_target(target: str) -> str:
    if target not in PREDICTION_TARGETS:
        raise ValueError(f"prediction_target must be one of {PREDICTION_TARGETS}, got {target!r}")
    return target


def diffusion_target(current: torch.Tensor, future: torch.Tensor, target: str) -> torch.Tensor:
    """The clean sample x0 the diffusion model learns to generate, in [-1, 1]."""
    return future if check_prediction_target(target) == "frame" else (future - current) / 2.0


def frame_from_sample(current: torch.Tensor, sample: torch.Tensor, target: str) -> torch.Tensor:
    """The imagined frame in [-1, 1] from a generated x0 (inverse of :func:`diffusion_target`)."""
    if check_prediction_target(target) == "frame":
        return sample.clamp(-1.0, 1.0)
    return (current + 2.0 * sample.clamp(-1.0, 1.0)).clamp(-1.0, 1.0)


# What the network outputs: the noise ε (the paper), or the clean sample x0 itself.
PREDICTION_TYPES = ("epsilon", "sample")


def make_training_scheduler(
    num_train_timesteps: int = 1000,
    beta_start: float = 1e-4,
    beta_end: float = 0.02,
    beta_schedule: str = "linear",
    prediction_type: str = "epsilon",
) -> DDPMScheduler:
    """The paper's forward process; ``clip_sample`` keeps x0 estimates in [-1, 1].

    ``prediction_type`` travels in the scheduler's config, so every sampler built from
    it (:func:`make_scheduler`) reads the network's output the same way."""
    from diffusers import DDPMScheduler

    if prediction_type not in PREDICTION_TYPES:
        raise ValueError(
            f"prediction_type must be one of {PREDICTION_TYPES}, got {prediction_type!r}"
        )
    return DDPMScheduler(
        num_train_timesteps=num_train_timesteps,
        beta_start=beta_start,
        beta_end=beta_end,
        beta_schedule=beta_schedule,
        prediction_type=prediction_type,
        clip_sample=True,
        clip_sample_range=1.0,
    )


def make_scheduler(sampler: str, training_config: Mapping[str, Any]) -> SchedulerMixin:
    """A fresh scheduler for ``sampler`` on the schedule described by ``training_config``.

    Schedulers keep per-run state (timesteps, DPM-Solver's history), so each caller that
    samples gets its own instance.
    """
    from diffusers import DDIMScheduler, DDPMScheduler, DPMSolverMultistepScheduler

    # Naming the source class lets diffusers drop DDPM-only keys (clip_sample, ...)
    # silently instead of warning about them on every call.
    config = {"_class_name": DDPMScheduler.__name__, **training_config}
    if sampler == "ddpm":
        return DDPMScheduler.from_config(config)
    if sampler == "ddim":
        # "trailing" spacing starts at t = T-1 (pure noise, as trained); the default
        # "leading" spacing starts at T - T/steps, which at 10 steps skips the noisiest
        # tenth of the schedule and leaves visible noise in the result.
        return DDIMScheduler.from_config(config, timestep_spacing="trailing")
    if sampler == "dpmsolver":
        # DPM-Solver has no clip_sample; thresholding with sample_max_value 1 clamps its
        # x0 estimates to [-1, 1], the same thing clip_sample does for DDPM and DDIM.
        return DPMSolverMultistepScheduler.from_config(
            config,
            algorithm_type="dpmsolver++",
            solver_order=2,
            timestep_spacing="trailing",
            thresholding=True,
            sample_max_value=1.0,
        )
    raise ValueError(f"unknown sampler {sampler!r}; choose one of {', '.join(SAMPLERS)}")


def sample_subgoal(
    net: nn.Module,
    scheduler: SchedulerMixin,
    current: torch.Tensor,
    num_inference_steps: int,
    generator: torch.Generator | None = None,
    prediction_target: str = "frame",
    task: torch.Tensor | None = None,
    guidance_scale: float = 1.0,
    null_task: int | None = None,
) -> torch.Tensor:
    """Imagine I_{t+k} for each frame of ``current`` (B, C, H, W) in [-1, 1].

    ``net(noisy_future, t, current, task)`` predicts ε or x0, as the scheduler's config
    says. ``task`` holds class ids (B,) of a task-conditioned network (None: the null
    task). A ``guidance_scale`` w ≠ 1 applies classifier-free guidance,
    out_null + w · (out_task − out_null), which needs ``null_task`` and costs a second
    network pass (batched with the first); both ε and x0 outputs are affine in x_t, so
    the same combination serves either. The initial noise and any sampler noise come
    from ``generator``, so a seeded generator gives the same images on every call (a
    CPU generator also works for a model on another device).
    """
    if num_inference_steps < 1:
        raise ValueError(f"num_inference_steps must be >= 1, got {num_inference_steps}")
    guided = task is not None and guidance_scale != 1.0
    if guided and null_task is None:
        raise ValueError("classifier-free guidance needs the network's null_task id")
    from diffusers.utils.torch_utils import randn_tensor

    scheduler.set_timesteps(num_inference_steps, device=current.device)
    sample = randn_tensor(
        current.shape, generator=generator, device=current.device, dtype=current.dtype
    )
    sample = sample * scheduler.init_noise_sigma
    if guided:
        both_current = torch.cat([current, current])
        both_tasks = torch.cat([task, torch.full_like(task, null_task)])
    for t in scheduler.timesteps:
        model_input = scheduler.scale_model_input(sample, t)
        # Under autocast the network answers in bfloat16; the update stays in float32.
        if guided:
            both = net(torch.cat([model_input, model_input]), t, both_current, both_tasks)
            with_task, without = both.to(sample.dtype).chunk(2)
            output = without + guidance_scale * (with_task - without)
        else:
            output = net(model_input, t, current, task).to(sample.dtype)
        sample = scheduler.step(output, t, sample, generator=generator).prev_sample
    return frame_from_sample(current, sample, prediction_target).to(current.dtype)
