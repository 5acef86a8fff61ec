"""``bench sampler``: does the dream see the future, toward the asked task, and how fast?

On held-out pairs (the model's validation episodes, or its test episodes with
``--split test``; never trained on), spread evenly over every episode of the split, it
scores against the true I_{t+k}: the trivial copy-current baseline (Î = I_t), DDPM with
all training steps (on a subset: it is slow), and DDIM and DPM-Solver++ at a few step
counts. Scores are PSNR, SSIM and MSE on [0, 1] intensities, per frame then averaged,
over the whole frame and over the moving region (pixels whose intensity changes by more
than ``--moving-threshold`` between I_t and I_{t+k}, where copy-current is wrong by
construction; the scores are src/diffusion/metrics.py's). Speed is milliseconds per
imagined subgoal at batch 1 and batch 8 for each row, and for the default sampler (the
env's, from ``INFERENCE_DEFAULTS``, unless told otherwise) the cost of one batch-1 dream:
``gflops`` (``torch.utils.flop_counter``) and ``ms_per_dream`` (median over
``--timing_repeats`` rounds).

Several ``--checkpoint``s are scored on the same held-out pairs (the first model's data
and split) in one run, their ``ms_per_dream`` timed in turns within each round, so that a
cheaper model is compared with the one it replaces on equal terms.

A task-conditioned model dreams toward the task in progress of each pair. On kitchen
frame pairs the report adds, for the default sampler, the scores per task in progress
beside copy-current's, and the **task-direction score**: on held-out states where
several of the episode's tasks are still to be done, the fraction whose dream toward the
task in progress is closer to the true I_{t+k} than the dream toward every other
remaining task (same noise for each; chance is the mean of 1 / tasks left).

A table, then one JSON line: ``{"default": {...}, "rows": [...], "per_task": {...},
"task_direction": ..., "gflops": ..., "ms_per_dream": ..., ...}`` for the first model,
and with several models ``"models": [{"checkpoint", "gflops", "ms_per_dream", "psnr",
"psnr_moving", "task_direction", "report"}, ...]`` (``report``: that model's own keys).
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import time
from collections.abc import Sequence
from typing import Any

import torch

from src.bench.held_out import HeldOutPairs, load_held_out_pairs, spread
from src.bench.options import non_negative_int, positive_int
from src.diffusion.cost import dream_gflop, interleaved_ms, predict_call
from src.diffusion.metrics import (
    intensities,
    mean_score,
    moving_mask,
    nearest_dream,
    per_pair_scores,
    score,
    task_direction_score,
)
from src.diffusion.predictor import (
    DATA_CONFIG_KEYS,
    INFERENCE_DEFAULTS,
    PRECISIONS,
    RUNTIMES,
    SHIPPED_CHECKPOINT,
    SubgoalPredictor,
)
from src.utils.frames import unit_range_to_frames
from src.utils.precision import cpu_description
from src.utils.report import emit_report, format_table

TIMING_BATCH = 8
COLUMNS = ("sampler", "steps", "pairs", "psnr", "psnr_moving", "ssim", "mse", "ms_b1", "ms_b8")
TASK_COLUMNS = ("task", "pairs", "psnr", "psnr_moving", "copy_psnr", "copy_psnr_moving")
UNSET = object()


def episode_count(value: str) -> int | None:
    """``--num_episodes``: a count ≥ 1, or all of them (``all``)."""
    if value.lower() in ("all", "null", "none"):
        return None
    try:
        count = int(value)
    except ValueError:
        count = 0
    if count < 1:
        raise argparse.ArgumentTypeError(f"a number of episodes ≥ 1, or all; got {value!r}")
    return count


def _data_class(class_path: str) -> type:
    """The data module class ``--datamodule`` names, or ``ValueError`` saying why not."""
    module_name, _, class_name = class_path.rpartition(".")
    try:
        found = getattr(importlib.import_module(module_name), class_name) if module_name else None
    except (ImportError, AttributeError):
        found = None
    if not isinstance(found, type):
        raise ValueError(
            f"--datamodule {class_path}: no such class; name one by its class path, such as "
            "src.data.FramePairDataModule"
        )
    return found


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m src.cli bench sampler", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument(
        "--checkpoint",
        nargs="+",
        # The env's default model (SHIPPED_CHECKPOINT), which follows the default: this
        # bench scores what DreamerKitchen-v0 dreams unless told otherwise, with its
        # inference defaults below. Runs of the default before 2026-12-24 scored
        # subgoal_cpu: --checkpoint checkpoints/subgoal_cpu.safetensors scores it again.
        default=[str(SHIPPED_CHECKPOINT)],
        help=".ckpt or .safetensors exports (default: the env's default model); several are "
        "scored on the same held-out pairs (the first one's data and split) in one run",
    )
    # Data settings default to those recorded in the checkpoint (the model's own
    # training data and split), so "held-out episodes" means the ones it never saw.
    parser.add_argument("--dataset", default=UNSET, help="Minari id (default: the model's)")
    parser.add_argument("--k", type=int, default=UNSET, help="frames between I_t and I_{t+k}")
    parser.add_argument(
        "--num_episodes", "--num-episodes", type=episode_count, default=UNSET, help="N or 'all'"
    )
    parser.add_argument("--tasks", nargs="*", default=UNSET)
    parser.add_argument("--val_fraction", "--val-fraction", type=float, default=UNSET)
    parser.add_argument("--test_fraction", "--test-fraction", type=float, default=UNSET)
    parser.add_argument("--split_seed", "--split-seed", type=int, default=UNSET)
    parser.add_argument("--render_preset", "--render-preset", default=UNSET)
    parser.add_argument("--split", choices=["val", "test"], default="val", help="held-out split")
    parser.add_argument("--cache_dir", "--cache-dir", default=".cache/frame_pairs")
    parser.add_argument(
        "--datamodule",
        default="src.data.FramePairDataModule",
        help="class path of the data module whose held-out split is scored",
    )
    parser.add_argument(
        "--pairs", type=positive_int, default=128, help="held-out pairs, spread over the split"
    )
    parser.add_argument(
        "--ddpm_pairs",
        "--ddpm-pairs",
        type=non_negative_int,
        default=8,
        help="subset scored by DDPM (0: skip)",
    )
    parser.add_argument(
        "--ddpm_steps", "--ddpm-steps", type=positive_int, default=None, help="default: all (T)"
    )
    parser.add_argument("--samplers", nargs="+", default=["ddim", "dpmsolver"])
    parser.add_argument("--steps", nargs="+", type=positive_int, default=[1, 2, 5, 10])
    # The env's own sampler by default: the row the targets and the cost refer to.
    parser.add_argument(
        "--default_sampler", "--default-sampler", default=INFERENCE_DEFAULTS["sampler"]
    )
    parser.add_argument(
        "--default_steps", "--default-steps", type=positive_int, default=INFERENCE_DEFAULTS["steps"]
    )
    parser.add_argument(
        "--guidance_scale",
        "--guidance-scale",
        type=float,
        default=INFERENCE_DEFAULTS["guidance_scale"],
        help="classifier-free guidance of task-conditioned dreams (1: none)",
    )
    parser.add_argument(
        "--condition",
        choices=["task", "none"],
        default=None,
        help="dream toward each pair's task, or without a task (default: task if the model "
        "is task-conditioned)",
    )
    parser.add_argument(
        "--direction_pairs",
        "--direction-pairs",
        type=non_negative_int,
        default=64,
        help="held-out states with ≥ 2 tasks left for the task-direction score (0: skip)",
    )
    parser.add_argument("--moving_threshold", "--moving-threshold", type=float, default=0.1)
    parser.add_argument(
        "--timing_repeats",
        "--timing-repeats",
        type=positive_int,
        default=10,
        help="batch-1 timing runs per row, and rounds of the models' ms_per_dream",
    )
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--device", default="auto")
    parser.add_argument(
        "--precision",
        default=INFERENCE_DEFAULTS["precision"],
        choices=PRECISIONS,
        help="32 (the env's default) or bf16; auto: bf16 where the device has bfloat16 "
        "units, else 32",
    )
    parser.add_argument(
        "--runtime",
        default=INFERENCE_DEFAULTS["runtime"],
        choices=RUNTIMES,
        help="what runs the network: auto (the env's default: ONNX Runtime for float32 on "
        "the CPU, else PyTorch), torch or onnx",
    )
    return parser


def _synchronize(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def imagine_all(
    predictor: SubgoalPredictor,
    current: torch.Tensor,
    seed: int,
    tasks: Sequence[str | None] | None = None,
) -> tuple[torch.Tensor, float]:
    """Imagined futures of every frame of ``current`` in batches of 8 (one seeded
    generator for all), toward ``tasks`` if given, and the ms per frame over those
    batches of 8."""
    generator = torch.Generator().manual_seed(seed)
    outputs, full_batch_seconds = [], []
    for i in range(0, current.shape[0], TIMING_BATCH):
        batch = current[i : i + TIMING_BATCH].to(predictor.device)
        batch_tasks = tasks[i : i + TIMING_BATCH] if tasks is not None else None
        start = time.perf_counter()
        outputs.append(predictor.predict(batch, generator=generator, tasks=batch_tasks).cpu())
        _synchronize(predictor.device)
        if batch.shape[0] == TIMING_BATCH:
            full_batch_seconds.append(time.perf_counter() - start)
    if not full_batch_seconds:  # fewer than 8 pairs: time one batch of 8 on its own
        repeat = torch.arange(TIMING_BATCH) % current.shape[0]
        batch_tasks = [tasks[int(i)] for i in repeat] if tasks is not None else None
        start = time.perf_counter()
        predictor.predict(current[repeat].to(predictor.device), generator, tasks=batch_tasks)
        _synchronize(predictor.device)
        full_batch_seconds.append(time.perf_counter() - start)
    ms = sum(full_batch_seconds) / len(full_batch_seconds) / TIMING_BATCH * 1000.0
    return torch.cat(outputs), ms


def ms_per_subgoal_b1(
    predictor: SubgoalPredictor, frame: torch.Tensor, repeats: int, task: str | None
) -> float:
    """Wall time of one uint8 frame in, one out: the env's path."""
    uint8 = unit_range_to_frames(frame[:1]).numpy()
    tasks = [task] if task is not None else None
    start = time.perf_counter()
    for _ in range(repeats):
        predictor.predict(uint8, tasks=tasks)
    _synchronize(predictor.device)
    return (time.perf_counter() - start) / repeats * 1000.0


