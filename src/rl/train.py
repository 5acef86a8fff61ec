"""``python -m src.cli rl --config configs/rl/<variant>.yaml``: one training run.

This module is a run's lifecycle. Read :func:`train` top to bottom: parse and check the
config, build the training and evaluation envs, build (or resume) the agent, take the run
directory, attach the callbacks, learn. What it builds with: :mod:`src.rl.factories`
(the envs and the agent), :mod:`src.rl.runs.resume` (an agent put back in its
checkpoint's state). A run lands in ``runs/<variant>/seed<k>/``: TensorBoard events,
``config.yaml``, ``evaluations.csv`` (one row per evaluation), ``commits.txt`` (the code
of each start), ``fingerprint.json`` (what decides its learning:
:mod:`src.rl.records.fingerprint`), ``checkpoints/``, ``gifs/`` and ``rl.lock`` (one training
process at a time: :mod:`src.rl.runs.lock`), so ``tensorboard --logdir runs`` shows the
variants side by side. A run that starts again from step 0 in its own directory (it stopped
before its first checkpoint) keeps its earlier start's rows as
``evaluations.until_<time of the new start>.csv``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv

from src.rl.callbacks import (
    CheckpointCallback,
    HyperparameterCallback,
    RolloutGifCallback,
    SuccessEvalCallback,
)
from src.rl.config import ExperimentConfig, parse_config
from src.rl.evaluations import EVALUATIONS_CSV, set_aside_evaluations
from src.rl.factories import (
    EVAL_SEED_OFFSET,
    build_model,
    configure_torch,
    goal_interval_of,
    make_env,
    silent_logger,
)
from src.rl.records.commits import RunClock, record_run_commit
from src.rl.records.fingerprint import record_run_fingerprint
from src.rl.runs.checkpoints import CHECKPOINT_DIR, LATEST_CHECKPOINT, load_latest_checkpoint
from src.rl.runs.lock import hold_run_directory, in_use_error, run_directory_holder
from src.rl.runs.resume import load_run_state, resume_model, resume_run_state
from src.utils.errors import exit_status
from src.utils.io import atomic_path
from src.utils.precision import bfloat16_is_native


def main(argv: list[str] | None = None) -> int:
    """The ``rl`` command: its exit status. A run refused (a bad config, a run directory
    in use or holding another run, a checkpoint that does not fit) is status 2 with an
    ``error:`` line on stderr, as ``python -m src.cli`` prints it (src/utils/errors.py):
    a sweep's trial that calls this gets the same status and line in its log."""
    return exit_status(lambda: train(argv))


def train(argv: list[str] | None) -> int:
    """One run, from parsing its config to its last step; a refusal raises the
    ``ValueError`` or ``FileNotFoundError`` that :func:`main` reports."""
    config, config_yaml = parse_config(argv)
    configure_torch(config.torch_threads)
    run_dir = config.run_dir
    checkpoint = checkpoint_to_start_from(config)
    if checkpoint is not None and checkpoint["step"] >= config.total_timesteps:
        # Nothing to train: a start recorded now (config.yaml, fingerprint, commit) would
        # only replace the run's own budget with this command's.
        print(
            f"{run_dir} is at step {checkpoint['step']}, at or past --total_timesteps "
            f"{config.total_timesteps}: nothing to train, and the run's records are left as "
            "they are"
        )
        return 0
    set_random_seed(config.seed)
    eval_seed = config.seed + EVAL_SEED_OFFSET
    with ExitStack() as held:  # the envs (each closed once, whatever ends the run), the lock
        train_env = make_env(
            config,
            config.env.n_envs,
            config.seed,
            evaluation=False,
            normalization_path=checkpoint.get("normalization") if checkpoint else None,
        )
        held.callback(close_env, train_env)
        eval_env = make_env(config, 1, eval_seed, evaluation=True)
        held.callback(close_env, eval_env)
        model, run_state = start_model(config, train_env, checkpoint)
        # What the "auto" precisions chose here (first layers; the env's subgoal model,
        # whose default is "auto": bf16 with the units, 32 without), for runs compared
        # across machines.
        native = "has" if bfloat16_is_native(model.device) else "has no"
        print(f"{model.device} {native} bfloat16 units; first layers: {model.first_layer_dtype}")
        # Only now, with the envs and the model built (every module the run trains with
        # is loaded, for the fingerprint): a refused start changes none of its files.
        run_dir.mkdir(parents=True, exist_ok=True)
        held.enter_context(hold_run_directory(run_dir))
        record_start(config, config_yaml, model, checkpoint)
        model.set_logger(configure(str(run_dir), ["stdout", "tensorboard"]))
        clock = RunClock(checkpoint["elapsed_s"] if checkpoint else 0.0)
        callbacks = run_callbacks(config, eval_env, eval_seed, clock)
        remaining = config.total_timesteps - model.num_timesteps
        if run_state is not None:
            # Again, last before learn: the random generators must not be drawn from in
            # between, and the pending logger values go to the run's logger.
            resume_run_state(model, checkpoint, run_state)
        if remaining > 0:
            model.learn(
                remaining,
                callback=callbacks,
                progress_bar=config.progress_bar,
                reset_num_timesteps=checkpoint is None,
            )
    print(f"{run_dir}: {model.num_timesteps} env steps, {clock.elapsed():.0f} s of training")
    return 0


