"""``python -m src.cli evaluate --policy RUN_OR_ZIP --episodes N --seed S --gif out.gif``:
score a saved policy on N seeded episodes, the way training evaluates it.

``--policy`` is a run directory (its ``config.yaml`` and latest checkpoint) or a model
``.zip``: one inside a run's ``checkpoints/`` (``model_<step>.zip``, statistics
``normalization_<step>.npz`` beside it, the run's ``config.yaml`` above), or an exported
policy ``<name>.zip`` with ``<name>.yaml`` (its config) and ``<name>.npz`` (its
VecNormalize statistics) beside it, as ``export_policy`` writes them. The default is the
shipped agent, ``checkpoints/ppo_dreamer_kettle.zip``. The env is the evaluation env of
the policy's config, seeded with ``--seed``: the same seed gives every policy the same
initial states. Scored by the kitchen's own success test and sparse task reward, beside
the env's own reward (``return``: what the policy was trained on; ``reward_per_step``
over all episodes' steps, since episodes that succeed end early), with which tasks each
episode did (``tasks_done``) and the fraction of episodes that did each task
(``task_completion``: what tells a multi-task policy's partial progress apart);
``--gif`` writes the first ``--gif_episodes`` episodes (for DreamerKitchen-v0: current |
imagined subgoal). Prints a table of episodes, then one JSON line.

An exported policy dreams with the subgoal model it was trained with: its YAML names the
file (``env.kwargs.checkpoint``) and records its SHA-256 (and its ``.json``'s) in its
header, and :func:`check_subgoal_model` refuses to play it when the file it resolves to
has another hash (a later change of the env's default, a retrained or damaged file).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import torch
from jsonargparse import ArgumentParser
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv

from src.rl.config import DREAMER_KITCHEN_ID, ExperimentConfig, parse_config
from src.rl.factories import EVAL_SEED_OFFSET, build_model, make_env
from src.rl.playback import play_episodes
from src.rl.records.fingerprint import encoder_files, model_files, model_part
from src.rl.records.run_fingerprints import FINGERPRINT_FILE, read_fingerprints
from src.rl.runs.checkpoints import (
    CHECKPOINT_DIR,
    LATEST_CHECKPOINT,
    load_latest_checkpoint,
    load_model_checkpoint,
)
from src.utils.errors import exit_status
from src.utils.io import file_sha256
from src.utils.panels import write_gif
from src.utils.report import emit_report
from src.utils.shipped import shipped_file

RUN_MODEL = re.compile(r"model_(\d+)")
# The trained agent that ships with the project (checkpoints/README.md says which run).
SHIPPED_POLICY = shipped_file("ppo_dreamer_kettle.zip")
# The subgoal model an exported policy dreams with, in its YAML's header (export_policy
# writes it), one line per file: ``# sha256 <hex> <file name>``. A comment, not a key:
# the config's keys are checked (src/rl/config.py refuses one it does not know, and
# env.kwargs are the env's own parameters), so the record sits beside them, where
# parse_config leaves it alone. The check lives here, not in src/rl/playback.py, which
# training loads (its bytes are part of every run's fingerprint); only playing back
# and exporting load this module.
MODEL_RECORD_HEADING = "# subgoal model (env.kwargs.checkpoint), checked by sha256 before playing:"
MODEL_RECORD_LINE = re.compile(r"^#\s+sha256 ([0-9a-f]{64})\s+(\S.*?)\s*$", re.MULTILINE)
# When the env's default model changed from subgoal_cpu (src/diffusion/predictor.py).
DEFAULT_MODEL_CHANGED = "2026-12-24"


def policy_files(
    path: Path, config: Path | None = None, option: str = "--policy"
) -> tuple[Path, Path, Path | None]:
    """(model zip, config YAML, normalisation statistics or None) of a saved policy;
    ``ValueError`` naming what is missing (and ``option``, the caller's name for it)."""
    if not path.exists():
        raise ValueError(f"{option} {path}: no such run directory or model .zip")
    if path.is_dir():
        checkpoint = load_latest_checkpoint(path)
        if (
            checkpoint is None
            and path.name == CHECKPOINT_DIR
            and (path / LATEST_CHECKPOINT).is_file()
        ):
            raise ValueError(
                f"{option} {path} is a run's checkpoints folder: name the run directory above "
                f"it ({path.parent}), or one model_*.zip in it"
            )
        if checkpoint is None:
            raise ValueError(f"{path} holds no checkpoint (checkpoints/latest.json)")
        model, normalization = checkpoint["model"], checkpoint.get("normalization")
        default_config = path / "config.yaml"
    elif path.suffix == ".zip" and path.is_file():
        model = path
        step = RUN_MODEL.fullmatch(path.stem)
        if step:
            normalization = path.with_name(f"normalization_{step[1]}.npz")
            default_config = path.parent.parent / "config.yaml"
        else:
            normalization = path.with_suffix(".npz")
            default_config = path.with_suffix(".yaml")
    else:
        raise ValueError(f"{option} {path}: expected a run directory or a model .zip")
    if config is not None and not config.is_file():
        raise ValueError(f"--config {config}: no such file; name the policy's rl config")
    config = config or default_config
    if not config.is_file():
        raise ValueError(
            f"no config for {path} at {config}: put the run's config.yaml there "
            "(export_policy writes it beside the .zip), or give it with --config (evaluate, "
            "export_policy)"
        )
    if normalization is not None and not Path(normalization).is_file():
        normalization = None
    return Path(model), config, normalization


def model_record_lines(files: list[Path]) -> list[str]:
    """The header lines that record ``files`` (a subgoal model's weights and the .json
    beside them, as :func:`model_files` lists them) by name and SHA-256."""
    return [MODEL_RECORD_HEADING] + [f"# sha256 {file_sha256(path)} {path.name}" for path in files]


def read_model_record(text: str) -> dict[str, str] | None:
    """{file name: sha256} of the record in a policy YAML's ``text``; None without one."""
    found = {name: sha for sha, name in MODEL_RECORD_LINE.findall(text)}
    return found or None


def check_subgoal_model(experiment: ExperimentConfig, config_path: Path, model_path: Path) -> None:
    """Refuse to play the policy ``model_path`` under ``config_path`` with another subgoal
    model, or frame encoder, than the one its YAML records (names and SHA-256 of the
    model's files): a ``ValueError`` naming the file, the hash recorded and the hash
    found, and the fix.

    A config that records none (a run's own ``config.yaml``, which plays with what it
    names) is not checked, with one exception: an exported policy's own ``<name>.yaml``
    that names no model either was exported when the env's default was another model
    (subgoal_cpu until :data:`DEFAULT_MODEL_CHANGED`), so it would dream with a model it
    was not trained with; it is refused, with the line to add."""
    files = model_files(experiment)
    encoder = encoder_files(experiment)  # a latent variant's frame encoder, checked alike
    if not files and not encoder:
        return  # a policy that reads no model
    record = read_model_record(config_path.read_text())
    if record is None:
        exported = Path(config_path).resolve() == Path(model_path).with_suffix(".yaml").resolve()
        if exported and files and not experiment.env.kwargs.get("checkpoint"):
            from src.diffusion.predictor import SHIPPED_MODEL_NAME, TEACHER_MODEL_NAME

            raise ValueError(
                f"{config_path} names no subgoal model (env.kwargs.checkpoint) and records "
                "none: it was exported when the env's default was another model "
                f"({TEACHER_MODEL_NAME} until {DEFAULT_MODEL_CHANGED}), and would now dream "
                f"with today's default, {SHIPPED_MODEL_NAME}. Fix: name the model it was "
                f"trained with under env.kwargs in {config_path} (checkpoint: "
                f"{TEACHER_MODEL_NAME}, if it was trained before {DEFAULT_MODEL_CHANGED}), "
                "or export it again from its run (python -m src.cli export_policy), which "
                "records the model's name and hash"
            )
        return
    for path in files + encoder:
        what, kwarg = (
            ("frame encoder", "encoder") if path in encoder else ("subgoal model", "checkpoint")
        )
        expected = record.get(path.name)
        if expected is None:
            recorded = ", ".join(sorted(record))
            raise ValueError(
                f"{config_path} records the model files {recorded}, but its env loads the "
                f"{what} {path}: the policy would run with another model than it was "
                f"exported with. Fix: set env.kwargs.{kwarg} in {config_path} to the recorded "
                "file (a bare shipped name such as subgoal_cpu.safetensors names the shipped "
                "file)"
            )
        found = file_sha256(path)
        if found != expected:
            state = "is missing" if found is None else f"has sha256 {found}"
            raise ValueError(
                f"{config_path}: the {what} file {path} {state}, but the policy was "
                f"exported with sha256 {expected}: it would run with another model than "
                "it was trained with. Fix: put back the file of that hash (in a clone of the "
                f"project: git checkout -- {path}), or point env.kwargs.{kwarg} in "
                f"{config_path} at a copy of it; only if the policy was trained with this "
                "file, export it again (python -m src.cli export_policy)"
            )


def run_of(model_path: Path) -> Path | None:
    """The run directory a policy's model zip is a checkpoint of (``<run>/checkpoints/
    model_<step>.zip``); None for an exported policy."""
    return model_path.parent.parent if RUN_MODEL.fullmatch(model_path.stem) else None


def check_trained_model(run_dir: Path | None, experiment) -> None:
    """``ValueError`` when the run ``run_dir`` recorded (its ``fingerprint.json``) that it
    trained with other model files (the subgoal model, and a latent variant's frame
    encoder) than those ``experiment``, its config, resolves to now; nothing to check
    without a run or its record."""
    recorded = read_fingerprints(run_dir / FINGERPRINT_FILE) if run_dir is not None else None
    if recorded is None:
        return
    found = model_part(experiment)
    files = model_files(experiment) + encoder_files(experiment)
    resolved = f"{', '.join(map(str, files))} (sha256 {found})" if files else "no model"
    for fingerprint in recorded.hashes:
        model = recorded.parts[fingerprint].get("model")
        if model != found:
            from src.diffusion.predictor import TEACHER_MODEL_NAME

            raise ValueError(
                f"{run_dir} trained with the subgoal model of sha256 {model} "
                f"({run_dir / FINGERPRINT_FILE}), but its config now resolves to "
                f"{resolved}; playing or exporting it "
                "would dream with another model than it learned with. Fix: pass --config a "
                "copy of its config whose env.kwargs.checkpoint names the model it trained "
                "with (checkpoint: "
                f"{TEACHER_MODEL_NAME} for a run that relied on the default before "
                f"{DEFAULT_MODEL_CHANGED})"
            )


def load_policy(
    policy: Path, seed: int, config: Path | None = None, reward_type: str | None = None
) -> tuple[BaseAlgorithm, VecEnv, ExperimentConfig, Path]:
    """The saved ``policy`` ready to act: (model, its evaluation env seeded with ``seed``,
    its config, the model zip). The model is built from the config and filled with the
    zip's policy weights: a policy file someone handed over runs no code when it is
    loaded (SB3's own ``.load`` unpickles). ``reward_type`` scores it by another of
    DreamerKitchen-v0's rewards than it trained on: the reward changes nothing the policy
    sees, so it acts as in its own env. The subgoal model its config records is checked
    first (:func:`check_subgoal_model`), and a run's checkpoint against the model files its
    run recorded (:func:`check_trained_model`). ``ValueError`` names what is missing or
    wrong."""
    model_path, config_path, normalization = policy_files(Path(policy), config)
    experiment, _ = parse_config(["--config", str(config_path)])
    check_subgoal_model(experiment, config_path, model_path)
    if reward_type is not None:
        if experiment.env.id != DREAMER_KITCHEN_ID:
            raise ValueError(
                f"{config_path} trains in {experiment.env.id}, which has no reward_type; "
                f"only a {DREAMER_KITCHEN_ID} policy can be scored by another reward"
            )
        experiment.env.kwargs = {**experiment.env.kwargs, "reward_type": reward_type}
    check_trained_model(run_of(model_path), experiment)
    if experiment.env.normalize and normalization is None:
        raise ValueError(
            f"{config_path} trains with VecNormalize but {policy} has no saved "
            "statistics (normalization_<step>.npz or <name>.npz)"
        )
    torch.set_num_threads(experiment.torch_threads)
    env = make_env(experiment, 1, seed, evaluation=True, normalization_path=normalization)
    try:
        model = build_model(experiment, env)
        load_model_checkpoint(model, model_path, policy_only=True)
    except ValueError:
        env.close()
        raise
    return model, env, experiment, model_path


def evaluate_policy(
    policy: Path,
    episodes: int,
    seed: int,
    config: Path | None = None,
    gif: Path | None = None,
    gif_episodes: int = 1,
    deterministic: bool | None = None,
    gif_upscale: int = 2,
) -> tuple[dict, list[dict]]:
    """Score the saved ``policy`` on ``episodes`` episodes seeded from ``seed``; returns
    (summary, one row per episode) and writes the first ``gif_episodes`` to ``gif``.
    ``deterministic`` None acts as the policy's config evaluates (``eval.deterministic``).
    ``ValueError`` names what is missing or wrong."""
    if episodes < 1:
        raise ValueError(f"--episodes must be ≥ 1, got {episodes}")
    # Checked before the episodes play, not when the GIF is written after them.
    if gif is not None and (gif.is_dir() or gif.suffix.lower() != ".gif"):
        what = "a folder" if gif.is_dir() else "not a .gif"
        raise ValueError(f"--gif {gif}: name a .gif file to write ({what})")
    if gif is not None and not 1 <= gif_episodes <= episodes:
        raise ValueError(
            f"--gif_episodes must be in [1, --episodes {episodes}] with --gif (the GIF "
            f"shows episodes that play), got {gif_episodes}"
        )
    model, env, experiment, model_path = load_policy(policy, seed, config)
    if deterministic is None:
        deterministic = experiment.eval.deterministic
    # A sampling policy's draws replay too: building the model seeded torch (SB3's seed=).
    played = play_episodes(
        model,
        env,
        episodes,
        seed,
        deterministic,
        lambda episode, _: gif is not None and episode < gif_episodes,
    )
    env.close()
    if gif is not None:
        write_gif(played.frames, gif, upscale=gif_upscale)
    tasks = list(experiment.env.tasks)
    rows = [
        {
            "episode": index,
            "success": success,
            "sparse_return": sparse_return,
            "return": episode_return,
            "length": length,
            "tasks_done": ", ".join(task for task in tasks if task in done_at) or "none",
        }
        for index, (success, sparse_return, episode_return, length, done_at) in enumerate(
            zip(
                played.successes,
                played.sparse_returns,
                played.returns,
                played.lengths,
                played.done_at,
                strict=True,
            )
        )
    ]
    summary = {
        "policy": str(model_path),
        "variant": experiment.variant,
        "episodes": episodes,
        "seed": seed,
        "deterministic": deterministic,
        "success_rate": float(np.mean(played.successes)),
        "sparse_return": float(np.mean(played.sparse_returns)),
        "return": float(np.mean(played.returns)),
        "reward_per_step": played.reward_per_step,
        "episode_length": float(np.mean(played.lengths)),
        "task_completion": {
            task: float(np.mean([task in done_at for done_at in played.done_at])) for task in tasks
        },
        "gif": str(gif) if gif is not None else None,
    }
    return summary, rows


def main(argv: list[str] | None = None) -> int:
    """``python -m src.cli evaluate``, with the project's one error mapping
    (:func:`src.utils.errors.exit_status`), also when called as a function."""
    return exit_status(lambda: _main(argv))


def _main(argv: list[str] | None) -> int:
    parser = ArgumentParser(prog="python -m src.cli evaluate", description=__doc__)
    parser.add_argument(
        "--policy",
        type=Path,
        default=SHIPPED_POLICY,
        help="a run directory or a .zip; default: shipped",
    )
    parser.add_argument("--config", type=Path | None, default=None, help="the policy's rl config")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument(
        "--seed", type=int, default=EVAL_SEED_OFFSET, help="default: training's eval seed"
    )
    parser.add_argument("--gif", type=Path | None, default=None)
    parser.add_argument("--gif_episodes", type=int, default=1)
    parser.add_argument(
        "--deterministic",
        type=bool | None,
        default=None,
        help="act with the mean action (true) or sample (false); default: the policy "
        "config's eval.deterministic",
    )
    args = parser.parse_args(argv)
    summary, rows = evaluate_policy(
        args.policy,
        args.episodes,
        args.seed,
        config=args.config,
        gif=args.gif,
        gif_episodes=args.gif_episodes,
        deterministic=args.deterministic,
    )
    emit_report(
        summary, rows, ["episode", "success", "sparse_return", "return", "length", "tasks_done"]
    )
    return 0
