"""Time one SAC gradient step of a shipped SAC config under two or more settings.

    OMP_NUM_THREADS=1 MUJOCO_GL=egl python scripts/time_sac_update.py \
        [--config configs/rl/sac_her_dreamer.yaml] \
        [--setting "--torch_threads 1" --setting "--torch_threads 2"]

A setting is config overrides, as on ``rl``'s command line; the default pair compares
1 and 2 torch threads (a SAC trial steps its single env in the training process, so of
the 2 CPUs a sweep gives it the second idles unless torch uses it for the updates).
Another pair, the sac_her_dreamer config as shipped against SB3's plain float32 updates:

    --setting "--policy.first_layer_dtype float32 --policy.optimizer_kwargs {}
    --policy.lean_actor_update false" --setting ""

Each setting builds its own model and fills its replay buffer with ``--fill``
random-policy steps, then times ``--steps`` updates (``model.train``, the config's batch
size) at its ``torch_threads``, the settings alternating ``--repeats`` times so drift in
a shared machine's load hits all alike. It prints the median ms per update of each and
its ratio to the first, measured in the same run.
"""

from __future__ import annotations

import argparse
import shlex
import statistics
import tempfile
import time

import torch

from src.rl.config import parse_config
from src.rl.train import build_model, configure_torch, make_env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/rl/sac_her_dreamer.yaml")
    parser.add_argument(
        "--setting",
        action="append",
        help="config overrides of one setting (repeat it; the first is the baseline)",
    )
    parser.add_argument("--fill", type=int, default=300, help="random steps stored first")
    parser.add_argument("--steps", type=int, default=20, help="updates timed per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    settings = args.setting or ["--torch_threads 1", "--torch_threads 2"]
    if len(settings) < 2:
        parser.error("give at least two --setting, or none for 1 against 2 threads")

    configure_torch(torch.get_num_threads())  # as training does; each setting's count below
    models, configs, venvs = [], [], []
    with tempfile.TemporaryDirectory() as output_dir:
        for setting in settings:
            argv = ["--config", args.config, "--sac.learning_starts", str(args.fill)]
            argv += [*shlex.split(setting), "--output_dir", output_dir]
            try:
                config, _ = parse_config(argv)
            except ValueError as error:
                parser.error(f"setting {setting!r}: {error}")
            if config.algo != "sac":
                parser.error(f"{args.config} is a {config.algo} config; give a SAC one")
            if config.sac.her and args.fill <= config.env.max_episode_steps:
                # HerReplayBuffer samples only from finished episodes.
                parser.error(
                    f"--fill {args.fill}: HER needs a whole episode stored first; give more "
                    f"than env.max_episode_steps ({config.env.max_episode_steps})"
                )
            venv = make_env(config, config.env.n_envs, config.seed, evaluation=False)
            model = build_model(config, venv)
            model.verbose = 0
            model.learn(total_timesteps=args.fill)  # stores the steps, trains nothing yet
            models.append(model)
            configs.append(config)
            venvs.append(venv)
        times: list[list[float]] = [[] for _ in settings]
        for _ in range(args.repeats):
            for index, (model, config) in enumerate(zip(models, configs, strict=True)):
                torch.set_num_threads(config.torch_threads)
                start = time.perf_counter()
                model.train(gradient_steps=args.steps, batch_size=config.sac.batch_size)
                times[index].append((time.perf_counter() - start) / args.steps * 1e3)
        for venv in venvs:
            venv.close()
    medians = [statistics.median(each) for each in times]
    print(f"{config.variant}, {args.repeats} × {args.steps} updates per setting:")
    for setting, median in zip(settings, medians, strict=True):
        ratio = median / medians[0]
        name = setting or "(as in the config)"
        print(f"  {name}: {median:.1f} ms per update, {ratio:.2f} of the first")


if __name__ == "__main__":
    main()
