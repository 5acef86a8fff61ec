"""SB3 callbacks of a training run: evaluation, frames, GIFs, checkpoints, hyperparameters.

Each callback works on a grid of env steps (multiples of its ``freq``), not of calls:
``_on_step`` only compares two integers, the work runs when the step count crosses the
next multiple. SB3's own ``EvalCallback.eval_freq`` counts calls, i.e. env steps ÷
n_envs, and restarts from zero when a run resumes; a grid of env steps is the same for
any n_envs and survives a resume.
"""

from __future__ import annotations

import contextlib
import csv
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HParam, Image
from stable_baselines3.common.vec_env import VecEnv, sync_envs_normalization

from src.rl.evaluations import EVALUATION_COLUMNS, SAMPLED_COLUMNS, read_evaluations
from src.rl.hparams import flat_hyperparameters, hyperparameter_table
from src.rl.playback import play_episodes
from src.rl.records.commits import RunClock
from src.rl.runs.checkpoints import save_checkpoint
from src.utils.io import atomic_path
from src.utils.panels import side_by_side, write_gif

# Text and images go to TensorBoard only; the stdout table is for scalars.
TENSORBOARD_ONLY = ("stdout", "log", "json", "csv")


@contextlib.contextmanager
def own_random_stream(model: BaseAlgorithm, seed: int):
    """Run the body on torch's generator seeded with ``seed``, and give training its own
    back afterwards: an evaluation that samples its actions (``eval.deterministic``
    false) then draws the same actions from the same weights whenever it runs, and draws
    nothing from the stream training samples its actions from, so how often and how long
    a run evaluates leaves its learning alone, and a resumed run need not know what its
    evaluations drew."""
    devices = [model.device.index or 0] if model.device.type == "cuda" else []
    with torch.random.fork_rng(devices=devices):
        torch.manual_seed(seed)
        yield


