"""How a dream is scored against the true I_{t+k}: the one definition of each score.

Frames come in as the model makes them, float (B, C, H, W) in [-1, 1]; the scores are on
[0, 1] intensities (:func:`intensities`), so PSNR and MSE read like image-quality numbers
elsewhere. Every score is per frame, then averaged over frames (:func:`mean_score`).

- **PSNR** (:func:`frame_psnr`): 10 log10(1 / MSE) over the whole frame, capped at
  100 dB (:data:`MAX_PSNR_DB`) so that an exact copy counts as a number, not inf.
- **Moving-region PSNR** (:func:`moving_psnr`): the same over the pixels whose intensity
  changes by more than a threshold between I_t and I_{t+k} (:func:`moving_mask`), where
  copying I_t is wrong by construction; NaN for a pair in which nothing moves.
- **Task direction** (:func:`nearest_dream`, :func:`task_direction_score`): from one
  state and one noise, the model dreams toward each task still to do; the state counts
  as a hit when the dream toward the task in progress is the nearest (MSE) to the true
  I_{t+k}. The score is the fraction of hits; chance is the mean of 1 / tasks left.

``bench sampler``, the ``dreams`` gallery and ``quickstart`` score with these functions;
the LightningModule's val/test metrics come from :func:`dream_metrics`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch

# 10 log10(1 / 1e-10): the MSE floor caps a perfect frame at 100 dB.
MSE_FLOOR = 1e-10
MAX_PSNR_DB = -10.0 * math.log10(MSE_FLOOR)


def intensities(frames: torch.Tensor) -> torch.Tensor:
    """[-1, 1] frames → float32 [0, 1] intensities (not clamped: the samplers already
    keep dreams in range, and the data's frames are in range)."""
    return (frames.float() + 1.0) / 2.0


def _decibels(mse: torch.Tensor) -> torch.Tensor:
    return -10.0 * torch.log10(mse.clamp_min(MSE_FLOOR))


def frame_psnr(pred: torch.Tensor, true: torch.Tensor) -> torch.Tensor:
    """PSNR (dB) of each frame of ``pred`` against ``true`` (B, ...), [0, 1] intensities,
    computed in their dtype, capped at :data:`MAX_PSNR_DB`.

    torchmetrics' ``peak_signal_noise_ratio(..., data_range=1.0, reduction="none",
    dim=(1, 2, 3))`` is the same definition, but it computes (2 ln R − ln MSE) · 10 / ln 10
    with float32 constants: on float32 frames above 64 dB it differs from this log10 by up
    to 2 float32 ulps (1.5e-5 dB, found on 20,000 random frames), and it returns inf for
    an exact copy. This keeps the numbers ``bench sampler`` has always reported."""
    squared = (pred - true).square()
    return _decibels(squared.mean(dim=tuple(range(1, squared.ndim))))


def moving_mask(current: torch.Tensor, future: torch.Tensor, threshold: float) -> torch.Tensor:
    """Bool: the pixels whose [0, 1] intensity changes by more than ``threshold`` from
    ``current`` to ``future``."""
    return (future - current).abs() > threshold


def moving_psnr(pred: torch.Tensor, true: torch.Tensor, moving: torch.Tensor) -> torch.Tensor:
    """PSNR (dB) of each frame (B, C, H, W) over its ``moving`` pixels only, capped as
    :func:`frame_psnr`; NaN for a frame without moving pixels.

    Our own: torchmetrics' PSNR has no mask, and an MSE over a varying number of pixels
    per frame is not a reduction over fixed dimensions."""
    moving = moving.float()
    moving_pixels = moving.sum(dim=(1, 2, 3))
    squared = (pred - true).square()
    moving_mse = (squared * moving).sum(dim=(1, 2, 3)) / moving_pixels.clamp_min(1.0)
    return torch.where(moving_pixels > 0, _decibels(moving_mse), torch.nan)


def per_pair_scores(
    imagined: torch.Tensor, current: torch.Tensor, future: torch.Tensor, moving_threshold: float
) -> dict[str, torch.Tensor]:
    """Per-frame PSNR, moving-region PSNR (NaN without motion), SSIM and MSE (all in
    [-1, 1] in, scores on [0, 1] intensities)."""
    # Imported here: torchmetrics takes seconds to import, and the gallery and
    # quickstart, which score PSNR alone, do without it.
    from torchmetrics.functional.image import structural_similarity_index_measure

    pred, cur, true = (intensities(x) for x in (imagined, current, future))
    moving = moving_mask(cur, true, moving_threshold)
    ssim = structural_similarity_index_measure(pred, true, data_range=1.0, reduction="none")
    return {
        "psnr": frame_psnr(pred, true),
        "psnr_moving": moving_psnr(pred, true, moving),
        "ssim": ssim,
        "mse": (pred - true).square().mean((1, 2, 3)),
    }


def mean_score(values: torch.Tensor) -> float:
    """The mean over frames, leaving out NaN (a moving-region PSNR without motion);
    NaN when nothing is left."""
    values = values[~values.isnan()]
    return values.mean().item() if values.numel() else math.nan


def score(
    imagined: torch.Tensor, current: torch.Tensor, future: torch.Tensor, moving_threshold: float
) -> dict[str, float]:
    """Frame-averaged PSNR / SSIM / MSE of ``imagined`` against ``future`` (all in [-1, 1])."""
    scores = per_pair_scores(imagined, current, future, moving_threshold)
    return {name: mean_score(values) for name, values in scores.items()}


def nearest_dream(dreams: torch.Tensor, truth: torch.Tensor) -> int:
    """Index of the dream of ``dreams`` (N, C, H, W) nearest (MSE) to ``truth``
    (1, C, H, W)."""
    distance = (dreams - truth).square().mean(dim=(1, 2, 3))
    return int(distance.argmin())


def task_direction_score(hits: Sequence[bool], tasks_left: Sequence[int]) -> dict[str, Any]:
    """The task-direction score of states, given for each whether the dream toward its
    task in progress was the nearest (``hits``) and how many tasks it had left: the
    fraction of hits, the number of states and chance (the mean of 1 / tasks left);
    None for no states."""
    if len(hits) != len(tasks_left):
        raise ValueError(f"{len(hits)} hits for {len(tasks_left)} states")
    return {
        "task_direction": float(np.mean(hits)) if len(hits) else None,
        "task_direction_states": len(hits),
        "task_direction_chance": (
            float(np.mean([1.0 / n for n in tasks_left])) if len(tasks_left) else None
        ),
    }


def dream_metrics():
    """The LightningModule's val/test image metrics (a torchmetrics ``MetricCollection``
    of PSNR, SSIM and MSE on [0, 1] intensities), PSNR per frame then averaged over the
    epoch, as :func:`frame_psnr` and :func:`mean_score` average.

    torchmetrics' own PSNR, not :func:`frame_psnr`: it accumulates over the epoch's
    batches (and devices), and val/psnr picks and names the checkpoints
    (``epoch=…-psnr=….ckpt``), so its values stay those of every earlier run: no 100 dB
    cap (an exact frame, which a dream never is, gives inf) and up to 2 float32 ulps
    from :func:`frame_psnr`."""
    from torchmetrics import MeanSquaredError, MetricCollection
    from torchmetrics.image import PeakSignalNoiseRatio, StructuralSimilarityIndexMeasure

    return MetricCollection(
        {
            "psnr": PeakSignalNoiseRatio(data_range=1.0, dim=(1, 2, 3)),
            "ssim": StructuralSimilarityIndexMeasure(data_range=1.0),
            "mse": MeanSquaredError(),
        }
    )
