"""``python -m src.cli dreams``: a PNG of what the subgoal model imagines from one
held-out reset state, toward each task it knows (and without a task), each dream
chained on its own output a few times.

The reset state is the first frame of a held-out episode of the model's own data (its
test split by default), so the picture shows states the model never trained on.

``--sequence TASK [TASK ...]`` draws instead the scripted expert's episode through those
tasks, in order, from ``--seed`` (FrankaKitchen-v1 asked for all of them, as
``bench expert --sequence`` plays it), its frames rendered as the env renders them. At
``--columns`` evenly spaced steps t (multiples of the model's horizon k) it shows the
real frame I_t, the dream from I_t toward the task in progress at t (the first task of
the sequence not yet completed, as DreamerKitchen-v0 conditions it), the true I_{t+k},
and the dream chained from I_0 alone, one dream per k steps, each toward the task in
progress at its step, up to t + k. It prints per task, over that task's columns, the
PSNR of the dream and of the chain against I_{t+k} beside copy-current's (I_t).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on these machines
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from src.diffusion.metrics import frame_psnr, intensities  # noqa: E402
from src.diffusion.predictor import (  # noqa: E402
    INFERENCE_DEFAULTS,
    SHIPPED_CHECKPOINT,
    SubgoalPredictor,
)
from src.utils.io import atomic_path, check_output_dir, check_output_file  # noqa: E402

DEFAULT_OUT = "outputs/dreams_per_task.png"
DEFAULT_SEQUENCE_OUT = "outputs/dreams_four_tasks.png"
DEFAULT_COLUMNS = 12
# The four-task study's episode limit (configs/rl/*_four_tasks.yaml).
DEFAULT_SEQUENCE_MAX_STEPS = 600
SEQUENCE_ROWS = ("$I_t$", "dream from $I_t$", "$I_{t+k}$ (true)", "chained from $I_0$")
# The sequence gallery's figure: inches per panel and around them, at SEQUENCE_DPI.
PANEL_INCHES = 1.25
LABEL_INCHES = 0.35
TITLE_INCHES = 0.6
SEQUENCE_DPI = 80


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


@dataclass
class ExpertRollout:
    """The scripted expert's episode through ``tasks``: ``frames[t]`` is the rendered
    frame after t env steps (uint8 (T + 1, H, W)), ``completions`` the step at which each
    task was first completed."""

    tasks: list[str]
    seed: int
    frames: np.ndarray
    completions: dict[str, int]

    def task_in_progress(self, t: int) -> str | None:
        """The first task of the sequence not completed after t steps (None: all done),
        what DreamerKitchen-v0 conditions the dream of frame t on."""
        return next((task for task in self.tasks if self.completions.get(task, t + 1) > t), None)


def record_expert_rollout(
    tasks: list[str], seed: int, image_size: int, render_preset: str, max_steps: int
) -> ExpertRollout:
    """Play the scripted expert through ``tasks`` in order from ``seed`` (as ``bench
    expert --sequence`` does) and render the true sim state after reset and every step."""
    import gymnasium as gym

    from src.kitchen.env import make_franka_kitchen
    from src.kitchen.expert import KitchenExpert, run_episode
    from src.kitchen.render import KitchenRenderer

    class Recorder(gym.Wrapper):
        def __init__(self, env: gym.Env, renderer: KitchenRenderer):
            super().__init__(env)
            self.renderer = renderer
            self.frames: list[np.ndarray] = []

        def reset(self, **kwargs):
            result = self.env.reset(**kwargs)
            self.frames = [self.renderer.render_env(self.env)]
            return result

        def step(self, action):
            result = self.env.step(action)
            self.frames.append(self.renderer.render_env(self.env))
            return result

    with KitchenRenderer(image_size, render_preset) as renderer:
        env = Recorder(make_franka_kitchen(tasks, max_steps), renderer)
        try:
            result = run_episode(env, KitchenExpert(env, tasks), seed, order=tasks)
        finally:
            env.close()
    return ExpertRollout(list(tasks), seed, np.stack(env.frames), dict(result.completions))


@dataclass
class SequenceGallery:
    """The panels of the sequence gallery, one per column (step t): uint8 (C, H, W)."""

    times: list[int]
    tasks: list[str | None]
    current: np.ndarray
    dreams: np.ndarray
    futures: np.ndarray
    chained: np.ndarray | None


def column_times(steps: int, k: int, columns: int) -> list[int]:
    """Up to ``columns`` steps t, multiples of k, evenly spread over [0, steps − k]."""
    if steps < k:
        raise ValueError(f"the expert's episode has {steps} steps, fewer than k = {k}")
    links = (steps - k) // k
    return [k * int(i) for i in np.unique(np.rint(np.linspace(0, links, columns)))]


def sequence_dreams(
    predictor: SubgoalPredictor,
    rollout: ExpertRollout,
    columns: int,
    seed: int,
    chain: bool = True,
) -> SequenceGallery:
    """Dreams along the expert's episode at ``columns`` steps, one generator seeded with
    ``seed`` for all of them (the columns' dreams first, then the chain)."""
    k = int(predictor.data_config.get("k", 5))
    times = column_times(len(rollout.frames) - 1, k, columns)
    tasks = [rollout.task_in_progress(t) for t in times]
    conditioned = predictor.task_vocabulary is not None
    generator = torch.Generator().manual_seed(seed)

    def dream(frame: np.ndarray, task: str | None) -> np.ndarray:
        return predictor.predict(frame[None], generator, tasks=[task] if conditioned else None)[0]

    frames = rollout.frames
    dreams = np.stack([dream(frames[t], task) for t, task in zip(times, tasks, strict=True)])
    chained = None
    if chain:
        # Link i imagines the frame at (i + 1)·k from the link before (I_0 first).
        links, imagined = [], frames[0]
        for step in range(0, times[-1] + 1, k):
            imagined = dream(imagined, rollout.task_in_progress(step))
            links.append(imagined)
        chained = np.stack([links[t // k] for t in times])
    return SequenceGallery(
        times, tasks, frames[times], dreams, frames[[t + k for t in times]], chained
    )


def sequence_scores(gallery: SequenceGallery, sequence: list[str]) -> list[dict]:
    """Per task of ``sequence``, over its columns: the mean PSNR (dB) against I_{t+k} of
    the dream, of copy-current (I_t) and of the chain, as ``bench sampler`` scores them."""
    from src.utils.frames import frames_to_unit_range

    def unit(frames: np.ndarray) -> torch.Tensor:
        # By way of the model's [-1, 1], as bench sampler's frames arrive: the same
        # float32 steps, so the same numbers.
        frames = frames_to_unit_range(torch.from_numpy(np.ascontiguousarray(frames)))
        return intensities(frames)

    future = unit(gallery.futures)

    def psnr(frames: np.ndarray) -> np.ndarray:
        return frame_psnr(unit(frames), future).numpy()

    dream, copy = psnr(gallery.dreams), psnr(gallery.current)
    chained = psnr(gallery.chained) if gallery.chained is not None else None
    rows = []
    for task in [*sequence, None]:
        mask = np.array([t == task for t in gallery.tasks])
        if task is None and not mask.any():
            continue
        row = {
            "task": task if task is not None else "(all done)",
            "columns": int(mask.sum()),
            "steps": " ".join(str(t) for t, m in zip(gallery.times, mask, strict=True) if m),
        }

        def mean(values: np.ndarray, mask: np.ndarray = mask) -> float:
            return float(values[mask].mean()) if mask.any() else float("nan")

        row.update(dream_psnr=mean(dream), copy_psnr=mean(copy))
        row["dream_minus_copy"] = row["dream_psnr"] - row["copy_psnr"]
        if chained is not None:
            row["chained_psnr"] = mean(chained)
        rows.append(row)
    return rows


def sequence_figure_inches(columns: int, rows: int) -> tuple[float, float]:
    """(width, height) of the sequence gallery's figure; × SEQUENCE_DPI gives pixels."""
    return LABEL_INCHES + PANEL_INCHES * columns, TITLE_INCHES + PANEL_INCHES * rows


def save_sequence_gallery(gallery: SequenceGallery, path: str | Path, title: str, k: int) -> Path:
    """Rows I_t, dream, I_{t+k} (and the chain when there is one), a column per step t."""
    panels = [gallery.current, gallery.dreams, gallery.futures]
    if gallery.chained is not None:
        panels.append(gallery.chained)
    rows, columns = len(panels), len(gallery.times)
    width, height = sequence_figure_inches(columns, rows)
    fig, axes = plt.subplots(rows, columns, figsize=(width, height), squeeze=False)
    for row, frames in enumerate(panels):
        for column in range(columns):
            ax = axes[row, column]
            ax.imshow(frames[column], cmap="gray", vmin=0, vmax=255, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if row == 0:
                task = gallery.tasks[column] or "all done"
                ax.set_title(f"t={gallery.times[column]}\n{task}", fontsize=7)
        label = SEQUENCE_ROWS[row].replace("k}", f"{k}}}")
        axes[row, 0].set_ylabel(label, fontsize=7)
    fig.suptitle(title, fontsize=8)
    fig.subplots_adjust(
        left=LABEL_INCHES / width,
        right=1 - 0.02 / width,
        bottom=0.05 / height,
        top=1 - TITLE_INCHES / height,
        wspace=0.04,
        hspace=0.04,
    )
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=SEQUENCE_DPI, format="png")
    plt.close(fig)
    return path


def _load_predictor(args: argparse.Namespace, default_precision: str) -> SubgoalPredictor:
    """The model of ``--checkpoint`` with the command's sampling options; ``--precision``
    when given, else ``default_precision``."""
    return SubgoalPredictor.from_checkpoint(
        args.checkpoint,
        device="cpu",
        sampler=args.sampler,
        steps=args.steps,
        guidance_scale=args.guidance_scale,
        precision=args.precision or default_precision,
    )


# The options of one gallery that the other ignores: given there, they are an error.
PER_TASK_ONLY = ("split", "episode", "chain", "cache_dir")
SEQUENCE_ONLY = ("columns", "max_steps", "no_chain")  # --precision serves both


def _check_options(args: argparse.Namespace, parser: argparse.ArgumentParser) -> None:
    """Before any model is loaded: the output path, the numbers, and no option that the
    chosen gallery would ignore."""
    ignored = SEQUENCE_ONLY if not args.sequence else PER_TASK_ONLY
    given = [f"--{name}" for name in ignored if getattr(args, name) != parser.get_default(name)]
    if given:
        where = "--sequence" if not args.sequence else "the per-task gallery (no --sequence)"
        verb = "applies" if len(given) == 1 else "apply"
        parser.error(f"{', '.join(given)} {verb} only to {where}: leave them out")
    if not np.isfinite(args.guidance_scale):
        parser.error(f"--guidance_scale must be a finite number, got {args.guidance_scale}")
    if args.sequence and args.max_steps < 1:
        parser.error(f"--max_steps must be ≥ 1, got {args.max_steps}")
    out = Path(args.out or (DEFAULT_SEQUENCE_OUT if args.sequence else DEFAULT_OUT))
    if out.suffix.lower() != ".png":
        parser.error(f"--out {out}: the gallery is a PNG; name a .png file")
    try:
        check_output_file(out, "--out")
        if not args.sequence:
            check_output_dir(args.cache_dir, "--cache_dir", writable=False)
    except ValueError as error:
        parser.error(str(error))


def sequence_main(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from src.kitchen.expert import validate_solvable
    from src.kitchen.render import DEFAULT_RENDER_PRESET
    from src.utils.report import format_table

    try:
        tasks = validate_solvable(args.sequence)
    except ValueError as error:
        parser.error(str(error))
    if len(set(tasks)) != len(tasks):
        parser.error(f"--sequence needs distinct tasks, got {tasks}")
    if args.columns < 1:
        parser.error("--columns must be ≥ 1")
    predictor = _load_predictor(args, default_precision=INFERENCE_DEFAULTS["precision"])
    vocabulary = predictor.task_vocabulary
    if vocabulary is not None and (unknown := [t for t in tasks if t not in vocabulary]):
        parser.error(f"the subgoal model was not trained on {unknown} (it knows {vocabulary})")
    preset = predictor.data_config.get("render_preset") or DEFAULT_RENDER_PRESET
    rollout = record_expert_rollout(tasks, args.seed, predictor.image_size, preset, args.max_steps)
    k = int(predictor.data_config.get("k", 5))
    gallery = sequence_dreams(predictor, rollout, args.columns, args.seed, chain=not args.no_chain)
    done = ", ".join(
        f"{task} @{rollout.completions[task]}" for task in tasks if task in rollout.completions
    )
    missed = [task for task in tasks if task not in rollout.completions]
    title = (
        f"{Path(args.checkpoint).name}, {args.sampler}-{args.steps} ({predictor.precision}): "
        f"the scripted expert's episode (seed {args.seed}, {len(rollout.frames) - 1} steps; "
        f"completed {done or 'nothing'}{'; missed ' + ', '.join(missed) if missed else ''}), "
        f"k={k}"
    )
    path = save_sequence_gallery(gallery, args.out or DEFAULT_SEQUENCE_OUT, title, k)
    rows = sequence_scores(gallery, tasks)
    columns = ["task", "columns", "steps", "dream_psnr", "copy_psnr", "dream_minus_copy"]
    if gallery.chained is not None:
        columns.append("chained_psnr")
    print(
        f"expert seed {args.seed}: {len(rollout.frames) - 1} steps, completions "
        f"{rollout.completions}; PSNR (dB) against I_(t+{k}) per task in progress"
    )
    print(format_table(rows, columns))
    print(f"dreams → {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m src.cli dreams", description=__doc__)
    # The env's default model, following it: the gallery shows what DreamerKitchen-v0
    # dreams unless told otherwise. The committed galleries drawn before 2026-12-24
    # (docs/dreams_per_task.png, results/four_tasks/dreams_four_tasks.png) are
    # subgoal_cpu's: --checkpoint checkpoints/subgoal_cpu.safetensors draws them again.
    parser.add_argument(
        "--checkpoint", default=str(SHIPPED_CHECKPOINT), help="default: the env's default model"
    )
    parser.add_argument(
        "--out", default=None, help=f"default {DEFAULT_OUT}; with --sequence {DEFAULT_SEQUENCE_OUT}"
    )
    parser.add_argument("--split", choices=["val", "test"], default="test")
    parser.add_argument("--episode", type=int, default=0, help="which held-out episode")
    parser.add_argument("--chain", type=int, default=3, help="dreams chained per task")
    parser.add_argument("--sampler", default=INFERENCE_DEFAULTS["sampler"])
    parser.add_argument("--steps", type=int, default=INFERENCE_DEFAULTS["steps"])
    parser.add_argument("--guidance_scale", "--guidance-scale", type=float, default=1.0)
    parser.add_argument("--cache_dir", "--cache-dir", default=".cache/frame_pairs")
    parser.add_argument("--seed", type=int, default=0, help="dream noise (and expert episode)")
    sequence = parser.add_argument_group("--sequence: dreams along the scripted expert's episode")
    sequence.add_argument(
        "--sequence", nargs="+", metavar="TASK", help="tasks the expert plays in this order"
    )
    sequence.add_argument("--columns", type=int, default=DEFAULT_COLUMNS, help="steps shown")
    sequence.add_argument(
        "--max_steps", "--max-steps", type=int, default=DEFAULT_SEQUENCE_MAX_STEPS
    )
    sequence.add_argument(
        "--precision",
        default=None,
        choices=["auto", "32", "bf16"],
        help=f"default {INFERENCE_DEFAULTS['precision']!r} with --sequence, else '32'",
    )
    sequence.add_argument("--no_chain", "--no-chain", action="store_true", help="no chained row")
    args = parser.parse_args(argv)
    _check_options(args, parser)
    if args.sequence:
        return sequence_main(args, parser)
    if args.chain < 1:
        parser.error("--chain must be ≥ 1")
    predictor = _load_predictor(args, default_precision="32")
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
    path = save_gallery(frame, chains, tasks, args.out or DEFAULT_OUT, title, k)
    print(f"dreams → {path}")
    return 0
