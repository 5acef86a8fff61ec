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
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from gymnasium_robotics.envs.franka_kitchen.kitchen_env import KitchenEnv

from src.diffusion.predictor import INFERENCE_DEFAULTS, SHIPPED_CHECKPOINT
from src.envs.rewards import pixel_distance
from src.kitchen.render import DEFAULT_RENDER_PRESET, KitchenRenderer, get_preset
from src.kitchen.state import OBS_DIM
from src.kitchen.tasks import validate_tasks
from src.utils.panels import gray_to_rgb, side_by_side
from src.utils.shipped import shipped_file

GOAL_SOURCES = ("diffusion", "current", "none")
REWARD_TYPES = ("sparse", "pixel", "pixel+sparse", "shaped")
# λ of reward_type "shaped": 1, the paper's pixel units, because then the shaping moves
# the return along a demonstration by less than the task does. On the scripted expert's
# kettle episodes (10, λ = 1, γ = 0.99, the shipped model) the mean |γΦ' − Φ| per step is
# 0.0148, 0.72 summed over its 48.5-step episodes, against the sparse reward of 1 for the
# task; the discounted shaping telescopes to 0.152 for it, 0.143-0.149 for the still arm,
# random actions and the shipped agent. `python scripts/analysis/reward_alignment.py
# --reward_type shaped --episodes 10 --seed 20000 --policies
# checkpoints/ppo_dreamer_kettle.zip` (AMD EPYC, AVX2, 2 cores shared; its JSON:
# results/reward_alignment/shaped_seed20000.json).
DEFAULT_SHAPING_SCALE = 1.0
DEFAULT_CHECKPOINT = SHIPPED_CHECKPOINT
# A new subgoal every k = 5 steps: the model imagines I_{t+5}, so the agent gets the
# horizon the model was trained for to reach it.
DEFAULT_GOAL_INTERVAL = 5
DEFAULT_IMAGE_SIZE = 64
DEFAULT_TASKS = ("kettle",)  # the paper's headline task
# How subgoals are imagined unless the caller says otherwise: the shipped model's
# inference defaults (chosen with bench sampler and bench env; docs/env.md).
DEFAULT_SAMPLER = INFERENCE_DEFAULTS["sampler"]
DEFAULT_SAMPLER_STEPS = INFERENCE_DEFAULTS["steps"]
DEFAULT_PRECISION = INFERENCE_DEFAULTS["precision"]
DEFAULT_GUIDANCE_SCALE = INFERENCE_DEFAULTS["guidance_scale"]
DEFAULT_RUNTIME = INFERENCE_DEFAULTS["runtime"]
# "task": dream toward the task in progress (the first requested task not yet done);
# "none": the model's unconditioned dream; "auto": "task" when the model knows tasks.
SUBGOAL_CONDITIONS = ("auto", "task", "none")
# make() kwargs of this env → arguments of load_subgoal_predictor.
PREDICTOR_KWARGS = {
    "checkpoint": "checkpoint",
    "device": "device",
    "sampler": "sampler",
    "sampler_steps": "steps",
    "sampler_precision": "precision",
    "guidance_scale": "guidance_scale",
    "sampler_runtime": "runtime",
}


