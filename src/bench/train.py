"""``python -m src.cli bench train``: training speed of ppo_state and other variants
(default ppo_image and ppo_dreamer; ``--variants`` names others, SAC ones too), each for
the same short budget, one after another in this process.

Each variant is the ``rl`` command on its shipped config, shortened: ``--rollouts``
rollouts of ``--n_steps`` steps per env (so at least two PPO updates), one evaluation of
``--eval_episodes`` episodes at the end (1 episode of ≤ 280 steps after 3 × 512 steps is
≤ 18 %, as the shipped configs' ≤ 20 %), no GIFs. Env steps/s is the run's env steps ÷
its training wall-clock, which counts rollouts, updates, the evaluation and the final
checkpoint, not building the envs or loading the subgoal model. ``ratio_vs_state`` is
each rate ÷ ppo_state's, measured in the same run (higher is better).
``--imagination batched in_env`` trains ppo_dreamer once per imagination layout
(``env.imagination``), and ``--checkpoint A B`` once per subgoal model, so that layouts
or models are compared in the same run; ``--runtime torch onnx`` likewise once per
runtime of the subgoal network (``env.kwargs.sampler_runtime``). ``dreamer_ratio`` is the
first ppo_dreamer row's.

A SAC variant trains for the same number of env steps as a PPO row (``--rollouts`` ×
``--n_steps`` × ppo_state's envs), its updates starting after ``--sac_learning_starts``
steps (default 300: one 280-step episode first, which HER needs before it can sample),
so that nearly every step it counts is a step with an update, as in a long run.
"""

from __future__ import annotations

import contextlib
import io
import json
import sys
import tempfile
from pathlib import Path
from typing import Literal

from jsonargparse import ArgumentParser

from src.diffusion.predictor import (
    INFERENCE_DEFAULTS,
    RUNTIMES,
    resolve_device,
    resolve_runtime,
)
from src.rl.config import parse_config
from src.rl.runs.checkpoints import CHECKPOINT_DIR, LATEST_CHECKPOINT
from src.rl.train import main as rl_main
from src.utils.report import emit_report

CONFIGS = Path(__file__).resolve().parents[2] / "configs" / "rl"
VARIANTS = ("ppo_state", "ppo_image", "ppo_dreamer")
PAPER_BATCH_SIZE = 64
COLUMNS = ("variant", "checkpoint", "runtime", "n_envs", "vec_env", "imagination", "env_steps")
COLUMNS += ("train_s",)
COLUMNS += ("env_steps_per_s",)
COLUMNS += ("ratio_vs_state",)


def _dreams(config) -> bool:
    return (
        config.env.id == "DreamerKitchen-v0"
        and config.env.kwargs.get("goal_source", "diffusion") == "diffusion"
    )


def variant_args(
    variant: str,
    args,
    output_dir: Path,
    imagination: str | None = None,
    checkpoint: str | None = None,
    runtime: str | None = None,
) -> list[str]:
    """The ``rl`` argv of one benchmarked variant (``imagination``: ppo_dreamer's
    ``env.imagination``, ``checkpoint`` its subgoal model, ``runtime`` what runs that
    model; default the config's)."""
    config_args = ["--config", str(CONFIGS / f"{variant}.yaml")]
    if checkpoint is not None and variant == "ppo_dreamer":
        config_args += ["--env.kwargs.checkpoint", checkpoint]
    if runtime is not None and variant == "ppo_dreamer":
        config_args += ["--env.kwargs.sampler_runtime", runtime]
    if imagination is not None:
        config_args += ["--env.imagination", imagination]
    if args.n_envs is not None:
        config_args += ["--env.n_envs", str(args.n_envs)]
    if args.vec_env is not None:
        config_args += ["--env.vec_env", args.vec_env]
    config, _ = parse_config(config_args)
    rollout = args.n_steps * config.env.n_envs
    steps = args.rollouts * rollout
    if config.algo == "sac":
        # As many env steps as a PPO row of ppo_state's envs (2 in its shipped config).
        state, _ = parse_config(["--config", str(CONFIGS / "ppo_state.yaml")])
        steps = args.rollouts * args.n_steps * (args.n_envs or state.env.n_envs)
        config_args += ["--sac.learning_starts", str(args.sac_learning_starts)]
    argv = [
        *config_args,
        "--seed", str(args.seed),
        "--total_timesteps", str(steps),
        "--ppo.n_steps", str(args.n_steps),
        "--ppo.batch_size", str(min(PAPER_BATCH_SIZE, rollout)),
        "--eval.freq", str(steps),
        "--eval.episodes", str(args.eval_episodes),
        "--eval.gif_freq", "0",
        "--checkpoint_freq", str(steps),
        "--progress_bar", "false",
        "--output_dir", str(output_dir),
    ]  # fmt: skip
    if args.max_episode_steps is not None:
        argv += ["--env.max_episode_steps", str(args.max_episode_steps)]
    return argv


