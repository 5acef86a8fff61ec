"""Does a dream reward pay for the task? The reward of a variant's env (by default
``ppo_dreamer``'s: the pixel distance to the imagined subgoal; ``--reward_type`` another
of DreamerKitchen-v0's, e.g. ``shaped``) earned by the scripted expert, which solves the
task, against behaviours that do not:

    python scripts/analysis/reward_alignment.py [--config configs/rl/ppo_dreamer.yaml]
        [--reward_type shaped] [--episodes 10] [--seed 20000] [--policies RUN_OR_ZIP ...]
        [--deterministic false] [--out results/reward_alignment/NAME.json]

Every behaviour plays the same seeded episodes of the config's evaluation env (the env
``evaluate`` scores a policy in, so a policy's row here is its ``evaluate`` figures):

- ``expert``: the scripted expert (``src/kitchen/expert.py``) on the config's tasks;
- ``still``: the zero action (each joint servo holds where it is);
- ``random``: N(0, 1) actions clipped to the bounds, what a freshly initialised PPO
  policy does (mean ≈ 0, std 1);
- each ``--policies`` entry: a saved policy (a run directory or a model .zip), scored by
  the config's reward whatever reward it trained on (``ppo_dreamer_input``'s sparse, say):
  the reward changes nothing a policy sees, so it acts as in its own env.

Every behaviour plays the same seeded episodes whatever the reward: a rerun with another
``--reward_type`` scores the same trajectories.

Prints one row per behaviour: success rate, the env reward summed per episode
(``return``), that reward per step over all steps (episodes that succeed end early, so
returns over different lengths do not compare) with its lowest and highest episode, the
reward per step over every episode's first steps as many as the expert's shortest
episode (``per_step_first``: the same stretch of each episode, from the same initial
states), and the mean episode length; the return discounted by the config's γ
(``discounted_return``: what the agent maximises), and the reward's dense part, the
reward minus the sparse task term (``sparse_reward_scale`` × the kitchen's sparse
reward): summed per episode, discounted (``dense_discounted``: for ``shaped`` it
telescopes to λ(γ^T Φ(s_T) − Φ(s_0))) and its size per step (``dense_abs_per_step``, the
mean |dense term| over all steps); then one JSON line, also written atomically to
``--out``. If the expert's reward per step is not above what the failing policies
reach, the reward does not point at the task.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from stable_baselines3.common.vec_env import VecEnvWrapper

from src.kitchen.expert import KitchenExpert
from src.rl.config import parse_config
from src.rl.evaluate import load_policy, policy_files
from src.rl.factories import make_env, reward_type_of
from src.rl.playback import Episodes, play_episodes
from src.utils.errors import exit_status
from src.utils.io import check_output_file
from src.utils.report import emit_report


class _Scripted:
    """A behaviour that is not a trained policy, behind SB3's ``predict`` signature so
    that ``play_episodes`` plays it like one."""

    def __init__(self, env, kind: str, seed: int, tasks: list[str]):
        self.kind, self.seed, self.episode = kind, seed, -1
        self.shape = env.action_space.shape
        self.draws = np.random.default_rng(seed)
        self.expert = None
        if kind == "expert":
            # The expert reads the kitchen's sim to plan and acts through the env's step:
            # DreamerKitchen-v0's inner kitchen, or FrankaKitchen-v1 itself.
            unwrapped = env.unwrapped.envs[0].unwrapped
            kitchen = getattr(unwrapped, "kitchen", unwrapped)
            self.expert = KitchenExpert(kitchen, tasks)

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        if self.expert is not None:
            if episode_start[0]:
                self.episode += 1
                self.expert.reset(rng=np.random.default_rng(self.seed + self.episode))
            return self.expert.act()[None], state
        if self.kind == "still":
            return np.zeros((1, *self.shape), np.float32), state
        return np.clip(self.draws.normal(size=(1, *self.shape)), -1, 1), state


class _SparseSteps(VecEnvWrapper):
    """Keeps the first env's sparse task reward of every step, which ``Episodes`` holds
    only summed per episode: the dense part of a step's reward is the rest."""

    def __init__(self, venv):
        super().__init__(venv)
        self.sparse: list[float] = []

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        self.sparse.append(float(infos[0].get("sparse_reward", 0.0)))
        return observations, rewards, dones, infos


_UNSET = object()


def _env_differences(policy_env, config_env) -> list[str]:
    """What of the env a policy trained in differs from the config's, one phrase a
    difference (``env.kwargs.checkpoint: 'a' for the policy, unset in the config``): a
    key left out on one side is the env's default there, which may not be the default the
    policy trained with (the default subgoal model changed on 2026-12-24)."""
    if policy_env.id != config_env.id:
        return [f"env.id: {policy_env.id} for the policy, {config_env.id} in the config"]
    ours, theirs = policy_env.kwargs, config_env.kwargs
    differences = []
    for key in sorted(set(ours) | set(theirs)):
        if ours.get(key, _UNSET) != theirs.get(key, _UNSET):
            mine = repr(ours[key]) if key in ours else "unset"
            other = repr(theirs[key]) if key in theirs else "unset"
            differences.append(f"env.kwargs.{key}: {mine} for the policy, {other} in the config")
    return differences