class DreamerKitchenEnv(gym.Env):
    """FrankaKitchen-v1 + current frame + imagined subgoal + pixel reward.

    ``predictor`` (any object with ``image_size`` and ``predict(uint8 (B, H, W),
    generator, tasks=None) → uint8 (B, H, W)``) replaces loading ``checkpoint``; with
    ``external_imagination=True`` the env holds no model and a vectorised wrapper
    supplies subgoals in one batch for all envs (see :meth:`goal_due`,
    :meth:`subgoal_task`, :meth:`set_goal`). ``render_preset`` defaults to the one the
    model was trained on (else the project's default).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 12}

    def __init__(
        self,
        tasks_to_complete: Sequence[str] = DEFAULT_TASKS,
        goal_source: str = "diffusion",
        goal_interval: int = DEFAULT_GOAL_INTERVAL,
        reward_type: str = "pixel",
        pixel_reward_scale: float = 1.0,
        sparse_reward_scale: float = 1.0,
        shaping_scale: float = DEFAULT_SHAPING_SCALE,
        shaping_gamma: float | None = None,
        include_state: bool = True,
        image_size: int | None = None,
        render_preset: str | None = None,
        checkpoint: str | None = None,
        sampler: str = DEFAULT_SAMPLER,
        sampler_steps: int = DEFAULT_SAMPLER_STEPS,
        # "auto", "32" or "bf16"; 32 as a number too: YAML and the command line read it so.
        sampler_precision: str | int = DEFAULT_PRECISION,
        subgoal_condition: str = "auto",
        guidance_scale: float = DEFAULT_GUIDANCE_SCALE,
        # "auto", "torch" or "onnx": what runs the subgoal network (SubgoalPredictor).
        sampler_runtime: str = DEFAULT_RUNTIME,
        device: str = "cpu",
        robot_noise_ratio: float = 0.01,
        object_noise_ratio: float = 0.0005,
        terminate_on_tasks_completed: bool = True,
        external_imagination: bool = False,
        predictor: Any = None,
        render_mode: str | None = None,
    ) -> None:
        super().__init__()
        self.tasks = validate_tasks(tasks_to_complete)
        if goal_source not in GOAL_SOURCES:
            raise ValueError(f"goal_source must be one of {GOAL_SOURCES}, got {goal_source!r}")
        if reward_type not in REWARD_TYPES:
            raise ValueError(f"reward_type must be one of {REWARD_TYPES}, got {reward_type!r}")
        if goal_source == "none" and reward_type != "sparse":
            raise ValueError(
                f"goal_source='none' has no subgoal frame to reward; use reward_type='sparse' "
                f"(got {reward_type!r})"
            )
        if reward_type == "shaped":
            if goal_source != "diffusion":
                raise ValueError(
                    "reward_type='shaped' shapes by the dream and needs goal_source='diffusion' "
                    f"(got {goal_source!r}; with 'current' the potential −d(I, I) is 0 everywhere)"
                )
            if shaping_gamma is None or not 0 < shaping_gamma <= 1:
                raise ValueError(
                    "reward_type='shaped' needs shaping_gamma, the agent's discount in (0, 1] "
                    f"(got {shaping_gamma!r}); `python -m src.cli rl` passes ppo.gamma / sac.gamma"
                )
        if not isinstance(goal_interval, int) or goal_interval < 1:
            raise ValueError(f"goal_interval must be an int ≥ 1, got {goal_interval!r}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if subgoal_condition not in SUBGOAL_CONDITIONS:
            raise ValueError(
                f"subgoal_condition must be one of {SUBGOAL_CONDITIONS}, got {subgoal_condition!r}"
            )
        self.goal_source = goal_source
        self.goal_interval = goal_interval
        self.reward_type = reward_type
        self.pixel_reward_scale = float(pixel_reward_scale)
        self.sparse_reward_scale = float(sparse_reward_scale)
        self.shaping_scale = float(shaping_scale)
        self.shaping_gamma = None if shaping_gamma is None else float(shaping_gamma)
        self.include_state = include_state
        self.render_mode = render_mode
        self.external_imagination = external_imagination

        self.predictor = None
        if goal_source == "diffusion" and not external_imagination:
            self.predictor = predictor or load_subgoal_predictor(
                checkpoint,
                device,
                sampler,
                sampler_steps,
                sampler_precision,
                guidance_scale,
                sampler_runtime,
            )
        model = self.predictor or predictor
        if model is not None:
            check_model_fit(
                model,
                {
                    "tasks_to_complete": self.tasks,
                    "goal_source": goal_source,
                    "image_size": image_size,
                    "render_preset": render_preset,
                    "subgoal_condition": subgoal_condition,
                },
            )
        self.image_size = image_size or getattr(model, "image_size", None) or DEFAULT_IMAGE_SIZE
        model_preset = getattr(model, "data_config", {}).get("render_preset")
        self.render_preset = render_preset or model_preset or DEFAULT_RENDER_PRESET
        get_preset(self.render_preset)
        if subgoal_condition == "auto":
            known = getattr(model, "task_vocabulary", None) is not None
            subgoal_condition = "task" if known else "none"
        self.subgoal_condition = subgoal_condition
        image_size = self.image_size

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
        self.renderer = (
            KitchenRenderer(image_size, self.render_preset) if goal_source != "none" else None
        )

        frame_space = spaces.Box(0, 255, shape=(1, image_size, image_size), dtype=np.uint8)
        observation_spaces: dict[str, spaces.Space] = {}
        if include_state or goal_source == "none":
            observation_spaces["observation"] = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float64)
        if goal_source != "none":
            observation_spaces["achieved_goal"] = frame_space
            observation_spaces["desired_goal"] = frame_space
        self.observation_space = spaces.Dict(observation_spaces)

        self._frame: np.ndarray | None = None
        self._goal: np.ndarray | None = None
        self._steps_since_goal = 0
        # reward_type "shaped": Φ of the state the last observation showed, and whether the
        # step that led there still owes the change of a dream installed after it.
        self._potential: float | None = None
        self._refresh_owed = False
        self._completed: list[str] = []
        self._generator = torch.Generator()
        self._view_renderer: KitchenRenderer | None = None

    # -- subgoals ----------------------------------------------------------------------

    def goal_due(self) -> bool:
        """Is a new subgoal owed now? At reset, then every ``goal_interval`` steps; every
        step for ``goal_source="current"``, whose goal is the current frame I_t."""
        if self.goal_source == "none":
            return False
        if self.goal_source == "current":
            return True
        return self._goal is None or self._steps_since_goal >= self.goal_interval

    def current_task(self) -> str | None:
        """The first requested task that is not done yet (None once all are done)."""
        return next((task for task in self.tasks if task not in self._completed), None)

    def subgoal_task(self) -> str | None:
        """The task the next dream is conditioned on: :meth:`current_task` with
        ``subgoal_condition="task"``, else None (an unconditioned dream)."""
        return self.current_task() if self.subgoal_condition == "task" else None

    def set_goal(self, goal: np.ndarray) -> float:
        """Install a subgoal frame, uint8 (H, W) or (1, H, W), made outside the env.

        Returns the reward that the step just taken still owes for the new dream (0 for
        other rewards, after a reset, or when no step is waiting for its dream): with
        ``reward_type="shaped"`` that step's Φ(s_{t+1}) is of the dream its observation
        shows, which arrives after :meth:`step` returned when a vectorised wrapper
        imagines it; the wrapper adds this to the step's reward."""
        goal = np.asarray(goal, dtype=np.uint8).reshape(1, self.image_size, self.image_size)
        self._goal = goal.copy()
        self._steps_since_goal = 0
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
            self.set_goal(self._frame)
        elif not self.external_imagination:
            task = self.subgoal_task()
            imagined = self.predictor.predict(
                self._frame,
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
        self._goal = None
        self._steps_since_goal = 0
        self._potential = None
        self._refresh_owed = False
        self._completed = []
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
        previous_goal = self._goal
        self._update_frame()
        self._steps_since_goal += 1
        self._completed = list(kitchen_info["episode_task_completions"])
        info = {
            "is_success": len(kitchen_info["episode_task_completions"]) == len(self.tasks),
            "sparse_reward": float(sparse_reward),
            "tasks_completed": list(kitchen_info["episode_task_completions"]),
        }
        if previous_goal is not None:
            info["pixel_distance"] = float(pixel_distance(self._frame, previous_goal))
        if self.reward_type == "shaped":
            reward = self._shaped_reward(float(sparse_reward), bool(terminated))
        else:
            if previous_goal is not None:
                # One code path for the reward: what HER recomputes is what the agent got.
                reward = float(self.compute_reward(self._frame, previous_goal, info))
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
        """Φ = −d(I, Î) of the frame and the dream the observation shows."""
        return -float(pixel_distance(self._frame, self._goal))

    def compute_reward(self, achieved_goal, desired_goal, info) -> np.ndarray:
        """Reward for (batches of) frames, as :meth:`step` computes it: (B,) for
        Stable-Baselines3's ``HerReplayBuffer``. The sparse term, which does not depend
        on the goal frame, is taken from ``info["sparse_reward"]`` when given.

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
        reward = np.zeros(achieved_goal.shape[:-3], np.float32)
        if self.reward_type != "sparse":
            reward -= self.pixel_reward_scale * pixel_distance(achieved_goal, desired_goal)
        if self.reward_type != "pixel":
            reward += self.sparse_reward_scale * _sparse_from_info(info, reward.shape)
        return reward

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        panels = [self._frame[0]] if self.goal_source != "none" else []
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
        if self.renderer is not None:
            self._frame = self.renderer.render_env(self.kitchen)[None]

    def _observation(self, kitchen_obs: dict) -> dict[str, np.ndarray]:
        observation = {}
        if "observation" in self.observation_space.spaces:
            observation["observation"] = np.array(kitchen_obs["observation"], dtype=np.float64)
        if self.goal_source != "none":
            observation["achieved_goal"] = self._frame.copy()
            goal = self._goal if self._goal is not None else self._frame
            observation["desired_goal"] = goal.copy()
        return observation


def _sparse_from_info(info, shape: tuple[int, ...]) -> np.ndarray:
    if info is None:
        return np.zeros(shape, np.float32)
    if isinstance(info, dict):
        return np.full(shape, info.get("sparse_reward", 0.0), np.float32)
    values = [item.get("sparse_reward", 0.0) if item else 0.0 for item in np.ravel(info)]
    return np.asarray(values, np.float32).reshape(shape)


def check_model_fit(model: Any, kwargs: dict[str, Any]) -> None:
    """Raise a ``ValueError`` naming the kwarg when the env ``kwargs`` (the make()
    kwargs of this env) do not fit the subgoal ``model``: its frame size, the render
    preset it was trained on, and for task-conditioned dreams the tasks it knows."""
    size = getattr(model, "image_size", None)
    image_size = kwargs.get("image_size")
    if size is not None and image_size is not None and image_size != size:
        raise ValueError(
            f"image_size={image_size} but the subgoal model imagines {size}x{size} "
            f"frames; leave image_size unset or pass image_size={size}"
        )
    model_preset = getattr(model, "data_config", {}).get("render_preset")
    render_preset = kwargs.get("render_preset")
    if model_preset is not None and render_preset is not None and render_preset != model_preset:
        raise ValueError(
            f"render_preset={render_preset!r} but the subgoal model was trained on "
            f"{model_preset!r} frames; pass render_preset={model_preset!r} or leave it unset"
        )
    vocabulary = getattr(model, "task_vocabulary", None)
    condition = kwargs.get("subgoal_condition", "auto")
    if condition == "auto":
        condition = "task" if vocabulary is not None else "none"
    if kwargs.get("goal_source", "diffusion") != "diffusion" or condition != "task":
        return
    if vocabulary is None:
        raise ValueError(
            "subgoal_condition='task' needs a task-conditioned subgoal model, and this one "
            "was trained without tasks; pass subgoal_condition='none'"
        )
    unknown = [t for t in kwargs.get("tasks_to_complete", DEFAULT_TASKS) if t not in vocabulary]
    if unknown:
        raise ValueError(
            f"the subgoal model was not trained on task(s) {unknown} (it knows {vocabulary}); "
            "pass subgoal_condition='none' to dream without a task"
        )


def subgoal_checkpoint_path(checkpoint: str | None = None) -> Path:
    """The file the env's ``checkpoint`` names: None is the shipped default model; a bare
    file name that is no file here but is one of the shipped models (``checkpoints/``, e.g.
    ``subgoal_cpu.safetensors``, the previous default) is that shipped file, so a config can
    pin a shipped model wherever the project is installed; anything else is a path."""
    if checkpoint is None:
        return DEFAULT_CHECKPOINT
    path = Path(checkpoint)
    if path.name == checkpoint and not path.exists() and shipped_file(checkpoint).is_file():
        return shipped_file(checkpoint)
    return path


def load_subgoal_predictor(
    checkpoint: str | None = None,
    device: str = "cpu",
    sampler: str = DEFAULT_SAMPLER,
    steps: int = DEFAULT_SAMPLER_STEPS,
    precision: str | int = DEFAULT_PRECISION,
    guidance_scale: float = DEFAULT_GUIDANCE_SCALE,
    runtime: str = DEFAULT_RUNTIME,
):
    """The subgoal model at ``checkpoint`` (default: the shipped one; see
    :func:`subgoal_checkpoint_path`), with a clear error when it is not there."""
    from src.diffusion.predictor import SubgoalPredictor

    path = subgoal_checkpoint_path(checkpoint)
    if not path.is_file():
        hint = (
            "the shipped default model is missing from checkpoints/; reinstall from a clone "
            "that has it, or train one (python -m src.cli fit --config configs/diffusion/cpu.yaml)"
            if checkpoint is None
            else "pass checkpoint= a .ckpt from `fit` or a .safetensors export"
        )
        raise FileNotFoundError(f"no subgoal model at {path}: {hint}")
    return SubgoalPredictor.from_checkpoint(
        path,
        device=device,
        sampler=sampler,
        steps=steps,
        precision=str(precision),  # a config's 32 is the precision "32"
        guidance_scale=guidance_scale,
        runtime=runtime,
    )
