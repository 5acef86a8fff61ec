"""bfloat16 against float32 on this CPU, for the two places the project can use it.

    OMP_NUM_THREADS=1 MUJOCO_GL=egl python scripts/time_bfloat16.py [--repeats 5]

- a dream: one batch-1 DDIM-1 prediction of the shipped subgoal model (what
  DreamerKitchen-v0 does every goal_interval steps), ``precision`` "32" against "bf16";
- a first layer: the product of sac_her_dreamer's critic input layer, a batch of 256
  rows of 8,260 features times its 256 x 8,260 weights, float32 against bfloat16.

Each is timed ``--repeats`` times, the two precisions alternating, after a warm-up; the
median ms of each and their ratio are printed, with whether this CPU has bfloat16 units
(AMX or AVX512-BF16: src/utils/precision.py), which is what the "auto" precisions go by.
It also prints how far apart the two precisions' dreams are (the same frames and noise;
grey levels of 0-255): runs whose "auto" chose differently imagine that differently.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import torch
import torch.nn.functional as F

# sac_her_dreamer's critic input: 59 state values, two 64 x 64 frames, 9 action values.
FIRST_LAYER = {"batch": 256, "in_features": 59 + 2 * 64 * 64 + 9, "out_features": 256}


def _kitchen_frames(predictor, count: int = 4, steps: int = 20) -> np.ndarray:
    """(count, H, W) uint8 kitchen frames: each after ``steps`` random actions from a
    seeded reset of DreamerKitchen-v0."""
    import gymnasium as gym

    from src.envs import ENV_ID  # importing src.envs registers it

    env = gym.make(ENV_ID, predictor=predictor, disable_env_checker=True)
    env.action_space.seed(0)
    frames = []
    for seed in range(count):
        observation, _ = env.reset(seed=seed)
        for _ in range(steps):
            observation, *_ = env.step(env.action_space.sample())
        frames.append(observation["achieved_goal"][0])
    env.close()
    return np.stack(frames)


def _ms_per_call(run, calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        run()
    return (time.perf_counter() - start) / calls * 1000


def _compare(runs: dict, repeats: int, calls: int) -> dict:
    for run in runs.values():
        run()  # warm-up: oneDNN builds its kernels on the first call
    times = {name: [] for name in runs}
    for _ in range(repeats):  # alternating, so drifting load hits both alike
        for name, run in runs.items():
            times[name].append(_ms_per_call(run, calls))
    medians = {name: statistics.median(values) for name, values in times.items()}
    float32, bfloat16 = medians.values()
    return {
        **{f"{name}_ms": round(value, 2) for name, value in medians.items()},
        "bfloat16_over_float32": round(bfloat16 / float32, 2),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)

    from src.diffusion.predictor import SHIPPED_CHECKPOINT, SubgoalPredictor
    from src.rl.train import configure_torch
    from src.utils.precision import bfloat16_is_native

    configure_torch(torch.get_num_threads())  # as training: denormals flushed
    predictors = {
        precision: SubgoalPredictor.from_checkpoint(
            SHIPPED_CHECKPOINT, device="cpu", sampler="ddim", steps=1, precision=precision
        )
        for precision in ("32", "bf16")
    }
    frames = _kitchen_frames(predictors["32"])
    dreams = {
        name: p.predict(frames, torch.Generator().manual_seed(0)).astype(np.int16)
        for name, p in predictors.items()
    }
    difference = np.abs(dreams["bf16"] - dreams["32"])
    frame = frames[:1]
    dream = _compare(
        {name: (lambda p=p: p.predict(frame)) for name, p in predictors.items()},
        args.repeats,
        calls=1,
    )
    generator = torch.Generator().manual_seed(0)
    shape = FIRST_LAYER
    inputs = torch.rand(shape["batch"], shape["in_features"], generator=generator)
    weight = torch.randn(shape["out_features"], shape["in_features"], generator=generator)
    pairs = {
        dtype: (inputs.to(dtype), weight.to(dtype)) for dtype in (torch.float32, torch.bfloat16)
    }
    layer = _compare(
        {
            str(dtype).removeprefix("torch."): (lambda x=x, w=w: F.linear(x, w))
            for dtype, (x, w) in pairs.items()
        },
        args.repeats,
        calls=5,
    )
    report = {
        "cpu_bfloat16_units": bfloat16_is_native("cpu"),
        "torch_threads": torch.get_num_threads(),
        "repeats": args.repeats,
        "dream": {
            **dream,
            "frames": len(frames),
            "mean_abs_difference_grey_levels": round(float(difference.mean()), 3),
            "max_abs_difference_grey_levels": int(difference.max()),
        },
        "first_layer": {**shape, **layer},
    }
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
