"""How often exploration alone solves the task in each variant's training env: the check
of results/figure4/README.md that the ``ppo_state`` env (FrankaKitchen-v1) and the
``ppo_image`` env (DreamerKitchen-v0) are equally easy for an untrained agent.

    python scripts/analysis/exploration_success.py [--episodes 20] [--variants ppo_state ppo_image]

Acts as a freshly initialised PPO policy does (mean ≈ 0, std 1: N(0, 1) actions,
clipped to the bounds), with the same action draws and the same episode seeds in every
env, and prints each env's success rate and mean episode length.
"""

from __future__ import annotations

import argparse

import numpy as np

from src.bench.options import positive_int
from src.rl.config import parse_config
from src.rl.factories import make_env
from src.utils.errors import exit_status


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=positive_int, default=20)
    parser.add_argument("--variants", nargs="+", default=["ppo_state", "ppo_image"])
    parser.add_argument("--seed", type=int, default=123)
    args = parser.parse_args()
    for variant in args.variants:
        one_env = ["--env.n_envs", "1", "--env.vec_env", "dummy"]
        config, _ = parse_config(["--config", f"configs/rl/{variant}.yaml", *one_env])
        env = make_env(config, 1, args.seed, evaluation=False)
        draws = np.random.default_rng(args.seed)
        successes, lengths, length = [], [], 0
        env.seed(args.seed)
        env.reset()
        while len(successes) < args.episodes:
            action = np.clip(draws.normal(size=(1, *env.action_space.shape)), -1, 1)
            _, _, dones, infos = env.step(action)
            length += 1
            if dones[0]:
                successes.append(float(infos[0]["is_success"]))
                lengths.append(length)
                length = 0
        env.close()
        print(
            f"{variant}: success {np.mean(successes):.2f} ({int(np.sum(successes))}/"
            f"{len(successes)}), mean episode length {np.mean(lengths):.1f}",
            flush=True,
        )


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