def run_benchmark(
    predictor: SubgoalPredictor,
    held_out: HeldOutPairs,
    samplers: Sequence[str],
    steps: Sequence[int],
    ddpm_pairs: int,
    ddpm_steps: int,
    moving_threshold: float,
    timing_repeats: int,
    seed: int,
    default: tuple[str, int],
    tasks: Sequence[str | None] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any], torch.Tensor]:
    """Rows for the table, the targets (default sampler vs copy and vs DDPM) and the
    default sampler's dreams.

    ``ms_b8`` is timed on the scoring pass itself (batches of 8), ``ms_b1`` on
    ``timing_repeats`` single frames; DDPM, at T network calls a frame, is scored on
    the first ``ddpm_pairs`` pairs (none when 0) and timed on one single frame.
    """
    current, future = held_out.current, held_out.future
    first_task = tasks[0] if tasks else None
    rows = [
        {
            "sampler": "copy",
            "steps": 0,
            "pairs": len(held_out),
            **score(current, current, future, moving_threshold),
            "ms_b1": 0.0,
            "ms_b8": 0.0,
        }
    ]
    dreams: dict[tuple[str, int], torch.Tensor] = {}

    def measure(sampler: str, n_steps: int, pairs: int, repeats: int) -> dict[str, Any]:
        predictor.set_sampler(sampler, n_steps)
        pair_tasks = tasks[:pairs] if tasks is not None else None
        imagined, ms_b8 = imagine_all(predictor, current[:pairs], seed, pair_tasks)
        if pairs == len(held_out):
            dreams[sampler, n_steps] = imagined
        return {
            "sampler": sampler,
            "steps": n_steps,
            "pairs": pairs,
            **score(imagined, current[:pairs], future[:pairs], moving_threshold),
            "ms_b1": ms_per_subgoal_b1(predictor, current, repeats, first_task),
            "ms_b8": ms_b8,
        }

    # Warm-up (allocator, kernels) so that the first timed row is not penalised.
    predictor.set_sampler("ddim", 1)
    imagine_all(predictor, current[:TIMING_BATCH], seed, tasks[:TIMING_BATCH] if tasks else None)
    for sampler in samplers:
        for n_steps in steps:
            rows.append(measure(sampler, n_steps, len(held_out), timing_repeats))
    if default not in dreams:
        rows.append(measure(*default, len(held_out), timing_repeats))
    chosen = next(r for r in rows if (r["sampler"], r["steps"]) == default)
    copy = rows[0]
    best = max(rows[1:], key=lambda r: r["psnr"])
    targets: dict[str, Any] = {
        "beats_copy_psnr": chosen["psnr"] > copy["psnr"],
        "beats_copy_psnr_moving": chosen["psnr_moving"] > copy["psnr_moving"],
        "psnr_gain_over_copy": chosen["psnr"] - copy["psnr"],
        "psnr_moving_gain_over_copy": chosen["psnr_moving"] - copy["psnr_moving"],
        "best_psnr_row": f"{best['sampler']}-{best['steps']}",
        "psnr_gap_to_best": best["psnr"] - chosen["psnr"],
    }
    if ddpm_pairs:
        rows.insert(1, measure("ddpm", ddpm_steps, ddpm_pairs, 1))
        ddpm = rows[1]
        # The DDPM comparison needs the default sampler on DDPM's own subset and seed.
        predictor.set_sampler(*default)
        subset_tasks = tasks[:ddpm_pairs] if tasks is not None else None
        on_subset = score(
            imagine_all(predictor, current[:ddpm_pairs], seed, subset_tasks)[0],
            current[:ddpm_pairs],
            future[:ddpm_pairs],
            moving_threshold,
        )
        targets.update(
            {
                "psnr_gap_to_ddpm_on_subset": ddpm["psnr"] - on_subset["psnr"],
                "within_0.5db_of_ddpm": ddpm["psnr"] - on_subset["psnr"] <= 0.5,
                "compute_ratio_vs_ddpm": ddpm_steps / default[1],
            }
        )
    return rows, targets, dreams[default]


