"""Grayscale frames of FrankaKitchen states, rendered at the target size directly.

The one renderer for training frames and env frames: both go through
:meth:`KitchenRenderer.render_qpos_qvel`, so the diffusion model and the agent see the
same world. It owns a private copy of the kitchen model, so changing its visual quality
never touches a live env's own renderer.
"""

from __future__ import annotations

import atexit
import weakref
from dataclasses import dataclass
from pathlib import Path

import cv2
import gymnasium_robotics
import mujoco
import numpy as np

from src.kitchen.gl import gl_error
from src.kitchen.state import NQ, NV, observation_to_qpos, observation_to_qvel
from src.utils.frames import frames_to_unit_range

KITCHEN_XML = (
    Path(gymnasium_robotics.__file__).parent
    / "envs/assets/kitchen_franka/kitchen_assets/kitchen_env_model.xml"
)

# FrankaKitchen-v1's default free camera (franka_env.DEFAULT_CAMERA_CONFIG).
CAMERA_DISTANCE = 2.2
CAMERA_AZIMUTH = 70.0
CAMERA_ELEVATION = -35.0
CAMERA_LOOKAT = (-0.2, 0.5, 2.0)


@dataclass(frozen=True)
class RenderPreset:
    """Visual quality. The cost of a kitchen frame is the shadow pass and multisampling
    over ≈142k mesh faces, not the pixel count, so ``fast`` drops those."""

    shadows: bool
    reflections: bool
    multisamples: int


RENDER_PRESETS: dict[str, RenderPreset] = {
    "fast": RenderPreset(shadows=False, reflections=False, multisamples=0),
    # What FrankaKitchen-v1's own rgb_array renderer shows (its XML: offsamples 8,
    # shadowsize 4096; MuJoCo's default scene flags: shadows and reflections on).
    "full": RenderPreset(shadows=True, reflections=True, multisamples=8),
}


# GL contexts must be freed while EGL is still up. MuJoCo's EGL module terminates the
# display in an atexit hook that it registers when the first context is made; atexit
# runs hooks last-in first-out, so ours is registered after that, at the first render
# context, and closes the live renderers before EGL goes away.
_LIVE_RENDERERS: weakref.WeakSet[KitchenRenderer] = weakref.WeakSet()
_EXIT_HOOK_REGISTERED = False


def _close_live_renderers() -> None:
    for renderer in list(_LIVE_RENDERERS):
        renderer.close()


def _track(renderer: KitchenRenderer) -> None:
    global _EXIT_HOOK_REGISTERED
    if not _EXIT_HOOK_REGISTERED:
        atexit.register(_close_live_renderers)
        _EXIT_HOOK_REGISTERED = True
    _LIVE_RENDERERS.add(renderer)


def get_preset(name: str) -> RenderPreset:
    if name not in RENDER_PRESETS:
        raise ValueError(f"unknown render preset {name!r}; choose one of {list(RENDER_PRESETS)}")
    return RENDER_PRESETS[name]


def default_camera() -> mujoco.MjvCamera:
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.distance = CAMERA_DISTANCE
    camera.azimuth = CAMERA_AZIMUTH
    camera.elevation = CAMERA_ELEVATION
    camera.lookat[:] = CAMERA_LOOKAT
    return camera


class KitchenRenderer:
    """Render FrankaKitchen states as grayscale ``image_size × image_size`` uint8 frames.

    >>> renderer = KitchenRenderer(image_size=120, preset="fast")
    >>> frame = renderer.render_observation(obs)   # (120, 120) uint8
    >>> frames = renderer.render_observations(episode_obs)   # (T, 120, 120) uint8
    """

    def __init__(self, image_size: int = 120, preset: str = "fast") -> None:
        if not isinstance(image_size, int) or image_size < 8:
            raise ValueError(f"image_size must be an int ≥ 8, got {image_size!r}")
        self.image_size = image_size
        self.preset_name = preset
        self.preset = get_preset(preset)
        self.model = mujoco.MjModel.from_xml_path(str(KITCHEN_XML))
        if self.model.nq != NQ or self.model.nv != NV:
            raise RuntimeError(
                f"kitchen model has nq={self.model.nq}, nv={self.model.nv}; expected {NQ}, {NV}"
            )
        # Multisampling is fixed when the GL context is made, so set it before that.
        self.model.vis.quality.offsamples = self.preset.multisamples
        self.data = mujoco.MjData(self.model)
        try:
            self._renderer = mujoco.Renderer(self.model, height=image_size, width=image_size)
        except Exception as error:  # mujoco raises several types for missing GL
            raise gl_error(error) from error
        self._camera = default_camera()
        _track(self)

    def render_qpos_qvel(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """Frame (H, W) uint8 of the sim state (qpos 30, qvel 29)."""
        if self._renderer is None:
            raise RuntimeError("this KitchenRenderer is closed")
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)
        self._renderer.update_scene(self.data, camera=self._camera)
        flags = self._renderer.scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.preset.shadows
        flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.preset.reflections
        rgb = self._renderer.render()
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)

    def render_observation(self, observation: np.ndarray) -> np.ndarray:
        """Frame (H, W) uint8 of one 59-dim kitchen observation (a dataset step)."""
        return self.render_qpos_qvel(
            observation_to_qpos(observation), observation_to_qvel(observation)
        )

    def render_observations(self, observations: np.ndarray) -> np.ndarray:
        """Frames (T, H, W) uint8 of observations (T, 59)."""
        observations = np.asarray(observations)
        qpos, qvel = observation_to_qpos(observations), observation_to_qvel(observations)
        frames = np.empty((len(observations), self.image_size, self.image_size), np.uint8)
        for i in range(len(observations)):
            frames[i] = self.render_qpos_qvel(qpos[i], qvel[i])
        return frames

    def render_env(self, env) -> np.ndarray:
        """Frame (H, W) uint8 of a live FrankaKitchen env's true (noise-free) sim state."""
        data = env.unwrapped.data
        return self.render_qpos_qvel(data.qpos, data.qvel)

    def render_tensor(self, observation: np.ndarray) -> np.ndarray:
        """The float32 (1, H, W) form in [−1, 1] of :meth:`render_observation`."""
        return frames_to_unit_range(self.render_observation(observation))

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        _LIVE_RENDERERS.discard(self)

    def __enter__(self) -> KitchenRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
