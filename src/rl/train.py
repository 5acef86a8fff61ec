"""``python -m src.cli rl --config configs/rl/<variant>.yaml``: one training run.

Read :func:`train` top to bottom: parse and check the config, build the training and
evaluation envs, build (or resume) the agent, take the run directory, attach the
callbacks, learn. A run lands in ``runs/<variant>/seed<k>/``: TensorBoard events,
``config.yaml``, ``evaluations.csv`` (one row per evaluation), ``commits.txt`` (the code
of each start), ``fingerprint.json`` (what decides its learning:
:mod:`src.rl.records.fingerprint`), ``checkpoints/``, ``gifs/`` and ``rl.lock`` (one training
process at a time: :mod:`src.rl.runs.lock`), so ``tensorboard --logdir runs`` shows the
variants side by side.
"""

from __future__ import annotations

import dataclasses
import inspect
import sys
from collections.abc import Mapping
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO, SAC, HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger, configure
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    SubprocVecEnv,
    VecEnv,
    VecNormalize,
)

from src.envs.dreamer_kitchen import DEFAULT_GOAL_INTERVAL, DreamerKitchenEnv
from src.envs.env_state import ResumableEnv
from src.envs.wrappers import (
    VecFlattenGoalObservation,
    make_dreamer_vec_env,
    make_kitchen_state_env,
)
from src.kitchen.env import FRANKA_KITCHEN_ID
from src.rl.callbacks import (
    CheckpointCallback,
    HyperparameterCallback,
    RolloutGifCallback,
    SuccessEvalCallback,
)
from src.rl.runs.checkpoints import (
    CHECKPOINT_DIR,
    LATEST_CHECKPOINT,
    UNREADABLE_FILE_ERRORS,
    damaged_checkpoint_error,
    load_latest_checkpoint,
    load_model_checkpoint,
    load_normalization,
    restore_episode_window,
)
from src.rl.config import ExperimentConfig, parse_config
from src.rl.evaluations import EVALUATIONS_CSV
from src.rl.records.fingerprint import record_run_fingerprint
from src.rl.policies import FlattenDictExtractor, first_layers_in_bfloat16, lean_actor_update
from src.rl.runs.replay_buffer import ReplayBufferMismatch, load_replay_buffer
from src.rl.runs.resume_state import restore_run_state
from src.rl.runs.lock import hold_run_directory, in_use_error, run_directory_holder
from src.rl.records.commits import RunClock, record_run_commit
from src.utils.io import atomic_path
from src.utils.precision import bfloat16_is_native
from src.utils.state_file import load_state

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}
# Evaluation episodes start from states the training envs never reset to.
EVAL_SEED_OFFSET = 10_000


def silent_logger() -> Logger:
    """An SB3 logger that writes nothing. A model's ``learn()`` without a logger set
    builds SB3's default one, which leaves an empty ``SB3-<time>`` folder in the temp
    directory even when it writes nothing."""
    return Logger(folder=None, output_formats=[])