def per_task_scores(
    held_out: HeldOutPairs, dreams: torch.Tensor, moving_threshold: float
) -> dict[str, dict[str, float]]:
    """Whole-frame and moving-region PSNR of the dreams and of copy-current, per task in
    progress."""
    current, future = held_out.current, held_out.future
    dream = per_pair_scores(dreams, current, future, moving_threshold)
    copy = per_pair_scores(current, current, future, moving_threshold)
    result = {}
    for task in sorted({t for t in held_out.tasks if t is not None}):
        mask = torch.tensor([t == task for t in held_out.tasks])
        result[task] = {
            "pairs": int(mask.sum()),
            "psnr": mean_score(dream["psnr"][mask]),
            "psnr_moving": mean_score(dream["psnr_moving"][mask]),
            "copy_psnr": mean_score(copy["psnr"][mask]),
            "copy_psnr_moving": mean_score(copy["psnr_moving"][mask]),
        }
    return result


def task_direction(
    predictor: SubgoalPredictor, held_out: HeldOutPairs, count: int, seed: int
) -> dict[str, Any]:
    """The task-direction score over up to ``count`` held-out states with ≥ 2 of the
    model's tasks left: is the dream toward the task in progress the closest (MSE) to
    the true I_{t+k} among the dreams toward each remaining task, all from the same
    noise?"""
    vocabulary = set(predictor.task_vocabulary or ())
    eligible = [
        i
        for i, (task, left) in enumerate(zip(held_out.tasks, held_out.remaining, strict=True))
        if task is not None and len(left) >= 2 and set(left) <= vocabulary
    ]
    chosen = [eligible[i] for i in spread(len(eligible), count)]
    hits, tasks_left = [], []
    for number, index in enumerate(chosen):
        left = held_out.remaining[index]
        frame = held_out.current[index : index + 1]
        # One call per task with the same seed: every dream starts from the same noise,
        # so they differ by the task alone.
        dreams = torch.cat(
            [
                predictor.predict(frame, torch.Generator().manual_seed(seed + number), [task])
                for task in left
            ]
        )
        nearest = nearest_dream(dreams, held_out.future[index : index + 1])
        hits.append(left[nearest] == held_out.tasks[index])
        tasks_left.append(len(left))
    return task_direction_score(hits, tasks_left)