def _runtime(config) -> str:
    """The runtime the config's env ran its subgoal network with, "auto" resolved as
    the predictor resolves it (ONNX Runtime for float32 on the CPU)."""
    from src.rl.records.fingerprint import imagination_precision

    runtime = config.env.kwargs.get("sampler_runtime", INFERENCE_DEFAULTS["runtime"])
    device = resolve_device(config.env.kwargs.get("device", "cpu"))
    return resolve_runtime(runtime, device, imagination_precision(config))


def _refused_options(args) -> str | None:
    """What is wrong with the benchmark's own options, before any run is built (rl's
    checks would name its keys, total_timesteps for --n_steps 0), or None."""
    lower_bounds = {
        "--rollouts": (args.rollouts, 2, "a benchmark of one update measures no update"),
        "--n_steps": (args.n_steps, 1, "the rollout length per env"),
        "--eval_episodes": (args.eval_episodes, 1, "each row ends with one evaluation"),
        "--sac_learning_starts": (args.sac_learning_starts, 0, "steps before SAC's updates"),
        "--n_envs": (args.n_envs, 1, "envs per variant"),
    }
    for option, (value, bound, what) in lower_bounds.items():
        if value is not None and value < bound:
            return f"{option} {value}: at least {bound} ({what})"
    dreamer_only = {
        "--checkpoint": args.checkpoint,
        "--imagination": args.imagination,
        "--runtime": args.runtime,
    }
    given = [option for option, value in dreamer_only.items() if value]
    if given and "ppo_dreamer" not in args.variants:
        return (
            f"{', '.join(given)} shape ppo_dreamer's rows only, and --variants has no "
            "ppo_dreamer: add it to --variants, or leave them out"
        )
    missing = [path for path in args.checkpoint or [] if not Path(path).is_file()]
    if missing:
        return f"--checkpoint {missing[0]}: no such file; name a subgoal model's .ckpt or export"
    return None


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m src.cli bench train", description=__doc__)
    parser.add_argument("--n_steps", type=int, default=512, help="PPO rollout length per env")
    parser.add_argument("--rollouts", type=int, default=3, help="at least 2: two updates")
    parser.add_argument("--eval_episodes", type=int, default=1)
    parser.add_argument(
        "--max_episode_steps", type=int | None, default=None, help="default: the configs' 280"
    )
    parser.add_argument(
        "--checkpoint",
        nargs="+",
        type=str,
        default=None,
        help="ppo_dreamer's subgoal models, one ppo_dreamer row each (default: the config's)",
    )
    parser.add_argument(
        "--variants",
        nargs="+",
        type=str,
        default=list(VARIANTS[1:]),
        help="the variants after ppo_state (configs/rl/<name>.yaml), one row each; "
        "ppo_dreamer's rows follow --checkpoint, --imagination and --runtime",
    )
    parser.add_argument(
        "--sac_learning_starts",
        type=int,
        default=300,
        help="a SAC row's steps before its first update",
    )
    parser.add_argument(
        "--n_envs", type=int | None, default=None, help="envs per variant (default: configs')"
    )
    parser.add_argument(
        "--vec_env",
        type=Literal["dummy", "subproc"] | None,
        default=None,
        help="dummy (one process) or subproc (env workers); default: the configs'",
    )
    parser.add_argument(
        "--imagination",
        nargs="+",
        choices=["batched", "in_env"],
        default=None,
        help="ppo_dreamer's env.imagination, one ppo_dreamer row each (default: the config's)",
    )
    parser.add_argument(
        "--runtime",
        nargs="+",
        choices=list(RUNTIMES),
        default=None,
        help="what runs ppo_dreamer's subgoal network, one ppo_dreamer row each "
        "(default: the env's, auto)",
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    refused = _refused_options(args)
    if refused:
        print(f"error: {refused}", file=sys.stderr)
        return 2

    unknown = [v for v in args.variants if not (CONFIGS / f"{v}.yaml").is_file()]
    if unknown or "ppo_state" in args.variants:
        what = (
            f"no configs/rl/{unknown[0]}.yaml" if unknown else "ppo_state is always the first row"
        )
        print(f"error: --variants: {what}; name variants of configs/rl/", file=sys.stderr)
        return 2

    rows = []
    with tempfile.TemporaryDirectory(prefix="bench_train_") as scratch:
        runs = [("ppo_state", None, None, None)]
        for variant in args.variants:
            if variant != "ppo_dreamer":
                runs.append((variant, None, None, None))
                continue
            runs += [
                ("ppo_dreamer", mode, checkpoint, runtime)
                for checkpoint in args.checkpoint or [None]
                for mode in args.imagination or [None]
                for runtime in args.runtime or [None]
            ]
        for number, (variant, imagination, checkpoint, runtime) in enumerate(runs):
            run_dir = Path(scratch) / f"{number}_{variant}"
            rl_argv = variant_args(variant, args, run_dir, imagination, checkpoint, runtime)
            # SB3's per-rollout tables would bury the benchmark's own table.
            with contextlib.redirect_stdout(io.StringIO()):
                code = rl_main(rl_argv)
            if code != 0:
                print(f"error: rl for {variant} exited with status {code}", file=sys.stderr)
                return code
            latest = json.loads((run_dir / CHECKPOINT_DIR / LATEST_CHECKPOINT).read_text())
            config, _ = parse_config(rl_argv)
            rows.append(
                {
                    "variant": variant,
                    "n_envs": config.env.n_envs,
                    "vec_env": config.env.vec_env,
                    "imagination": config.env.imagination if _dreams(config) else "",
                    "checkpoint": checkpoint or "",
                    "runtime": _runtime(config) if _dreams(config) else "",
                    "env_steps": latest["step"],
                    "train_s": round(latest["elapsed_s"], 2),
                    "env_steps_per_s": round(latest["step"] / latest["elapsed_s"], 2),
                }
            )
    state = rows[0]["env_steps_per_s"]
    for row in rows:
        row["ratio_vs_state"] = round(row["env_steps_per_s"] / state, 3)
    # The first ppo_dreamer row: the config's layout and model, or the first given.
    dreamer = next((row for row in rows if row["variant"] == "ppo_dreamer"), {})
    summary = {
        "rows": rows,
        "dreamer_steps_per_s": dreamer.get("env_steps_per_s"),
        "dreamer_ratio": dreamer.get("ratio_vs_state"),
        "n_steps": args.n_steps,
        "rollouts": args.rollouts,
        "eval_episodes": args.eval_episodes,
        "n_envs": [row["n_envs"] for row in rows],
        "vec_env": [row["vec_env"] for row in rows],
        "imagination": [row["imagination"] for row in rows],
    }
    emit_report(
        summary,
        rows,
        COLUMNS,
    )
    return 0
