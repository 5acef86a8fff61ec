"""``python -m src.cli bench render``: our renderer against FrankaKitchen-v1's own.

Both render the same kitchen states at the same size in the same process, so the ratio
is free of the machine's load swings that an absolute frames/s would carry.
"""

from __future__ import annotations

import time

import gymnasium as gym
import gymnasium_robotics
import numpy as np
from jsonargparse import ArgumentParser

from src.kitchen.render import RENDER_PRESETS, KitchenRenderer
from src.utils.report import emit_report

gym.register_envs(gymnasium_robotics)


def _sample_states(env, count: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Distinct sim states from a short random rollout (each frame differs)."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    states = []
    for _ in range(count):
        env.step(env.action_space.sample())
        data = env.unwrapped.data
        states.append((data.qpos.copy(), data.qvel.copy()))
    return states


def _frames_per_second(render_one, states) -> float:
    render_one(states[0])  # first frame pays for GL context set-up and texture upload
    start = time.perf_counter()
    for state in states:
        render_one(state)
    return len(states) / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m src.cli bench render", description=__doc__)
    parser.add_argument("--size", type=int, default=120, help="frame height = width (px)")
    parser.add_argument("--preset", type=str, default="fast", choices=list(RENDER_PRESETS))
    parser.add_argument("--frames", type=int, default=100, help="frames for our renderer")
    parser.add_argument(
        "--baseline_frames", type=int, default=10, help="frames for FrankaKitchen-v1 (slow)"
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    baseline_env = gym.make(
        "FrankaKitchen-v1",
        render_mode="rgb_array",
        width=args.size,
        height=args.size,
        disable_env_checker=True,
    )
    states = _sample_states(baseline_env, max(args.frames, args.baseline_frames), args.seed)
    kitchen = baseline_env.unwrapped.robot_env

    def render_baseline(state):
        kitchen.set_state(*state)
        return baseline_env.render()

    renderer = KitchenRenderer(image_size=args.size, preset=args.preset)
    ours_fps = _frames_per_second(lambda s: renderer.render_qpos_qvel(*s), states[: args.frames])
    baseline_fps = _frames_per_second(render_baseline, states[: args.baseline_frames])
    renderer.close()
    baseline_env.close()

    rows = [
        {"renderer": f"ours ({args.preset}, grayscale)", "frames": args.frames, "fps": ours_fps},
        {
            "renderer": "FrankaKitchen-v1 rgb_array",
            "frames": args.baseline_frames,
            "fps": baseline_fps,
        },
    ]
    summary = {
        "size": args.size,
        "preset": args.preset,
        "ours_fps": round(ours_fps, 2),
        "gymnasium_fps": round(baseline_fps, 2),
        "ratio": round(ours_fps / baseline_fps, 2),
    }
    emit_report(summary, rows, ["renderer", "frames", "fps"])
    return 0
