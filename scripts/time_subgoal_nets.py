"""Where the time of one imagined subgoal goes, on one thread (the README's numbers on
why ``ppo_dreamer`` cannot reach 100 env steps/s on 2 cores):

    OMP_NUM_THREADS=1 python scripts/time_subgoal_nets.py [--compile]

1. The shipped model through ``SubgoalPredictor.predict`` (DDIM-1, the env's "auto"
   precision: bf16 on a CPU with bfloat16 units, float32 without; printed) at batch 1
   and 2, as shipped and with the network in channels-last memory format, and the
   largest pixel difference channels-last makes.
2. Untrained UNets of other sizes, one forward at batch 1 on 64 px frames, in the same
   precision.
3. With ``--compile``: the shipped network under ``torch.compile`` (≈ 1 min to compile
   per batch shape).

A timing script, not a benchmark with targets: run it on a quiet machine, and compare
rows of one run only.
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np
import torch

from src.diffusion.predictor import SHIPPED_CHECKPOINT, SubgoalPredictor
from src.diffusion.unet import ConditionalUNet

PLAIN = {"down_block_types": ("DownBlock2D",) * 3, "up_block_types": ("UpBlock2D",) * 3}
SIZES = {
    "(32, 64, 96) with attention (shipped)": {"block_out_channels": (32, 64, 96)},
    "(32, 64, 96) no attention": {
        "block_out_channels": (32, 64, 96), "mid_block_attention": False, **PLAIN
    },
    "(16, 32, 48) with attention": {
        "block_out_channels": (16, 32, 48), "norm_num_groups": 16, "attention_head_dim": 8
    },
    "(16, 32, 64) no attention": {
        "block_out_channels": (16, 32, 64), "norm_num_groups": 16,
        "mid_block_attention": False, **PLAIN,
    },
}  # fmt: skip


def ms_per_call(fn, repeats: int = 30) -> float:
    for _ in range(3):
        fn()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - start) / repeats * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--compile", action="store_true", help="also time torch.compile")
    args = parser.parse_args()
    torch.set_num_threads(1)
    shipped = SubgoalPredictor.from_checkpoint(
        SHIPPED_CHECKPOINT, device="cpu", sampler="ddim", steps=1, precision="auto"
    )
    print(f"precision: {shipped.precision}")
    channels_last = copy.copy(shipped)
    channels_last.net = copy.deepcopy(shipped.net).to(memory_format=torch.channels_last)
    frames = np.random.default_rng(0).integers(0, 255, (2, 64, 64), dtype=np.uint8)
    tasks = ["kettle", "kettle"]
    for batch in (1, 2):
        row = {
            name: ms_per_call(lambda p=p, b=batch: p.predict(frames[:b], tasks=tasks[:b]))
            for name, p in (("shipped", shipped), ("channels-last", channels_last))
        }
        print(f"predict b{batch}: " + ", ".join(f"{k} {v:.1f} ms" for k, v in row.items()))
    dreams = [
        p.predict(frames, generator=torch.Generator().manual_seed(1), tasks=tasks).astype(int)
        for p in (shipped, channels_last)
    ]
    print(f"channels-last moves pixels by up to {np.abs(dreams[0] - dreams[1]).max()} grey levels")

    noisy, current = torch.randn(1, 1, 64, 64), torch.randn(1, 1, 64, 64)
    timestep, task = torch.tensor(999), torch.tensor([0])
    bf16 = shipped.precision == "bf16"
    with torch.inference_mode(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        for name, config in SIZES.items():
            net = ConditionalUNet(
                sample_size=64, task_vocabulary=shipped.task_vocabulary, **config
            ).eval()
            params = sum(p.numel() for p in net.parameters()) / 1e6
            ms = ms_per_call(lambda net=net: net(noisy, timestep, current, task), repeats=20)
            print(f"untrained {name}: {params:.2f}M parameters, b1 forward {ms:.1f} ms")
        if args.compile:
            compiled = torch.compile(shipped.net, dynamic=False)
            eager = ms_per_call(lambda: shipped.net(noisy, timestep, current, task))
            started = time.perf_counter()
            compiled(noisy, timestep, current, task)
            print(f"torch.compile: {time.perf_counter() - started:.0f} s to compile at b1")
            fast = ms_per_call(lambda: compiled(noisy, timestep, current, task))
            print(f"shipped b1 forward: eager {eager:.1f} ms, compiled {fast:.1f} ms")


if __name__ == "__main__":
    main()
