import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest

from src.kitchen.gl import configure_headless_gl
from src.kitchen.render import KitchenRenderer
from src.kitchen.state import (
    observation_to_qpos,
    observation_to_qvel,
    qpos_qvel_to_observation,
)
from src.utils.frames import frames_to_unit_range, unit_range_to_frames

gym.register_envs(gymnasium_robotics)


@pytest.fixture(scope="module")
def noiseless_env():
    env = gym.make(
        "FrankaKitchen-v1", robot_noise_ratio=0.0, object_noise_ratio=0.0, disable_env_checker=True
    )
    env.reset(seed=3)
    env.action_space.seed(3)
    for _ in range(8):
        observation, *_ = env.step(env.action_space.sample())
    yield env, observation["observation"]
    env.close()


@pytest.fixture(scope="module")
def renderer():
    with KitchenRenderer(image_size=64, preset="fast") as r:
        yield r


def test_state_mapping_matches_live_sim(noiseless_env):
    env, observation = noiseless_env
    data = env.unwrapped.data
    np.testing.assert_allclose(observation_to_qpos(observation), data.qpos, atol=1e-12)
    np.testing.assert_allclose(observation_to_qvel(observation), data.qvel, atol=1e-12)
    np.testing.assert_allclose(
        qpos_qvel_to_observation(data.qpos, data.qvel), observation, atol=1e-12
    )


def test_state_mapping_rejects_wrong_width():
    with pytest.raises(ValueError, match="59"):
        observation_to_qpos(np.zeros(60))


def test_frame_from_live_env_equals_frame_from_observation(noiseless_env, renderer):
    env, observation = noiseless_env
    from_env = renderer.render_env(env)
    from_observation = renderer.render_observation(observation)
    assert from_env.shape == (64, 64) and from_env.dtype == np.uint8
    np.testing.assert_array_equal(from_env, from_observation)


def test_frame_shows_the_scene(noiseless_env, renderer):
    frame = renderer.render_observation(noiseless_env[1])
    # Not blank, not saturated: the kitchen fills the view with many grey levels.
    assert 40 < frame.mean() < 215
    assert frame.std() > 25
    assert len(np.unique(frame)) > 64
    # Every quarter of the picture has structure (the whole scene is in view).
    for quarter in (frame[:32, :32], frame[:32, 32:], frame[32:, :32], frame[32:, 32:]):
        assert quarter.std() > 10


def test_frames_follow_the_state(noiseless_env, renderer):
    env, observation = noiseless_env
    moved = observation.copy()
    moved[0:7] += 0.5  # swing the arm's joints
    assert (
        np.abs(
            renderer.render_observation(moved).astype(int)
            - renderer.render_observation(observation)
        ).mean()
        > 1
    )


def test_rendering_is_deterministic_and_batched(noiseless_env, renderer):
    observation = noiseless_env[1]
    batch = renderer.render_observations(np.stack([observation, observation]))
    assert batch.shape == (2, 64, 64)
    np.testing.assert_array_equal(batch[0], batch[1])
    np.testing.assert_array_equal(batch[0], renderer.render_observation(observation))


def test_render_size_is_direct():
    with KitchenRenderer(image_size=40, preset="fast") as small:
        frame = small.render_observation(qpos_qvel_to_observation(small.data.qpos, small.data.qvel))
    assert frame.shape == (40, 40)


def test_full_preset_differs_from_fast(noiseless_env):
    observation = noiseless_env[1]
    with KitchenRenderer(32, "full") as full, KitchenRenderer(32, "fast") as fast:
        assert (
            np.abs(
                full.render_observation(observation).astype(int)
                - fast.render_observation(observation)
            ).mean()
            > 1
        )


def test_unknown_preset_and_bad_size():
    with pytest.raises(ValueError, match="preset"):
        KitchenRenderer(32, "ultra")
    with pytest.raises(ValueError, match="image_size"):
        KitchenRenderer(3)


def test_unit_range_round_trip():
    frames = np.arange(256, dtype=np.uint8).reshape(16, 16)
    images = frames_to_unit_range(frames)
    assert images.shape == (1, 16, 16) and images.dtype == np.float32
    assert images.min() == -1.0 and images.max() == 1.0
    np.testing.assert_array_equal(unit_range_to_frames(images), frames)


def test_headless_gl_respects_user_value(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert configure_headless_gl() == "osmesa"
    monkeypatch.delenv("MUJOCO_GL")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert configure_headless_gl() == "egl"