MODEL_COLUMNS = ("checkpoint", "gflops", "ms_per_dream", "psnr", "psnr_moving", "task_direction")


def score_model(
    predictor: SubgoalPredictor,
    checkpoint: str,
    held_out: HeldOutPairs,
    args: argparse.Namespace,
    condition: str,
) -> dict[str, Any]:
    """One model's report on ``held_out``: its rows, targets, per-task scores and
    task-direction score, as the JSON line gives them."""
    tasks = held_out.tasks if condition == "task" and held_out.tasks is not None else None
    if tasks is not None:
        known = set(predictor.task_vocabulary)
        tasks = [t if t in known else None for t in tasks]
    ddpm_steps = args.ddpm_steps or predictor.noise_scheduler_config["num_train_timesteps"]
    default = (args.default_sampler, args.default_steps)
    rows, targets, dreams = run_benchmark(
        predictor,
        held_out,
        samplers=args.samplers,
        steps=args.steps,
        ddpm_pairs=min(args.ddpm_pairs, len(held_out)),
        ddpm_steps=ddpm_steps,
        moving_threshold=args.moving_threshold,
        timing_repeats=args.timing_repeats,
        seed=args.seed,
        default=default,
        tasks=tasks,
    )
    per_task = (
        per_task_scores(held_out, dreams, args.moving_threshold)
        if held_out.tasks is not None
        else {}
    )
    if per_task:
        targets["beats_copy_psnr_moving_every_task"] = all(
            scores["psnr_moving"] > scores["copy_psnr_moving"] for scores in per_task.values()
        )
    direction: dict[str, Any] = {"task_direction": None}
    if condition == "task" and held_out.remaining is not None and args.direction_pairs:
        predictor.set_sampler(*default)
        direction = task_direction(predictor, held_out, args.direction_pairs, args.seed)
    return {
        "default": {"sampler": args.default_sampler, "steps": args.default_steps},
        "rows": rows,
        "per_task": per_task,
        **direction,
        "targets": targets,
        "checkpoint": str(checkpoint),
        "condition": condition,
        "guidance_scale": args.guidance_scale,
        "precision": predictor.precision,  # "auto" resolved
        "runtime": predictor.runtime,  # "auto" resolved
    }


