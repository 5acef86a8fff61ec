"""``bench sampler``: does the dream see the future, and how fast?

On pairs of the validation episodes (never trained on) it scores, against the true
I_{t+k}: the trivial copy-current baseline (Î = I_t), DDPM with all training steps
(on a subset: it is slow), and DDIM and DPM-Solver++ at a few step counts. Scores are
PSNR, SSIM and MSE on [0, 1] intensities, per frame then averaged, over the whole
frame and over the moving region (pixels whose intensity changes by more than
``--moving-threshold`` between I_t and I_{t+k}, where copy-current is wrong by
construction). Speed is milliseconds per imagined subgoal at batch 1 and batch 8.

A table, then one JSON line: ``{"default": {...}, "rows": [...], ...}``.
"""

from __future__ import annotations

import argparse
import importlib
import math
import time
from collections.abc import Sequence
from typing import Any

import torch
from torchmetrics.functional.image import structural_similarity_index_measure

from src.diffusion.predictor import SubgoalPredictor
from src.utils.report import emit_report

TIMING_BATCH = 8
COLUMNS = ("sampler", "steps", "pairs", "psnr", "psnr_moving", "ssim", "mse", "ms_b1", "ms_b8")


# Used when neither the command line nor the checkpoint says (FramePairDataModule's).
DATA_DEFAULTS = {
    "dataset_id": "dreamer/kitchen-expert-v0",
    "k": 5,
    "num_episodes": 5,
    "tasks": None,
    "val_fraction": 0.2,
    "split_seed": 0,
    "render_preset": "fast",
}
UNSET = object()


def _episode_count(value: str) -> int | None:
    return None if value.lower() in ("all", "null", "none") else int(value)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m src.cli bench sampler", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--checkpoint", required=True, help=".ckpt or .safetensors export")
    # Data settings default to those recorded in the checkpoint (the model's own
    # training data and split), so "validation episodes" means the ones it never saw.
    parser.add_argument("--dataset", default=UNSET, help="Minari id (default: the model's)")
    parser.add_argument("--k", type=int, default=UNSET, help="frames between I_t and I_{t+k}")
    parser.add_argument("--num-episodes", type=_episode_count, default=UNSET, help="N or 'all'")
    parser.add_argument("--tasks", nargs="*", default=UNSET)
    parser.add_argument("--val-fraction", type=float, default=UNSET)
    parser.add_argument("--split-seed", type=int, default=UNSET)
    parser.add_argument("--render-preset", default=UNSET)
    parser.add_argument("--cache-dir", default=".cache/frame_pairs")
    parser.add_argument(
        "--datamodule",
        default="src.data.FramePairDataModule",
        help="class path of the data module whose val split is scored",
    )
    parser.add_argument("--pairs", type=int, default=64, help="validation pairs to score")
    parser.add_argument("--ddpm-pairs", type=int, default=8, help="subset scored by DDPM")
    parser.add_argument("--ddpm-steps", type=int, default=None, help="default: all (T)")
    parser.add_argument("--samplers", nargs="+", default=["ddim", "dpmsolver"])
    parser.add_argument("--steps", nargs="+", type=int, default=[5, 10, 25, 50])
    parser.add_argument("--default-sampler", default="ddim")
    parser.add_argument("--default-steps", type=int, default=10)
    parser.add_argument("--moving-threshold", type=float, default=0.1)
    parser.add_argument("--timing-repeats", type=int, default=3, help="batch-1 timing runs")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="auto")
    parser.add_argument("--precision", default="32", choices=["32", "bf16"])
    return parser


def load_validation_pairs(
    datamodule: str, image_size: int, pairs: int, **datamodule_kwargs: Any
) -> tuple[torch.Tensor, torch.Tensor]:
    """The first ``pairs`` (current, future) pairs of the data module's val split."""
    module_name, class_name = datamodule.rsplit(".", 1)
    data_class = getattr(importlib.import_module(module_name), class_name)
    data = data_class(image_size=image_size, **datamodule_kwargs)
    data.prepare_data()
    data.setup("validate")
    currents, futures, seen = [], [], 0
    for current, future in data.val_dataloader():
        currents.append(current)
        futures.append(future)
        seen += current.shape[0]
        if seen >= pairs:
            break
    if not currents:
        raise ValueError(f"the validation split of {datamodule_kwargs} has no pairs")
    return torch.cat(currents)[:pairs], torch.cat(futures)[:pairs]


