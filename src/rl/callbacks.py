"""SB3 callbacks of a training run: evaluation, frames, GIFs, checkpoints, hyperparameters.

Each callback works on a grid of env steps (multiples of its ``freq``), not of calls:
``_on_step`` only compares two integers, the work runs when the step count crosses the
next multiple. SB3's own ``EvalCallback.eval_freq`` counts calls, i.e. env steps ÷
n_envs, and restarts from zero when a run resumes; a grid of env steps is the same for
any n_envs and survives a resume.
"""

from __future__ import annotations

import csv
import json
import math
import pickle
import time
import zipfile
import zlib
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import HParam, Image
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.save_util import (
    load_from_zip_file,
    recursive_setattr,
    save_to_zip_file,
)
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, sync_envs_normalization

from src.rl.replay_buffer import save_replay_buffer
from src.utils.io import atomic_path
from src.utils.panels import side_by_side, write_gif
from src.utils.provenance import git_commit

CHECKPOINT_DIR = "checkpoints"
LATEST_CHECKPOINT = "latest.json"
# The checkpoint before the latest one, kept as the way back when the latest is damaged.
PREVIOUS_CHECKPOINT = "previous.json"
# What reading a damaged (truncated, overwritten) checkpoint file raises: the zip and npz
# readers, zlib, torch's weights-only unpickler, JSON.
UNREADABLE_FILE_ERRORS = (
    OSError,
    EOFError,
    ValueError,
    KeyError,
    RuntimeError,
    zipfile.BadZipFile,
    zlib.error,
    pickle.UnpicklingError,
)
# The step counters of an SB3 model that a resumed run continues from.
STEP_COUNTERS = ("num_timesteps", "_n_updates", "_episode_num")
# Every evaluation of a run, one row each (see SuccessEvalCallback): what compare reads
# and what a study commits.
EVALUATIONS_CSV = "evaluations.csv"
# The code each start of a run ran: "<step it started from> <git commit>" per line.
RUN_COMMITS = "commits.txt"
# Text and images go to TensorBoard only; the stdout table is for scalars.
TENSORBOARD_ONLY = ("stdout", "log", "json", "csv")


def record_run_commit(run_dir: Path, step: int) -> None:
    """Append this checkout's commit to the run's :data:`RUN_COMMITS`, as the code of the
    run from ``step`` on (a resumed run may continue on newer code)."""
    path = run_dir / RUN_COMMITS
    before = path.read_text() if path.is_file() else ""
    with atomic_path(path) as tmp:
        tmp.write_text(f"{before}{step} {git_commit()}\n")


def read_run_starts(run_dir: Path) -> list[tuple[int, str]]:
    """The starts of the run whose training was kept, in order: (the step it started
    from, its commit); [] when it recorded none. A start that a later start replaced, by
    resuming from a step at or before its own (a run killed before its first checkpoint
    starts again from 0), trained nothing that was kept, and is left out."""
    path = run_dir / RUN_COMMITS
    if not path.is_file():
        return []
    starts = [line.split(" ", 1) for line in path.read_text().splitlines() if " " in line]
    kept, replaced_from = [], math.inf
    for step, commit in reversed(starts):
        if int(step) < replaced_from:
            kept.append((int(step), commit))
            replaced_from = int(step)
    return kept[::-1]


def read_run_commits(run_dir: Path) -> list[str]:
    """The distinct commits the run's kept training comes from, in order."""
    return list(dict.fromkeys(commit for _, commit in read_run_starts(run_dir)))


def describe_run_starts(starts: list[tuple[int, str]]) -> str:
    """One line for a run's provenance: its commit, and for each resume the commit it
    went on with and the step it resumed from, so a resumed run shows as one even when
    it went on with the same code ("<a> then <a> from step 8192")."""
    return " then ".join(
        commit if index == 0 and step == 0 else f"{commit} from step {step}"
        for index, (step, commit) in enumerate(starts)
    )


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
        self._call_if_due()
        return True

    def _call_if_due(self) -> None:
        if self.num_timesteps >= self._next_due:
            self._next_due = (self.num_timesteps // self.freq + 1) * self.freq
            self._on_due()

    def _on_due(self) -> None:
        raise NotImplementedError


def _render(env: VecEnv) -> np.ndarray:
    """RGB frame (H, W, 3) of the first env: for DreamerKitchen-v0, current | subgoal."""
    return np.asarray(env.env_method("render", indices=[0])[0])


@dataclass
class Episodes:
    """What :func:`play_episodes` saw: one entry per episode, and the recorded frames."""

    successes: list[float] = field(default_factory=list)
    sparse_returns: list[float] = field(default_factory=list)
    # The env's own reward at every step: what the policy was trained on (the pixel
    # reward for DreamerKitchen-v0's default), unnormalised, as the evaluation env's
    # VecNormalize leaves rewards alone.
    rewards: list[list[float]] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)

    @property
    def returns(self) -> list[float]:
        return [float(sum(episode)) for episode in self.rewards]

    @property
    def lengths(self) -> list[int]:
        return [len(episode) for episode in self.rewards]

    @property
    def reward_per_step(self) -> float:
        """The env reward over all steps of all episodes: episodes that succeed end
        early, so returns over different lengths do not compare, and this does."""
        return float(np.sum(self.returns) / np.sum(self.lengths))


