"""Whether ONNX Runtime dreams what PyTorch dreams (the figures behind
results/dream_cost/README.md's "the same dreams"):

    python scripts/analysis/onnx_same_dreams.py [--checkpoint MODEL ...] [--frames 4]
        [--seed 0]

Loads each model twice, with runtime "torch" and "onnx" (float32, CPU, one thread), and
dreams DDIM-1 from the same random uint8 frames with the same noise, each toward a task
of its vocabulary. Prints per model how far the traced graph's output is from PyTorch's
(the check every load makes) and how many dream pixels differ, by how many grey levels.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from src.bench.options import positive_int
from src.diffusion.onnx_runtime import OnnxNet
from src.diffusion.predictor import SubgoalPredictor
from src.utils.errors import exit_status

DEFAULT_MODELS = [
    "checkpoints/subgoal_cpu.safetensors",
    "checkpoints/subgoal_patch2_distill.safetensors",
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", nargs="+", default=DEFAULT_MODELS)
    parser.add_argument("--frames", type=positive_int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    for path in args.checkpoint:
        predictors = {
            runtime: SubgoalPredictor.from_checkpoint(
                path, device="cpu", steps=1, precision="32", runtime=runtime
            )
            for runtime in ("torch", "onnx")
        }
        size = predictors["torch"].image_size
        rng = np.random.default_rng(args.seed)
        frames = rng.integers(0, 256, (args.frames, size, size), dtype=np.uint8)
        vocabulary = predictors["torch"].task_vocabulary
        tasks = None if vocabulary is None else [
            vocabulary[i % len(vocabulary)] for i in range(args.frames)
        ]  # fmt: skip
        dreams = {
            runtime: predictor.predict(
                frames, torch.Generator().manual_seed(args.seed), tasks=tasks
            ).astype(int)
            for runtime, predictor in predictors.items()
        }
        moved = np.abs(dreams["torch"] - dreams["onnx"])
        graph = OnnxNet(predictors["torch"].net, threads=1).max_abs_error
        print(
            f"{path}: graph within {graph:.1e} of PyTorch; {int((moved > 0).sum())} of "
            f"{moved.size} dream pixels differ, by at most {int(moved.max())} grey level(s)"
        )


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