def score(
    imagined: torch.Tensor, current: torch.Tensor, future: torch.Tensor, moving_threshold: float
) -> dict[str, float]:
    """Frame-averaged PSNR / SSIM / MSE of ``imagined`` against ``future`` (all in [-1, 1])."""
    pred, cur, true = ((x.float() + 1.0) / 2.0 for x in (imagined, current, future))
    squared = (pred - true).square()
    # A floor of 1e-10 caps a perfect frame at 100 dB instead of inf.
    psnr = -10.0 * torch.log10(squared.mean(dim=(1, 2, 3)).clamp_min(1e-10))
    moving = ((true - cur).abs() > moving_threshold).float()
    moving_pixels = moving.sum(dim=(1, 2, 3))
    has_motion = moving_pixels > 0
    moving_mse = (squared * moving).sum(dim=(1, 2, 3)) / moving_pixels.clamp_min(1.0)
    psnr_moving = -10.0 * torch.log10(moving_mse[has_motion].clamp_min(1e-10))
    ssim = structural_similarity_index_measure(pred, true, data_range=1.0, reduction="none")
    return {
        "psnr": psnr.mean().item(),
        "psnr_moving": psnr_moving.mean().item() if has_motion.any() else math.nan,
        "ssim": ssim.mean().item(),
        "mse": squared.mean().item(),
    }


def _synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def imagine_all(
    predictor: SubgoalPredictor, current: torch.Tensor, seed: int
) -> tuple[torch.Tensor, float]:
    """Imagined futures of every frame of ``current`` in batches of 8 (one seeded
    generator for all), and the ms per frame over those batches of 8."""
    generator = torch.Generator().manual_seed(seed)
    outputs, full_batch_seconds = [], []
    for i in range(0, current.shape[0], TIMING_BATCH):
        batch = current[i : i + TIMING_BATCH].to(predictor.device)
        start = time.perf_counter()
        outputs.append(predictor.predict(batch, generator=generator).cpu())
        _synchronize(predictor.device)
        if batch.shape[0] == TIMING_BATCH:
            full_batch_seconds.append(time.perf_counter() - start)
    if not full_batch_seconds:  # fewer than 8 pairs: time one batch of 8 on its own
        batch = current[torch.arange(TIMING_BATCH) % current.shape[0]].to(predictor.device)
        start = time.perf_counter()
        predictor.predict(batch, generator=generator)
        _synchronize(predictor.device)
        full_batch_seconds.append(time.perf_counter() - start)
    ms = sum(full_batch_seconds) / len(full_batch_seconds) / TIMING_BATCH * 1000.0
    return torch.cat(outputs), ms


def ms_per_subgoal_b1(predictor: SubgoalPredictor, frame: torch.Tensor, repeats: int) -> float:
    """Wall time of one uint8 frame in, one out: the env's path."""
    uint8 = ((frame[:1, 0] + 1.0) * 127.5).round().to(torch.uint8).numpy()
    start = time.perf_counter()
    for _ in range(repeats):
        predictor.predict(uint8)
    _synchronize(predictor.device)
    return (time.perf_counter() - start) / repeats * 1000.0