def play_episodes(
    model: BaseAlgorithm,
    env: VecEnv,
    episodes: int,
    seed: int,
    deterministic: bool = True,
    record: Callable[[int, int], bool] = lambda episode, step: False,
) -> Episodes:
    """``episodes`` episodes of ``model`` on the first env of ``env``, reseeded with
    ``seed`` (so every call starts from the same states). Scored by the kitchen's own
    ``is_success`` and ``sparse_reward`` in ``info``; ``record(episode, step)`` says which
    views to keep (step 0 is the view after reset). ``model`` is anything with SB3's
    ``predict(observation, state, episode_start, deterministic)``: the recurrent state
    and episode starts are passed on, as SB3's own ``evaluate_policy`` does."""
    played = Episodes()
    env.seed(seed)
    observation = env.reset()
    if record(0, 0):
        played.frames.append(_render(env))
    state, episode_start = None, np.ones(env.num_envs, dtype=bool)
    sparse_return, rewards = 0.0, []
    while len(played.successes) < episodes:
        action, state = model.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        observation, step_rewards, dones, infos = env.step(action)
        episode_start = dones
        sparse_return += float(infos[0].get("sparse_reward", 0.0))
        rewards.append(float(step_rewards[0]))
        if dones[0]:  # the env has reset; its view belongs to the next episode
            played.successes.append(float(infos[0]["is_success"]))
            played.sparse_returns.append(sparse_return)
            played.rewards.append(rewards)
            sparse_return, rewards = 0.0, []
            if len(played.successes) < episodes and record(len(played.successes), 0):
                played.frames.append(_render(env))
        elif record(len(played.successes), len(rewards)):
            played.frames.append(_render(env))
    return played


EVALUATION_COLUMNS = ("step", "success_rate", "sparse_return", "episode_length", "wall_clock_s")


def read_evaluations(path: Path) -> list[dict[str, float]]:
    """The rows of an ``evaluations.csv``, as numbers, in file order."""
    with Path(path).open(newline="") as handle:
        rows = [{key: float(value) for key, value in row.items()} for row in csv.DictReader(handle)]
    for row in rows:
        row["step"] = int(row["step"])
    return rows


class SuccessEvalCallback(EveryEnvSteps):
    """Evaluates the policy on ``eval_env`` every ``freq`` env steps and at the end.

    The headline metric is ``eval/success_rate``: the fraction of episodes in which the
    kitchen's own test says every requested task is done — the same metric for every
    variant, whatever reward it trains on. Also ``eval/sparse_return`` (the kitchen's task
    reward summed over an episode), ``eval/episode_length`` and ``time/elapsed_s``. Given
    the ``goal_interval`` of an env with goal frames, the first episode gives the image
    ``eval/frames``: current | imagined | reached, the last being the view
    ``goal_interval`` steps after the subgoal was set.

    Given ``csv_path``, every evaluation is also a row of that CSV (``EVALUATION_COLUMNS``),
    small enough to commit: rewritten atomically each time, and on a resume cut back to
    the steps the checkpoint had reached, so a step evaluated twice keeps its latest row.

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
        csv_path: Path | None = None,
    ) -> None:
        super().__init__(freq)
        self.eval_env = eval_env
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
        played = play_episodes(
            self.model, self.eval_env, self.episodes, self.seed, self.deterministic, self._record
        )
        self.last_result = {
            "eval/success_rate": float(np.mean(played.successes)),
            "eval/sparse_return": float(np.mean(played.sparse_returns)),
            "eval/episode_length": float(np.mean(played.lengths)),
        }
        for key, value in self.last_result.items():
            self.logger.record(key, value)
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
        self._rows = [old for old in self._rows if old["step"] != row["step"]] + [row]
        with atomic_path(self.csv_path, suffix=".csv") as tmp, tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=EVALUATION_COLUMNS)
            writer.writeheader()
            writer.writerows(self._rows)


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
    ) -> None:
        super().__init__(freq)
        self.eval_env = eval_env
        self.directory = Path(directory)
        self.seed = seed
        self.deterministic = deterministic
        self.written: list[Path] = []

    def _on_due(self) -> None:
        sync_envs_normalization(self.training_env, self.eval_env)
        played = play_episodes(
            self.model, self.eval_env, 1, self.seed, self.deterministic, lambda *_: True
        )
        path = self.directory / f"step_{self.num_timesteps:09d}.gif"
        write_gif(played.frames, path)
        self.written.append(path)


def _running_stats(vec_normalize: VecNormalize) -> dict[str, RunningMeanStd]:
    """VecNormalize's running statistics by name: ``ret``, ``obs`` or ``obs.<key>``."""
    stats = {"ret": vec_normalize.ret_rms}
    if vec_normalize.norm_obs:
        obs_rms = vec_normalize.obs_rms
        if isinstance(obs_rms, dict):
            stats.update({f"obs.{key}": rms for key, rms in obs_rms.items()})
        else:
            stats["obs"] = obs_rms
    return stats


