"""Wrappers of the project's envs: FrankaKitchen-v1 as a state-only task, and around
``DreamerKitchen-v0`` the paper's flat MLP input and batched imagination."""

from __future__ import annotations

import dataclasses
import functools
import os
import sys
from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.vec_env import SubprocVecEnv, VecEnv, VecEnvWrapper

from src.kitchen.env import make_franka_kitchen
from src.kitchen.render import KitchenRenderer
from src.utils.errors import USER_ERROR_STATUS, USER_ERRORS, ProjectError, debugging
from src.utils.frames import frames_to_unit_range
from src.utils.panels import gray_to_rgb

# Where make_dreamer_vec_env's envs get their subgoals imagined.
IMAGINATION_MODES = ("batched", "in_env")
# Frames of KitchenStateObservation.render (rollout GIFs).
GIF_RENDER_SIZE = 64


class KitchenStateObservation(gym.Wrapper):
    """FrankaKitchen-v1 as a state-only task: the 59-dim ``observation`` alone, and in
    ``info`` the names DreamerKitchen-v0 uses — ``is_success`` (every requested task
    done, by the kitchen's own test), ``sparse_reward`` and ``tasks_completed`` — so one
    evaluation scores every variant. ``render`` uses the project's renderer, far faster
    on a CPU than FrankaKitchen's own ``rgb_array`` (docs/design.md)."""

    def __init__(self, env: gym.Env, tasks: Sequence[str]) -> None:
        super().__init__(env)
        self.tasks = set(tasks)
        self.observation_space = env.observation_space["observation"]
        self._renderer: KitchenRenderer | None = None

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        return observation["observation"], {**info, "is_success": False}

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        done_tasks = list(info["episode_task_completions"])
        info = {
            **info,
            "is_success": self.tasks <= set(done_tasks),
            "sparse_reward": float(reward),
            "tasks_completed": done_tasks,
        }
        return observation["observation"], reward, terminated, truncated, info

    def render(self) -> np.ndarray:
        if self._renderer is None:
            self._renderer = KitchenRenderer(GIF_RENDER_SIZE, "fast")
        return gray_to_rgb(self._renderer.render_env(self.env))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
        super().close()


def make_kitchen_state_env(
    tasks: Sequence[str], max_episode_steps: int, **kwargs
) -> KitchenStateObservation:
    """A module-level factory, so subprocess workers can unpickle it and register the
    robotics envs themselves."""
    return KitchenStateObservation(make_franka_kitchen(tasks, max_episode_steps, **kwargs), tasks)


def _flat_goal_space(
    observation_space: spaces.Dict, keys: Sequence[str]
) -> tuple[list[str], spaces.Box]:
    available = observation_space.spaces
    present = [key for key in keys if key in available]
    if not present:
        raise ValueError(f"none of {list(keys)} is in the observation (it has {list(available)})")
    size = sum(int(np.prod(available[key].shape)) for key in present)
    return present, spaces.Box(-np.inf, np.inf, (size,), np.float32)


def flatten_goal_observation(
    observation: dict[str, np.ndarray], keys: Sequence[str], batched: bool = False
) -> np.ndarray:
    """The parts ``keys`` of an observation, concatenated flat (per row when ``batched``):
    frames (uint8) mapped to [−1, 1] as the diffusion model sees them, states as they are."""
    parts = []
    for key in keys:
        value = observation[key]
        if value.dtype == np.uint8:
            value = frames_to_unit_range(value)  # adds a channel axis; flattened below
        value = np.asarray(value, np.float32)
        parts.append(value.reshape(len(value), -1) if batched else value.ravel())
    return np.concatenate(parts, axis=-1)


class FlattenGoalObservation(gym.ObservationWrapper):
    """The paper's policy input for one env: the 59-dim state ++ the subgoal frame in
    [−1, 1], flat. ``keys`` picks the parts, in order.

    Not for envs whose subgoals :class:`BatchedImagination` supplies: those get their
    subgoal after the per-env wrappers ran; use :class:`VecFlattenGoalObservation`.
    """

    def __init__(self, env: gym.Env, keys: Sequence[str] = ("observation", "desired_goal")) -> None:
        super().__init__(env)
        self.keys, self.observation_space = _flat_goal_space(env.observation_space, keys)

    def observation(self, observation: dict[str, np.ndarray]) -> np.ndarray:
        return flatten_goal_observation(observation, self.keys)


class VecFlattenGoalObservation(VecEnvWrapper):
    """:class:`FlattenGoalObservation` for a whole VecEnv, stacked above
    :class:`BatchedImagination` so the flat vector carries the batched subgoal.
    Terminal observations in ``infos`` are flattened too: PPO bootstraps from them."""

    def __init__(self, venv: VecEnv, keys: Sequence[str] = ("observation", "desired_goal")) -> None:
        self.keys, space = _flat_goal_space(venv.observation_space, keys)
        super().__init__(venv, observation_space=space)

    def reset(self) -> np.ndarray:
        return flatten_goal_observation(self.venv.reset(), self.keys, batched=True)

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        for info in infos:
            if "terminal_observation" in info:
                info["terminal_observation"] = flatten_goal_observation(
                    info["terminal_observation"], self.keys
                )
        return (
            flatten_goal_observation(observations, self.keys, batched=True),
            rewards,
            dones,
            infos,
        )


