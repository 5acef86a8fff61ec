"""How a saved policy's Gaussian actions sit against the [−1, 1] action bounds (the
numbers behind checkpoints/README.md's "why the mean action fails"):

    python scripts/analysis/policy_action_stats.py [--policy checkpoints/ppo_dreamer_kettle.zip]
        [--seed 20000] [--steps 60]

Steps the policy's evaluation env with its mean action from a seeded reset and prints,
per joint, the action std, the mean action's magnitude (clipped to the bounds, as the
env receives it), and the fraction of actions sampled at each step that fall outside
the bounds and would be clipped.
"""

from __future__ import annotations

import argparse

import numpy as np

from src.bench.options import positive_int
from src.rl.evaluate import SHIPPED_POLICY, load_policy
from src.utils.errors import exit_status


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default=str(SHIPPED_POLICY))
    parser.add_argument("--seed", type=int, default=20000)
    parser.add_argument("--steps", type=positive_int, default=60)
    args = parser.parse_args()
    model, env, _, _ = load_policy(args.policy, seed=args.seed)
    env.seed(args.seed)
    observation = env.reset()
    stds, means, outside = [], [], []
    for _ in range(args.steps):
        tensor, _ = model.policy.obs_to_tensor(observation)
        distribution = model.policy.get_distribution(tensor).distribution
        mean = np.clip(distribution.mean.detach().numpy()[0], -1, 1)
        stds.append(distribution.stddev.detach().numpy()[0])
        means.append(np.abs(mean))
        outside.append(np.abs(distribution.sample().detach().numpy()[0]) > 1)
        observation, *_ = env.step(mean[None])
    env.close()
    rows = {"std": stds, "|mean action|": means, "sampled outside bounds": outside}
    for name, values in rows.items():
        per_joint = np.mean(values, axis=0)
        print(f"{name:>24}: {np.round(per_joint, 2)}  mean {np.mean(per_joint):.3f}")


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