def save_normalization(vec_normalize: VecNormalize, path: Path) -> None:
    """VecNormalize's statistics as plain arrays in an ``.npz`` (atomically). Not
    ``VecNormalize.save``: that pickles, and resuming must never unpickle a file."""
    arrays = {}
    for name, rms in _running_stats(vec_normalize).items():
        arrays.update(
            {f"{name}.mean": rms.mean, f"{name}.var": rms.var, f"{name}.count": rms.count}
        )
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)


def load_normalization(vec_normalize: VecNormalize, path: Path) -> None:
    """Restore :func:`save_normalization`'s statistics into a VecNormalize built from the
    run's config; a file of another layout or a damaged one is a ``ValueError``."""
    try:
        with np.load(path, allow_pickle=False) as arrays:
            saved = {name: arrays[name] for name in arrays.files}
    except UNREADABLE_FILE_ERRORS as error:
        raise damaged_checkpoint_error(Path(path), error) from error
    for name, rms in _running_stats(vec_normalize).items():
        fields = {field: f"{name}.{field}" for field in ("mean", "var", "count")}
        if not set(fields.values()) <= set(saved) or saved[fields["mean"]].shape != rms.mean.shape:
            raise ValueError(
                f"{path} does not hold statistics for {name} of shape {rms.mean.shape} "
                f"(it has {sorted(saved)}); was it saved with another config?"
            )
        rms.mean = saved[fields["mean"]].copy()
        rms.var = saved[fields["var"]].copy()
        rms.count = float(saved[fields["count"]])


def damaged_checkpoint_error(path: Path, error: BaseException | str) -> ValueError:
    """The error for a checkpoint file that cannot be read, with the way back to the
    previous checkpoint when one is kept beside it."""
    previous_pointer = path.parent / PREVIOUS_CHECKPOINT
    try:
        previous = json.loads(previous_pointer.read_text())
    except UNREADABLE_FILE_ERRORS:  # none kept, or its pointer is damaged too
        previous = None
    if isinstance(previous, dict) and path.name not in previous.values():
        fix = (
            f"to resume from the previous checkpoint (step {previous.get('step')}), copy "
            f"{previous_pointer} over {path.parent / LATEST_CHECKPOINT} and run again with "
            "--resume true"
        )
    else:
        fix = "no earlier checkpoint is kept: start a new run (another --output_dir)"
    return ValueError(f"{path} is damaged and cannot be read ({error}); {fix}")


# The files of a checkpoint besides its model, by their key in latest.json.
CHECKPOINT_EXTRAS = ("normalization", "replay_buffer")


def _files(entry: Mapping[str, Any]) -> set[str]:
    return {entry["model"], *(entry[key] for key in CHECKPOINT_EXTRAS if key in entry)}


def _is_number(value: Any) -> bool:
    """An int or float (NumPy's too), not a bool: what an episode's Monitor info holds."""
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def episode_window(model: BaseAlgorithm) -> dict[str, list] | None:
    """SB3's window of the last episodes (``ep_info_buffer``: each one's Monitor return,
    length and time; ``ep_success_buffer``), what ``rollout/ep_rew_mean``, ``ep_len_mean``
    and ``success_rate`` average, as plain JSON; None before the first ``learn``. SB3 saves
    them in its zip only cloudpickled, which :func:`load_model_checkpoint` never reads."""
    if model.ep_info_buffer is None or model.ep_success_buffer is None:
        return None
    infos = [
        {str(key): value.item() if isinstance(value, np.generic) else value
         for key, value in info.items() if _is_number(value)}
        for info in model.ep_info_buffer
    ]  # fmt: skip
    return {"infos": infos, "successes": [bool(success) for success in model.ep_success_buffer]}


