"""Time one SAC gradient step of a shipped SAC config at 1 and at 2 torch threads.

    OMP_NUM_THREADS=1 MUJOCO_GL=egl python scripts/time_sac_update.py \
        [--config configs/rl/sac_her_dreamer.yaml]

A SAC trial steps its single env in the training process, so of the 2 CPUs a sweep gives
it (``cpus_per_trial``) the second idles unless torch uses it for the updates. This fills
the replay buffer with ``--fill`` random-policy steps, then times ``--steps`` updates
(``model.train``, the config's batch size) per thread count, alternating the counts
``--repeats`` times so drift in a shared machine's load hits both alike. It prints the
median ms per update of each count and their ratio, measured in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import torch

from src.rl.config import parse_config
from src.rl.train import build_model, make_env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/rl/sac_her_dreamer.yaml")
    parser.add_argument("--fill", type=int, default=300, help="random steps stored first")
    parser.add_argument("--steps", type=int, default=20, help="updates timed per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as output_dir:
        config, _ = parse_config(
            [
                "--config",
                args.config,
                "--sac.learning_starts",
                str(args.fill),
                "--output_dir",
                output_dir,
            ]
        )
        if config.algo != "sac":
            parser.error(f"{args.config} is a {config.algo} config; give a SAC one")
        venv = make_env(config, config.env.n_envs, config.seed, evaluation=False)
        model = build_model(config, venv)
        model.verbose = 0
        model.learn(total_timesteps=args.fill)  # stores the steps, trains nothing yet
        times: dict[int, list[float]] = {1: [], 2: []}
        for _ in range(args.repeats):
            for threads in times:
                torch.set_num_threads(threads)
                start = time.perf_counter()
                model.train(gradient_steps=args.steps, batch_size=config.sac.batch_size)
                times[threads].append((time.perf_counter() - start) / args.steps * 1e3)
        venv.close()
    one, two = (statistics.median(times[threads]) for threads in times)
    print(f"{config.variant}: {one:.1f} ms per update at 1 thread, {two:.1f} ms at 2 threads")
    counts = f"{args.repeats} × {args.steps} updates each"
    print(f"2 threads / 1 thread: {two / one:.2f} of the time ({counts})")


if __name__ == "__main__":
    main()