class BatchedImagination(VecEnvWrapper):
    """One subgoal model for all envs of a VecEnv: the subgoals that are due are imagined
    in one batch, instead of n model copies competing for the same cores.

    The wrapped envs are ``DreamerKitchen-v0`` made with ``external_imagination=True``;
    after every reset and step this wrapper asks which envs owe a subgoal
    (``goal_due``), predicts them from their current frames, each toward its own
    env's task in progress when the envs dream task-conditioned (``subgoal_task``), and
    installs them (``set_goal``) before the observation goes on to the agent. What
    ``set_goal`` returns after a step (the shaped reward's charge for the new dream,
    ``reward_type="shaped"``) is added to that env's reward, and to the episode return
    that the per-env ``Monitor`` below reports at the episode's end (``info["episode"]``,
    SB3's ``rollout/ep_rew_mean``), which it recorded without the charges. A Monitor's
    own CSV is written before this wrapper sees the episode, so
    :func:`make_dreamer_vec_env` refuses ``monitor_dir`` with batched shaped dreams.

    With ``frame_encoder`` (envs that read or reward in a latent) the dreams' z are
    encoded here too, in the same batch as they were dreamed, and handed to the envs
    with them (``set_goal(goal, latent)``); each env still encodes its own current
    frame, which its step needs before any wrapper sees it.
    """

    def __init__(self, venv: VecEnv, predictor, seed: int = 0, frame_encoder=None) -> None:
        super().__init__(venv)
        if not all(venv.get_attr("external_imagination")):
            raise ValueError("BatchedImagination needs envs made with external_imagination=True")
        self.predictor = predictor
        self.frame_encoder = frame_encoder
        self.generator = torch.Generator().manual_seed(seed)
        self.task_conditioned = all(c == "task" for c in venv.get_attr("subgoal_condition"))
        # Per env, the charges added to its rewards since its episode began (resumable).
        self.charged = np.zeros(self.num_envs, np.float64)

    def seed(self, seed: int | None = None):
        if seed is not None:
            self.generator.manual_seed(seed)
        return self.venv.seed(seed)

    def _imagine(self, observations: dict[str, np.ndarray]) -> tuple[dict, np.ndarray]:
        """The observations with the due subgoals installed, and per env the reward its
        last step still owes for them (:meth:`DreamerKitchenEnv.set_goal`)."""
        owed = np.zeros(self.num_envs, np.float32)
        due = np.flatnonzero(self.venv.env_method("goal_due"))
        if due.size:
            # Asked of the envs, not read from the observation: it may show z(I), or no I.
            frames = np.stack(self.venv.env_method("current_frame", indices=due.tolist()))
            tasks = (
                self.venv.env_method("subgoal_task", indices=due.tolist())
                if self.task_conditioned
                else None
            )
            goals = self.predictor.predict(
                np.ascontiguousarray(frames[:, 0]), generator=self.generator, tasks=tasks
            )
            latents = [None] * len(goals)
            if self.frame_encoder is not None:
                dreams = np.asarray(goals, np.uint8).reshape(len(goals), *frames.shape[1:])
                latents = np.asarray(self.frame_encoder.encode(dreams), np.float32)
            for index, goal, latent in zip(due, goals, latents, strict=True):
                (owed[index],) = self.venv.env_method(
                    "set_goal", goal, latent, indices=[int(index)]
                )
                # The goal as the observation shows it: the dream, or its z.
                (shown,) = self.venv.env_method("desired_goal", indices=[int(index)])
                observations["desired_goal"][index] = shown
        return observations, owed

    def reset(self):
        self.charged[:] = 0.0
        return self._imagine(self.venv.reset())[0]

    def step_wait(self):
        observations, rewards, dones, infos = self.venv.step_wait()
        observations, owed = self._imagine(observations)
        # A done env owes nothing here: its observation is its next episode's first.
        self.charged += owed
        for index in np.flatnonzero(dones):
            episode = infos[index].get("episode")
            if episode is not None:
                # Rounded as Monitor rounds the returns it reports.
                episode["r"] = round(float(episode["r"]) + float(self.charged[index]), 6)
            self.charged[index] = 0.0
        return observations, rewards + owed, dones, infos