def restore_episode_window(model: BaseAlgorithm, window: Any, pointer: Path) -> None:
    """Put :func:`episode_window`'s lists back, so a resumed run's rollout statistics
    average over the same last episodes as an uninterrupted run's, not over the few since
    the resume; ``learn(reset_num_timesteps=False)`` keeps them. ``pointer``: the file
    they came from, named when they are damaged."""
    valid = (
        isinstance(window, dict)
        and isinstance(window.get("infos"), list)
        and isinstance(window.get("successes"), list)
        and all(
            isinstance(info, dict) and all(_is_number(value) for value in info.values())
            for info in window["infos"]
        )
        and all(isinstance(success, bool) for success in window["successes"])
    )
    if not valid:
        raise damaged_checkpoint_error(pointer, "its episode window is not lists of numbers")
    size = model._stats_window_size  # SB3's stats_window_size, not exposed otherwise
    model.ep_info_buffer = deque(window["infos"], maxlen=size)
    model.ep_success_buffer = deque(window["successes"], maxlen=size)


def save_checkpoint(model: BaseAlgorithm, run_dir: Path, elapsed_s: float) -> Path:
    """Model, VecNormalize statistics and an off-policy model's replay buffer
    (:mod:`src.rl.replay_buffer`) at the current step, then ``latest.json``
    pointing at them and holding :func:`episode_window`: every file is written atomically
    and the pointer last, so a run killed at any moment leaves a complete previous
    checkpoint to resume from. The checkpoint before it stays too, ``previous.json``
    pointing at it: the way back when a file of the latest is damaged later (a full disk,
    a broken copy)."""
    directory = Path(run_dir) / CHECKPOINT_DIR
    step = model.num_timesteps
    model_path = directory / f"model_{step:09d}.zip"
    with atomic_path(model_path, suffix=".zip") as tmp:
        model.save(tmp)
    entry: dict[str, Any] = {"step": step, "elapsed_s": elapsed_s, "model": model_path.name}
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        stats_path = directory / f"normalization_{step:09d}.npz"
        save_normalization(vec_normalize, stats_path)
        entry["normalization"] = stats_path.name
    if isinstance(model, OffPolicyAlgorithm) and model.replay_buffer is not None:
        buffer_path = directory / f"replay_buffer_{step:09d}.npz"
        save_replay_buffer(model.replay_buffer, buffer_path)
        entry["replay_buffer"] = buffer_path.name
    window = episode_window(model)
    if window is not None:
        entry["episodes"] = window
    latest, previous = directory / LATEST_CHECKPOINT, directory / PREVIOUS_CHECKPOINT
    if latest.is_file():
        last = json.loads(latest.read_text())
        if last["step"] != step:  # the end of training saves the last due step again
            with atomic_path(previous) as tmp:
                tmp.write_text(json.dumps(last, indent=2) + "\n")
    with atomic_path(latest) as tmp:
        tmp.write_text(json.dumps(entry, indent=2) + "\n")
    keep = {LATEST_CHECKPOINT, PREVIOUS_CHECKPOINT} | _files(entry)
    if previous.is_file():
        keep |= _files(json.loads(previous.read_text()))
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
    try:
        entry = json.loads(pointer.read_text())
    except UNREADABLE_FILE_ERRORS as error:
        raise damaged_checkpoint_error(pointer, error) from error
    if "vecnormalize" in entry:
        raise ValueError(
            f"{pointer} is from an older version that pickled VecNormalize over every flat "
            "feature, frame pixels included; it cannot be resumed: start a new run"
        )
    entry["model"] = directory / entry["model"]
    for key in CHECKPOINT_EXTRAS:
        if key in entry:
            entry[key] = directory / entry[key]
    return entry


