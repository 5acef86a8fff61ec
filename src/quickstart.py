"""``python -m src.cli quickstart``: the project's main job, end to end, on shipped defaults.

1. Record a small scripted-expert Minari dataset (skipped when it already exists): new
   episodes, none of which the shipped subgoal model trained on.
2. Render its frame pairs (I_t, I_{t+k}) as the subgoal model sees frames (its size, k
   and render preset), let the model dream I_{t+k} from each I_t, and score the dreams
   against the true futures beside copying I_t; ``dreams.png`` shows a few rows of
   current | true I_{t+k} | dream. The model is the one step 3 dreams with: the agent's
   own (the shipped agent's config pins ``subgoal_cpu.safetensors``, the model it was
   trained with, and records its hash, checked before anything runs), or for
   ``--agent expert`` the ``--checkpoint`` given, default the env's default model.
3. Put an agent at the controls of ``DreamerKitchen-v0``, which imagines its subgoals
   with that model: the shipped PPO agent (``--agent policy``: it acts from the state
   and the imagined subgoal, sampling its actions as it was selected to) for
   ``--episodes`` episodes from evaluation seed ``--seed``, or the scripted expert
   (``--agent expert``) for one episode. Prints the tasks done and the step each was
   done at; ``rollout.gif`` shows the first episode as current | imagined.

The shipped agent was chosen by 20 sampled episodes from evaluation seed 20000
(``checkpoints/README.md``); quickstart's default seed is that protocol's, fixed before
any demo was run, and the action draws are seeded by the policy's config (its
``seed``), as ``evaluate`` seeds them: the same command gives the same GIF.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import minari
import numpy as np
import torch
from jsonargparse import ArgumentParser

from src.data.frame_pairs import FramePairs, FramePairSpec, load_or_build_frame_pairs
from src.diffusion.metrics import frame_psnr
from src.kitchen.collect import CollectConfig, collect_dataset
from src.kitchen.collect import build_parser as build_collect_parser
from src.kitchen.expert import KitchenExpert
from src.kitchen.render import DEFAULT_RENDER_PRESET
from src.kitchen.tasks import TASKS
from src.utils.io import atomic_path
from src.utils.panels import side_by_side, write_gif

GIF_SCALE = 3  # 64 px frames are small on a screen
AGENTS = ("policy", "expert")
# The shipped agent's selection protocol (checkpoints/README.md): 20 episodes with
# sampled actions from evaluation seed 20000.
SELECTION_SEED = 20000
DREAM_ROWS = 4  # rows of dreams.png
DREAM_BATCH = 64
DREAM_SEED = 0


# -- step 2: the model's dreams against the true futures -------------------------------


def subgoal_model(env_kwargs: dict[str, Any]):
    """The subgoal model DreamerKitchen-v0 imagines with under ``env_kwargs`` (its make()
    kwargs), loaded with the same sampler settings."""
    from src.envs.frame_models import ImaginationSettings

    return ImaginationSettings.from_env_kwargs(env_kwargs).load()


def model_pair_spec(predictor, dataset_id: str) -> FramePairSpec:
    """Pairs of ``dataset_id`` made as the model's own training pairs were: its frame
    size, k and render preset (the env's defaults for a model that records none)."""
    data = predictor.data_config
    return FramePairSpec(
        dataset_id=dataset_id,
        k=int(data.get("k", FramePairSpec.k)),
        num_episodes=None,
        image_size=predictor.image_size,
        render_preset=data.get("render_preset") or DEFAULT_RENDER_PRESET,
    )


def psnr(frames: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Per-frame PSNR (dB) of uint8 (B, H, W) ``frames`` against ``reference``, as
    ``bench sampler`` scores it (capped at 100 dB for an exact copy), in float64."""

    def unit(images: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(images.astype(np.float64) / 255.0)

    return frame_psnr(unit(frames), unit(reference)).numpy()


def dream_pairs(predictor, pairs: FramePairs, seed: int = DREAM_SEED) -> np.ndarray:
    """uint8 (P, H, W): the model's dream of I_{t+k} from each pair's I_t, told the task
    in progress when the model is task-conditioned; seeded, so a rerun dreams alike."""
    conditioned = predictor.task_vocabulary is not None
    generator = torch.Generator().manual_seed(seed)
    dreams = []
    for start in range(0, len(pairs), DREAM_BATCH):
        batch = slice(start, start + DREAM_BATCH)
        tasks = [TASKS[t] if t >= 0 else None for t in pairs.task[batch]] if conditioned else None
        dreams.append(predictor.predict(pairs.frames[pairs.current[batch]], generator, tasks))
    return np.concatenate(dreams)


def save_dream_preview(
    pairs: FramePairs, dreams: np.ndarray, path: Path, rows: int = DREAM_ROWS
) -> Path:
    """PNG of ``rows`` pairs spread over the episodes: current | true I_{t+k} | dream,
    each dream titled with its PSNR against the truth and that of copying I_t."""
    import matplotlib

    matplotlib.use("Agg")  # files only: no display on these machines
    import matplotlib.pyplot as plt

    chosen = np.linspace(0, len(pairs) - 1, min(rows, len(pairs))).round().astype(int)
    k = int(pairs.header.get("k", pairs.future[0] - pairs.current[0]))
    first = {e: int(np.flatnonzero(pairs.frame_episode == e)[0]) for e in pairs.episode_ids}
    fig, axes = plt.subplots(len(chosen), 3, figsize=(6.6, 2.3 * len(chosen)), squeeze=False)
    for row, index in zip(axes, chosen, strict=True):
        current = pairs.frames[pairs.current[index]]
        future = pairs.frames[pairs.future[index]]
        episode = int(pairs.frame_episode[pairs.current[index]])
        t = int(pairs.current[index]) - first[episode]
        dream_db = psnr(dreams[index][None], future[None])[0]
        copy_db = psnr(current[None], future[None])[0]
        titles = (
            f"episode {episode}, $I_{{{t}}}$",
            f"true $I_{{{t + k}}}$",
            f"dream: {dream_db:.1f} dB (copy {copy_db:.1f})",
        )
        for ax, image, title in zip(row, (current, future, dreams[index]), titles, strict=True):
            ax.imshow(image, cmap="gray", vmin=0, vmax=255)
            ax.set_title(title, fontsize=9)
            ax.axis("off")
    fig.suptitle(f"{pairs.header.get('dataset_id', '')}: the subgoal model's dreams, k = {k}")
    fig.tight_layout()
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return path


# -- step 3: an agent at the controls --------------------------------------------------


def policy_rollout(path: Path, policy: Path, seed: int, episodes: int = 1) -> dict:
    """``episodes`` episodes of the saved ``policy`` in its own evaluation env (the
    subgoal model it was trained with), acting in its config's evaluation mode
    (``eval.deterministic``), seeded as ``evaluate`` seeds them; the first episode is
    recorded to ``path`` as current | imagined. Returns the tasks asked, each episode's
    success, length and the step each task was done at."""
    from src.rl.evaluate import load_policy
    from src.rl.playback import play_episodes

    model, env, experiment, _ = load_policy(policy, seed)
    try:
        played = play_episodes(
            model,
            env,
            episodes,
            seed,
            experiment.eval.deterministic,
            lambda episode, _: episode == 0,
        )
    finally:
        env.close()
    write_gif(played.frames, path, upscale=GIF_SCALE)
    return {
        "tasks": list(experiment.env.tasks),
        "deterministic": experiment.eval.deterministic,
        "episodes": [
            {"success": bool(success), "steps": length, "done_at": done_at}
            for success, length, done_at in zip(
                played.successes, played.lengths, played.done_at, strict=True
            )
        ],
    }


def expert_rollout(path: Path, checkpoint: str | None, steps: int, seed: int) -> dict:
    """One episode of the scripted expert at the controls of DreamerKitchen-v0, recorded
    to ``path`` as what it sees | what the model imagines; returns it as
    :func:`policy_rollout` does, with the mean pixel distance to the subgoal."""
    from src.envs import ENV_ID

    env = gym.make(ENV_ID, checkpoint=checkpoint, max_episode_steps=steps)
    # The expert reads the kitchen's sim to plan and acts through DreamerKitchen's step.
    expert = KitchenExpert(env.unwrapped.kitchen, env.unwrapped.tasks)
    tasks = list(env.unwrapped.tasks)
    observation, _ = env.reset(seed=seed)
    expert.reset(rng=np.random.default_rng(seed))
    panels, distances, done_at, info = [], [], {}, {"is_success": False}
    for step in range(1, steps + 1):
        panels.append(side_by_side(observation["achieved_goal"][0], observation["desired_goal"][0]))
        observation, _, terminated, truncated, info = env.step(expert.act())
        distances.append(info["pixel_distance"])
        for task in info["tasks_completed"]:
            done_at.setdefault(task, step)
        if terminated or truncated:
            break
    env.close()
    write_gif(panels, path, upscale=GIF_SCALE, fps=10)
    episode = {"success": bool(info["is_success"]), "steps": len(distances), "done_at": done_at}
    return {"tasks": tasks, "episodes": [episode], "mean_pixel_distance": float(np.mean(distances))}


def describe_episode(episode: dict, tasks: list[str]) -> str:
    """'kettle done at step 21' / 'kettle not done in 280 steps', task by task."""
    parts = [
        f"{task} done at step {episode['done_at'][task]}"
        if task in episode["done_at"]
        else f"{task} not done in {episode['steps']} steps"
        for task in tasks
    ]
    return "; ".join(parts)


def _step(number: int, text: str) -> float:
    print(f"\n[{number}] {text}", flush=True)
    return time.perf_counter()


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m src.cli quickstart", description=__doc__)
    parser.add_argument("--collect_config", type=str, default="configs/data/quickstart.yaml")
    parser.add_argument("--cache_dir", type=str, default=".cache/frame_pairs")
    parser.add_argument("--out", type=str, default="outputs/quickstart")
    parser.add_argument("--agent", default="policy", choices=AGENTS, help="who acts in the rollout")
    parser.add_argument(
        "--policy", type=str | None, default=None, help="--agent policy: default shipped"
    )
    parser.add_argument(
        "--episodes", type=int, default=5, help="--agent policy: episodes scored (≥ 1)"
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=SELECTION_SEED,
        help="first episode seed (default: the shipped agent's selection protocol's)",
    )
    parser.add_argument(
        "--checkpoint",
        type=str | None,
        default=None,
        help="--agent expert: subgoal model (default: the env's default model)",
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
    if args.episodes < 1:
        raise ValueError(f"--episodes must be ≥ 1, got {args.episodes}")
    if args.rollout_steps < 1:
        raise ValueError(f"--rollout_steps must be ≥ 1, got {args.rollout_steps}")
    policy, env_kwargs = None, {"checkpoint": args.checkpoint}
    if args.agent == "policy":
        from src.rl.config import parse_config
        from src.rl.evaluate import SHIPPED_POLICY, check_subgoal_model, policy_files

        policy = Path(args.policy) if args.policy is not None else SHIPPED_POLICY
        zip_path, config, _ = policy_files(policy)  # a missing file fails now, not after step 1
        experiment = parse_config(["--config", str(config)])[0]
        # So does a subgoal model other than the one the agent's config records.
        check_subgoal_model(experiment, config, zip_path)
        env_kwargs = experiment.env.kwargs
    predictor = subgoal_model(env_kwargs)  # a missing model fails now too
    out = Path(args.out)
    start = time.perf_counter()

    collect_values = build_collect_parser().parse_args(["--config", args.collect_config]).as_dict()
    collect_values.pop("config", None)
    collect = CollectConfig(**collect_values)
    t = _step(1, f"new expert episodes: dataset {collect.dataset_id} ({args.collect_config})")
    if collect.dataset_id in minari.list_local_datasets():
        print("    already in the local Minari store: kept as it is")
    else:
        dataset, _ = collect_dataset(collect)
        print(
            f"    wrote {dataset.total_episodes} episodes, {dataset.total_steps} steps "
            f"in {time.perf_counter() - t:.0f} s"
        )

    spec = model_pair_spec(predictor, collect.dataset_id)
    from src.envs.frame_models import subgoal_checkpoint_path

    model_name = subgoal_checkpoint_path(env_kwargs.get("checkpoint")).name
    t = _step(
        2,
        f"the subgoal model {model_name} dreams I_t+{spec.k} on them ({spec.image_size} px, "
        f"{spec.render_preset} frames, as it was trained)",
    )
    pairs, cache = load_or_build_frame_pairs(spec, args.cache_dir)
    dreams = dream_pairs(predictor, pairs)
    futures = pairs.frames[pairs.future]
    dream_db = psnr(dreams, futures).mean()
    copy_db = psnr(pairs.frames[pairs.current], futures).mean()
    preview = save_dream_preview(pairs, dreams, out / "dreams.png")
    print(
        f"    {len(pairs)} pairs from {len(pairs.episode_ids)} episodes: dream PSNR "
        f"{dream_db:.2f} dB against the true I_t+{spec.k}, copying I_t {copy_db:.2f} dB, "
        f"in {time.perf_counter() - t:.0f} s\n    cache   {cache}\n    dreams  {preview}"
    )

    rollout = out / "rollout.gif"
    if policy is not None:
        t = _step(
            3,
            f"DreamerKitchen-v0 ({policy.name} at the controls, {args.episodes} episodes "
            f"from seed {args.seed}): current | imagined",
        )
        summary = policy_rollout(rollout, policy, args.seed, args.episodes)
        detail = "mean actions" if summary["deterministic"] else "sampled actions"
    else:
        t = _step(3, "DreamerKitchen-v0 (scripted expert at the controls): current | imagined")
        summary = expert_rollout(rollout, args.checkpoint, args.rollout_steps, args.seed)
        detail = f"mean pixel distance to the subgoal {summary['mean_pixel_distance']:.3f}"
    episodes = summary["episodes"]
    print(f"    episode 0 (the GIF): {describe_episode(episodes[0], summary['tasks'])}")
    for index, episode in enumerate(episodes[1:], start=1):
        print(f"    episode {index}: {describe_episode(episode, summary['tasks'])}")
    successes = sum(episode["success"] for episode in episodes)
    print(
        f"    success {successes} / {len(episodes)} ({detail}), "
        f"in {time.perf_counter() - t:.0f} s\n    gif     {rollout}"
    )
    if policy is not None:
        print(
            f"    (a few episodes; `python -m src.cli evaluate --policy {policy} --episodes 20 "
            "--seed 30000` scores it on 20 more)"
        )

    print(f"\nquickstart done in {time.perf_counter() - start:.0f} s; outputs in {out}/")
    return 0