def make_env(
    config: ExperimentConfig,
    n_envs: int,
    seed: int,
    evaluation: bool,
    normalization_path: Path | None = None,
) -> VecEnv:
    """The vectorised env of ``config``: n envs, VecNormalize when configured, then the
    flat observation for flat variants.

    VecNormalize sits below the flattening, on the Dict observation, and normalises the
    state only: frames enter the flat vector in [−1, 1], as the Dict variants see them in
    [0, 1]. Normalising each of 4,096 pixels as its own feature would turn one grey level
    of change in a near-constant pixel into ±10. ``normalization_path`` restores saved
    statistics (:func:`load_normalization`). The evaluation env renders frames (for its
    image and GIFs), is never a subprocess env, and leaves its statistics to the
    training env's. Training envs are wrapped last in :class:`ResumableEnv`, through which
    a checkpoint reads their exact state (:mod:`src.rl.runs.resume_state`)."""
    env = config.env
    vec_env_cls = SubprocVecEnv if env.vec_env == "subproc" and not evaluation else DummyVecEnv
    wrapper_class = None if evaluation else ResumableEnv
    flat_keys = None
    if env.id == FRANKA_KITCHEN_ID:
        venv = make_vec_env(
            make_kitchen_state_env,
            n_envs=n_envs,
            seed=seed,
            env_kwargs={
                "tasks": env.tasks,
                "max_episode_steps": env.max_episode_steps,
                **env.kwargs,
            },
            vec_env_cls=vec_env_cls,
            wrapper_class=wrapper_class,
        )
    else:
        kwargs = {"tasks_to_complete": env.tasks, **env.kwargs}
        if reward_type_of(config) == "shaped":
            # The shaping's γ is the agent's own discount, not a second constant.
            kwargs["shaping_gamma"] = config.algo_config.gamma
        if evaluation:
            kwargs["render_mode"] = "rgb_array"
        venv = make_dreamer_vec_env(
            n_envs,
            kwargs,
            seed=seed,
            vec_env_cls=vec_env_cls,
            max_episode_steps=env.max_episode_steps,
            imagination="batched" if evaluation else env.imagination,
            torch_threads=config.torch_threads,
            wrapper_class=wrapper_class,
        )
        if env.observation == "flat":
            flat_keys = config.flat_observation_keys
    if env.normalize:
        venv = _normalize(venv, config, evaluation, flat_keys)
        if normalization_path is not None:
            load_normalization(venv, normalization_path)
    if flat_keys is not None:
        venv = VecFlattenGoalObservation(venv, flat_keys)
    return venv


def _normalize(
    venv: VecEnv, config: ExperimentConfig, evaluation: bool, flat_keys: list[str] | None
) -> VecNormalize:
    norm_obs_keys = None
    if isinstance(venv.observation_space, spaces.Dict):
        # Frames stay uint8 (SB3 scales them for Dict policies, the flattening for flat
        # ones); only the state is normalised, and only where the policy sees it.
        norm_obs_keys = [
            key
            for key, space in venv.observation_space.spaces.items()
            if space.dtype != np.uint8 and (flat_keys is None or key in flat_keys)
        ]
    return VecNormalize(
        venv,
        training=not evaluation,
        norm_obs=norm_obs_keys != [],
        norm_reward=not evaluation,
        norm_obs_keys=norm_obs_keys or None,
        gamma=config.algo_config.gamma,
    )


def build_model(config: ExperimentConfig, venv: VecEnv) -> BaseAlgorithm:
    policy_kwargs: dict = {
        "net_arch": config.policy.net_arch,
        "activation_fn": ACTIVATIONS[config.policy.activation],
    }
    if config.policy.features_extractor == "flatten":
        policy_kwargs["features_extractor_class"] = FlattenDictExtractor
    if config.policy.optimizer_kwargs:
        policy_kwargs["optimizer_kwargs"] = dict(config.policy.optimizer_kwargs)
    common = {
        "policy_kwargs": policy_kwargs,
        "seed": config.seed,
        "device": config.device,
        "verbose": 1,
    }
    if config.algo == "ppo":
        model = PPO(config.policy.name, venv, **dataclasses.asdict(config.ppo), **common)
    else:
        model = _build_sac(config, venv, common)
    dtype = first_layer_dtype_of(config, model.device)
    if dtype == "bfloat16":
        first_layers_in_bfloat16(model.policy)
    if config.algo == "sac" and config.policy.lean_actor_update:
        lean_actor_update(model)
    # Saved with the model's other attributes, so a resume can check it (resume_model).
    model.first_layer_dtype = dtype
    return model


def first_layer_dtype_of(config: ExperimentConfig, device: torch.device) -> str:
    """``policy.first_layer_dtype``, with "auto" resolved for ``device``."""
    dtype = config.policy.first_layer_dtype
    if dtype != "auto":
        return dtype
    return "bfloat16" if bfloat16_is_native(device) else "float32"