def load_model_checkpoint(
    model: BaseAlgorithm, path: Path, policy_only: bool = False
) -> dict[str, Any]:
    """Restore into ``model``, built afresh from the run's config, what :func:`save_checkpoint`
    saved: the state dicts of its networks and optimizers, its other torch variables
    (SAC's entropy coefficient) and its step counters. Returns the zip's plain (JSON)
    class attributes, hyperparameters among them. ``policy_only`` restores the policy's
    networks and the counters alone, all that acting needs: it also reads what
    :func:`save_policy` wrote.

    Not ``model.load``: SB3 cloudpickles the code-like entries of its zip (schedules,
    spaces, classes) and unpickles them on load, so a crafted file in a run directory would
    run code. Here those come from the config; the zip's ``data`` is read as JSON only, and
    its tensors by torch with ``weights_only``."""
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            saved = json.loads(archive.read("data"))
        _, params, variables = load_from_zip_file(path, load_data=False, device=model.device)
    except UNREADABLE_FILE_ERRORS as error:
        raise damaged_checkpoint_error(path, error) from error
    counters = {key: saved.get(key) for key in STEP_COUNTERS}
    if not all(isinstance(value, int) for value in counters.values()):
        raise damaged_checkpoint_error(path, f"step counters {counters}")
    try:
        if policy_only:
            if "policy" not in params:
                raise ValueError(f"it holds no policy weights (policy.pth), only {sorted(params)}")
            # Not set_parameters(exact_match=False): that loads modules non-strictly,
            # and a policy missing some of its weights must not act half-initialised.
            model.policy.load_state_dict(params["policy"])
            variables = None
        else:
            model.set_parameters(params, exact_match=True, device=model.device)
    except (RuntimeError, ValueError) as error:
        raise ValueError(
            f"{path} does not fit the model its run's config builds ({error}); was it saved "
            "with another config?"
        ) from error
    for name, value in (variables or {}).items():
        if value is not None:  # SAC with a fixed entropy coefficient saves None
            recursive_setattr(model, f"{name}.data", value.data)
    for key, value in counters.items():
        setattr(model, key, value)
    return {
        key: value
        for key, value in saved.items()
        if not (isinstance(value, dict) and ":serialized:" in value)
    }


def save_policy(model: BaseAlgorithm, path: Path, source: Mapping[str, Any]) -> Path:
    """The policy's weights and step counters alone, as an SB3-layout zip (``data`` and
    ``policy.pth``) that :func:`load_model_checkpoint` reads with ``policy_only``: what
    a trained agent needs to act, without the optimizer state that makes a checkpoint
    three times as big (PPO's two Adam moments per weight) or the code-like entries SB3
    would pickle. ``source`` (plain
    JSON: where the weights come from) is kept in ``data``. Written atomically."""
    data: dict[str, Any] = {key: getattr(model, key) for key in STEP_COUNTERS}
    data["source"] = dict(source)
    json.dumps(data)  # plain JSON only: anything else SB3 would cloudpickle
    with atomic_path(Path(path), suffix=".zip") as tmp:
        save_to_zip_file(tmp, data=data, params={"policy": model.policy.state_dict()})
    return Path(path)


class CheckpointCallback(EveryEnvSteps):
    """:func:`save_checkpoint` every ``freq`` env steps and when training ends.

    Checked when a rollout starts, not at each step: that is after the update that used
    the steps collected so far (SB3 trains between rollouts, PPO and SAC alike). Saved
    at the rollout's last step instead, a checkpoint would hold the weights from before
    that rollout's update, and a run resumed from it would never learn from the rollout.
    """

    def __init__(self, run_dir: Path, freq: int, clock: RunClock) -> None:
        super().__init__(freq)
        self.run_dir = Path(run_dir)
        self.clock = clock

    def _on_step(self) -> bool:
        return True

    def _on_rollout_start(self) -> None:
        self._call_if_due()

    def _on_due(self) -> None:
        save_checkpoint(self.model, self.run_dir, self.clock.elapsed())

    def _on_training_end(self) -> None:
        save_checkpoint(self.model, self.run_dir, self.clock.elapsed())


def flat_hyperparameters(config: Mapping[str, Any]) -> dict[str, Any]:
    """A nested config as ``{dotted.key: value}``, values as TensorBoard's HParams view
    takes them (numbers, booleans and strings; anything else as its text)."""
    flat: dict[str, Any] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, Mapping) and value:
            for key, item in value.items():
                walk(f"{prefix}.{key}" if prefix else str(key), item)
        else:
            flat[prefix] = value if isinstance(value, (bool, int, float, str)) else str(value)

    walk("", config)
    return flat


def hyperparameter_table(config: Mapping[str, Any]) -> str:
    """A Markdown table of a nested config, one dotted key per row (CleanRL's layout)."""
    rows = [f"|{key}|{value}|" for key, value in flat_hyperparameters(config).items()]
    return "|param|value|\n|-|-|\n" + "\n".join(rows)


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
