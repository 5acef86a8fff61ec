"""A run's envs and agent, built from its config: what :mod:`src.rl.train` starts a run
with, and what evaluating (:mod:`src.rl.evaluate`), benchmarks and analyses rebuild.

- :func:`make_env`: the vectorised training or evaluation env (VecNormalize on the state,
  the flat observation of flat variants);
- :func:`build_model`: the SB3 algorithm of ``config.algo`` with its policy (bfloat16
  first layers, SAC's lean actor update and HER where configured);
- :func:`configure_torch`, :func:`silent_logger`, and what a config implies but does not
  spell out (:func:`reward_type_of`, :func:`goal_interval_of`,
  :func:`first_layer_dtype_of`).

A model resumed from a checkpoint is built here too, then put in the checkpoint's state
by :mod:`src.rl.runs.resume`.
"""

from __future__ import annotations

import dataclasses
import inspect
from pathlib import Path

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO, SAC, HerReplayBuffer
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.vec_env import (
    DummyVecEnv,
    SubprocVecEnv,
    VecEnv,
    VecNormalize,
)

from src.envs.dreamer_kitchen import DEFAULT_GOAL_INTERVAL, DreamerKitchenEnv
from src.envs.env_state import ResumableEnv
from src.envs.wrappers import (
    VecFlattenGoalObservation,
    make_dreamer_vec_env,
    make_kitchen_state_env,
)
from src.kitchen.env import FRANKA_KITCHEN_ID
from src.rl.config import ExperimentConfig
from src.rl.policies import FlattenDictExtractor, first_layers_in_bfloat16, lean_actor_update
from src.rl.runs.checkpoints import load_normalization
from src.utils.precision import bfloat16_is_native

ALGORITHMS: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}
ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}
# Evaluation episodes start from states the training envs never reset to.
EVAL_SEED_OFFSET = 10_000


def silent_logger() -> Logger:
    """An SB3 logger that writes nothing. A model's ``learn()`` without a logger set
    builds SB3's default one, which leaves an empty ``SB3-<time>`` folder in the temp
    directory even when it writes nothing."""
    return Logger(folder=None, output_formats=[])


def make_env(
    config: ExperimentConfig,
    n_envs: int,
    seed: int,
    evaluation: bool,
    normalization_path: Path | None = None,
) -> VecEnv:
    """The vectorised env of ``config``: n envs, VecNormalize when configured, then the
    flat observation for flat variants.

    VecNormalize sits below the flattening, on the Dict observation, and normalises the
    state only: frames enter the flat vector in [−1, 1], as the Dict variants see them in
    [0, 1]. Normalising each of 4,096 pixels as its own feature would turn one grey level
    of change in a near-constant pixel into ±10. ``normalization_path`` restores saved
    statistics (:func:`load_normalization`). The evaluation env renders frames (for its
    image and GIFs), is never a subprocess env, and leaves its statistics to the
    training env's. Training envs are wrapped last in :class:`ResumableEnv`, through which
    a checkpoint reads their exact state (:mod:`src.rl.runs.resume_state`)."""
    env = config.env
    vec_env_cls = SubprocVecEnv if env.vec_env == "subproc" and not evaluation else DummyVecEnv
    wrapper_class = None if evaluation else ResumableEnv
    flat_keys = None
    if env.id == FRANKA_KITCHEN_ID:
        venv = make_vec_env(
            make_kitchen_state_env,
            n_envs=n_envs,
            seed=seed,
            env_kwargs={
                "tasks": env.tasks,
                "max_episode_steps": env.max_episode_steps,
                **env.kwargs,
            },
            vec_env_cls=vec_env_cls,
            wrapper_class=wrapper_class,
        )
    else:
        kwargs = {"tasks_to_complete": env.tasks, **env.kwargs}
        if reward_type_of(config) == "shaped":
            # The shaping's γ is the agent's own discount, not a second constant.
            kwargs["shaping_gamma"] = config.algo_config.gamma
        if evaluation:
            kwargs["render_mode"] = "rgb_array"
        venv = make_dreamer_vec_env(
            n_envs,
            kwargs,
            seed=seed,
            vec_env_cls=vec_env_cls,
            max_episode_steps=env.max_episode_steps,
            imagination="batched" if evaluation else env.imagination,
            torch_threads=config.torch_threads,
            wrapper_class=wrapper_class,
        )
        if env.observation == "flat":
            flat_keys = config.flat_observation_keys
    if env.normalize:
        venv = _normalize(venv, config, evaluation, flat_keys)
        if normalization_path is not None:
            load_normalization(venv, normalization_path)
    if flat_keys is not None:
        venv = VecFlattenGoalObservation(venv, flat_keys)
    return venv


