"""Does the dream's shaping point at the task, one step at a time? From the states the
scripted expert passes through, each step is branched: the expert's own action, the
zero action (the arm holds) and ``--random`` clipped N(0, 1) actions (what a new PPO
policy does) are each taken from the same state, dreams and noise included, and scored
by the shaping term the agent would be paid, λ(γΦ(s′) − Φ(s)) with Φ = −d(I, Î):

    python scripts/analysis/shaping_action_ranking.py [--config configs/rl/ppo_dreamer_shaped.yaml]
        [--episodes 10] [--seed 20000] [--random 8] [--out results/reward_alignment/NAME.json]

``reward_alignment.py`` asks whether a reward ranks whole episodes (expert above
failures); this asks what PPO's advantages see, whether the shaping of a step prefers
the action that makes progress. Potential-based shaping cannot change which policy is
optimal, so if it speeds learning at all it is through these per-step preferences.

The branches are reported apart for the two kinds of step:
- within a goal interval, where the dream stays and the shaping of an action is
  λ(−γ d(I′, Î) + d(I, Î)): it prefers the action whose next frame is nearest the dream,
  as the pixel reward does;
- the refresh step, where a new dream Î′ is made from the action's next frame, and the
  step is charged the change of dream: λ(−γ d(I′, Î′) + d(I, Î)).

Per kind of step: how often the expert's action is paid more than a random one (ties
count half) and more than the zero action, and the mean shaping of each. 0.5 means the
shaping cannot tell the expert's action from a random one. Each branch restores the
env's whole state (``src/envs/env_state.py``); the expert's branch must pay exactly what
the real step then pays, which the script checks at every step. Prints a table, then one
JSON line, also written atomically to ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv

from src.envs.env_state import get_env_state, set_env_state
from src.envs.wrappers import make_dreamer_vec_env
from src.kitchen.expert import KitchenExpert
from src.rl.config import parse_config
from src.rl.factories import reward_type_of
from src.utils.errors import exit_status
from src.utils.io import check_output_file
from src.utils.report import emit_report

KINDS = ("within an interval", "refresh")


def _make_env(config):
    """One env of ``config`` that dreams inside itself, so that a branch's dream is part of
    the state it restores (the batched evaluation env dreams outside the env)."""
    kwargs = {
        "tasks_to_complete": config.env.tasks,
        **config.env.kwargs,
        "shaping_gamma": config.algo_config.gamma,
    }
    venv = make_dreamer_vec_env(
        1,
        kwargs,
        vec_env_cls=DummyVecEnv,
        max_episode_steps=config.env.max_episode_steps,
        imagination="in_env",
        torch_threads=config.torch_threads,
    )
    return venv, venv.envs[0]


def _shaping(env, state, action, sparse_scale: float) -> tuple[float, float]:
    """The reward and its shaping term of ``action`` taken from ``state``."""
    set_env_state(env, state)
    _, reward, _, _, info = env.step(action)
    return float(reward), float(reward) - sparse_scale * info["sparse_reward"]


def branch_episode(env, config, seed: int, n_random: int) -> list[dict]:
    """One row per step of the expert's episode from ``env.reset(seed=seed)``: the kind
    of step and the shaping of the expert's, the zero and each random action."""
    dreamer = env.unwrapped
    sparse_scale = float(dreamer.sparse_reward_scale)
    env.reset(seed=seed)
    expert = KitchenExpert(dreamer.kitchen, config.env.tasks)
    expert.reset(rng=np.random.default_rng(seed))
    draws = np.random.default_rng(seed)
    zero = np.zeros(env.action_space.shape, np.float32)
    low, high = env.action_space.low, env.action_space.high
    rows, done = [], False
    while not done:
        action = expert.act()
        state = get_env_state(env)
        # The step that reaches the end of the interval is the one a new dream follows.
        refresh = dreamer.goal_due(steps_ahead=1)
        expert_reward, expert_shaping = _shaping(env, state, action, sparse_scale)
        _, still = _shaping(env, state, zero, sparse_scale)
        randoms = [
            _shaping(env, state, np.clip(draws.normal(size=low.shape), low, high), sparse_scale)[1]
            for _ in range(n_random)
        ]
        set_env_state(env, state)
        _, reward, terminated, truncated, _ = env.step(action)
        if float(reward) != expert_reward:
            raise RuntimeError(
                f"step {len(rows)} of the episode of seed {seed}: the expert's branch paid "
                f"{expert_reward}, the real step {reward}; restoring the env's state missed "
                "something (src/envs/env_state.py)"
            )
        rows.append(
            {
                "kind": KINDS[refresh],
                "expert": expert_shaping,
                "still": still,
                "random": randoms,
                "terminated": bool(terminated),
            }
        )
        done = terminated or truncated
    return rows


def _preferred(expert: float, other: np.ndarray) -> float:
    """How often ``expert`` is above ``other`` (ties half)."""
    return float(np.mean((expert > other) + 0.5 * (expert == other)))


def summarise(steps: list[dict]) -> list[dict]:
    """One row per kind of step (the step that ends an episode by success is left out:
    its branches differ by the task reward's end of episode, Φ = 0, not by the dream)."""
    rows = []
    for kind in KINDS:
        chosen = [step for step in steps if step["kind"] == kind and not step["terminated"]]
        if not chosen:
            continue
        expert = np.array([step["expert"] for step in chosen])
        still = np.array([step["still"] for step in chosen])
        randoms = np.array([step["random"] for step in chosen])
        rows.append(
            {
                "steps": kind,
                "n": len(chosen),
                "expert_above_random": float(
                    np.mean([_preferred(e, r) for e, r in zip(expert, randoms, strict=True)])
                ),
                "expert_above_still": float(np.mean((expert > still) + 0.5 * (expert == still))),
                "expert_shaping": float(expert.mean()),
                "still_shaping": float(still.mean()),
                "random_shaping": float(randoms.mean()),
                "random_shaping_std": float(randoms.std()),
            }
        )
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/rl/ppo_dreamer_shaped.yaml")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=20000)
    parser.add_argument("--random", type=int, default=8, help="random actions per step")
    parser.add_argument("--out", type=Path, help="also write the JSON line here, atomically")
    args = parser.parse_args()
    if args.episodes < 1 or args.random < 1:
        parser.error(f"--episodes and --random must be ≥ 1, got {args.episodes}, {args.random}")
    if args.out is not None:  # before minutes of episodes, not after
        check_output_file(args.out, "--out")
    config, _ = parse_config(["--config", args.config])
    if config.env.id != "DreamerKitchen-v0" or reward_type_of(config) != "shaped":
        raise ValueError(
            f"{args.config} is not a DreamerKitchen-v0 config with reward_type "
            "shaped; pass one, e.g. configs/rl/ppo_dreamer_shaped.yaml"
        )
    venv, env = _make_env(config)
    steps = []
    try:
        for episode in range(args.episodes):
            steps += branch_episode(env, config, args.seed + episode, args.random)
            print(f"episode {episode}: {len(steps)} steps so far", flush=True)
    finally:
        venv.close()
    rows = summarise(steps)
    summary = {
        "config": args.config,
        "env_kwargs": config.env.kwargs,
        "gamma": config.algo_config.gamma,
        "seed": args.seed,
        "episodes": args.episodes,
        "random_per_step": args.random,
        "rows": rows,
    }
    columns = list(rows[0])
    emit_report(summary, rows, columns, out=args.out)


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
