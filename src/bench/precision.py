"""``python -m src.cli bench precision``: bfloat16 against float32 on this machine's CPU,
for the two places the project can use it, and how far the two precisions' results are.

- a dream: one batch-1 DDIM-1 prediction of the subgoal model (``--checkpoint``,
  default the env's default model: what DreamerKitchen-v0 does every goal_interval
  steps), ``precision`` "32" against "bf16", both under PyTorch (bf16 has no ONNX
  Runtime path; the env's default dream is float32 under ONNX Runtime);
- a first layer: the product of sac_her_dreamer's critic input layer, a batch of 256
  rows of 8,260 features times its 256 x 8,260 weights, float32 against bfloat16.

Each is timed ``--repeats`` times, the two precisions alternating, after a warm-up; the
rows give the median ms of each and their ratio, and the JSON line whether this CPU has
bfloat16 units (AMX or AVX512-BF16: ``src/utils/precision.py``), which is what the
"auto" precisions go by. Also how far apart the two precisions' dreams are (the same
frames and noise; grey levels of 0-255) and, with ``--drift_observations`` > 0, how far a
SAC policy with bfloat16 first layers (``--drift_config``) is from the same weights in
float32 on the same observations (collected from its env with random actions) and
actions: the Q-values (largest difference over their largest magnitude), the critic's
and actor's gradients (of the summed Q-values and of the summed mean actions: norm of
the difference over the float32 norm) and the largest difference of the mean actions.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from jsonargparse import ArgumentParser

from src.utils.report import emit_report

# sac_her_dreamer's critic input: 59 state values, two 64 x 64 frames, 9 action values.
FIRST_LAYER = {"batch": 256, "in_features": 59 + 2 * 64 * 64 + 9, "out_features": 256}
COLUMNS = ("what", "float32_ms", "bfloat16_ms", "bfloat16_over_float32")


def kitchen_frames(predictor, count: int = 4, steps: int = 20) -> np.ndarray:
    """(count, H, W) uint8 kitchen frames at the model's size and preset: each after
    ``steps`` random actions from a seeded reset of DreamerKitchen-v0."""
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


def _ms_per_call(run: Callable[[], object], calls: int) -> float:
    start = time.perf_counter()
    for _ in range(calls):
        run()
    return (time.perf_counter() - start) / calls * 1000


def compare(runs: dict[str, Callable[[], object]], repeats: int, calls: int) -> dict:
    """Median ms per call of the float32 run and the bfloat16 run (in that order), the
    two alternating ``repeats`` times after a warm-up, and their ratio."""
    for run in runs.values():
        run()  # warm-up: oneDNN builds its kernels on the first call
    times: dict[str, list[float]] = {name: [] for name in runs}
    for _ in range(repeats):  # alternating, so drifting load hits both alike
        for name, run in runs.items():
            times[name].append(_ms_per_call(run, calls))
    float32, bfloat16 = (statistics.median(values) for values in times.values())
    return {
        "float32_ms": round(float32, 2),
        "bfloat16_ms": round(bfloat16, 2),
        "bfloat16_over_float32": round(bfloat16 / float32, 2),
    }


def first_layer_drift(config_path: str, observations: int) -> dict:
    """How far the SAC policy of ``config_path`` with bfloat16 first layers is from the
    same weights in float32 on ``observations`` observations (see the module doc)."""
    from src.rl.config import parse_config
    from src.rl.factories import build_model, make_env

    policies = {}
    with tempfile.TemporaryDirectory() as output_dir:
        for dtype in ("float32", "bfloat16"):
            argv = ["--config", config_path, "--policy.first_layer_dtype", dtype]
            config, _ = parse_config(
                [*argv, "--sac.buffer_size", "1000", "--output_dir", output_dir]
            )
            if config.algo != "sac":
                raise ValueError(
                    f"--drift_config {config_path} is a {config.algo} config: the drift is of "
                    "SAC's first layers; give a SAC config (configs/rl/sac_*.yaml)"
                )
            # One env in this process (an evaluation env): it only supplies observations.
            venv = make_env(config, 1, config.seed, evaluation=True)
            policies[dtype] = build_model(config, venv).policy
            if dtype == "float32":
                venv.action_space.seed(config.seed)
                venv.reset()
                batch = []
                for _ in range(observations):
                    observation, *_ = venv.step(np.array([venv.action_space.sample()]))
                    batch.append(observation)
            action_size = venv.action_space.shape[0]
            venv.close()
    policies["bfloat16"].load_state_dict(policies["float32"].state_dict())
    if isinstance(batch[0], dict):  # HER's goal-conditioned observations
        observed = {key: np.concatenate([obs[key] for obs in batch]) for key in batch[0]}
    else:
        observed = np.concatenate(batch)
    actions = torch.rand(observations, action_size, generator=torch.Generator().manual_seed(0))
    actions = actions * 2 - 1
    results = {}
    for dtype, policy in policies.items():
        features, _ = policy.obs_to_tensor(observed)
        policy.zero_grad()
        q_values = torch.cat(policy.critic(features, actions), dim=1)
        q_values.sum().backward()
        mean_actions = policy.actor(features, deterministic=True)
        mean_actions.sum().backward()
        results[dtype] = {
            "q": q_values.detach(),
            "critic": torch.cat([p.grad.flatten() for p in policy.critic.parameters()]),
            # The log-std head has no gradient from mean actions.
            "actor": torch.cat(
                [p.grad.flatten() for p in policy.actor.parameters() if p.grad is not None]
            ),
            "actions": mean_actions.detach(),
        }
    full, mixed = results["float32"], results["bfloat16"]
    q = (mixed["q"] - full["q"]).abs().max() / full["q"].abs().max()
    drift = {net: (mixed[net] - full[net]).norm() / full[net].norm() for net in ("critic", "actor")}
    return {
        "variant": config.variant,
        "observations": observations,
        "q_max_difference_over_max_q": round(float(q), 5),
        "critic_gradient_difference_over_norm": round(float(drift["critic"]), 5),
        "actor_gradient_difference_over_norm": round(float(drift["actor"]), 5),
        "mean_action_max_difference": float((mixed["actions"] - full["actions"]).abs().max()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m src.cli bench precision", description=__doc__)
    parser.add_argument("--repeats", type=int, default=5, help="timings per precision (≥ 1)")
    parser.add_argument(
        "--checkpoint", type=str | None, default=None, help="subgoal model; default the env's"
    )
    parser.add_argument("--drift_config", type=str, default="configs/rl/sac_her_dreamer.yaml")
    parser.add_argument(
        "--drift_observations", type=int, default=256, help="0: leave the SAC drift out"
    )
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.drift_observations < 0:
        raise ValueError("--repeats must be ≥ 1 and --drift_observations ≥ 0")
    if args.drift_observations == 0 and args.drift_config != parser.get_default("drift_config"):
        raise ValueError("--drift_config applies with --drift_observations > 0 only")
    if args.drift_observations and not Path(args.drift_config).is_file():
        raise FileNotFoundError(f"--drift_config {args.drift_config}: no such file")

    from src.diffusion.predictor import SHIPPED_CHECKPOINT, SubgoalPredictor
    from src.rl.factories import configure_torch
    from src.utils.precision import bfloat16_is_native

    configure_torch(torch.get_num_threads())  # as training: denormals flushed
    # The env's default model, following it: the question is what bf16 would do to the
    # dream the env runs. docs/performance.md's figures (before 2026-12-24) are
    # subgoal_cpu's: --checkpoint checkpoints/subgoal_cpu.safetensors measures it again.
    predictors = {
        precision: SubgoalPredictor.from_checkpoint(
            args.checkpoint or SHIPPED_CHECKPOINT,
            device="cpu",
            sampler="ddim",
            steps=1,
            precision=precision,
        )
        for precision in ("32", "bf16")
    }
    frames = kitchen_frames(predictors["32"])
    dreams = {
        name: p.predict(frames, torch.Generator().manual_seed(0)).astype(np.int16)
        for name, p in predictors.items()
    }
    difference = np.abs(dreams["bf16"] - dreams["32"])
    frame = frames[:1]
    dream = compare(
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
    layer = compare(
        {
            str(dtype).removeprefix("torch."): (lambda x=x, w=w: F.linear(x, w))
            for dtype, (x, w) in pairs.items()
        },
        args.repeats,
        calls=5,
    )
    size = predictors["32"].image_size
    size_text = f"{shape['batch']} x {shape['in_features']:,} x {shape['out_features']}"
    rows = [
        {"what": f"batch-1 DDIM-1 dream ({size} px)", **dream},
        {"what": f"first-layer product {size_text}", **layer},
    ]
    summary = {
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
        "sac_first_layer_drift": (
            first_layer_drift(args.drift_config, args.drift_observations)
            if args.drift_observations
            else None
        ),
    }
    emit_report(summary, rows, COLUMNS)
    return 0
