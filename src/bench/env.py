"""``python -m src.cli bench env``: DreamerKitchen-v0 against rendered FrankaKitchen-v1.

The baseline is what any image-based agent pays anyway: FrankaKitchen-v1 stepping plus
our renderer (the model's render preset) each step. DreamerKitchen-v0 adds imagination
on top; the ratio says how much of the baseline rate is left (target ≥ 0.7). All rows
run one after another in this process (the subprocess row's envs in ``n_envs`` worker
processes, imagining in this one), on the same random actions.
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
import torch
from jsonargparse import ArgumentParser
from jsonargparse.typing import PositiveInt
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from src.diffusion.predictor import RUNTIMES
from src.envs import ENV_ID
from src.envs.dreamer_kitchen import DEFAULT_GOAL_INTERVAL
from src.envs.frame_models import (
    DEFAULT_GUIDANCE_SCALE,
    DEFAULT_PRECISION,
    DEFAULT_RUNTIME,
    DEFAULT_SAMPLER,
    DEFAULT_SAMPLER_STEPS,
    load_subgoal_predictor,
)
from src.envs.wrappers import make_dreamer_vec_env
from src.kitchen.env import make_franka_kitchen
from src.kitchen.render import DEFAULT_RENDER_PRESET, KitchenRenderer
from src.utils.report import emit_report


def _rate(step, steps: int) -> float:
    step()  # warm-up: first render context, first model call
    start = time.perf_counter()
    for _ in range(steps):
        step()
    return steps / (time.perf_counter() - start)


def _single_env_rate(env, renderer, steps: int, seed: int) -> float:
    env.reset(seed=seed)
    env.action_space.seed(seed)

    def step():
        *_, terminated, truncated, _ = env.step(env.action_space.sample())
        if renderer is not None:
            renderer.render_env(env)
        if terminated or truncated:
            env.reset()

    return _rate(step, steps)


def _vec_env_rate(venv, steps: int) -> float:
    venv.reset()
    actions = np.stack([venv.action_space.sample() for _ in range(venv.num_envs)])
    return venv.num_envs * _rate(lambda: venv.step(actions), max(steps // venv.num_envs, 1))


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m src.cli bench env", description=__doc__)
    parser.add_argument(
        "--checkpoint", type=str | None, default=None, help="default: shipped model"
    )
    parser.add_argument("--steps", type=PositiveInt, default=200)
    parser.add_argument("--n_envs", type=PositiveInt, default=2, help="envs of the vectorised rows")
    parser.add_argument("--sampler", type=str, default=DEFAULT_SAMPLER)
    parser.add_argument("--sampler_steps", type=PositiveInt, default=DEFAULT_SAMPLER_STEPS)
    parser.add_argument("--precision", type=str, default=DEFAULT_PRECISION)
    parser.add_argument("--guidance_scale", type=float, default=DEFAULT_GUIDANCE_SCALE)
    parser.add_argument("--runtime", default=DEFAULT_RUNTIME, choices=RUNTIMES)
    parser.add_argument("--seed", type=int, default=0)
    # One thread, as the RL runs use: on 2 shared cores, a second torch thread that waits
    # on a busy core made single predictions up to 30x slower here.
    parser.add_argument("--torch_threads", type=PositiveInt, default=1)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.torch_threads)

    predictor = load_subgoal_predictor(
        args.checkpoint,
        "cpu",
        args.sampler,
        args.sampler_steps,
        args.precision,
        args.guidance_scale,
        args.runtime,
    )
    size = predictor.image_size
    preset = predictor.data_config.get("render_preset", DEFAULT_RENDER_PRESET)
    rows = []

    kitchen = make_franka_kitchen(["kettle"])
    with KitchenRenderer(size, preset) as renderer:
        kitchen_sps = _single_env_rate(kitchen, renderer, args.steps, args.seed)
    kitchen.close()
    rows.append(
        {
            "env": f"FrankaKitchen-v1 + render {size} px ({preset})",
            "n_envs": 1,
            "steps_per_s": kitchen_sps,
        }
    )

    results = {}
    for interval in (DEFAULT_GOAL_INTERVAL, 1):
        env = gym.make(
            ENV_ID, predictor=predictor, goal_interval=interval, disable_env_checker=True
        )
        results[interval] = _single_env_rate(env, None, args.steps, args.seed)
        env.close()
        rows.append(
            {
                "env": f"{ENV_ID}, goal_interval {interval}",
                "n_envs": 1,
                "steps_per_s": results[interval],
            }
        )
    vec_rates = {}
    for name, vec_env_cls in (("batched", DummyVecEnv), ("subprocess workers", SubprocVecEnv)):
        venv = make_dreamer_vec_env(
            args.n_envs, {"predictor": predictor}, seed=args.seed, vec_env_cls=vec_env_cls
        )
        vec_rates[name] = _vec_env_rate(venv, args.steps)
        venv.close()
        rows.append(
            {
                "env": f"{ENV_ID}, goal_interval {DEFAULT_GOAL_INTERVAL}, {name}",
                "n_envs": args.n_envs,
                "steps_per_s": vec_rates[name],
            }
        )
    vec_sps = vec_rates["batched"]
    for row in rows:
        row["ratio"] = row["steps_per_s"] / kitchen_sps

    summary = {
        "kitchen_sps": round(kitchen_sps, 2),
        "dreamer_sps": round(results[DEFAULT_GOAL_INTERVAL], 2),
        "ratio": round(results[DEFAULT_GOAL_INTERVAL] / kitchen_sps, 3),
        "n_envs": args.n_envs,
        "dreamer_vec_sps": round(vec_sps, 2),
        "vec_ratio": round(vec_sps / kitchen_sps, 3),
        "dreamer_subproc_sps": round(vec_rates["subprocess workers"], 2),
        "subproc_ratio": round(vec_rates["subprocess workers"] / kitchen_sps, 3),
        "goal_interval": DEFAULT_GOAL_INTERVAL,
        "interval1_sps": round(results[1], 2),
        "interval1_ratio": round(results[1] / kitchen_sps, 3),
        "image_size": size,
        "sampler": f"{args.sampler}-{args.sampler_steps}",
        "precision": predictor.precision,  # "auto" resolved
        "runtime": predictor.runtime,  # "auto" resolved
        "render_preset": preset,
        "subgoal_condition": "task" if predictor.task_vocabulary is not None else "none",
        "torch_threads": args.torch_threads,
    }
    emit_report(summary, rows, ["env", "n_envs", "steps_per_s", "ratio"])
    return 0