def dream_costs(
    predictors: Sequence[SubgoalPredictor], default: tuple[str, int], rounds: int
) -> list[dict[str, float]]:
    """GFLOP and median ms of one batch-1 dream with the default sampler, per model; the
    models take turns in each timing round, so their ms compare within this run."""
    for predictor in predictors:
        predictor.set_sampler(*default)
    gflops = [dream_gflop(predictor) for predictor in predictors]
    ms = interleaved_ms({i: predict_call(p) for i, p in enumerate(predictors)}, rounds)
    return [{"gflops": g, "ms_per_dream": ms[i]} for i, g in enumerate(gflops)]


def main(argv: list[str]) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    _data_class(args.datamodule)  # before any model is loaded
    predictors = [
        SubgoalPredictor.from_checkpoint(
            path,
            device=args.device,
            precision=args.precision,
            guidance_scale=args.guidance_scale,
            runtime=args.runtime,
        )
        for path in args.checkpoint
    ]
    predictor = predictors[0]
    for path, other in zip(args.checkpoint[1:], predictors[1:], strict=True):
        if other.image_size != predictor.image_size:
            raise ValueError(
                f"{path} dreams {other.image_size} px frames and {args.checkpoint[0]} "
                f"{predictor.image_size} px: models compared on the same pairs need one size"
            )
    condition = args.condition or ("task" if predictor.task_vocabulary is not None else "none")
    for path, model in zip(args.checkpoint, predictors, strict=True):
        if condition == "task" and model.task_vocabulary is None:
            parser.error(f"--condition task: {path} is not task-conditioned")
    given = {
        "dataset_id": args.dataset,
        "k": args.k,
        "num_episodes": args.num_episodes,
        "tasks": args.tasks,
        "val_fraction": args.val_fraction,
        "test_fraction": args.test_fraction,
        "split_seed": args.split_seed,
        "render_preset": args.render_preset,
    }
    # What neither the command line nor the first checkpoint says comes from the data
    # module's own defaults.
    data_class_path = args.datamodule
    defaults = inspect.signature(_data_class(data_class_path))
    data = {}
    for key in DATA_CONFIG_KEYS:
        if key == "image_size":
            continue
        if given.get(key, UNSET) is not UNSET:
            data[key] = given[key]
        elif key in predictor.data_config:
            data[key] = predictor.data_config[key]
        elif key in defaults.parameters:
            data[key] = defaults.parameters[key].default
    held_out = load_held_out_pairs(
        data_class_path,
        predictor.image_size,
        args.pairs,
        args.split,
        **data,
        cache_dir=args.cache_dir,
        batch_size=TIMING_BATCH,
    )
    default = (args.default_sampler, args.default_steps)
    costs = dream_costs(predictors, default, args.timing_repeats)
    reports = []
    for path, model, cost in zip(args.checkpoint, predictors, costs, strict=True):
        report = {**score_model(model, path, held_out, args, condition), **cost}
        reports.append(report)
        if len(predictors) > 1:
            print(f"\n{path}: {cost['gflops']:.3f} GFLOP, {cost['ms_per_dream']:.1f} ms a dream")
        if report["per_task"]:
            task_rows = [{"task": task, **values} for task, values in report["per_task"].items()]
            print(format_table(task_rows, TASK_COLUMNS) + "\n", flush=True)
        if len(predictors) > 1:
            print(format_table(report["rows"], COLUMNS), flush=True)
    current, future = held_out.current, held_out.future
    moving = moving_mask(intensities(current), intensities(future), args.moving_threshold)
    moving_fraction = moving.float().mean()
    summary = {
        **reports[0],
        "split": args.split,
        "dataset": data.get("dataset_id"),
        "num_episodes": data.get("num_episodes"),
        "image_size": predictor.image_size,
        "moving_threshold": args.moving_threshold,
        "moving_fraction": moving_fraction.item(),
        "device": str(predictor.device),
        "cpu": cpu_description(),
        "threads": torch.get_num_threads(),
    }
    if len(predictors) == 1:
        emit_report(summary, summary["rows"], COLUMNS)
        return 0
    chosen = [
        next(r for r in rep["rows"] if (r["sampler"], r["steps"]) == default) for rep in reports
    ]
    models = [
        {
            "checkpoint": rep["checkpoint"],
            "gflops": rep["gflops"],
            "ms_per_dream": rep["ms_per_dream"],
            "psnr": row["psnr"],
            "psnr_moving": row["psnr_moving"],
            "task_direction": rep["task_direction"],
            "report": rep,
        }
        for rep, row in zip(reports, chosen, strict=True)
    ]
    summary["models"] = models
    print()
    emit_report(summary, models, MODEL_COLUMNS)
    return 0
