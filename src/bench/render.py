"""``python -m src.cli bench render``: each render preset against FrankaKitchen-v1's own.

Every renderer draws the same kitchen states at the same size in the same process, so
the ratios are free of the machine's load swings that an absolute frames/s would carry.
The states are dataset-like: one scripted-expert episode through every task it solves
(random actions barely move the arm), or the first episodes of the Minari dataset given
with ``--dataset_id``, evenly subsampled.

Fidelity, as PSNR (dB) and SSIM of grayscale frames of the same states. The PSNR is of
the MSE pooled over all frames, not a mean of per-frame PSNRs as ``bench sampler``'s: a
few frames far off weigh as their squared error, not as their share of frames.

- ``*_vs_full_geometry``: against the preset's own lighting drawn with the original
  meshes and tessellation, i.e. what its geometry simplification costs (``lite`` against
  ``fast``). null where the preset is full geometry already (identical frames).
- ``*_vs_full_preset``: against ``full``, FrankaKitchen-v1's own look (shadows,
  reflections, 8× MSAA), on the slow subset of states. null for ``full`` itself.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import torch
from jsonargparse import ArgumentParser
from jsonargparse.typing import PositiveInt
from torchmetrics.functional.image import (
    peak_signal_noise_ratio,
    structural_similarity_index_measure,
)

from src.data.episodes import load_minari_dataset
from src.kitchen.env import make_franka_kitchen
from src.kitchen.expert import SOLVABLE_TASKS, KitchenExpert
from src.kitchen.render import DEFAULT_RENDER_PRESET, RENDER_PRESETS, KitchenRenderer
from src.kitchen.state import observation_to_qpos, observation_to_qvel
from src.utils.report import emit_report

State = tuple[np.ndarray, np.ndarray]


def expert_states(seed: int, max_steps: int) -> list[State]:
    """Every sim state of one scripted-expert episode doing all the tasks it solves."""
    env = make_franka_kitchen(SOLVABLE_TASKS, max_steps)
    expert = KitchenExpert(env, SOLVABLE_TASKS)
    observation, _ = env.reset(seed=seed)
    expert.reset(observation, rng=np.random.default_rng(seed))
    states = []
    for _ in range(max_steps):
        observation, _, terminated, truncated, _ = env.step(expert.act(observation))
        data = env.unwrapped.data
        states.append((data.qpos.copy(), data.qvel.copy()))
        if terminated or truncated or expert.done:
            break
    env.close()
    return states


def dataset_states(dataset_id: str, episodes: int) -> list[State]:
    """The states of the first ``episodes`` episodes of a local Minari kitchen dataset."""
    dataset = load_minari_dataset(dataset_id)
    observations = []
    for episode in dataset.iterate_episodes(range(min(episodes, dataset.total_episodes))):
        raw = episode.observations
        observations.append(np.asarray(raw["observation"] if isinstance(raw, dict) else raw))
    stacked = np.concatenate(observations)
    return list(zip(observation_to_qpos(stacked), observation_to_qvel(stacked), strict=True))


def evenly_spaced(count: int, total: int) -> np.ndarray:
    return np.unique(np.linspace(0, total - 1, min(count, total)).round().astype(int))


def render_timed(
    render_one: Callable[[np.ndarray, np.ndarray], np.ndarray], states: list[State]
) -> tuple[np.ndarray, float]:
    """Frames of ``states`` (qpos, qvel) and the frames/s it took to draw them."""
    render_one(*states[0])  # first frame pays for GL context set-up and texture upload
    start = time.perf_counter()
    frames = np.stack([render_one(*state) for state in states])
    return frames, len(states) / (time.perf_counter() - start)


def fidelity(frames: np.ndarray, reference: np.ndarray) -> tuple[float | None, float]:
    """PSNR (dB, None for identical frames) and SSIM of uint8 frames (N, H, W)."""
    ours = torch.from_numpy(frames).float().unsqueeze(1)
    truth = torch.from_numpy(reference).float().unsqueeze(1)
    psnr = float(peak_signal_noise_ratio(ours, truth, data_range=255.0))
    ssim = float(structural_similarity_index_measure(ours, truth, data_range=255.0))
    return (round(psnr, 2) if math.isfinite(psnr) else None), round(ssim, 4)


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m src.cli bench render", description=__doc__)
    parser.add_argument("--size", type=PositiveInt, default=120, help="frame height = width (px)")
    parser.add_argument(
        "--preset",
        default=DEFAULT_RENDER_PRESET,
        choices=list(RENDER_PRESETS),
        help="the preset reported as ours_fps and ratio",
    )
    parser.add_argument(
        "--frames", type=PositiveInt, default=100, help="states for the fast presets"
    )
    parser.add_argument(
        "--baseline_frames",
        type=PositiveInt,
        default=10,
        help="states for FrankaKitchen-v1 and the full preset (≈1 frame/s each)",
    )
    parser.add_argument("--seed", type=int, default=0, help="the expert episode's seed")
    parser.add_argument(
        "--max_steps", type=PositiveInt, default=600, help="expert episode step limit"
    )
    parser.add_argument(
        "--dataset_id", type=str, default=None, help="take states from this Minari dataset"
    )
    parser.add_argument("--dataset_episodes", type=PositiveInt, default=5, help="episodes it reads")
    args = parser.parse_args(argv)

    if args.dataset_id is None:
        pool = expert_states(args.seed, args.max_steps)
        source = f"scripted expert, seed {args.seed}, {len(pool)} steps"
    else:
        pool = dataset_states(args.dataset_id, args.dataset_episodes)
        source = f"{args.dataset_id}, first {args.dataset_episodes} episodes, {len(pool)} steps"
    states = [pool[i] for i in evenly_spaced(args.frames, len(pool))]
    slow_indices = evenly_spaced(args.baseline_frames, len(states))
    slow_states = [states[i] for i in slow_indices]

    baseline_env = make_franka_kitchen(render_mode="rgb_array", width=args.size, height=args.size)
    baseline_env.reset(seed=args.seed)
    kitchen = baseline_env.unwrapped.robot_env

    def render_baseline(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        kitchen.set_state(qpos, qvel)
        return baseline_env.render()

    _, baseline_fps = render_timed(render_baseline, slow_states)
    baseline_env.close()

    frames, fps, reference = {}, {}, {}
    for name, preset in RENDER_PRESETS.items():
        timed_states = slow_states if name == "full" else states
        with KitchenRenderer(args.size, preset) as renderer:
            frames[name], fps[name] = render_timed(renderer.render_qpos_qvel, timed_states)
        if not preset.full_geometry:
            with KitchenRenderer(args.size, preset.with_full_geometry()) as renderer:
                reference[name] = np.stack([renderer.render_qpos_qvel(*s) for s in timed_states])

    full_look = frames["full"]
    baseline_row = {"renderer": "FrankaKitchen-v1 rgb_array", "frames": len(slow_states)}
    rows = [{**baseline_row, "fps": baseline_fps, "ratio": 1.0}]
    presets = {}
    for name in RENDER_PRESETS:
        geometry_psnr, geometry_ssim = (
            fidelity(frames[name], reference[name]) if name in reference else (None, None)
        )
        on_slow_states = frames[name] if name == "full" else frames[name][slow_indices]
        look_psnr, look_ssim = fidelity(on_slow_states, full_look)
        presets[name] = {
            "fps": round(fps[name], 2),
            "ratio": round(fps[name] / baseline_fps, 2),
            "ratio_vs_fast": round(fps[name] / fps["fast"], 2),
            "psnr_vs_full_geometry": geometry_psnr,
            "ssim_vs_full_geometry": geometry_ssim,
            "psnr_vs_full_preset": look_psnr,
            "ssim_vs_full_preset": look_ssim if name != "full" else None,
        }
        cells = {key: "—" if value is None else value for key, value in presets[name].items()}
        rows.append({"renderer": name, "frames": len(frames[name]), **cells})
    summary = {
        "size": args.size,
        "default": DEFAULT_RENDER_PRESET,
        "preset": args.preset,
        "states": source,
        "ours_fps": presets[args.preset]["fps"],
        "gymnasium_fps": round(baseline_fps, 2),
        "ratio": presets[args.preset]["ratio"],
        "presets": presets,
    }
    columns = ["renderer", "frames", "fps", "ratio", "ratio_vs_fast"]
    columns += ["psnr_vs_full_geometry", "ssim_vs_full_geometry"]
    columns += ["psnr_vs_full_preset", "ssim_vs_full_preset"]
    emit_report(summary, rows, columns)
    return 0