def _build_sac(config: ExperimentConfig, venv: VecEnv, common: dict) -> SAC:
    sac = dataclasses.asdict(config.sac)
    her = {key: sac.pop(key) for key in ("her", "n_sampled_goal", "goal_selection_strategy")}
    if her["her"]:
        common["replay_buffer_class"] = HerReplayBuffer
        common["replay_buffer_kwargs"] = {
            "n_sampled_goal": her["n_sampled_goal"],
            "goal_selection_strategy": her["goal_selection_strategy"],
            # A relabelled transition's reward is recomputed from its infos; without them
            # compute_reward sees no sparse_reward and drops the task term. Kept only for
            # rewards that have it: the copy costs memory and a deepcopy per sample.
            "copy_info_dict": reward_type_of(config) != "pixel",
        }
    return SAC(config.policy.name, venv, **sac, **common)


def resume_model(
    config: ExperimentConfig, venv: VecEnv, checkpoint: Mapping[str, Any]
) -> BaseAlgorithm:
    """The run's model, built from ``config``, in the state of ``checkpoint``
    (:func:`load_latest_checkpoint`'s entry; :func:`load_model_checkpoint`: nothing is
    unpickled), with the window of last episodes that its rollout statistics average,
    an off-policy model with its replay buffer. The algorithm's
    hyperparameters must be the checkpoint's: a run trained half with one setting and
    half with another is no run of either. The envs, the next observation and the random
    generators are put back last, by :func:`restore_run_state` just before ``learn``.

    A checkpoint of a version that kept less (no run state; SAC without its replay
    buffer) is refused: resumed from it, the run would go on as some other run, and its
    curve would not be the curve of one run."""
    path = checkpoint["model"]
    missing = [
        what
        for key, what in (
            ("run_state", "the envs' and random generators' state"),
            ("replay_buffer", "the replay buffer"),
        )
        if key not in checkpoint and (key != "replay_buffer" or config.algo == "sac")
    ]
    if missing:
        raise ValueError(
            f"{path.parent / LATEST_CHECKPOINT} is from an older version that did not save "
            f"{' or '.join(missing)}, so the run cannot go on exactly as it would have: it "
            "cannot be resumed; start a new run (another --output_dir)"
        )
    model = build_model(config, venv)
    saved = load_model_checkpoint(model, path)
    changed = [
        f"{config.algo}.{key} {saved[key]!r} in the checkpoint, {value!r} in the config"
        for key, value in dataclasses.asdict(config.algo_config).items()
        if key in saved and saved[key] != value
    ]
    # Absent from checkpoints of versions without the setting: they ran float32.
    saved_dtype = saved.get("first_layer_dtype", "float32")
    if saved_dtype != model.first_layer_dtype:
        auto = f" ('auto' on this {model.device.type})" * (
            config.policy.first_layer_dtype == "auto"
        )
        changed.append(
            f"policy.first_layer_dtype {saved_dtype!r} in the checkpoint, "
            f"{model.first_layer_dtype!r} in the config{auto}"
        )
    if changed:
        raise ValueError(
            f"{path} was trained with other hyperparameters ({'; '.join(changed)}); resume "
            "with the run's own settings, or start a new run with another --output_dir"
        )
    if "episodes" in checkpoint:  # absent from checkpoints of older versions
        restore_episode_window(model, checkpoint["episodes"], path.parent / LATEST_CHECKPOINT)
    if config.algo == "sac":
        try:
            load_replay_buffer(model.replay_buffer, checkpoint["replay_buffer"])
        except ReplayBufferMismatch:
            raise  # read, but of another config: not damage
        except UNREADABLE_FILE_ERRORS as error:
            raise damaged_checkpoint_error(checkpoint["replay_buffer"], error) from error
    return model


def load_run_state(checkpoint: Mapping[str, Any]) -> dict[str, Any]:
    """The checkpoint's run state, read from its file; ``ValueError`` for a damaged one."""
    path = checkpoint["run_state"]
    try:
        return load_state(path)
    except UNREADABLE_FILE_ERRORS as error:
        raise damaged_checkpoint_error(path, error) from error