def make_dreamer_vec_env(
    n_envs: int = 1,
    env_kwargs: dict | None = None,
    seed: int = 0,
    vec_env_cls: type[VecEnv] | None = None,
    max_episode_steps: int | None = None,
    wrapper_class=None,
    monitor_dir: str | None = None,
    imagination: str = "batched",
    torch_threads: int | None = None,
) -> VecEnv:
    """n ``DreamerKitchen-v0`` envs as an SB3 VecEnv. With ``goal_source="diffusion"``
    and ``imagination="batched"`` they share one subgoal model through
    :class:`BatchedImagination`, in this process; with ``imagination="in_env"`` each env
    loads its own copy and imagines its own subgoals, which in subprocess workers
    (``vec_env_cls=SubprocVecEnv``) runs in parallel with the other workers' stepping
    and imagining. ``torch_threads`` sets torch's thread count in each worker."""
    from stable_baselines3.common.env_util import make_vec_env

    from src.envs import make_dreamer_kitchen
    from src.envs.dreamer_kitchen import DEFAULT_TASKS
    from src.envs.frame_models import (
        ImaginationSettings,
        check_model_fit,
        load_frame_encoder,
        resolve_condition,
    )

    if imagination not in IMAGINATION_MODES:
        raise ValueError(
            f"imagination must be one of {', '.join(IMAGINATION_MODES)}, got {imagination!r}"
        )
    kwargs = dict(env_kwargs or {})
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    factory = make_dreamer_kitchen
    if torch_threads is not None:
        factory = functools.partial(_make_with_torch_threads, torch_threads)
    predictor, frame_encoder = None, None
    dreams = kwargs.get("goal_source", "diffusion") == "diffusion"
    settings = ImaginationSettings.from_env_kwargs(kwargs)
    if dreams and imagination == "in_env" and kwargs.get("predictor") is None:
        # Each env loads its own copy, in its worker; a missing or unfitting model is
        # found here first, with its own message, not as a worker's dropped connection.
        # Only its metadata is read: PyTorch, not an ONNX Runtime session traced for nothing.
        model = dataclasses.replace(settings, runtime="torch").load()
        check_model_fit(model, {"tasks_to_complete": DEFAULT_TASKS, **kwargs})
    if dreams and imagination == "batched":
        if monitor_dir is not None and kwargs.get("reward_type") == "shaped":
            # Its rows are written inside the env, before BatchedImagination adds the
            # refresh charges: its returns would not be the rewards the agent got.
            raise ValueError(
                "monitor_dir with reward_type='shaped' and imagination='batched' would "
                "record episode returns without the dream-refresh charges; use "
                "imagination='in_env', or leave monitor_dir unset and read "
                "info['episode'] (SB3's rollout/ep_rew_mean)"
            )
        predictor = kwargs.pop("predictor", None) or settings.load()
        kwargs["external_imagination"] = True
        # The envs hold no model: what they would read from it is settled here.
        check_model_fit(predictor, {"tasks_to_complete": DEFAULT_TASKS, **kwargs})
        kwargs.setdefault("image_size", predictor.image_size)
        model_preset = predictor.data_config.get("render_preset")
        if model_preset is not None:
            kwargs.setdefault("render_preset", model_preset)
        condition = kwargs.get("subgoal_condition", "auto")
        kwargs["subgoal_condition"] = resolve_condition(condition, predictor)
        if "latent" in (kwargs.get("goal_representation"), kwargs.get("potential")):
            # One encoder for the batch of dreams, the one the envs use for their own
            # frames too (in this process they share it; subprocess workers get a copy).
            frame_encoder = kwargs.get("frame_encoder") or load_frame_encoder(
                kwargs.get("encoder"), kwargs.get("device", "cpu")
            )
            kwargs["frame_encoder"] = frame_encoder
    in_workers = vec_env_cls is not None and issubclass(vec_env_cls, SubprocVecEnv)
    if in_workers:
        factory = functools.partial(_start_in_worker, factory)
    try:
        venv = make_vec_env(
            # A module-level factory, not the id: subprocess workers unpickle it by name,
            # which imports src.envs and so registers the id there too.
            factory,
            n_envs=n_envs,
            seed=seed,
            env_kwargs=kwargs,
            vec_env_cls=vec_env_cls,
            wrapper_class=wrapper_class,
            monitor_dir=monitor_dir,
        )
    except (EOFError, ConnectionResetError, BrokenPipeError) as error:
        if not in_workers:
            raise
        raise ProjectError(
            "the env's subprocess workers stopped while building their envs (a worker's "
            "error is above); fix what it names, or pass --env.vec_env dummy to build them "
            "in this process"
        ) from error
    if predictor is None:
        return venv
    return BatchedImagination(venv, predictor, seed=seed, frame_encoder=frame_encoder)


def _start_in_worker(factory, **kwargs) -> gym.Env:
    """``factory(**kwargs)`` in a subprocess worker. A user's error there (a bad kwarg, a
    model file that is not one) would end the worker in a traceback and reach the main
    process only as a dropped connection: the worker prints it as the ``error:`` line a
    command prints, and ends; the main process then says its workers stopped."""
    try:
        return factory(**kwargs)
    except USER_ERRORS as error:
        if debugging():
            raise
        print(f"error: {error}", file=sys.stderr, flush=True)
        os._exit(USER_ERROR_STATUS)


def _make_with_torch_threads(torch_threads: int, **kwargs) -> gym.Env:
    """``make_dreamer_kitchen`` after setting torch's thread count, which is per process:
    a subprocess worker that imagines would otherwise take every core for itself."""
    from src.envs import make_dreamer_kitchen

    torch.set_num_threads(torch_threads)
    return make_dreamer_kitchen(**kwargs)