def _play(model, env, episodes: int, seed: int, deterministic: bool = False):
    """The episodes played, and per episode the sparse task reward of each step."""
    recorder = _SparseSteps(env)
    played = play_episodes(model, recorder, episodes, seed, deterministic)
    recorder.close()
    ends = np.cumsum(played.lengths)[:-1]
    return played, np.split(np.asarray(recorder.sparse), ends)


def _row(name: str, played: Episodes, sparse: list[np.ndarray], scales: dict) -> dict:
    per_step = np.asarray(played.returns) / np.asarray(played.lengths)
    dense = [
        np.asarray(rewards) - scales["sparse"] * steps
        for rewards, steps in zip(played.rewards, sparse, strict=True)
    ]
    discounts = [scales["gamma"] ** np.arange(len(rewards)) for rewards in played.rewards]
    first = scales["first"]
    return {
        "behaviour": name,
        "episodes": len(played.successes),
        "success": float(np.mean(played.successes)),
        "return": float(np.mean(played.returns)),
        "reward_per_step": played.reward_per_step,
        # The spread over episodes, to see whether two behaviours' figures overlap.
        "per_step_min": float(per_step.min()),
        "per_step_max": float(per_step.max()),
        # Over the same stretch of every episode (from the same initial states): the
        # steps the expert needs at least (all of an episode that ended sooner).
        "per_step_first": float(np.mean([np.mean(episode[:first]) for episode in played.rewards])),
        "length": float(np.mean(played.lengths)),
        "sparse_return": float(np.mean(played.sparse_returns)),
        "discounted_return": float(
            np.mean([np.dot(d, r) for d, r in zip(discounts, played.rewards, strict=True)])
        ),
        "dense_return": float(np.mean([episode.sum() for episode in dense])),
        "dense_discounted": float(
            np.mean([np.dot(d, e) for d, e in zip(discounts, dense, strict=True)])
        ),
        "dense_abs_per_step": float(np.mean(np.abs(np.concatenate(dense)))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/rl/ppo_dreamer.yaml")
    parser.add_argument(
        "--reward_type",
        help="score every behaviour by this DreamerKitchen-v0 reward (default: the config's)",
    )
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=20000)
    parser.add_argument("--policies", nargs="*", default=[])
    parser.add_argument(
        "--deterministic",
        choices=["true", "false"],
        default="false",
        help="the policies act with their mean action (true) or sample (false)",
    )
    parser.add_argument("--out", type=Path, help="also write the JSON line here, atomically")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be ≥ 1, got {args.episodes}")
    overrides = ["--env.kwargs.reward_type", args.reward_type] if args.reward_type else []
    if args.out is not None:  # before minutes of episodes, not after
        check_output_file(args.out, "--out")
    config, _ = parse_config(["--config", args.config, *overrides])
    reward_type = config.env.kwargs.get("reward_type")
    for policy in args.policies:  # before minutes of baselines, not after
        _, policy_config, _ = policy_files(Path(policy), option="--policies")
        trained, _ = parse_config(["--config", str(policy_config)])
        # Scored by the config's reward (load_policy's reward_type), so that is no difference.
        if reward_type is not None:
            trained.env.kwargs = {**trained.env.kwargs, "reward_type": reward_type}
        differences = _env_differences(trained.env, config.env)
        if differences:
            raise ValueError(
                f"{policy} was trained in another env than {args.config} "
                f"({'; '.join(differences)}), so the baselines would play other dreams "
                "or rewards than it; pass the config it was trained with as --config: "
                "its variant's, its run's config.yaml, or an exported policy's own .yaml "
                "(checkpoints/ppo_dreamer_kettle.yaml for the shipped agent)"
            )
    played, sparse = {}, {}
    for kind in ("expert", "still", "random"):
        env = make_env(config, 1, args.seed, evaluation=True)
        actor = _Scripted(env, kind, args.seed, config.env.tasks)
        played[kind], sparse[kind] = _play(actor, env, args.episodes, args.seed)
        print(f"{kind}: done", flush=True)
    for policy in args.policies:
        # Scored by the config's reward, whatever reward the policy trained on.
        model, env, _, _ = load_policy(Path(policy), args.seed, reward_type=reward_type)
        deterministic = args.deterministic == "true"
        played[policy], sparse[policy] = _play(model, env, args.episodes, args.seed, deterministic)
        print(f"{policy}: done", flush=True)
    first = min(played["expert"].lengths)
    scales = {
        "first": first,
        "gamma": config.algo_config.gamma,
        # The pixel reward alone holds no sparse term.
        "sparse": 0.0
        if reward_type_of(config) == "pixel"
        else config.env.kwargs.get("sparse_reward_scale", 1.0),
    }
    rows = [_row(name, played[name], sparse[name], scales) for name in played]
    summary = {
        "config": args.config,
        "reward_type": reward_type_of(config),
        "env_kwargs": config.env.kwargs,
        "gamma": scales["gamma"],
        "seed": args.seed,
        "first_steps": first,
        "rows": rows,
    }
    columns = [
        "behaviour",
        "episodes",
        "success",
        "return",
        "reward_per_step",
        "per_step_min",
        "per_step_max",
        "per_step_first",
        "length",
        "discounted_return",
        "dense_discounted",
        "dense_abs_per_step",
    ]
    emit_report(summary, rows, columns, out=args.out)


if __name__ == "__main__":
    # A ValueError raised on purpose is one `error:` line (status 2), as in `src.cli`.
    raise SystemExit(exit_status(main))