def resume_run_state(
    model: BaseAlgorithm, checkpoint: Mapping[str, Any], state: dict[str, Any]
) -> None:
    """:func:`restore_run_state` of ``state``, the checkpoint's run state
    (:func:`load_run_state`); ``ValueError`` for a damaged one or one of another config.
    Putting a state back twice puts it back once: the first time checks it."""
    try:
        restore_run_state(model, state)
    except (KeyError, TypeError) as error:
        path = checkpoint["run_state"]
        raise damaged_checkpoint_error(path, f"{type(error).__name__}: {error}") from error


def configure_torch(threads: int) -> None:
    """Flush denormal floats to zero, then use ``threads`` torch threads; call it before
    the first torch operation of the thread that trains.

    Why: the first-layer weights of inputs that are constant over a batch get exactly
    zero gradients, and Adam's first moment of each such weight decays by beta1 (0.9)
    every update into the denormal range and stays there: 75 % of sac_her_dreamer's
    actor first moments and 51 % of its critic's at 16,384 steps, which made its
    optimizer steps 7.8x slower (29.7 against 3.8 ms: docs/performance.md, SAC updates).
    Flushing changes no value above 1.2e-38. The flag is per thread, and
    the OpenMP worker threads that torch starts copy it from the thread that starts them,
    so it must be set before any parallel torch operation starts them."""
    torch.set_flush_denormal(True)
    torch.set_num_threads(threads)


def reward_type_of(config: ExperimentConfig) -> str:
    """The DreamerKitchen-v0 reward of ``config``, the env's default when unset."""
    default = inspect.signature(DreamerKitchenEnv).parameters["reward_type"].default
    return config.env.kwargs.get("reward_type", default)


def goal_interval_of(config: ExperimentConfig) -> int | None:
    """Steps between subgoals for an env with goal frames, else None."""
    kwargs = config.env.kwargs
    if config.env.id == FRANKA_KITCHEN_ID or kwargs.get("goal_source") == "none":
        return None
    return kwargs.get("goal_interval", DEFAULT_GOAL_INTERVAL)


def main(argv: list[str] | None = None) -> int:
    """The ``rl`` command: its exit status (2: refused, with the reason on stderr)."""
    with ExitStack() as held:  # the run directory's lock, once taken, until the end
        return train(argv, held)


