import mujoco
import numpy as np
import pytest
import torch

from src.diffusion.metrics import frame_psnr
from src.kitchen.env import make_franka_kitchen
from src.kitchen.expert import SOLVABLE_TASKS, KitchenExpert
from src.kitchen.gl import configure_headless_gl
from src.kitchen.render import (
    DEFAULT_RENDER_PRESET,
    KITCHEN_XML,
    MESH_CACHE_ENV,
    KitchenRenderer,
    load_or_build_simplified_meshes,
    mesh_cache_key,
)
from src.kitchen.state import (
    observation_to_qpos,
    observation_to_qvel,
    qpos_qvel_to_observation,
)
from src.utils.frames import frames_to_unit_range, unit_range_to_frames

LITE_MIN_PSNR_DB = 28.0  # issue 9's bar for lite against full geometry at 64 px


@pytest.fixture(scope="module", autouse=True)
def private_mesh_cache(tmp_path_factory):
    """Renderers made here cache simplified meshes in a tmp dir, never the user's."""
    cache_dir = tmp_path_factory.mktemp("render_meshes")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(MESH_CACHE_ENV, str(cache_dir))
        yield cache_dir


@pytest.fixture(scope="module")
def expert_observations():
    """A handful of dataset-like states: the arm reaching, kettle and microwave moving."""
    env = make_franka_kitchen(robot_noise_ratio=0.0, object_noise_ratio=0.0)
    expert = KitchenExpert(env, SOLVABLE_TASKS)
    observation, _ = env.reset(seed=1)
    expert.reset(observation, rng=np.random.default_rng(1))
    observations = [observation["observation"]]
    for _ in range(240):
        observation, *_ = env.step(expert.act(observation))
        observations.append(observation["observation"])
    env.close()
    return np.stack(observations[::40])


@pytest.fixture(scope="module")
def lite():
    with KitchenRenderer(image_size=64) as r:
        yield r


def _psnr(frames: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """PSNR (dB) per frame of uint8 frames (N, H, W), as the project scores frames."""

    def unit(images: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(images.astype(np.float64) / 255.0)

    return frame_psnr(unit(frames), unit(reference)).numpy()


@pytest.fixture(scope="module")
def noiseless_env():
    env = make_franka_kitchen(robot_noise_ratio=0.0, object_noise_ratio=0.0)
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


def test_lite_is_the_default_and_lighter(lite):
    assert DEFAULT_RENDER_PRESET == "lite" and lite.preset_name == "lite"
    original = mujoco.MjModel.from_xml_path(str(KITCHEN_XML))
    assert lite.model.mesh_face.shape[0] < 0.2 * original.mesh_face.shape[0]
    assert lite.model.vis.quality.numslices == 8


def test_lite_matches_full_geometry(expert_observations, lite, renderer):
    frames = lite.render_observations(expert_observations)
    reference = renderer.render_observations(expert_observations)  # fast: same lighting
    assert (_psnr(frames, reference) >= LITE_MIN_PSNR_DB).all()


def test_lite_keeps_kinematics(expert_observations, lite):
    original = mujoco.MjModel.from_xml_path(str(KITCHEN_XML))
    assert (lite.model.nq, lite.model.nv, lite.model.nbody) == (
        original.nq,
        original.nv,
        original.nbody,
    )
    original_data = mujoco.MjData(original)
    for observation in expert_observations:
        first = lite.render_observation(observation)
        np.testing.assert_array_equal(first, lite.render_observation(observation))
        original_data.qpos[:] = observation_to_qpos(observation)
        original_data.qvel[:] = observation_to_qvel(observation)
        mujoco.mj_forward(original, original_data)
        np.testing.assert_array_equal(lite.data.xpos, original_data.xpos)
        np.testing.assert_array_equal(lite.data.xquat, original_data.xquat)


def _cache_files(cache_dir):
    return sorted(path.name for path in cache_dir.iterdir())


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        ("garbage", "cannot read"),
        ("truncated", "cannot read"),
        ("stale key", "its key does not match"),
    ],
)
def test_corrupt_mesh_cache_is_rebuilt(tmp_path, damage, reason):
    spec = mujoco.MjSpec.from_file(str(KITCHEN_XML))
    built = load_or_build_simplified_meshes(spec, 0.05, tmp_path)
    (cache_file,) = tmp_path.iterdir()
    if damage == "garbage":
        cache_file.write_bytes(b"not an npz")
    elif damage == "truncated":
        cache_file.write_bytes(cache_file.read_bytes()[:5000])
    else:
        with np.load(cache_file, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
        np.savez(cache_file, **{**arrays, "key": np.array("stale")})
    with pytest.warns(UserWarning, match=f"unusable: {reason}.*rebuilding"):
        rebuilt = load_or_build_simplified_meshes(spec, 0.05, tmp_path)
    assert rebuilt.keys() == built.keys()
    for name, (vertices, faces) in built.items():
        np.testing.assert_array_equal(rebuilt[name][0], vertices)
        np.testing.assert_array_equal(rebuilt[name][1], faces)
    assert _cache_files(tmp_path) == [cache_file.name]
    with np.load(cache_file, allow_pickle=False) as archive:
        assert str(archive["key"]) != "stale"


def test_renderer_rebuilds_corrupt_cache_with_correct_frames(tmp_path, expert_observations, lite):
    with KitchenRenderer(64, "lite", mesh_cache_dir=tmp_path) as first:
        expected = first.render_observations(expert_observations)
    np.testing.assert_array_equal(expected, lite.render_observations(expert_observations))
    (cache_file,) = tmp_path.iterdir()
    cache_file.write_bytes(b"\x00" * 1000)
    with pytest.warns(UserWarning, match="unusable"):
        rebuilt = KitchenRenderer(64, "lite", mesh_cache_dir=tmp_path)
    with rebuilt:
        np.testing.assert_array_equal(rebuilt.render_observations(expert_observations), expected)


def test_failed_cache_write_leaves_no_partial_file(tmp_path, monkeypatch):
    def write_half_then_fail(file, **arrays):
        with open(file, "wb") as partial:
            partial.write(b"PK\x03\x04 half an archive")
        raise OSError("No space left on device")

    monkeypatch.setattr(np, "savez", write_half_then_fail)
    spec = mujoco.MjSpec.from_file(str(KITCHEN_XML))
    with pytest.warns(UserWarning, match="could not write the render mesh cache"):
        meshes = load_or_build_simplified_meshes(spec, 0.05, tmp_path)
    assert meshes and all(len(faces) > 0 for _, faces in meshes.values())
    assert _cache_files(tmp_path) == []


def test_mesh_cache_key_follows_ratio_and_assets(tmp_path):
    spec = mujoco.MjSpec.from_file(str(KITCHEN_XML))
    mesh = next(m for m in spec.meshes if m.name == "link0_viz")
    source = tmp_path / "link0.stl"
    source.write_bytes((KITCHEN_XML.parent / spec.meshdir / mesh.file).read_bytes())
    key = mesh_cache_key({"link0_viz": source}, 0.05)
    assert key != mesh_cache_key({"link0_viz": source}, 0.1)
    source.write_bytes(source.read_bytes() + b"\x00")
    assert key != mesh_cache_key({"link0_viz": source}, 0.05)