class EveryEnvSteps(BaseCallback):
    """Calls :meth:`_on_due` each time the env step count has reached a multiple of
    ``freq``, checked when a rollout starts and when training ends.

    Checked when a rollout starts, not at each step: that is after the update that used
    the steps collected so far (SB3 trains between rollouts, PPO and SAC alike), so what
    runs at step N sees the policy of step N. Checked at a rollout's last step, as SB3's
    own ``EvalCallback`` and ``CheckpointCallback`` are, it would see the weights from
    before that rollout's update: a run resumed from such a checkpoint would never learn
    from the rollout, and an evaluation or a GIF would show the policy of one update
    earlier.
    """

    def __init__(self, freq: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.freq = freq
        self._next_due = freq

    def _on_training_start(self) -> None:
        self._next_due = (self.num_timesteps // self.freq + 1) * self.freq

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        self._call_if_due()

    def _on_training_end(self) -> None:
        self._call_if_due()

    def _call_if_due(self) -> None:
        if self.num_timesteps >= self._next_due:
            self._next_due = (self.num_timesteps // self.freq + 1) * self.freq
            self._on_due()

    def _on_due(self) -> None:
        raise NotImplementedError


class SuccessEvalCallback(EveryEnvSteps):
    """Evaluates the policy on ``eval_env`` every ``freq`` env steps and at the end.

    The headline metric is ``eval/success_rate``: the fraction of episodes in which the
    kitchen's own test says every requested task is done — the same metric for every
    variant, whatever reward it trains on. Also ``eval/sparse_return`` (the kitchen's task
    reward summed over an episode), ``eval/episode_length`` and ``time/elapsed_s``; given
    the env's ``tasks``, ``eval/task_completion/<task>`` too (the fraction of episodes that
    did that task, spaces in its name as ``_``: a multi-task run's progress task by task,
    summing to ``eval/sparse_return``), logged but not a column of the CSV below. Given
    the ``goal_interval`` of an env with goal frames, the first episode gives the image
    ``eval/frames``: current | imagined | reached, the last being the view
    ``goal_interval`` steps after the subgoal was set. With ``sampled``, the same
    episodes are played a second time with sampled actions: ``eval_sampled/success_rate``
    and ``eval_sampled/sparse_return``.

    Given ``csv_path``, every evaluation is also a row of that CSV (``EVALUATION_COLUMNS``),
    small enough to commit: rewritten atomically each time, and on a resume cut back to
    the steps the checkpoint had reached, so a step evaluated twice keeps its latest row.

    The eval env is reseeded with ``seed`` each time, and torch's generator with it
    (:func:`own_random_stream`), so every evaluation sees the same initial states and
    differs only by the policy; its normalisation statistics are copied from the
    training env first.

    Checked when a rollout starts (:class:`EveryEnvSteps`), as checkpoints are, so the
    evaluation at step N scores the policy that the checkpoint at N holds; and at the
    end of training whether due or not, so the last evaluation scores the final policy.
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
        csv_path: Path | None = None,
        tasks: Sequence[str] = (),
        sampled: bool = False,
    ) -> None:
        super().__init__(freq)
        self.sampled = sampled
        self.eval_env = eval_env
        self.tasks = list(tasks)
        self.episodes = episodes
        self.seed = seed
        self.clock = clock
        self.deterministic = deterministic
        self.goal_interval = goal_interval
        self.csv_path = Path(csv_path) if csv_path is not None else None
        self.last_result: dict[str, float] = {}
        self._last_eval_step: int | None = None
        self._rows: list[dict[str, float]] = []

    def _on_training_start(self) -> None:
        super()._on_training_start()
        if self.csv_path is not None and self.csv_path.is_file():
            self._rows = [
                row for row in read_evaluations(self.csv_path) if row["step"] <= self.num_timesteps
            ]

    def _on_due(self) -> None:
        self.evaluate()

    def _on_training_end(self) -> None:
        if self._last_eval_step != self.num_timesteps:
            self.evaluate()

    def _record(self, episode: int, step: int) -> bool:
        return bool(self.goal_interval) and episode == 0 and step in (0, self.goal_interval)

    def evaluate(self) -> dict[str, float]:
        sync_envs_normalization(self.training_env, self.eval_env)
        with own_random_stream(self.model, self.seed):
            played = play_episodes(
                self.model,
                self.eval_env,
                self.episodes,
                self.seed,
                self.deterministic,
                self._record,
            )
        self.last_result = {
            "eval/success_rate": float(np.mean(played.successes)),
            "eval/sparse_return": float(np.mean(played.sparse_returns)),
            "eval/episode_length": float(np.mean(played.lengths)),
        }
        if self.sampled:
            # The same initial states (the eval env is reseeded), actions sampled as the
            # policy trains with them, from a stream of their own.
            with own_random_stream(self.model, self.seed):
                sampled = play_episodes(
                    self.model, self.eval_env, self.episodes, self.seed, False, lambda *_: False
                )
            self.last_result["eval_sampled/success_rate"] = float(np.mean(sampled.successes))
            self.last_result["eval_sampled/sparse_return"] = float(np.mean(sampled.sparse_returns))
        for key, value in self.last_result.items():
            self.logger.record(key, value)
        for task in self.tasks:
            done = np.mean([task in done_at for done_at in played.done_at])
            tag = f"eval/task_completion/{task.replace(' ', '_')}"
            self.logger.record(tag, float(done))
        elapsed = self.clock.elapsed()
        self.logger.record("time/elapsed_s", elapsed)
        if len(played.frames) == 2:  # the first episode lasted goal_interval steps
            start, reached = played.frames
            size = start.shape[0]
            frames = side_by_side(start, reached[:, :size])
            self.logger.record("eval/frames", Image(frames, "HWC"), exclude=TENSORBOARD_ONLY)
        self.logger.dump(self.num_timesteps)
        self._last_eval_step = self.num_timesteps
        if self.csv_path is not None:
            self._write_row(elapsed)
        return self.last_result

    def _write_row(self, elapsed: float) -> None:
        row = {
            "step": self.num_timesteps,
            "success_rate": self.last_result["eval/success_rate"],
            "sparse_return": self.last_result["eval/sparse_return"],
            "episode_length": self.last_result["eval/episode_length"],
            "wall_clock_s": round(elapsed, 3),
        }
        if self.sampled:
            row["sampled_success_rate"] = self.last_result["eval_sampled/success_rate"]
            row["sampled_sparse_return"] = self.last_result["eval_sampled/sparse_return"]
        columns = EVALUATION_COLUMNS + SAMPLED_COLUMNS * self.sampled
        self._rows = [old for old in self._rows if old["step"] != row["step"]] + [row]
        with atomic_path(self.csv_path, suffix=".csv") as tmp, tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns)
            writer.writeheader()
            writer.writerows(self._rows)


class RolloutGifCallback(EveryEnvSteps):
    """Every ``freq`` env steps, one evaluation episode as a GIF in ``directory``
    (``step_<n>.gif``; for DreamerKitchen-v0, current | subgoal side by side), played by
    the policy of the checkpoint at step n (:class:`EveryEnvSteps`)."""

    def __init__(
        self,
        eval_env: VecEnv,
        freq: int,
        directory: Path,
        seed: int,
        deterministic: bool = True,
    ) -> None:
        super().__init__(freq)
        self.eval_env = eval_env
        self.directory = Path(directory)
        self.seed = seed
        self.deterministic = deterministic
        self.written: list[Path] = []

    def _on_due(self) -> None:
        sync_envs_normalization(self.training_env, self.eval_env)
        with own_random_stream(self.model, self.seed):
            played = play_episodes(
                self.model, self.eval_env, 1, self.seed, self.deterministic, lambda *_: True
            )
        path = self.directory / f"step_{self.num_timesteps:09d}.gif"
        write_gif(played.frames, path)
        self.written.append(path)


class CheckpointCallback(EveryEnvSteps):
    """:func:`save_checkpoint` every ``freq`` env steps, after the update that used the
    steps so far (:class:`EveryEnvSteps`), and when training ends."""

    def __init__(self, run_dir: Path, freq: int, clock: RunClock) -> None:
        super().__init__(freq)
        self.run_dir = Path(run_dir)
        self.clock = clock

    def _on_due(self) -> None:
        save_checkpoint(self.model, self.run_dir, self.clock.elapsed())

    def _on_training_end(self) -> None:
        save_checkpoint(self.model, self.run_dir, self.clock.elapsed())


class HyperparameterCallback(BaseCallback):
    """Writes the run's config into TensorBoard when training starts: as a text table,
    and through SB3's ``HParam`` for TensorBoard's HParams view, where runs can be
    filtered and sorted by any setting against their evaluation success."""

    def __init__(self, config: Mapping[str, Any]) -> None:
        super().__init__()
        self.hyperparameters = flat_hyperparameters(config)
        self.table = hyperparameter_table(config)

    def _on_training_start(self) -> None:
        # Written with the logger's next dump: dumping now would hand the stdout table
        # an empty row (the text is TensorBoard-only).
        self.logger.record("hyperparameters", self.table, exclude=TENSORBOARD_ONLY)
        # The HParams view pairs the settings with the scalars logged under these tags;
        # the zeros only name them (SB3's HParam convention: TensorBoard shows the logged
        # values).
        metrics = {"eval/success_rate": 0.0, "eval/sparse_return": 0.0}
        self.logger.record(
            "hparams", HParam(self.hyperparameters, metrics), exclude=TENSORBOARD_ONLY
        )

    def _on_step(self) -> bool:
        return True
