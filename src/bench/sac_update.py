"""``python -m src.cli bench sac_update``: one SAC gradient step of a SAC config under two
or more settings, timed on this machine.

    python -m src.cli bench sac_update [--config configs/rl/sac_her_dreamer.yaml] \\
        [--setting "--torch_threads 1" --setting "--torch_threads 2"]

A setting is config overrides, as on ``rl``'s command line (``""``: the config as it
is); the default pair compares 1 and 2 torch threads (a SAC trial steps its single env
in the training process, so of the 2 CPUs a sweep gives it the second idles unless
torch uses it for the updates). The lean actor update against SB3's own:

    --setting "--policy.lean_actor_update false" --setting ""

Each setting builds its own model and fills its replay buffer with ``--fill``
random-policy steps, then times ``--steps`` updates (``model.train``, the config's batch
size) at its ``torch_threads``, the settings alternating ``--repeats`` times so drift in
a shared machine's load hits all alike. The rows give the median ms per update of each
and its ratio to the first, measured in the same run.
"""

from __future__ import annotations

import shlex
import statistics
import tempfile
import time
from pathlib import Path

import torch
from jsonargparse import ArgumentParser

from src.rl.config import parse_config
from src.rl.factories import build_model, configure_torch, make_env, silent_logger
from src.utils.report import emit_report

DEFAULT_SETTINGS = ["--torch_threads 1", "--torch_threads 2"]


def main(argv: list[str] | None = None) -> int:
    parser = ArgumentParser(prog="python -m src.cli bench sac_update", description=__doc__)
    parser.add_argument("--config", type=str, default="configs/rl/sac_her_dreamer.yaml")
    parser.add_argument(
        "--setting",
        type=str,
        action="append",
        default=None,
        help="config overrides of one setting (repeat it; the first is the baseline)",
    )
    parser.add_argument("--fill", type=int, default=300, help="random steps stored first")
    parser.add_argument("--steps", type=int, default=20, help="updates timed per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    settings = args.setting or DEFAULT_SETTINGS
    if len(settings) < 2:
        raise ValueError("give at least two --setting, or none for 1 against 2 threads")
    if not Path(args.config).is_file():  # else each setting's parse would be blamed
        raise FileNotFoundError(f"--config {args.config}: no such file; name a SAC rl config")
    if min(args.fill, args.steps, args.repeats) < 1:
        raise ValueError("--fill, --steps and --repeats must be ≥ 1")

    configure_torch(torch.get_num_threads())  # as training does; each setting's count below
    models, configs, venvs = [], [], []
    with tempfile.TemporaryDirectory() as output_dir:
        try:
            for setting in settings:
                overrides = ["--config", args.config, "--sac.learning_starts", str(args.fill)]
                tokens = shlex.split(setting)
                if any(token.split("=")[0] == "--algo" for token in tokens):
                    raise ValueError(
                        f"--setting {setting!r}: this benchmark times SAC updates, so a "
                        "setting cannot change --algo"
                    )
                overrides += [*tokens, "--output_dir", output_dir]
                try:
                    config, _ = parse_config(overrides)
                except ValueError as error:
                    raise ValueError(f"--setting {setting!r}: {error}") from error
                if config.algo != "sac":
                    raise ValueError(f"{args.config} is a {config.algo} config; give a SAC one")
                if config.sac.her and args.fill <= config.env.max_episode_steps:
                    # HerReplayBuffer samples only from finished episodes.
                    raise ValueError(
                        f"--fill {args.fill}: HER needs a whole episode stored first; give "
                        f"more than env.max_episode_steps ({config.env.max_episode_steps})"
                    )
                venv = make_env(config, config.env.n_envs, config.seed, evaluation=False)
                venvs.append(venv)
                model = build_model(config, venv)
                model.verbose = 0
                model.set_logger(silent_logger())  # no SB3-<time> folder in the temp dir
                model.learn(total_timesteps=args.fill)  # stores the steps, trains nothing yet
                models.append(model)
                configs.append(config)
            times: list[list[float]] = [[] for _ in settings]
            for _ in range(args.repeats):
                for index, (model, config) in enumerate(zip(models, configs, strict=True)):
                    torch.set_num_threads(config.torch_threads)
                    start = time.perf_counter()
                    model.train(gradient_steps=args.steps, batch_size=config.sac.batch_size)
                    times[index].append((time.perf_counter() - start) / args.steps * 1e3)
        finally:
            for venv in venvs:
                venv.close()
    medians = [statistics.median(each) for each in times]
    rows = [
        {
            "setting": setting or "(as in the config)",
            "ms_per_update": round(median, 2),
            "of_the_first": round(median / medians[0], 3),
        }
        for setting, median in zip(settings, medians, strict=True)
    ]
    summary = {
        "variant": configs[0].variant,
        "config": args.config,
        "fill": args.fill,
        "steps": args.steps,
        "repeats": args.repeats,
        "rows": rows,
    }
    emit_report(summary, rows, ["setting", "ms_per_update", "of_the_first"])
    return 0
