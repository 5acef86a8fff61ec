"""``bench encoder``: which frame encoder's latent distance should the env measure to the dream?

On held-out expert episodes (the encoders' test split, ``--split val`` for validation;
the subgoal model's split is the same in the shipped presets), every candidate given by
``--encoders`` and, in the same run, **pixel distance** (L2 over the [−1, 1] frame) are
scored on four questions:

- **Ranking.** From the expert's states (every ``--stride``-th step with a frame k steps
  ahead), the state is restored in FrankaKitchen-v1 (physics from the dataset's
  observation, as ``scripts/analysis/shaping_action_ranking.py`` branches restored env
  states) and stepped once with the expert's recorded action, the zero action and
  ``--random`` clipped N(0, 1) actions; each next frame is rendered from the true sim
  state. Scored: how often the expert's next frame is nearer the goal than a random
  action's (ties half) and than standing still's, over the states where the expert
  moves (its robot joints end more than ``--moving_threshold`` rad from standing
  still's). Goals: the true I_{t+k}, then the dream Î of the subgoal model from I_t
  toward the task in progress (the env's own goal; loaded as the env loads it).
- **Progress.** Spearman ρ, along each task of each held-out episode (from the previous
  completion to this one), between the step and the distance to the frame at the task's
  completion; −1: the distance falls every step.
- **Probe.** R² on the held-out frames of a least-squares linear map from z to the task
  objects' joints (kettle position, microwave hinge, bottom burner, light switch, slide
  cabinet), fitted on ``--probe_frames`` training frames; beside PCA of the pixels at the
  same d, fitted on the same frames.
- **Cost.** GFLOP (``torch.utils.flop_counter``) and median ms of one frame at batch 1 on
  one thread, the candidates timed in turns.

**Target**: on both goals, the expert-above-random score above pixel distance's, and the
expert above standing still in ≥ 90 % of the states where it moves. The choice: among
the candidates that meet it, the best expert-above-random toward the dream; if none
does, the first candidate in the order stated before any measurement
(:data:`~src.encoder.encoder.PREFERENCE_ORDER`, docs/encoder.md), and the JSON says so.

A table per section, a summary table, then one JSON line (``--out``: also to a file).
"""

from __future__ import annotations

import argparse
import inspect
import math
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import torch
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import OBS_ELEMENT_INDICES
from torch.utils.flop_counter import FlopCounterMode

from src.bench.options import positive_int
from src.data.datamodule import FramePairDataModule
from src.data.episodes import iter_kitchen_episodes, load_minari_dataset
from src.diffusion.cost import interleaved_ms
from src.encoder.encoder import FrameEncoderModel
from src.encoder.measures import (
    GOALS,
    PixelPCA,
    choose,
    linear_probe_r2,
    meets_target,
    preferred,
    ranking_rows,
    spearman,
)
from src.envs.frame_models import (
    DEFAULT_PRECISION,
    DEFAULT_RUNTIME,
    load_subgoal_predictor,
    subgoal_checkpoint_path,
)
from src.kitchen.env import make_franka_kitchen
from src.kitchen.render import DEFAULT_RENDER_PRESET, KitchenRenderer
from src.kitchen.state import observation_to_qpos, observation_to_qvel
from src.kitchen.tasks import NO_TASK, first_completion_steps, tasks_in_progress
from src.utils.io import check_output_dir, check_output_file, file_sha256
from src.utils.precision import cpu_description
from src.utils.report import emit_report, format_table