def train(argv: list[str] | None, held: ExitStack) -> int:
    try:
        config, config_yaml = parse_config(argv)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    configure_torch(config.torch_threads)
    run_dir = config.run_dir
    # Refused at once, before the envs are built; the lock itself is taken below.
    holder = run_directory_holder(run_dir)
    if holder is not None:
        print(f"error: {in_use_error(run_dir, holder)}", file=sys.stderr)
        return 2
    try:
        checkpoint = load_latest_checkpoint(run_dir)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if checkpoint is not None and not config.resume:
        print(
            f"error: {run_dir} already holds a run (step {checkpoint['step']}); pass --resume true "
            "to continue it or --output_dir for a new one",
            file=sys.stderr,
        )
        return 2
    if checkpoint is None and config.resume is True:
        print(
            f"error: --resume true, but {run_dir} holds no checkpoint (no "
            f"{CHECKPOINT_DIR}/{LATEST_CHECKPOINT}); check --output_dir, or pass --resume auto "
            "to start a new run where there is none",
            file=sys.stderr,
        )
        return 2

    set_random_seed(config.seed)
    eval_seed = config.seed + EVAL_SEED_OFFSET
    train_env = None
    try:
        train_env = make_env(
            config,
            config.env.n_envs,
            config.seed,
            evaluation=False,
            normalization_path=checkpoint.get("normalization") if checkpoint else None,
        )
        eval_env = make_env(config, 1, eval_seed, evaluation=True)
    except (ValueError, FileNotFoundError) as error:
        # A subgoal model that is missing or does not fit, saved statistics that do not.
        if train_env is not None:
            train_env.close()
        print(f"error: {error}", file=sys.stderr)
        return 2

    run_state = None
    if checkpoint is None:
        model = build_model(config, train_env)
    else:
        try:
            model = resume_model(config, train_env, checkpoint)
            # Put back now too, to refuse a run state that does not fit before anything
            # is written (the logger: one that writes nothing, for the pending values).
            run_state = load_run_state(checkpoint)
            model.set_logger(silent_logger())
            resume_run_state(model, checkpoint, run_state)
        except ValueError as error:  # a damaged checkpoint, or one of another config
            train_env.close()
            eval_env.close()
            print(f"error: {error}", file=sys.stderr)
            return 2
        print(f"resuming {run_dir} from step {model.num_timesteps}")
    # What the "auto" precisions chose here (first layers; the env's subgoal model, whose
    # default is "auto": bf16 with the units, 32 without), for runs compared across machines.
    native = "has" if bfloat16_is_native(model.device) else "has no"
    print(f"{model.device} {native} bfloat16 units; first layers: {model.first_layer_dtype}")
    # Written once the run is known to start: a refused resume changes none of the run's
    # files. The fingerprint first: it refuses an unreadable fingerprint.json before it
    # writes. Here, with the envs and the model built: every module the run trains with
    # is loaded.
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        held.enter_context(hold_run_directory(run_dir))
        # Another process may have trained here while this one built its envs.
        if load_latest_checkpoint(run_dir) != checkpoint:
            raise ValueError(
                f"{run_dir} changed while this run was starting (another process saved a "
                "checkpoint there); run the command again"
            )
        start = record_run_fingerprint(
            run_dir, config, model.first_layer_dtype, model.num_timesteps
        )
    except ValueError as error:
        train_env.close()
        eval_env.close()
        print(f"error: {error}", file=sys.stderr)
        return 2
    with atomic_path(run_dir / "config.yaml") as tmp:
        tmp.write_text(config_yaml)
    record_run_commit(run_dir, model.num_timesteps)
    dirty = f" (uncommitted: {', '.join(start['uncommitted'] or ['unknown'])})"
    print(f"fingerprint {start['fingerprint']}{dirty * start['dirty']}")
    model.set_logger(configure(str(run_dir), ["stdout", "tensorboard"]))

    clock = RunClock(checkpoint["elapsed_s"] if checkpoint else 0.0)
    callbacks = [
        HyperparameterCallback(dataclasses.asdict(config)),
        SuccessEvalCallback(
            eval_env,
            config.eval.freq,
            config.eval.episodes,
            eval_seed,
            clock,
            goal_interval=goal_interval_of(config),
            deterministic=config.eval.deterministic,
            csv_path=run_dir / EVALUATIONS_CSV,
            tasks=config.env.tasks,
        ),
        CheckpointCallback(run_dir, config.checkpoint_freq, clock),
    ]
    if config.eval.gif_freq:
        callbacks.append(
            RolloutGifCallback(
                eval_env,
                config.eval.gif_freq,
                run_dir / "gifs",
                eval_seed,
                deterministic=config.eval.deterministic,
            )
        )

    remaining = config.total_timesteps - model.num_timesteps
    if run_state is not None:
        # Again, last before learn: the random generators must not be drawn from in
        # between, and the pending logger values go to the run's logger.
        try:
            resume_run_state(model, checkpoint, run_state)
        except ValueError as error:  # checked above: not expected
            train_env.close()
            eval_env.close()
            print(f"error: {error}", file=sys.stderr)
            return 2
    if remaining > 0:
        model.learn(
            remaining,
            callback=CallbackList(callbacks),
            progress_bar=config.progress_bar,
            reset_num_timesteps=checkpoint is None,
        )
    train_env.close()
    eval_env.close()
    print(f"{run_dir}: {model.num_timesteps} env steps, {clock.elapsed():.0f} s of training")
    return 0
