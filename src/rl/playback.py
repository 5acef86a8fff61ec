"""Episodes of a policy on a VecEnv, scored by the kitchen's own success test, with the
views a caller asks to keep: what evaluation, GIFs and the analysis scripts share."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecEnv


def _render(env: VecEnv) -> np.ndarray:
    """RGB frame (H, W, 3) of the first env: for DreamerKitchen-v0, current | subgoal."""
    return np.asarray(env.env_method("render", indices=[0])[0])


@dataclass
class Episodes:
    """What :func:`play_episodes` saw: one entry per episode, and the recorded frames."""

    successes: list[float] = field(default_factory=list)
    sparse_returns: list[float] = field(default_factory=list)
    # The env's own reward at every step: what the policy was trained on (the pixel
    # reward for DreamerKitchen-v0's default), unnormalised, as the evaluation env's
    # VecNormalize leaves rewards alone.
    rewards: list[list[float]] = field(default_factory=list)
    # The step (from 1) at which each task was first counted done, by the kitchen's own
    # test (``info["tasks_completed"]``); a task not done is absent.
    done_at: list[dict[str, int]] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)

    @property
    def returns(self) -> list[float]:
        return [float(sum(episode)) for episode in self.rewards]

    @property
    def lengths(self) -> list[int]:
        return [len(episode) for episode in self.rewards]

    @property
    def reward_per_step(self) -> float:
        """The env reward over all steps of all episodes: episodes that succeed end
        early, so returns over different lengths do not compare, and this does."""
        return float(np.sum(self.returns) / np.sum(self.lengths))


def play_episodes(
    model: BaseAlgorithm,
    env: VecEnv,
    episodes: int,
    seed: int,
    deterministic: bool = True,
    record: Callable[[int, int], bool] = lambda episode, step: False,
) -> Episodes:
    """``episodes`` episodes of ``model`` on the first env of ``env``, reseeded with
    ``seed`` (so every call starts from the same states). Scored by the kitchen's own
    ``is_success`` and ``sparse_reward`` in ``info``; ``record(episode, step)`` says which
    views to keep (step 0 is the view after reset). ``model`` is anything with SB3's
    ``predict(observation, state, episode_start, deterministic)``: the recurrent state
    and episode starts are passed on, as SB3's own ``evaluate_policy`` does."""
    played = Episodes()
    env.seed(seed)
    observation = env.reset()
    if record(0, 0):
        played.frames.append(_render(env))
    state, episode_start = None, np.ones(env.num_envs, dtype=bool)
    sparse_return, rewards, done_at = 0.0, [], {}
    while len(played.successes) < episodes:
        action, state = model.predict(
            observation, state=state, episode_start=episode_start, deterministic=deterministic
        )
        observation, step_rewards, dones, infos = env.step(action)
        episode_start = dones
        sparse_return += float(infos[0].get("sparse_reward", 0.0))
        rewards.append(float(step_rewards[0]))
        for task in infos[0].get("tasks_completed", ()):
            done_at.setdefault(task, len(rewards))
        if dones[0]:  # the env has reset; its view belongs to the next episode
            played.successes.append(float(infos[0]["is_success"]))
            played.sparse_returns.append(sparse_return)
            played.rewards.append(rewards)
            played.done_at.append(done_at)
            sparse_return, rewards, done_at = 0.0, [], {}
            if len(played.successes) < episodes and record(len(played.successes), 0):
                played.frames.append(_render(env))
        elif record(len(played.successes), len(rewards)):
            played.frames.append(_render(env))
    return played