# The data settings that decide which episodes are held out: every encoder of one run
# (and ideally the subgoal model) must share them, or "held out" means nothing.
SPLIT_KEYS = ("dataset_id", "num_episodes", "tasks", "val_fraction", "test_fraction", "split_seed")
# The task objects' sim-qpos indices (FrankaKitchen's own task joints); the kettle by its
# position only (its free joint's first three numbers), not its quaternion.
PROBE_TARGETS = {
    "kettle position": OBS_ELEMENT_INDICES["kettle"][:3],
    "microwave hinge": OBS_ELEMENT_INDICES["microwave"],
    "bottom burner": OBS_ELEMENT_INDICES["bottom burner"],
    "light switch": OBS_ELEMENT_INDICES["light switch"],
    "slide cabinet": OBS_ELEMENT_INDICES["slide cabinet"],
}
RANK_COLUMNS = (
    "scorer", "goal", "states", "above_random", "random_95", "random_vs_pixel",
    "random_vs_pixel_95", "above_still", "still_95", "still_vs_pixel", "still_vs_pixel_95",
    "moving_states",
)  # fmt: skip
PROGRESS_COLUMNS = ("scorer", "segments", "rho_mean", "rho_median", "falling")
PROBE_COLUMNS = ("features", "d", *PROBE_TARGETS, "mean")
COST_COLUMNS = ("encoder", "kind", "d", "gflop", "ms_per_frame", "parameters")
SUMMARY_COLUMNS = (
    "scorer", "kind", "d", "meets_target", "rank_true", "rank_dream", "still_true",
    "still_dream", "rho_mean", "probe_r2", "gflop", "ms_per_frame",
)  # fmt: skip
DREAM_BATCH = 64