def run_benchmark(
    predictor: SubgoalPredictor,
    current: torch.Tensor,
    future: torch.Tensor,
    samplers: Sequence[str],
    steps: Sequence[int],
    ddpm_pairs: int,
    ddpm_steps: int,
    moving_threshold: float,
    timing_repeats: int,
    seed: int,
    default: tuple[str, int],
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Rows for the table and the targets (default sampler vs copy and vs DDPM).

    ``ms_b8`` is timed on the scoring pass itself (batches of 8), ``ms_b1`` on
    ``timing_repeats`` single frames; DDPM, at T network calls a frame, is scored on
    the first ``ddpm_pairs`` pairs and timed on one single frame.
    """
    rows = [
        {
            "sampler": "copy",
            "steps": 0,
            "pairs": current.shape[0],
            **score(current, current, future, moving_threshold),
            "ms_b1": 0.0,
            "ms_b8": 0.0,
        }
    ]

    def measure(sampler: str, n_steps: int, pairs: int, repeats: int) -> dict[str, Any]:
        predictor.set_sampler(sampler, n_steps)
        imagined, ms_b8 = imagine_all(predictor, current[:pairs], seed)
        return {
            "sampler": sampler,
            "steps": n_steps,
            "pairs": pairs,
            **score(imagined, current[:pairs], future[:pairs], moving_threshold),
            "ms_b1": ms_per_subgoal_b1(predictor, current, repeats),
            "ms_b8": ms_b8,
        }

    # Warm-up (allocator, kernels) so that the first timed row is not penalised.
    predictor.set_sampler("ddim", 1)
    imagine_all(predictor, current[:TIMING_BATCH], seed)
    for sampler in samplers:
        for n_steps in steps:
            rows.append(measure(sampler, n_steps, current.shape[0], timing_repeats))
    default_sampler, default_steps = default
    if not any((r["sampler"], r["steps"]) == default for r in rows):
        rows.append(measure(default_sampler, default_steps, current.shape[0], timing_repeats))
    chosen = next(r for r in rows if (r["sampler"], r["steps"]) == default)
    rows.insert(1, measure("ddpm", ddpm_steps, ddpm_pairs, 1))
    ddpm = rows[1]
    # The DDPM comparison needs the default sampler on DDPM's own subset and seed.
    predictor.set_sampler(default_sampler, default_steps)
    on_subset = score(
        imagine_all(predictor, current[:ddpm_pairs], seed)[0],
        current[:ddpm_pairs],
        future[:ddpm_pairs],
        moving_threshold,
    )
    copy = rows[0]
    targets = {
        "beats_copy_psnr": chosen["psnr"] > copy["psnr"],
        "beats_copy_psnr_moving": chosen["psnr_moving"] > copy["psnr_moving"],
        "psnr_gain_over_copy": chosen["psnr"] - copy["psnr"],
        "psnr_moving_gain_over_copy": chosen["psnr_moving"] - copy["psnr_moving"],
        "psnr_gap_to_ddpm_on_subset": ddpm["psnr"] - on_subset["psnr"],
        "within_0.5db_of_ddpm": ddpm["psnr"] - on_subset["psnr"] <= 0.5,
        "compute_ratio_vs_ddpm": ddpm_steps / default_steps,
    }
    return rows, targets


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    predictor = SubgoalPredictor.from_checkpoint(
        args.checkpoint, device=args.device, precision=args.precision
    )
    given = {
        "dataset_id": args.dataset,
        "k": args.k,
        "num_episodes": args.num_episodes,
        "tasks": args.tasks,
        "val_fraction": args.val_fraction,
        "split_seed": args.split_seed,
        "render_preset": args.render_preset,
    }
    data = {
        key: given[key]
        if given[key] is not UNSET
        else predictor.data_config.get(key, DATA_DEFAULTS[key])
        for key in DATA_DEFAULTS
    }
    current, future = load_validation_pairs(
        args.datamodule,
        predictor.image_size,
        args.pairs,
        **data,
        cache_dir=args.cache_dir,
        batch_size=TIMING_BATCH,
    )
    ddpm_steps = args.ddpm_steps or predictor.noise_scheduler_config["num_train_timesteps"]
    rows, targets = run_benchmark(
        predictor,
        current,
        future,
        samplers=args.samplers,
        steps=args.steps,
        ddpm_pairs=min(args.ddpm_pairs, current.shape[0]),
        ddpm_steps=ddpm_steps,
        moving_threshold=args.moving_threshold,
        timing_repeats=args.timing_repeats,
        seed=args.seed,
        default=(args.default_sampler, args.default_steps),
    )
    moving_fraction = ((future - current).abs() / 2.0 > args.moving_threshold).float().mean()
    summary = {
        "default": {"sampler": args.default_sampler, "steps": args.default_steps},
        "rows": rows,
        "targets": targets,
        "checkpoint": str(args.checkpoint),
        "dataset": data["dataset_id"],
        "num_episodes": data["num_episodes"],
        "image_size": predictor.image_size,
        "precision": args.precision,
        "moving_threshold": args.moving_threshold,
        "moving_fraction": moving_fraction.item(),
        "device": str(predictor.device),
    }
    emit_report(summary, rows, COLUMNS)
    return 0
