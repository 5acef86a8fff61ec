"""SB3 callbacks of a training run: evaluation, frames, GIFs, checkpoints, hyperparameters.

Each callback works on a grid of env steps (multiples of its ``freq``), not of calls:
``_on_step`` only compares two integers, the work runs when the step count crosses the
next multiple. SB3's own ``EvalCallback.eval_freq`` counts calls, i.e. env steps ÷
n_envs, and restarts from zero when a run resumes; a grid of env steps is the same for
any n_envs and survives a resume.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import imageio.v3 as iio
import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Image
from stable_baselines3.common.vec_env import VecEnv, sync_envs_normalization

from src.utils.io import atomic_path

CHECKPOINT_DIR = "checkpoints"
LATEST_CHECKPOINT = "latest.json"
# Text and images go to TensorBoard only; the stdout table is for scalars.
TENSORBOARD_ONLY = ("stdout", "log", "json", "csv")


class RunClock:
    """Training wall-clock that survives resumes: seconds spent before + this process's."""

    def __init__(self, elapsed_before: float = 0.0) -> None:
        self.elapsed_before = elapsed_before
        self._start = time.perf_counter()

    def elapsed(self) -> float:
        return self.elapsed_before + time.perf_counter() - self._start


class EveryEnvSteps(BaseCallback):
    """Calls :meth:`_on_due` each time the env step count reaches a multiple of ``freq``."""

    def __init__(self, freq: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.freq = freq
        self._next_due = freq

    def _on_training_start(self) -> None:
        self._next_due = (self.num_timesteps // self.freq + 1) * self.freq

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next_due:
            self._next_due = (self.num_timesteps // self.freq + 1) * self.freq
            self._on_due()
        return True

    def _on_due(self) -> None:
        raise NotImplementedError


def _render(env: VecEnv) -> np.ndarray:
    """RGB frame (H, W, 3) of the first env: for DreamerKitchen-v0, current | subgoal."""
    return np.asarray(env.env_method("render", indices=[0])[0])


class SuccessEvalCallback(EveryEnvSteps):
    """Evaluates the policy on ``eval_env`` every ``freq`` env steps and at the end.

    The headline metric is ``eval/success_rate``: the fraction of episodes in which the
    kitchen's own test says every requested task is done — the same metric for every
    variant, whatever reward it trains on. Also ``eval/sparse_return`` (the kitchen's task
    reward summed over an episode), ``eval/episode_length`` and ``time/elapsed_s``. Given
    the ``goal_interval`` of an env with goal frames, the first episode gives the image
    ``eval/frames``: current | imagined | reached, the last being the view
    ``goal_interval`` steps after the subgoal was set.

    The eval env is reseeded with ``seed`` each time, so every evaluation sees the same
    initial states and differs only by the policy; its normalisation statistics are
    copied from the training env first.
    """

    def __init__(
        self,
        eval_env: VecEnv,
        freq: int,
        episodes: int,
        seed: int,
        clock: RunClock,
        goal_interval: int | None = None,
        deterministic: bool = True,
    ) -> None:
        super().__init__(freq)
        self.eval_env = eval_env
        self.episodes = episodes
        self.seed = seed
        self.clock = clock
        self.deterministic = deterministic
        self.goal_interval = goal_interval
        self.last_result: dict[str, float] = {}
        self._last_eval_step: int | None = None

    def _on_due(self) -> None:
        self.evaluate()

    def _on_training_end(self) -> None:
        if self._last_eval_step != self.num_timesteps:
            self.evaluate()

    def evaluate(self) -> dict[str, float]:
        sync_envs_normalization(self.training_env, self.eval_env)
        self.eval_env.seed(self.seed)
        observation = self.eval_env.reset()
        start = _render(self.eval_env) if self.goal_interval else None
        reached = None
        successes, returns, lengths = [], [], []
        episode_return, length = 0.0, 0
        while len(successes) < self.episodes:
            action, _ = self.model.predict(observation, deterministic=self.deterministic)
            observation, _, dones, infos = self.eval_env.step(action)
            episode_return += float(infos[0].get("sparse_reward", 0.0))
            length += 1
            if start is not None and not successes and length == self.goal_interval:
                if not dones[0]:  # after a done the env has already reset
                    reached = _render(self.eval_env)
            if dones[0]:
                successes.append(float(infos[0]["is_success"]))
                returns.append(episode_return)
                lengths.append(length)
                episode_return, length = 0.0, 0

        self.last_result = {
            "eval/success_rate": float(np.mean(successes)),
            "eval/sparse_return": float(np.mean(returns)),
            "eval/episode_length": float(np.mean(lengths)),
        }
        for key, value in self.last_result.items():
            self.logger.record(key, value)
        self.logger.record("time/elapsed_s", self.clock.elapsed())
        if reached is not None:
            size = start.shape[0]
            frames = np.concatenate([start, reached[:, :size]], axis=1)
            self.logger.record("eval/frames", Image(frames, "HWC"), exclude=TENSORBOARD_ONLY)
        self.logger.dump(self.num_timesteps)
        self._last_eval_step = self.num_timesteps
        return self.last_result


class RolloutGifCallback(EveryEnvSteps):
    """Every ``freq`` env steps, one evaluation episode as a GIF in ``directory``
    (``step_<n>.gif``; for DreamerKitchen-v0, current | subgoal side by side)."""

    def __init__(
        self,
        eval_env: VecEnv,
        freq: int,
        directory: Path,
        seed: int,
        deterministic: bool = True,
        upscale: int = 2,
        fps: int = 12,
    ) -> None:
        super().__init__(freq)
        self.eval_env = eval_env
        self.directory = Path(directory)
        self.seed = seed
        self.deterministic = deterministic
        self.upscale = upscale
        self.fps = fps
        self.written: list[Path] = []

    def _on_due(self) -> None:
        sync_envs_normalization(self.training_env, self.eval_env)
        self.eval_env.seed(self.seed)
        observation = self.eval_env.reset()
        frames = [_render(self.eval_env)]
        while True:
            action, _ = self.model.predict(observation, deterministic=self.deterministic)
            observation, _, dones, _ = self.eval_env.step(action)
            if dones[0]:  # the env has reset; its frame belongs to the next episode
                break
            frames.append(_render(self.eval_env))
        # Frames are 32-120 px; nearest-neighbour upscaling keeps pixels visible.
        clip = np.stack(frames).repeat(self.upscale, axis=1).repeat(self.upscale, axis=2)
        path = self.directory / f"step_{self.num_timesteps:09d}.gif"
        with atomic_path(path, suffix=".gif") as tmp:
            iio.imwrite(tmp, clip, duration=1000 / self.fps, loop=0)
        self.written.append(path)


def save_checkpoint(model: BaseAlgorithm, run_dir: Path, elapsed_s: float) -> Path:
    """Model and VecNormalize statistics at the current step, then ``latest.json``
    pointing at them: every file is written atomically and the pointer last, so a run
    killed at any moment leaves a complete previous checkpoint to resume from."""
    directory = Path(run_dir) / CHECKPOINT_DIR
    step = model.num_timesteps
    model_path = directory / f"model_{step:09d}.zip"
    with atomic_path(model_path, suffix=".zip") as tmp:
        model.save(tmp)
    entry: dict[str, Any] = {"step": step, "elapsed_s": elapsed_s, "model": model_path.name}
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        stats_path = directory / f"vecnormalize_{step:09d}.pkl"
        with atomic_path(stats_path, suffix=".pkl") as tmp:
            vec_normalize.save(tmp)
        entry["vecnormalize"] = stats_path.name
    with atomic_path(directory / LATEST_CHECKPOINT) as tmp:
        tmp.write_text(json.dumps(entry, indent=2) + "\n")
    keep = {entry["model"], entry.get("vecnormalize"), LATEST_CHECKPOINT}
    for old in directory.iterdir():
        if old.name not in keep and not old.name.startswith("."):
            old.unlink()
    return directory / LATEST_CHECKPOINT


def load_latest_checkpoint(run_dir: Path) -> dict[str, Any] | None:
    """``latest.json`` of a run with its file names made absolute, or None."""
    directory = Path(run_dir) / CHECKPOINT_DIR
    pointer = directory / LATEST_CHECKPOINT
    if not pointer.is_file():
        return None
    entry = json.loads(pointer.read_text())
    entry["model"] = directory / entry["model"]
    if "vecnormalize" in entry:
        entry["vecnormalize"] = directory / entry["vecnormalize"]
    return entry


class CheckpointCallback(EveryEnvSteps):
    """:func:`save_checkpoint` every ``freq`` env steps and when training ends."""

    def __init__(self, run_dir: Path, freq: int, clock: RunClock) -> None:
        super().__init__(freq)
        self.run_dir = Path(run_dir)
        self.clock = clock

    def _on_due(self) -> None:
        save_checkpoint(self.model, self.run_dir, self.clock.elapsed())

    def _on_training_end(self) -> None:
        save_checkpoint(self.model, self.run_dir, self.clock.elapsed())


def hyperparameter_table(config: Mapping[str, Any]) -> str:
    """A Markdown table of a nested config, one dotted key per row (CleanRL's layout)."""
    rows = []

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, Mapping) and value:
            for key, item in value.items():
                walk(f"{prefix}.{key}" if prefix else str(key), item)
        else:
            rows.append(f"|{prefix}|{value}|")

    walk("", config)
    return "|param|value|\n|-|-|\n" + "\n".join(rows)


class HyperparameterCallback(BaseCallback):
    """Writes the run's config into TensorBoard as a text table when training starts."""

    def __init__(self, config: Mapping[str, Any]) -> None:
        super().__init__()
        self.table = hyperparameter_table(config)

    def _on_training_start(self) -> None:
        # Written with the logger's next dump: dumping now would hand the stdout table
        # an empty row (the text is TensorBoard-only).
        self.logger.record("hyperparameters", self.table, exclude=TENSORBOARD_ONLY)

    def _on_step(self) -> bool:
        return True