def close_env(venv: VecEnv) -> None:
    """Close ``venv``, whose worker processes may have stopped first: a terminal's Ctrl-C
    reaches them too, and each ends on it, so their pipes are gone (EOFError,
    BrokenPipeError) and nothing is left to close. Else the run's KeyboardInterrupt
    would end in a traceback of the pipe's error."""
    try:
        venv.close()
    except (EOFError, BrokenPipeError, ConnectionResetError):
        pass


def checkpoint_to_start_from(config: ExperimentConfig) -> Mapping[str, Any] | None:
    """The run directory's latest checkpoint to resume from, None for a new run;
    ``ValueError`` before any env is built for a run that must not start: its directory
    in use by another process (the lock itself is taken once the envs are built), a run
    there without ``--resume``, none there with ``--resume true``, a damaged pointer."""
    run_dir = config.run_dir
    holder = run_directory_holder(run_dir)
    if holder is not None:
        raise in_use_error(run_dir, holder)
    checkpoint = load_latest_checkpoint(run_dir)
    if checkpoint is not None and not config.resume:
        raise ValueError(
            f"{run_dir} already holds a run (step {checkpoint['step']}); pass --resume true "
            "to continue it or --output_dir for a new one"
        )
    if checkpoint is not None:
        _check_the_runs_seed(config)
    if checkpoint is None and config.resume is True:
        raise ValueError(
            f"--resume true, but {run_dir} holds no checkpoint (no "
            f"{CHECKPOINT_DIR}/{LATEST_CHECKPOINT}); check --output_dir, or pass --resume auto "
            "to start a new run where there is none"
        )
    return checkpoint


def _check_the_runs_seed(config: ExperimentConfig) -> None:
    """``ValueError`` when a resume asks for another seed than the run's ``config.yaml``
    records: the seed leaves the fingerprint (a study's seeds share one), so nothing else
    would catch a run that trained half with one seed and went on as another."""
    path = config.run_dir / "config.yaml"
    try:
        recorded = yaml.safe_load(path.read_text()).get("seed")
    except (OSError, yaml.YAMLError, AttributeError):
        return  # no readable record to hold it to: the checkpoint's checks still run
    if recorded is not None and recorded != config.seed:
        raise ValueError(
            f"{config.run_dir} trained with seed {recorded}, not {config.seed}: resume it with "
            f"--seed {recorded}, or pass --output_dir for a new run"
        )


def start_model(
    config: ExperimentConfig, venv: VecEnv, checkpoint: Mapping[str, Any] | None
) -> tuple[BaseAlgorithm, dict[str, Any] | None]:
    """A new model, or the checkpoint's with its run state (to put back again just
    before ``learn``); ``ValueError`` for a checkpoint that is damaged or of another
    config."""
    if checkpoint is None:
        return build_model(config, venv), None
    model = resume_model(config, venv, checkpoint)
    # Put back now too, to refuse a run state that does not fit before anything is
    # written (the logger: one that writes nothing, for the pending values).
    run_state = load_run_state(checkpoint)
    model.set_logger(silent_logger())
    resume_run_state(model, checkpoint, run_state)
    print(f"resuming {config.run_dir} from step {model.num_timesteps}")
    return model, run_state


def record_start(
    config: ExperimentConfig,
    config_yaml: str,
    model: BaseAlgorithm,
    checkpoint: Mapping[str, Any] | None,
) -> None:
    """Write this start into the run directory (whose lock this process holds): its
    fingerprint first, which refuses an unreadable fingerprint.json before anything is
    written, then config.yaml and the commit. ``ValueError`` when another process saved
    a checkpoint there while this one built its envs."""
    run_dir = config.run_dir
    if load_latest_checkpoint(run_dir) != checkpoint:
        raise ValueError(
            f"{run_dir} changed while this run was starting (another process saved a "
            "checkpoint there); run the command again"
        )
    # A start from step 0 in a run directory with evaluations (an earlier life that
    # evaluated before its first checkpoint) sets them aside before fingerprint.json shows
    # the start, so a snapshot never files the earlier life's rows under the new one.
    set_aside = None if checkpoint is not None else _set_aside_earlier_evaluations(run_dir)
    start = record_run_fingerprint(
        run_dir, config, model.first_layer_dtype, model.num_timesteps, before_write=set_aside
    )
    with atomic_path(run_dir / "config.yaml") as tmp:
        tmp.write_text(config_yaml)
    record_run_commit(run_dir, model.num_timesteps)
    dirty = f" (uncommitted: {', '.join(start['uncommitted'] or ['unknown'])})"
    print(f"fingerprint {start['fingerprint']}{dirty * start['dirty']}")


def _set_aside_earlier_evaluations(run_dir: Path) -> Callable[[dict[str, Any]], None]:
    """What a start from step 0 does to the run directory before its fingerprint records
    it: :func:`src.rl.evaluations.set_aside_evaluations`, said where there was a file."""

    def set_aside(start: dict[str, Any]) -> None:
        aside = set_aside_evaluations(run_dir, start["started_at"])
        if aside is not None:
            print(
                f"note: {run_dir} starts again from step 0 (no checkpoint there); the "
                f"evaluations of its earlier start are kept as {aside.name}"
            )

    return set_aside


def run_callbacks(
    config: ExperimentConfig, eval_env: VecEnv, eval_seed: int, clock: RunClock
) -> CallbackList:
    """What runs beside learning: the hyperparameters for TensorBoard, the evaluations
    (evaluations.csv), the checkpoints, and the rollout GIFs when configured."""
    run_dir = config.run_dir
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
            sampled=config.eval.sampled,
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
    return CallbackList(callbacks)
