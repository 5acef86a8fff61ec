"""How far a SAC policy with bfloat16 first layers is from the same policy in float32.

    OMP_NUM_THREADS=1 MUJOCO_GL=egl python scripts/bfloat16_drift.py \
        [--config configs/rl/sac_her_dreamer.yaml] [--observations 256]

Builds the config's model twice, with ``policy.first_layer_dtype`` float32 and bfloat16,
gives both the same weights, and feeds both the same observations, collected from the
config's env with random actions, and the same random actions. It prints how far the
bfloat16 Q-values are from float32's (largest difference over their largest magnitude),
how far the critic's and the actor's gradients are (of the summed Q-values and of the
summed mean actions: norm of the difference over the float32 norm) and the largest
difference of the mean actions.
"""

from __future__ import annotations

import argparse
import tempfile

import numpy as np
import torch

from src.rl.config import parse_config
from src.rl.train import build_model, configure_torch, make_env


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/rl/sac_her_dreamer.yaml")
    parser.add_argument("--observations", type=int, default=256)
    args = parser.parse_args()

    configure_torch(1)  # as training does
    policies = {}
    with tempfile.TemporaryDirectory() as output_dir:
        for dtype in ("float32", "bfloat16"):
            argv = ["--config", args.config, "--policy.first_layer_dtype", dtype]
            config, _ = parse_config(
                [*argv, "--sac.buffer_size", "1000", "--output_dir", output_dir]
            )
            if config.algo != "sac":
                parser.error(f"{args.config} is a {config.algo} config; give a SAC one")
            venv = make_env(config, 1, config.seed, evaluation=False)
            policies[dtype] = build_model(config, venv).policy
            if dtype == "float32":
                venv.action_space.seed(config.seed)
                observation, batch = venv.reset(), []
                for _ in range(args.observations):
                    observation, *_ = venv.step(np.array([venv.action_space.sample()]))
                    batch.append(observation)
            venv.close()
    policies["bfloat16"].load_state_dict(policies["float32"].state_dict())
    observations = {key: np.concatenate([obs[key] for obs in batch]) for key in batch[0]}
    actions = torch.rand(args.observations, venv.action_space.shape[0]) * 2 - 1

    results = {}
    for dtype, policy in policies.items():
        features, _ = policy.obs_to_tensor(observations)
        policy.zero_grad()
        q_values = torch.cat(policy.critic(features, actions), dim=1)
        q_values.sum().backward()
        mean_actions = policy.actor(features, deterministic=True)
        mean_actions.sum().backward()
        results[dtype] = {
            "q": q_values.detach(),
            "critic": torch.cat([p.grad.flatten() for p in policy.critic.parameters()]),
            # The log-std head has no gradient from mean actions.
            "actor": torch.cat(
                [p.grad.flatten() for p in policy.actor.parameters() if p.grad is not None]
            ),
            "actions": mean_actions.detach(),
        }
    full, mixed = results["float32"], results["bfloat16"]
    q = (mixed["q"] - full["q"]).abs().max() / full["q"].abs().max()
    print(f"{config.variant}, {args.observations} observations, the same weights:")
    print(f"  Q-values: largest difference {q:.2%} of their largest magnitude")
    for net in ("critic", "actor"):
        drift = (mixed[net] - full[net]).norm() / full[net].norm()
        print(f"  {net} gradient: difference {drift:.2%} of its norm")
    print(
        f"  mean actions: largest difference {(mixed['actions'] - full['actions']).abs().max():.1e}"
    )


if __name__ == "__main__":
    main()