@dataclass
class Episode:
    """One episode of the cache with what its states say: frames (L, H, W) uint8,
    observations (L, 59), the actions taken from them (L − 1, 9; None where not read),
    the task in progress per step (None: none) and each task's first completion."""

    episode_id: int
    frames: np.ndarray
    observations: np.ndarray
    actions: np.ndarray | None
    tasks: list[str | None]
    completions: dict[str, int]


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m src.cli bench encoder", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--encoders", nargs="+", required=True, help="exported .safetensors")
    parser.add_argument("--split", choices=["test", "val"], default="test")
    parser.add_argument("--subgoal_model", default=None, help="the dreamer (default: shipped)")
    parser.add_argument("--precision", default=DEFAULT_PRECISION, help="of the dreams")
    parser.add_argument("--runtime", default=DEFAULT_RUNTIME, help="of the dreams")
    parser.add_argument("--k", type=positive_int, default=None, help="default: the subgoal model's")
    parser.add_argument("--episodes", type=positive_int, default=None, help="default: all held out")
    parser.add_argument("--stride", type=positive_int, default=1, help="every n-th state ranked")
    parser.add_argument("--random", type=positive_int, default=8, help="random actions a state")
    parser.add_argument("--moving_threshold", type=float, default=0.01, help="rad")
    parser.add_argument("--probe_frames", type=positive_int, default=2000)
    parser.add_argument(
        "--probe_min_range",
        type=float,
        default=0.01,
        help="rad or m: a joint that moves less over the held-out frames gets no R²",
    )
    parser.add_argument("--timing_repeats", type=positive_int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cache_dir", default=".cache/frame_pairs")
    parser.add_argument("--out", type=Path, help="also write the JSON line here, atomically")
    return parser


# -- data ----------------------------------------------------------------------------------


def shared_data_config(encoders: Mapping[str, FrameEncoderModel]) -> dict[str, Any]:
    """The data settings the encoders share; a ValueError names any that differ."""
    configs = {name: model.data_config for name, model in encoders.items()}
    first_name, first = next(iter(configs.items()))
    missing = [name for name, config in configs.items() if "dataset_id" not in config]
    if missing:
        raise ValueError(f"{missing}: no training data recorded; export them again")
    for name, config in configs.items():
        keys = [*SPLIT_KEYS, "image_size", "render_preset"]
        differ = [key for key in keys if config.get(key) != first.get(key)]
        if differ:
            raise ValueError(
                f"{name} and {first_name} were trained on other data or splits ({differ}): "
                "scored on one held-out split, they must share it"
            )
    return first


def _spread(total: int, count: int) -> np.ndarray:
    if total <= count:
        return np.arange(total)
    return np.unique(np.linspace(0, total - 1, count).round().astype(int))


def load_episodes(
    data_config: Mapping[str, Any], split: str, cache_dir: str, with_actions: bool
) -> list[Episode]:
    """The ``split`` episodes of the frame-pair cache that ``data_config`` names, with their
    states (and actions) from the Minari dataset."""
    accepted = inspect.signature(FramePairDataModule).parameters
    data = FramePairDataModule(
        **{k: v for k, v in data_config.items() if k in accepted}, cache_dir=cache_dir
    )
    data.prepare_data()
    data.setup()
    pairs = data.pairs
    tasks = pairs.header["tasks"]
    wanted = set(np.unique(pairs.pair_episode[data.split_pair_indices(split)]).tolist())
    dataset = load_minari_dataset(pairs.header["dataset_id"])
    actions = {}
    if with_actions:
        for raw in dataset.iterate_episodes(episode_indices=sorted(wanted)):
            actions[int(raw.id)] = np.asarray(raw.actions, np.float64)
    episodes = []
    for kept in iter_kitchen_episodes(dataset, pairs.header["num_episodes"], tasks):
        if kept.episode_id not in wanted:
            continue
        frames = pairs.frames[pairs.frame_episode == kept.episode_id]
        if len(frames) != len(kept.observations):
            raise ValueError(
                f"episode {kept.episode_id}: {len(frames)} cached frames for "
                f"{len(kept.observations)} states; delete the cache in {cache_dir} to rebuild it"
            )
        labels = tasks_in_progress(kept.observations, tasks)
        episodes.append(
            Episode(
                kept.episode_id,
                frames,
                kept.observations,
                actions[kept.episode_id][: len(frames) - 1] if with_actions else None,
                [None if label == NO_TASK else tasks[label] for label in labels],
                first_completion_steps(kept.observations, tasks),
            )
        )
    if not episodes:
        raise ValueError(f"the {split} split of {dict(data_config)} has no episodes")
    return episodes


# -- ranking -------------------------------------------------------------------------------


@dataclass
class Branches:
    """Per ranked state (an episode and a step): the next frames (S, 2 + R, H, W) of the
    expert's, the zero and the random actions, the goals (S, H, W) by name, whether the
    expert moves, and the mean largest robot-joint gap between the expert's branch and
    the dataset's next state (how faithfully the state was restored)."""

    states: list[tuple[Episode, int]]
    frames: np.ndarray
    goals: dict[str, np.ndarray]
    moving: np.ndarray
    restore_gap: float


def _restore(robot, observation: np.ndarray) -> None:
    """The kitchen at a dataset state: the whole MuJoCo state reset (so every branch
    starts from the same solver warm start), then qpos and qvel from the observation;
    the robot's last joint reading, which the next action's position target is built
    on, is the observation's own (the noisy reading the expert acted on)."""
    mujoco.mj_resetData(robot.model, robot.data)
    robot.set_state(observation_to_qpos(observation), observation_to_qvel(observation))
    robot._last_robot_qpos = np.array(observation[:9], dtype=np.float64)


def branch_states(
    episodes: Sequence[Episode], k: int, args: argparse.Namespace, image_size: int, preset: str
) -> Branches:
    """Branch every ranked state (goal: the true I_{t+k} only; the dream comes after)."""
    # The tasks to complete do not change the physics: the env's default ones.
    env = make_franka_kitchen()
    env.reset(seed=args.seed)
    robot = env.unwrapped.robot_env
    low, high = env.action_space.low, env.action_space.high
    draws = np.random.default_rng(args.seed)
    states, frames, goals, moving, gaps = [], [], [], [], []
    try:
        with KitchenRenderer(image_size, preset) as renderer:
            for episode in episodes:
                for t in range(0, len(episode.frames) - k, args.stride):
                    actions = [episode.actions[t], np.zeros_like(low)]
                    actions += [np.clip(draws.normal(size=low.shape), low, high)
                                for _ in range(args.random)]  # fmt: skip
                    branch, joints = [], []
                    for action in actions:
                        _restore(robot, episode.observations[t])
                        robot.step(action)
                        branch.append(renderer.render_qpos_qvel(robot.data.qpos, robot.data.qvel))
                        joints.append(np.array(robot.data.qpos[:9]))
                    gaps.append(np.abs(joints[0] - episode.observations[t + 1][:9]).max())
                    moving.append(np.abs(joints[0] - joints[1]).max() > args.moving_threshold)
                    states.append((episode, t))
                    frames.append(np.stack(branch))
                    goals.append(episode.frames[t + k])
    finally:
        env.close()
    if not states:
        raise ValueError(f"no held-out state has a frame k = {k} steps ahead; lower --k")
    goals = {"true": np.stack(goals)}
    return Branches(states, np.stack(frames), goals, np.array(moving), float(np.mean(gaps)))


def dream_goals(predictor, states: Sequence[tuple[Episode, int]], seed: int) -> np.ndarray:
    """The subgoal model's dream from each state's frame toward its task in progress (the
    env's goal), in batches, seeded."""
    vocabulary = predictor.task_vocabulary
    generator = torch.Generator().manual_seed(seed)
    dreams = []
    for i in range(0, len(states), DREAM_BATCH):
        chunk = states[i : i + DREAM_BATCH]
        frames = np.stack([episode.frames[t] for episode, t in chunk])
        tasks = None
        if vocabulary is not None:
            tasks = [e.tasks[t] if e.tasks[t] in vocabulary else None for e, t in chunk]
        dreams.append(predictor.predict(frames, generator, tasks=tasks))
    return np.concatenate(dreams)


Embed = Callable[[np.ndarray], np.ndarray]


def pixel_embedding(frames: np.ndarray) -> np.ndarray:
    """Pixel distance as an embedding: the frame itself, flattened, in [−1, 1]."""
    return frames.reshape(len(frames), -1).astype(np.float32) / 127.5 - 1.0


def ranking_outcomes(embed: Embed, branches: Branches) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per goal, per state: the share of random actions whose next frame the expert's is
    nearer the goal than (ties half), and, in the states where the expert moves, whether
    it is nearer than the zero action's (1, ½ or 0)."""
    count, options = branches.frames.shape[:2]
    z = embed(branches.frames.reshape(count * options, *branches.frames.shape[2:]))
    z = z.reshape(count, options, -1)
    outcomes = {}
    for goal in GOALS:
        target = embed(branches.goals[goal])
        distance = np.linalg.norm(z - target[:, None, :], axis=-1)
        expert, still, random = distance[:, 0], distance[:, 1], distance[:, 2:]
        outcomes[goal] = (
            preferred(expert[:, None], random).mean(axis=1),
            preferred(expert, still)[branches.moving],
        )
    return outcomes


# -- progress and probe -------------------------------------------------------------------


def progress_row(name: str, embed: Embed, episodes: Sequence[Episode]) -> dict[str, Any]:
    """Spearman ρ of step against the distance to each task's completion frame, per task
    of each episode (from the previous completion); an episode that completes nothing
    counts once, toward its last frame."""
    rhos = []
    for episode in episodes:
        ends = sorted(set(episode.completions.values())) or [len(episode.frames) - 1]
        z = embed(episode.frames)
        start = 0
        for end in ends:
            if end - start >= 2:
                distance = np.linalg.norm(z[start : end + 1] - z[end], axis=-1)
                rhos.append(spearman(np.arange(start, end + 1), distance))
            start = end
    values = np.array([r for r in rhos if not math.isnan(r)])
    return {
        "scorer": name,
        "segments": len(values),
        "rho_mean": float(values.mean()) if len(values) else math.nan,
        "rho_median": float(np.median(values)) if len(values) else math.nan,
        "falling": float((values < 0).mean()) if len(values) else math.nan,
    }


def probe_targets(observations: np.ndarray) -> np.ndarray:
    qpos = observation_to_qpos(observations)
    return np.concatenate([qpos[:, index] for index in PROBE_TARGETS.values()], axis=1)


def probe_row(
    name: str,
    d: int,
    train: tuple[np.ndarray, np.ndarray],
    test: tuple[np.ndarray, np.ndarray],
    min_range: float,
) -> dict[str, Any]:
    """R² per task object (the mean over its joints that move by more than ``min_range``
    over the held-out frames; NaN for an object none of whose joints does)."""
    r2 = linear_probe_r2(*train, *test, min_range=min_range)
    row: dict[str, Any] = {"features": name, "d": d}
    column = 0
    for target, index in PROBE_TARGETS.items():
        values = r2[column : column + len(index)]
        column += len(index)
        row[target] = float(np.nanmean(values)) if not np.isnan(values).all() else math.nan
    objects = [row[t] for t in PROBE_TARGETS if not math.isnan(row[t])]
    row["mean"] = float(np.mean(objects)) if objects else math.nan
    return row


def probe_rows(
    encoders: Mapping[str, FrameEncoderModel],
    train_episodes: Sequence[Episode],
    test_episodes: Sequence[Episode],
    count: int,
    seed: int,
    min_range: float,
) -> list[dict[str, Any]]:
    train_frames = np.concatenate([e.frames for e in train_episodes])
    train_states = np.concatenate([e.observations for e in train_episodes])
    chosen = _spread(len(train_frames), count)
    train_frames, train_y = train_frames[chosen], probe_targets(train_states[chosen])
    test_frames = np.concatenate([e.frames for e in test_episodes])
    test_y = probe_targets(np.concatenate([e.observations for e in test_episodes]))
    rows = []
    for name, model in encoders.items():
        train = (model.encode(train_frames), train_y)
        test = (model.encode(test_frames), test_y)
        rows.append(probe_row(name, model.latent_dim, train, test, min_range))
    for d in sorted({model.latent_dim for model in encoders.values()}):
        pca = PixelPCA(train_frames, d, seed)
        train = (pca.transform(train_frames), train_y)
        test = (pca.transform(test_frames), test_y)
        rows.append(
            probe_row(f"pixel PCA-{pca.components}", pca.components, train, test, min_range)
        )
    return rows


# -- cost -------------------------------------------------------------------


def cost_rows(encoders: Mapping[str, FrameEncoderModel], repeats: int) -> list[dict[str, Any]]:
    """GFLOP and median ms of one frame at batch 1 on one thread, per encoder."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        calls, rows = {}, []
        for name, model in encoders.items():
            frame = np.zeros((1, model.image_size, model.image_size), np.uint8)
            counter = FlopCounterMode(display=False)
            with counter:
                model.encode(frame)
            calls[name] = lambda model=model, frame=frame: model.encode(frame)
            rows.append(
                {
                    "encoder": name,
                    "kind": model.kind,
                    "d": model.latent_dim,
                    "gflop": counter.get_total_flops() / 1e9,
                    "parameters": sum(p.numel() for p in model.net.parameters()),
                }
            )
        ms = interleaved_ms(calls, repeats)
    finally:
        torch.set_num_threads(threads)
    for row in rows:
        row["ms_per_frame"] = ms[row["encoder"]]
    return rows


def _plain(value: Any) -> Any:
    """NaN → None, recursively: the JSON line stays strict JSON."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return _plain(value.item())
    return value


def _names(paths: Sequence[str]) -> list[str]:
    stems = [Path(p).stem for p in paths]
    return stems if len(set(stems)) == len(stems) and "pixel" not in stems else list(paths)


def main(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    if args.out is not None:  # before the benchmark's minutes, not after them
        check_output_file(args.out, "--out")
    check_output_dir(args.cache_dir, "--cache_dir", writable=False)
    names = _names(args.encoders)
    encoders = {
        n: FrameEncoderModel.from_file(p) for n, p in zip(names, args.encoders, strict=True)
    }
    data_config = shared_data_config(encoders)
    size = next(iter(encoders.values())).image_size
    predictor = load_subgoal_predictor(
        args.subgoal_model, precision=args.precision, runtime=args.runtime
    )
    if predictor.image_size != size:
        raise ValueError(
            f"the subgoal model dreams {predictor.image_size} px frames and the encoders take "
            f"{size} px: the dream is a goal for the encoder, so they must match"
        )
    subgoal_data = predictor.data_config or {}
    if any(subgoal_data.get(key) != data_config.get(key) for key in SPLIT_KEYS if subgoal_data):
        warnings.warn(
            "the subgoal model was trained on another split than the encoders: some held-out "
            "episodes may be its training episodes, which flatters its dreams",
            stacklevel=2,
        )
    k = args.k or subgoal_data.get("k") or data_config.get("k", 5)
    held_out = load_episodes(data_config, args.split, args.cache_dir, with_actions=True)
    held_out = held_out[: args.episodes] if args.episodes else held_out
    train = load_episodes(data_config, "train", args.cache_dir, with_actions=False)

    preset = data_config.get("render_preset") or DEFAULT_RENDER_PRESET
    branches = branch_states(held_out, k, args, size, preset)
    branches.goals["dream"] = dream_goals(predictor, branches.states, args.seed)
    scorers: dict[str, Embed] = {"pixel": pixel_embedding}
    scorers.update({name: model.encode for name, model in encoders.items()})
    outcomes = {name: ranking_outcomes(embed, branches) for name, embed in scorers.items()}
    ranking = [
        row
        for name in scorers
        for row in ranking_rows(
            name, outcomes[name], outcomes["pixel"] if name != "pixel" else None
        )
    ]
    progress = [progress_row(name, embed, held_out) for name, embed in scorers.items()]
    probe = probe_rows(
        encoders, train, held_out, args.probe_frames, args.seed, args.probe_min_range
    )
    cost = cost_rows(encoders, args.timing_repeats)

    by_rank = {(row["scorer"], row["goal"]): row for row in ranking}
    by_name = {row["scorer"]: row for row in progress}
    by_probe = {row["features"]: row for row in probe}
    by_cost = {row["encoder"]: row for row in cost}
    summary_rows = []
    for name in scorers:
        summary_rows.append(
            {
                "scorer": name,
                "kind": encoders[name].kind if name in encoders else "pixel",
                "d": encoders[name].latent_dim if name in encoders else size * size,
                "meets_target": meets_target(ranking, name) if name in encoders else None,
                "rank_true": by_rank[name, "true"]["above_random"],
                "rank_dream": by_rank[name, "dream"]["above_random"],
                "still_true": by_rank[name, "true"]["above_still"],
                "still_dream": by_rank[name, "dream"]["above_still"],
                "rho_mean": by_name[name]["rho_mean"],
                "probe_r2": by_probe.get(name, {}).get("mean", math.nan),
                "gflop": by_cost.get(name, {}).get("gflop", 0.0),
                "ms_per_frame": by_cost.get(name, {}).get("ms_per_frame", 0.0),
            }
        )
    for title, rows, columns in (
        ("ranking: expert's next frame nearer the goal than", ranking, RANK_COLUMNS),
        ("progress: Spearman ρ(step, distance to the task's completion frame)", progress,
         PROGRESS_COLUMNS),
        ("probe: R² of a linear map to the task objects' joints, held out", probe, PROBE_COLUMNS),
        ("cost: one frame, batch 1, one thread", cost, COST_COLUMNS),
    ):  # fmt: skip
        print(f"{title}\n{format_table(rows, columns)}\n", flush=True)
    summary = {
        "split": args.split,
        "dataset": data_config.get("dataset_id"),
        "episodes": [e.episode_id for e in held_out],
        "states": len(branches.states),
        "k": int(k),
        "stride": args.stride,
        "random_per_state": args.random,
        "moving_threshold": args.moving_threshold,
        "probe_min_range": args.probe_min_range,
        "restore_gap_rad": branches.restore_gap,
        "subgoal_model": str(subgoal_checkpoint_path(args.subgoal_model)),
        "subgoal_sha256": file_sha256(subgoal_checkpoint_path(args.subgoal_model)),
        "encoders": [
            {
                "name": n,
                "path": str(p),
                "sha256": file_sha256(p),
                "kind": encoders[n].kind,
                "latent_dim": encoders[n].latent_dim,
            }
            for n, p in zip(names, args.encoders, strict=True)
        ],  # fmt: skip
        "ranking": ranking,
        "progress": progress,
        "probe": probe,
        "cost": cost,
        "summary": summary_rows,
        "target": "above_random above pixel's and above_still >= 0.9, toward both goals",
        "choice": choose(summary_rows),
        "cpu": cpu_description(),
        "threads": torch.get_num_threads(),  # the cost section ran on 1
        "cost_threads": 1,
    }
    print("summary")
    emit_report(_plain(summary), summary_rows, SUMMARY_COLUMNS, out=args.out)
    return 0
