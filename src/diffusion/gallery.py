"""``python -m src.cli dreams``: a PNG of what the subgoal model imagines from one
held-out reset state, toward each task it knows (and without a task), each dream
chained on its own output a few times.

The reset state is the first frame of a held-out episode of the model's own data (its
test split by default), so the picture shows states the model never trained on.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on these machines
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from src.diffusion.predictor import (  # noqa: E402
    INFERENCE_DEFAULTS,
    SHIPPED_CHECKPOINT,
    SubgoalPredictor,
)
from src.utils.io import atomic_path  # noqa: E402


def held_out_reset_frame(predictor: SubgoalPredictor, split: str, episode: int, cache_dir: str):
    """uint8 (H, W) first frame of the ``episode``-th held-out episode of ``split``, and
    that episode's id."""
    from src.data import FramePairDataModule

    data = FramePairDataModule(**predictor.data_config, cache_dir=cache_dir)
    data.setup("test")
    # The split's own pair indices: "test" falls back to "val" as the data module does.
    episodes = np.unique(data.pairs.pair_episode[data.split_pair_indices(split)])
    if not 0 <= episode < len(episodes):
        raise ValueError(f"--episode must be in [0, {len(episodes)}) for the {split} split")
    episode_id = int(episodes[episode])
    first = int(np.flatnonzero(data.pairs.frame_episode == episode_id)[0])
    return data.pairs.frames[first], episode_id


def dream_chains(
    predictor: SubgoalPredictor,
    frame: np.ndarray,
    tasks: list[str | None],
    links: int,
    seed: int,
) -> np.ndarray:
    """uint8 (links, len(tasks), H, W): each task's dream from ``frame``, then the dream
    of that dream, ``links`` times, from the same noise seed for every task."""
    chains = np.empty((links, len(tasks), *frame.shape), np.uint8)
    current = np.repeat(frame[None], len(tasks), axis=0)
    conditioned = predictor.task_vocabulary is not None
    for link in range(links):
        dreams = [
            predictor.predict(
                current[i : i + 1],
                torch.Generator().manual_seed(seed + link),
                tasks=[task] if conditioned else None,
            )[0]
            for i, task in enumerate(tasks)
        ]
        chains[link] = current = np.stack(dreams)
    return chains


def save_gallery(
    frame: np.ndarray,
    chains: np.ndarray,
    tasks: list[str | None],
    path: str | Path,
    title: str,
    k: int,
) -> Path:
    links, columns = chains.shape[:2]
    fig, axes = plt.subplots(
        links, columns + 1, figsize=(1.9 * (columns + 1), 2.0 * links + 0.4), squeeze=False
    )
    axes[0, 0].imshow(frame, cmap="gray", vmin=0, vmax=255)
    axes[0, 0].set_title("$I_0$ (held out)", fontsize=8)
    for link in range(links):
        for column, task in enumerate(tasks):
            ax = axes[link, column + 1]
            ax.imshow(chains[link, column], cmap="gray", vmin=0, vmax=255)
            name = task if task is not None else "no task"
            ax.set_title(f"{name}: dream {link + 1} (t+{k * (link + 1)})", fontsize=8)
    for ax in axes.ravel():
        ax.axis("off")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m src.cli dreams", description=__doc__)
    parser.add_argument("--checkpoint", default=str(SHIPPED_CHECKPOINT))
    parser.add_argument("--out", default="outputs/dreams_per_task.png")
    parser.add_argument("--split", choices=["val", "test"], default="test")
    parser.add_argument("--episode", type=int, default=0, help="which held-out episode")
    parser.add_argument("--chain", type=int, default=3, help="dreams chained per task")
    parser.add_argument("--sampler", default=INFERENCE_DEFAULTS["sampler"])
    parser.add_argument("--steps", type=int, default=INFERENCE_DEFAULTS["steps"])
    parser.add_argument("--guidance_scale", "--guidance-scale", type=float, default=1.0)
    parser.add_argument("--cache_dir", "--cache-dir", default=".cache/frame_pairs")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.chain < 1:
        parser.error("--chain must be ≥ 1")
    predictor = SubgoalPredictor.from_checkpoint(
        args.checkpoint,
        device="cpu",
        sampler=args.sampler,
        steps=args.steps,
        guidance_scale=args.guidance_scale,
    )
    try:
        frame, episode_id = held_out_reset_frame(
            predictor, args.split, args.episode, args.cache_dir
        )
    except ValueError as error:
        parser.error(str(error))
    tasks: list[str | None] = [*(predictor.task_vocabulary or []), None]
    chains = dream_chains(predictor, frame, tasks, args.chain, args.seed)
    k = predictor.data_config.get("k", 5)
    title = (
        f"{Path(args.checkpoint).name}: dreams from the reset state of held-out episode "
        f"{episode_id} ({args.split}), {args.sampler}-{args.steps}"
    )
    path = save_gallery(frame, chains, tasks, args.out, title, k)
    print(f"dreams → {path}")
    return 0
