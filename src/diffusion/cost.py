"""What a dream costs: its floating-point operations and its wall time at batch 1.

A batch-1 dream on a CPU core is compute-bound (the shipped 64 px model runs near half
an AVX2 core's float32 peak), so FLOPs are the machine-independent measure of its cost
and milliseconds the machine's own. Timings from one process are compared only with each
other: :func:`interleaved_ms` takes its rounds in turn across everything it times, so a
neighbour's load falls on all of them alike.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Mapping

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

from src.diffusion.predictor import SubgoalPredictor
from src.diffusion.unet import ConditionalUNet


def _counted_gflop(run: Callable[[], object]) -> float:
    counter = FlopCounterMode(display=False)
    with torch.inference_mode(), counter:
        run()
    return counter.get_total_flops() / 1e9


def forward_gflop(net: ConditionalUNet) -> float:
    """GFLOP of one batch-1 forward of ``net`` (with a task, where it takes one)."""
    size, channels = net.sample_size, net.image_channels
    frame = torch.zeros(1, channels, size, size)
    task = None if net.task_vocabulary is None else torch.zeros(1, dtype=torch.long)
    return _counted_gflop(lambda: net(frame, torch.tensor([0]), frame, task))


def dream_input(predictor: SubgoalPredictor) -> tuple[np.ndarray, list[str] | None]:
    """One uint8 frame and its task, as the env hands them to :meth:`predict`."""
    size = predictor.image_size
    frame = np.random.default_rng(0).integers(0, 256, (1, size, size), dtype=np.uint8)
    tasks = None if predictor.task_vocabulary is None else predictor.task_vocabulary[:1]
    return frame, tasks


def dream_gflop(predictor: SubgoalPredictor) -> float:
    """GFLOP of one batch-1 dream with the predictor's sampler: every network pass its
    steps and guidance make, and the sampler's own arithmetic. A predictor run by ONNX
    Runtime is counted through its network in PyTorch (the same graph: torch's counter
    cannot see ONNX Runtime's kernels)."""
    if predictor.runtime != "torch":
        predictor = predictor.with_runtime("torch")
    frame, tasks = dream_input(predictor)
    return _counted_gflop(lambda: predictor.predict(frame, tasks=tasks))


def interleaved_ms(
    runs: Mapping[str, Callable[[], object]], rounds: int, warmup: int = 2
) -> dict[str, float]:
    """Median milliseconds of each callable over ``rounds`` rounds; each round calls
    every one of them once, in turn, after ``warmup`` untimed rounds."""
    if rounds < 1:
        raise ValueError(f"rounds must be ≥ 1, got {rounds}")
    times: dict[str, list[float]] = {name: [] for name in runs}
    for round_number in range(warmup + rounds):
        for name, run in runs.items():
            start = time.perf_counter()
            run()
            if round_number >= warmup:
                times[name].append((time.perf_counter() - start) * 1000.0)
    return {name: statistics.median(values) for name, values in times.items()}


def predict_call(predictor: SubgoalPredictor) -> Callable[[], object]:
    """One batch-1 dream through :meth:`SubgoalPredictor.predict`: the env's path."""
    frame, tasks = dream_input(predictor)
    return lambda: predictor.predict(frame, tasks=tasks)
