"""``python -m src.cli quickstart``: the project's main job, end to end, on shipped defaults.

1. Record the scripted-expert Minari dataset (skipped when it already exists).
2. Render and cache its frame pairs; write a preview PNG of pairs.
3. Roll out ``DreamerKitchen-v0`` with the shipped subgoal model and the shipped PPO
   agent at the controls (``--agent policy``: it acts from the state and the imagined
   subgoal), or the scripted expert (``--agent expert``), and save a GIF of current |
   imagined frames.
"""

from __future__ import annotations

import time
from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
from jsonargparse import ArgumentParser

from src.data.cli import build_parser as build_pairs_parser
from src.data.frame_pairs import FramePairSpec, load_or_build_frame_pairs
from src.data.preview import save_pair_preview
from src.kitchen.collect import CollectConfig, collect_dataset
from src.kitchen.collect import build_parser as build_collect_parser
from src.kitchen.expert import KitchenExpert
from src.utils.panels import side_by_side, write_gif

GIF_SCALE = 3  # 64 px frames are small on a screen
AGENTS = ("policy", "expert")


def expert_rollout_gif(path: Path, checkpoint: str | None, steps: int, seed: int) -> dict:
    """Drive DreamerKitchen-v0 with the scripted expert and record what it sees and what
    the model imagines; returns a summary of the episode."""
    from src.envs import ENV_ID

    env = gym.make(ENV_ID, checkpoint=checkpoint, max_episode_steps=steps)
    # The expert reads the kitchen's sim to plan and acts through DreamerKitchen's step.
    expert = KitchenExpert(env.unwrapped.kitchen, env.unwrapped.tasks)
    observation, _ = env.reset(seed=seed)
    expert.reset(rng=np.random.default_rng(seed))
    panels, distances, info = [], [], {"is_success": False}
    for _ in range(steps):
        panels.append(side_by_side(observation["achieved_goal"][0], observation["desired_goal"][0]))
        observation, _, terminated, truncated, info = env.step(expert.act())
        distances.append(info["pixel_distance"])
        if terminated or truncated:
            break
    env.close()
    write_gif(panels, path, upscale=GIF_SCALE, fps=10)
    return {"steps": len(distances), "success": bool(info["is_success"]),
            "mean_pixel_distance": float(np.mean(distances))}  # fmt: skip


def policy_rollout_gif(path: Path, policy: Path, seed: int) -> dict:
    """One episode of the saved ``policy`` in its own evaluation env (the subgoal model it
    was trained with), recorded as current | imagined; returns a summary of it."""
    from src.rl.evaluate import evaluate_policy

    summary, _ = evaluate_policy(policy, 1, seed, gif=path, gif_upscale=GIF_SCALE)
    return {"steps": int(summary["episode_length"]), "success": bool(summary["success_rate"])}


def _step(number: int, text: str) -> float:
    print(f"\n[{number}] {text}", flush=True)
    return time.perf_counter()


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m src.cli quickstart", description=__doc__)
    parser.add_argument("--collect_config", type=str, default="configs/data/quickstart.yaml")
    parser.add_argument("--pairs_config", type=str, default="configs/data/frame_pairs.yaml")
    parser.add_argument("--out", type=str, default="outputs/quickstart")
    parser.add_argument(
        "--agent", type=str, default="policy", choices=AGENTS, help="who acts in the rollout"
    )
    parser.add_argument(
        "--policy", type=str | None, default=None, help="--agent policy: default shipped"
    )
    parser.add_argument(
        "--checkpoint", type=str | None, default=None, help="--agent expert: subgoal model"
    )
    parser.add_argument("--rollout_steps", type=int, default=80, help="--agent expert")
    args = parser.parse_args(argv)
    if args.agent == "policy" and args.checkpoint is not None:
        raise ValueError(
            "--checkpoint sets the subgoal model of --agent expert; the trained agent dreams "
            "with the model of its own config (--policy)"
        )
    if args.agent == "expert" and args.policy is not None:
        raise ValueError("--policy is the agent of --agent policy; drop it, or drop --agent expert")
    policy = None
    if args.agent == "policy":
        from src.rl.evaluate import SHIPPED_POLICY, policy_files

        policy = Path(args.policy) if args.policy is not None else SHIPPED_POLICY
        policy_files(policy)  # a missing file fails now, not after steps 1 and 2
    out = Path(args.out)
    start = time.perf_counter()

    collect_values = build_collect_parser().parse_args(["--config", args.collect_config]).as_dict()
    collect_values.pop("config", None)
    collect = CollectConfig(**collect_values)
    t = _step(1, f"expert dataset {collect.dataset_id} ({args.collect_config})")
    if collect.dataset_id in minari.list_local_datasets():
        print("    already in the local Minari store: kept as it is")
    else:
        dataset, _ = collect_dataset(collect)
        print(
            f"    wrote {dataset.total_episodes} episodes, {dataset.total_steps} steps "
            f"in {time.perf_counter() - t:.0f} s"
        )

    pairs_args = build_pairs_parser().parse_args(["--config", args.pairs_config])
    spec = FramePairSpec(**{**pairs_args.pairs.as_dict(), "dataset_id": collect.dataset_id})
    t = _step(2, f"frame pairs at {spec.image_size} px, k = {spec.k} ({args.pairs_config})")
    pairs, cache = load_or_build_frame_pairs(spec, pairs_args.cache_dir)
    preview = save_pair_preview(pairs, out / "pairs.png")
    print(
        f"    {len(pairs)} pairs from {len(pairs.episode_ids)} episodes in "
        f"{time.perf_counter() - t:.0f} s\n    cache   {cache}\n    preview {preview}"
    )

    rollout = out / "rollout.gif"
    if policy is not None:
        text = f"DreamerKitchen-v0 rollout ({policy.name} at the controls): current | imagined"
        t = _step(3, text)
        summary = policy_rollout_gif(rollout, policy, seed=0)
        detail = f" (one episode; `python -m src.cli evaluate --policy {policy}` scores more)"
    else:
        t = _step(3, "DreamerKitchen-v0 rollout (expert at the controls): current | imagined")
        summary = expert_rollout_gif(rollout, args.checkpoint, args.rollout_steps, seed=0)
        detail = f", mean pixel distance to the subgoal {summary['mean_pixel_distance']:.3f}"
    print(
        f"    {summary['steps']} steps, tasks {'done' if summary['success'] else 'not done'}"
        f"{detail}, in {time.perf_counter() - t:.0f} s\n    gif     {rollout}"
    )

    print(f"\nquickstart done in {time.perf_counter() - start:.0f} s; outputs in {out}/")
    return 0