def _normalize(
    venv: VecEnv, config: ExperimentConfig, evaluation: bool, flat_keys: list[str] | None
) -> VecNormalize:
    norm_obs_keys = None
    if isinstance(venv.observation_space, spaces.Dict):
        # Frames stay uint8 (SB3 scales them for Dict policies, the flattening for flat
        # ones); only the state is normalised, and only where the policy sees it.
        norm_obs_keys = [
            key
            for key, space in venv.observation_space.spaces.items()
            if space.dtype != np.uint8 and (flat_keys is None or key in flat_keys)
        ]
    return VecNormalize(
        venv,
        training=not evaluation,
        norm_obs=norm_obs_keys != [],
        norm_reward=not evaluation,
        norm_obs_keys=norm_obs_keys or None,
        gamma=config.algo_config.gamma,
    )


def build_model(config: ExperimentConfig, venv: VecEnv) -> BaseAlgorithm:
    policy_kwargs: dict = {
        "net_arch": config.policy.net_arch,
        "activation_fn": ACTIVATIONS[config.policy.activation],
    }
    if config.policy.features_extractor == "flatten":
        policy_kwargs["features_extractor_class"] = FlattenDictExtractor
    if config.policy.optimizer_kwargs:
        policy_kwargs["optimizer_kwargs"] = dict(config.policy.optimizer_kwargs)
    common = {
        "policy_kwargs": policy_kwargs,
        "seed": config.seed,
        "device": config.device,
        "verbose": 1,
    }
    if config.algo == "ppo":
        model = PPO(config.policy.name, venv, **dataclasses.asdict(config.ppo), **common)
    else:
        model = _build_sac(config, venv, common)
    dtype = first_layer_dtype_of(config, model.device)
    if dtype == "bfloat16":
        first_layers_in_bfloat16(model.policy)
    if config.algo == "sac" and config.policy.lean_actor_update:
        lean_actor_update(model)
    # Saved with the model's other attributes, so a resume can check it
    # (src.rl.runs.resume.resume_model).
    model.first_layer_dtype = dtype
    return model


def first_layer_dtype_of(config: ExperimentConfig, device: torch.device) -> str:
    """``policy.first_layer_dtype``, with "auto" resolved for ``device``."""
    dtype = config.policy.first_layer_dtype
    if dtype != "auto":
        return dtype
    return "bfloat16" if bfloat16_is_native(device) else "float32"


def _build_sac(config: ExperimentConfig, venv: VecEnv, common: dict) -> SAC:
    sac = dataclasses.asdict(config.sac)
    her = {key: sac.pop(key) for key in ("her", "n_sampled_goal", "goal_selection_strategy")}
    if her["her"]:
        common["replay_buffer_class"] = HerReplayBuffer
        common["replay_buffer_kwargs"] = {
            "n_sampled_goal": her["n_sampled_goal"],
            "goal_selection_strategy": her["goal_selection_strategy"],
            # A relabelled transition's reward is recomputed from its infos; without them
            # compute_reward sees no sparse_reward and drops the task term. Kept only for
            # rewards that have it: the copy costs memory and a deepcopy per sample.
            "copy_info_dict": reward_type_of(config) != "pixel",
        }
    return SAC(config.policy.name, venv, **sac, **common)


def configure_torch(threads: int) -> None:
    """Flush denormal floats to zero, then use ``threads`` torch threads; call it before
    the first torch operation of the thread that trains.

    Why: the first-layer weights of inputs that are constant over a batch get exactly
    zero gradients, and Adam's first moment of each such weight decays by beta1 (0.9)
    every update into the denormal range and stays there, where every optimizer step
    is several times slower (how much, on sac_her_dreamer: docs/performance.md, SAC
    updates, "flushing denormals"). Flushing changes no value above 1.2e-38 (float32's
    smallest normal number). The flag is per thread, and
    the OpenMP worker threads that torch starts copy it from the thread that starts them,
    so it must be set before any parallel torch operation starts them."""
    torch.set_flush_denormal(True)
    torch.set_num_threads(threads)


def reward_type_of(config: ExperimentConfig) -> str:
    """The DreamerKitchen-v0 reward of ``config``, the env's default when unset."""
    default = inspect.signature(DreamerKitchenEnv).parameters["reward_type"].default
    return config.env.kwargs.get("reward_type", default)


def goal_interval_of(config: ExperimentConfig) -> int | None:
    """Steps between subgoals for an env with goal frames, else None."""
    kwargs = config.env.kwargs
    if config.env.id == FRANKA_KITCHEN_ID or kwargs.get("goal_source") == "none":
        return None
    return kwargs.get("goal_interval", DEFAULT_GOAL_INTERVAL)
