"""``DreamerKitchen-v0``: FrankaKitchen-v1 with its camera frame and an imagined subgoal.

Each observation carries the current frame ``achieved_goal`` (I_t) and a subgoal frame
``desired_goal`` (Î_t): what the diffusion model imagines the view will look like k
steps ahead (``goal_source="diffusion"``), toward the task in progress when the model
is task-conditioned; the current frame itself, every step (``"current"``, the ablation
without imagination); or nothing (``"none"``, state only). The dense
reward is the paper's −‖I_{t+1} − Î_t‖₂ / √(H·W); the kitchen's sparse task reward and
``is_success`` are always in ``info``, so every variant is scored on the same metric.

``reward_type="shaped"`` is the sparse task reward plus potential-based shaping (Ng,
Harada & Russell 1999), which leaves the optimal policy of the sparse task unchanged:

    r_t = sparse_t + λ · (γ · Φ(s_{t+1}) − Φ(s_t)),    Φ(s) = −d(I, Î)

with d the pixel distance between the frame I and the dream Î the observation of s
shows, γ the agent's own discount (``shaping_gamma``, which the rl training code sets
from ``ppo.gamma`` / ``sac.gamma``) and λ ``shaping_scale``. A step after which a new
dream is shown takes that dream into Φ(s_{t+1}), so over an episode the terms telescope
to γ^T Φ(s_T) − Φ(s_0). Φ = 0 once the episode terminates (its tasks are done); at a
truncation (the step limit) the episode goes on in principle, and Φ(s_T) is the real one.

**In a learned latent** (issue 51): a frame encoder φ (frame → z ∈ R^d,
:class:`~src.envs.frame_models.FrameEncoder`; ``encoder`` names its file, default the
shipped time-contrastive one) can stand in for the pixels.

- ``goal_representation="latent"``: the observation's ``desired_goal`` is z(Î) and its
  ``achieved_goal`` z(I) (d float32 each) in place of the frames, and the goal reward
  of ``reward_type="pixel"`` (eq. 4) is its latent form −‖z(I_{t+1}) − z(Î_t)‖₂/√d
  (:func:`~src.envs.rewards.latent_distance`), which :meth:`compute_reward` recomputes
  from latents, so HER relabels with the achieved z(I) and its replay stores d floats a
  goal, not frames.
- ``potential="latent"`` (``reward_type="shaped"``): Φ(s) = −‖z(I) − z(Î)‖₂/√d, with
  either goal representation.
- ``include_achieved_goal=False`` leaves I (or z(I)) out of the observation. An env whose
  reward and observation need no current frame then renders only when it dreams (every
  ``goal_interval`` steps), and encodes only its dreams.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import KitchenEnv

from src.envs.dreamer_options import (
    RENDER_MODES,
    GoalRepresentation,
    GoalSource,
    Potential,
    RewardType,
    check_latent_options,
    check_options,
)
from src.envs.frame_models import (
    DEFAULT_GUIDANCE_SCALE,
    DEFAULT_PRECISION,
    DEFAULT_RUNTIME,
    DEFAULT_SAMPLER,
    DEFAULT_SAMPLER_STEPS,
    FrameEncoder,
    ImaginationSettings,
    SubgoalCondition,
    SubgoalModel,
    check_frame_encoder,
    check_model_fit,
    load_frame_encoder,
    resolve_condition,
)
from src.envs.kitchen_state import (
    env_random_state,
    kitchen_state,
    set_env_random_state,
    set_kitchen_state,
)
from src.envs.rewards import latent_distance, pixel_distance
from src.kitchen.render import DEFAULT_RENDER_PRESET, KitchenRenderer, get_preset
from src.kitchen.state import OBS_DIM
from src.kitchen.tasks import validate_tasks
from src.utils.panels import gray_to_rgb, side_by_side

# λ of reward_type "shaped": 1, the paper's pixel units, because then the shaping moves
# the return along a demonstration by less than the task does (the measurement:
# docs/env.md, shaping scale).
DEFAULT_SHAPING_SCALE = 1.0
# A new subgoal every k = 5 steps: the model imagines I_{t+5}, so the agent gets the
# horizon the model was trained for to reach it.
DEFAULT_GOAL_INTERVAL = 5
DEFAULT_IMAGE_SIZE = 64
DEFAULT_TASKS = ("kettle",)  # the paper's headline task


class DreamerKitchenEnv(gym.Env):
    """FrankaKitchen-v1 + current frame + imagined subgoal + pixel reward.

    ``predictor`` (any :class:`~src.envs.frame_models.SubgoalModel`) replaces loading
    ``checkpoint``, and ``frame_encoder`` (any :class:`~src.envs.frame_models.FrameEncoder`)
    loading ``encoder``; with ``external_imagination=True`` the env holds no subgoal model
    and a vectorised wrapper supplies subgoals in one batch for all envs (see
    :meth:`goal_due`, :meth:`subgoal_task`, :meth:`current_frame`, :meth:`set_goal`,
    :meth:`desired_goal`), while the env keeps its frame encoder. ``render_preset``
    defaults to the one the model was trained on (else the project's default).
    ``sampler_precision`` is "auto", "32" or "bf16" (32 as a number too: YAML and the
    command line read it so);
    ``sampler_runtime`` "auto", "torch" or "onnx", what runs the subgoal network.
    :meth:`get_state` and :meth:`set_state` read out and put back the episode in
    progress, for an exact resume.
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 12}
    # What the env carries from one step to the next besides its generators and the
    # kitchen (get_state's keys): the frame and the dream shown, the steps since the
    # dream, the shaped reward's Φ of the state the last observation showed and whether
    # the step that led there still owes the change of a dream installed after it, the
    # tasks done, and the encoder's z of the frame and of the dream (None where not
    # computed: the frame of the state shown is rendered, and encoded, on first use).
    _EPISODE_STATE = (
        "_frame",
        "_goal",
        "_steps_since_goal",
        "_potential",
        "_refresh_owed",
        "_completed",
        "_frame_latent",
        "_goal_latent",
    )
    # Added to _EPISODE_STATE after states were first saved: absent from an older state.
    _LATER_EPISODE_STATE = ("_frame_latent", "_goal_latent")

    def __init__(
        self,
        tasks_to_complete: Sequence[str] = DEFAULT_TASKS,
        goal_source: GoalSource = "diffusion",
        goal_interval: int = DEFAULT_GOAL_INTERVAL,
        reward_type: RewardType = "pixel",
        pixel_reward_scale: float = 1.0,
        sparse_reward_scale: float = 1.0,
        shaping_scale: float = DEFAULT_SHAPING_SCALE,
        shaping_gamma: float | None = None,
        include_state: bool = True,
        goal_representation: GoalRepresentation = "pixels",
        potential: Potential = "pixel",
        include_achieved_goal: bool = True,
        encoder: str | None = None,
        image_size: int | None = None,
        render_preset: str | None = None,
        checkpoint: str | None = None,
        sampler: str = DEFAULT_SAMPLER,
        sampler_steps: int = DEFAULT_SAMPLER_STEPS,
        sampler_precision: str | int = DEFAULT_PRECISION,
        subgoal_condition: SubgoalCondition = "auto",
        guidance_scale: float = DEFAULT_GUIDANCE_SCALE,
        sampler_runtime: str = DEFAULT_RUNTIME,
        device: str = "cpu",
        robot_noise_ratio: float = 0.01,
        object_noise_ratio: float = 0.0005,
        terminate_on_tasks_completed: bool = True,
        external_imagination: bool = False,
        predictor: SubgoalModel | None = None,
        frame_encoder: FrameEncoder | None = None,
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        self.tasks = validate_tasks(tasks_to_complete)
        check_options(
            goal_source, reward_type, goal_interval, shaping_gamma, subgoal_condition, render_mode
        )
        check_latent_options(goal_source, reward_type, goal_representation, potential)
        self.goal_source, self.goal_interval = goal_source, goal_interval
        self.reward_type, self.include_state = reward_type, include_state
        self.goal_representation, self.potential = goal_representation, potential
        self.include_achieved_goal = bool(include_achieved_goal)
        self.pixel_reward_scale = float(pixel_reward_scale)
        self.sparse_reward_scale = float(sparse_reward_scale)
        self.shaping_scale = float(shaping_scale)
        self.shaping_gamma = None if shaping_gamma is None else float(shaping_gamma)
        self.render_mode, self.external_imagination = render_mode, external_imagination
        imagination = ImaginationSettings(
            checkpoint=checkpoint,
            device=device,
            sampler=sampler,
            sampler_steps=sampler_steps,
            precision=sampler_precision,
            guidance_scale=guidance_scale,
            runtime=sampler_runtime,
        )
        self._resolve_frame_models(
            predictor, imagination, image_size, render_preset, subgoal_condition
        )
        self._resolve_encoder(frame_encoder, encoder, device)
        self._build_kitchen(terminate_on_tasks_completed, robot_noise_ratio, object_noise_ratio)
        self._generator = torch.Generator()
        self._view_renderer: KitchenRenderer | None = None
        self._clear_episode()

    def _resolve_frame_models(
        self,
        predictor: SubgoalModel | None,
        imagination: ImaginationSettings,
        image_size: int | None,
        render_preset: str | None,
        subgoal_condition: str,
    ) -> None:
        """The one place where the env's frame models are resolved, and what follows
        from them: the frame size, the render preset and the subgoal condition.

        The subgoal model is ``predictor``, else the one ``imagination`` loads when the
        env dreams itself (none with ``external_imagination``); a ``predictor`` given
        with ``external_imagination`` is not held, but the env fits itself to it. The
        frame encoder (frame → latent vector) is resolved beside it, by
        :meth:`_resolve_encoder` (its contract: :mod:`src.envs.frame_models`)."""
        self.predictor = None
        if self.goal_source == "diffusion" and not self.external_imagination:
            self.predictor = predictor or imagination.load()
        model = self.predictor or predictor
        if model is not None:
            fit = {
                "tasks_to_complete": self.tasks,
                "goal_source": self.goal_source,
                "image_size": image_size,
                "render_preset": render_preset,
                "subgoal_condition": subgoal_condition,
            }
            check_model_fit(model, fit)
        model_size = None if model is None else model.image_size
        self.image_size = image_size or model_size or DEFAULT_IMAGE_SIZE
        model_preset = None if model is None else model.data_config.get("render_preset")
        self.render_preset = render_preset or model_preset or DEFAULT_RENDER_PRESET
        get_preset(self.render_preset)
        self.subgoal_condition = resolve_condition(subgoal_condition, model)

    def _resolve_encoder(
        self, frame_encoder: FrameEncoder | None, encoder: str | None, device: str
    ) -> None:
        """The frame encoder, where the goal or the potential is latent: ``frame_encoder``,
        else the one ``encoder`` names. It runs in this env, at one frame a call (the
        cost: docs/encoder.md), with in_env imagination in the same process as the dream."""
        self.uses_latent = "latent" in (self.goal_representation, self.potential)
        self.frame_encoder = None
        if self.uses_latent:
            self.frame_encoder = frame_encoder or load_frame_encoder(encoder, device)
            check_frame_encoder(self.frame_encoder, self.image_size)
        # What needs the frame of every state, not only of the states that dream: the
        # observation's achieved goal, the goal reward, the shaping's potential, and
        # goal_source "current" (whose goal is that frame).
        self._frame_every_step = (
            self.include_achieved_goal
            or self.reward_type != "sparse"
            or self.goal_source == "current"
        )

    def _build_kitchen(
        self,
        terminate_on_tasks_completed: bool,
        robot_noise_ratio: float,
        object_noise_ratio: float,
    ) -> None:
        """The kitchen, its renderer, and the spaces."""
        # The bare KitchenEnv, not make_franka_kitchen's gym.make: the step limit is this
        # env's own (its registration, or make's max_episode_steps), and FrankaKitchen-v1's
        # TimeLimit of 280 inside would cut a longer one short.
        self.kitchen = KitchenEnv(
            tasks_to_complete=list(self.tasks),
            terminate_on_tasks_completed=terminate_on_tasks_completed,
            robot_noise_ratio=robot_noise_ratio,
            object_noise_ratio=object_noise_ratio,
        )
        self.action_space = self.kitchen.action_space
        size, dreams = self.image_size, self.goal_source != "none"
        self.renderer = KitchenRenderer(size, self.render_preset) if dreams else None
        if self.goal_representation == "latent":
            dim = (self.frame_encoder.latent_dim,)
            goal_space = spaces.Box(-np.inf, np.inf, shape=dim, dtype=np.float32)
        else:
            goal_space = spaces.Box(0, 255, shape=(1, size, size), dtype=np.uint8)
        observation_spaces: dict[str, spaces.Space] = {}
        if self.include_state or not dreams:
            observation_spaces["observation"] = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float64)
        if dreams and self.include_achieved_goal:
            observation_spaces["achieved_goal"] = goal_space
        if dreams:
            observation_spaces["desired_goal"] = goal_space
        self.observation_space = spaces.Dict(observation_spaces)

    def _clear_episode(self) -> None:
        """No episode yet: :data:`_EPISODE_STATE` as before the first reset."""
        self._frame: np.ndarray | None = None
        self._goal: np.ndarray | None = None
        self._steps_since_goal = 0
        self._potential: float | None = None
        self._refresh_owed = False
        self._completed: list[str] = []
        self._frame_latent: np.ndarray | None = None
        self._goal_latent: np.ndarray | None = None

    # -- exact resume ------------------------------------------------------------------

    def get_state(self) -> dict[str, Any]:
        """Everything this env carries from one step to the next, so that
        :meth:`set_state` on an env made with the same kwargs steps on exactly as this
        one would: :data:`_EPISODE_STATE` by name, the episode seeds (``np_random``),
        the diffusion noise (``generator``) and the kitchen (``kitchen``,
        :func:`~src.envs.kitchen_state.kitchen_state`). Copies: the env runs on."""
        state = {name: getattr(self, name) for name in self._EPISODE_STATE}
        for name, value in state.items():
            if isinstance(value, np.ndarray | list):
                state[name] = value.copy()
        return {
            **state,
            **env_random_state(self),
            "generator": self._generator.get_state().numpy(),
            "kitchen": kitchen_state(self.kitchen),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Put back a :meth:`get_state` (also one read back from a state file)."""
        for name in self._EPISODE_STATE:
            value = state.get(name) if name in self._LATER_EPISODE_STATE else state[name]
            setattr(self, name, value.copy() if isinstance(value, np.ndarray) else value)
        self._completed = list(state["_completed"])
        set_env_random_state(self, state)
        self._generator.set_state(torch.from_numpy(np.array(state["generator"], dtype=np.uint8)))
        set_kitchen_state(self.kitchen, state["kitchen"])

    # -- subgoals ----------------------------------------------------------------------

    def goal_due(self, steps_ahead: int = 0) -> bool:
        """Is a new subgoal owed now (or, with ``steps_ahead``, that many steps from now:
        1 asks whether the next step's observation shows a new one)? At reset, then every
        ``goal_interval`` steps; every step for ``goal_source="current"``, whose goal is
        the current frame I_t."""
        if self.goal_source == "none":
            return False
        if self.goal_source == "current":
            return True
        due = self._steps_since_goal + steps_ahead >= self.goal_interval
        return self._goal is None or due

    def current_task(self) -> str | None:
        """The first requested task that is not done yet (None once all are done)."""
        return next((task for task in self.tasks if task not in self._completed), None)

    def subgoal_task(self) -> str | None:
        """The task the next dream is conditioned on: :meth:`current_task` with
        ``subgoal_condition="task"``, else None (an unconditioned dream)."""
        return self.current_task() if self.subgoal_condition == "task" else None

    def current_frame(self) -> np.ndarray:
        """The frame I of the state the last observation shows, uint8 (1, H, W), rendered
        now if it was not yet: what a vectorised wrapper imagines from."""
        if self.renderer is None:
            raise ValueError("goal_source='none' renders no frames")
        if self._frame is None:
            self._frame = self.renderer.render_env(self.kitchen)[None]
        return self._frame

    def desired_goal(self) -> np.ndarray:
        """The observation's ``desired_goal`` now: the dream (or z of it), before the first
        dream of an episode a stand-in (the frame, or zeros in the latent)."""
        if self.goal_representation == "latent":
            if self._goal_latent is None:
                return np.zeros(self.frame_encoder.latent_dim, np.float32)
            return self._goal_latent.copy()
        goal = self._goal if self._goal is not None else self.current_frame()
        return goal.copy()

    def set_goal(self, goal: np.ndarray, latent: np.ndarray | None = None) -> float:
        """Install a subgoal frame, uint8 (H, W) or (1, H, W), made outside the env, and
        optionally its z (``latent``, (d,)) when the caller encoded it already; else the
        env encodes it where it measures in the latent.

        Returns the reward that the step just taken still owes for the new dream (0 for
        other rewards, after a reset, or when no step is waiting for its dream): with
        ``reward_type="shaped"`` that step's Φ(s_{t+1}) is of the dream its observation
        shows, which arrives after :meth:`step` returned when a vectorised wrapper
        imagines it; the wrapper adds this to the step's reward."""
        goal = np.asarray(goal, dtype=np.uint8).reshape(1, self.image_size, self.image_size)
        self._goal = goal.copy()
        self._steps_since_goal = 0
        if self.uses_latent:
            if latent is None:
                latent = self._encode(self._goal)
            self._goal_latent = np.asarray(latent, np.float32).reshape(-1).copy()
        if self.reward_type != "shaped":
            return 0.0
        potential = self._potential_shown()
        owed = 0.0
        if self._refresh_owed:
            owed = self.shaping_scale * self.shaping_gamma * (potential - self._potential)
        self._potential = potential
        self._refresh_owed = False
        return owed

    def _refresh_goal(self) -> None:
        if not self.goal_due():
            return
        if self.goal_source == "current":
            # The goal is the frame itself, so is its z.
            latent = self._current_latent() if self.uses_latent else None
            self.set_goal(self.current_frame(), latent)
        elif not self.external_imagination:
            task = self.subgoal_task()
            imagined = self.predictor.predict(
                self.current_frame(),
                generator=self._generator,
                tasks=[task] if self.subgoal_condition == "task" else None,
            )
            self.set_goal(imagined)

    # -- Gymnasium API -----------------------------------------------------------------

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        # The kitchen's own noise and the diffusion noise both follow this env's seed:
        # same seed, same episode.
        kitchen_obs, _ = self.kitchen.reset(seed=int(self.np_random.integers(2**31)))
        self._generator.manual_seed(int(self.np_random.integers(2**63)))
        self._clear_episode()
        self._update_frame()
        self._refresh_goal()
        info = {"is_success": False, "tasks_to_complete": list(self.tasks)}
        return self._observation(kitchen_obs), info

    def step(self, action):
        # FrankaKitchen takes a NaN action (MuJoCo only warns, into MUJOCO_LOG.TXT) and
        # answers a wrong length with numpy's broadcast error from inside its controller.
        checked = np.asarray(action)
        if checked.shape != self.action_space.shape:
            raise ValueError(
                f"action must have shape {self.action_space.shape} (one joint velocity per "
                f"actuator), got {checked.shape}"
            )
        if not np.isfinite(checked).all():
            raise ValueError(f"action must be finite, got {checked.tolist()}")
        if self.reward_type == "shaped" and self._potential is None:
            raise ValueError(
                "reward_type='shaped' needs the dream of the state the step starts from: with "
                "external_imagination=True, call set_goal after reset"
            )
        kitchen_obs, sparse_reward, terminated, truncated, kitchen_info = self.kitchen.step(action)
        previous_goal, previous_latent = self._goal, self._goal_latent
        self._update_frame()
        self._steps_since_goal += 1
        self._completed = list(kitchen_info["episode_task_completions"])
        info = {
            "is_success": len(kitchen_info["episode_task_completions"]) == len(self.tasks),
            "sparse_reward": float(sparse_reward),
            "tasks_completed": list(kitchen_info["episode_task_completions"]),
        }
        if previous_goal is not None and self._frame is not None:
            info["pixel_distance"] = float(pixel_distance(self._frame, previous_goal))
        if previous_latent is not None and self._frame is not None:
            distance = latent_distance(self._current_latent(), previous_latent)
            info["latent_distance"] = float(distance)
        if self.reward_type == "shaped":
            reward = self._shaped_reward(float(sparse_reward), bool(terminated))
        else:
            if previous_goal is not None and self.reward_type != "sparse":
                # One code path for the reward: what HER recomputes is what the agent got.
                if self.goal_representation == "latent":
                    achieved, desired = self._current_latent(), previous_latent
                else:
                    achieved, desired = self._frame, previous_goal
                reward = float(self.compute_reward(achieved, desired, info))
            else:
                sparse_term = self.reward_type != "pixel"
                reward = self.sparse_reward_scale * float(sparse_reward) * sparse_term
            self._refresh_goal()
        return self._observation(kitchen_obs), reward, bool(terminated), bool(truncated), info

    def _shaped_reward(self, sparse_reward: float, terminated: bool) -> float:
        """sparse + λ(γΦ(s_{t+1}) − Φ(s_t)) of the step just taken, its frame rendered."""
        potential = self._potential
        self._refresh_goal()  # a dream due now is part of s_{t+1}
        next_potential = 0.0 if terminated else self._potential_shown()
        self._potential = next_potential
        # Imagined outside (external_imagination): the dream due now comes with set_goal.
        self._refresh_owed = not terminated and self.goal_due()
        shaping = self.shaping_gamma * next_potential - potential
        return self.sparse_reward_scale * sparse_reward + self.shaping_scale * shaping

    def _potential_shown(self) -> float:
        """Φ = −d(I, Î) of the frame and the dream the observation shows, d in pixels or
        in the latent (``potential``)."""
        if self.potential == "latent":
            return -float(latent_distance(self._current_latent(), self._goal_latent))
        return -float(pixel_distance(self.current_frame(), self._goal))

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray:
        """Reward for (batches of) goals, as :meth:`step` computes it: (B,) for
        Stable-Baselines3's ``HerReplayBuffer``. Goals as the observation shows them:
        frames (…, 1, H, W), or with ``goal_representation="latent"`` latents (…, d). The
        sparse term, which does not depend on the goal, is taken from
        ``info["sparse_reward"]`` when given.

        Not for ``reward_type="shaped"``: its shaping term needs the previous frame and
        dream (Φ(s_t)), which an (achieved, desired) pair does not hold."""
        if self.reward_type == "shaped":
            raise ValueError(
                "compute_reward cannot recompute reward_type='shaped': its term "
                "γΦ(s_{t+1}) − Φ(s_t) needs the previous frame and dream, which HER's "
                "(achieved_goal, desired_goal) pairs do not hold; relabel with reward_type "
                "'pixel', 'pixel+sparse' or 'sparse'"
            )
        achieved_goal = np.asarray(achieved_goal)
        if self.goal_representation == "latent":
            reward = np.zeros(achieved_goal.shape[:-1], np.float32)
            distance = latent_distance
        else:
            reward = np.zeros(achieved_goal.shape[:-3], np.float32)
            distance = pixel_distance
        if self.reward_type != "sparse":
            reward -= self.pixel_reward_scale * distance(achieved_goal, desired_goal)
        if self.reward_type != "pixel":
            reward += self.sparse_reward_scale * _sparse_from_info(info, reward.shape)
        return reward

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        panels = [self.current_frame()[0]] if self.goal_source != "none" else []
        if self._goal is not None:
            panels.append(self._goal[0])
        if not panels:
            # State-only envs render nothing per step; a view renderer is made once, here.
            if self._view_renderer is None:
                self._view_renderer = KitchenRenderer(DEFAULT_IMAGE_SIZE, self.render_preset)
            panels = [self._view_renderer.render_env(self.kitchen)]
        return gray_to_rgb(side_by_side(*panels))

    def close(self) -> None:
        for renderer in (self.renderer, self._view_renderer):
            if renderer is not None:
                renderer.close()
        self.kitchen.close()

    # -- helpers -----------------------------------------------------------------------

    def _update_frame(self) -> None:
        """A new state: its frame and z are not known yet. Rendered now where every state
        needs its frame, else on first use (:meth:`current_frame`)."""
        self._frame, self._frame_latent = None, None
        if self.renderer is not None and self._frame_every_step:
            self.current_frame()

    def _encode(self, frame: np.ndarray) -> np.ndarray:
        return np.asarray(self.frame_encoder.encode(frame[None]), np.float32)[0]

    def _current_latent(self) -> np.ndarray:
        """z(I) of the frame of the state shown, encoded on first use."""
        if self._frame_latent is None:
            self._frame_latent = self._encode(self.current_frame())
        return self._frame_latent

    def _observation(self, kitchen_obs: dict) -> dict[str, np.ndarray]:
        observation = {}
        spaces_ = self.observation_space.spaces
        if "observation" in spaces_:
            observation["observation"] = np.array(kitchen_obs["observation"], dtype=np.float64)
        if "achieved_goal" in spaces_:
            latent = self.goal_representation == "latent"
            achieved = self._current_latent() if latent else self.current_frame()
            observation["achieved_goal"] = achieved.copy()
        if "desired_goal" in spaces_:
            observation["desired_goal"] = self.desired_goal()
        return observation


def _sparse_from_info(info, shape: tuple[int, ...]) -> np.ndarray:
    if info is None:
        return np.zeros(shape, np.float32)
    if isinstance(info, dict):
        return np.full(shape, info.get("sparse_reward", 0.0), np.float32)
    values = [item.get("sparse_reward", 0.0) if item else 0.0 for item in np.ravel(info)]
    return np.asarray(values, np.float32).reshape(shape)
