"""quickstart's parts: the task steps it reports (play_episodes records them), its dreams
beside the true futures, and a machine without OpenGL answered by an error line that
names the fix."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

from src.data.frame_pairs import FramePairs
from src.quickstart import describe_episode, dream_pairs, psnr, save_dream_preview
from src.rl.playback import play_episodes


class TwoTasks(gym.Env):
    """Does kettle at step 2 and microwave at step 4 of every 5-step episode."""

    observation_space = gym.spaces.Box(-1, 1, (1,))
    action_space = gym.spaces.Box(-1, 1, (1,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(1, np.float32), {}

    def step(self, action):
        self.t += 1
        done = [task for task, at in (("kettle", 2), ("microwave", 4)) if self.t >= at]
        info = {"tasks_completed": done, "is_success": len(done) == 2}
        return np.zeros(1, np.float32), 0.0, False, self.t == 5, info


class StandStill:
    """SB3's ``predict`` signature, acting with zeros."""

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        return np.zeros((1, 1), np.float32), state


def test_play_episodes_records_when_each_task_was_first_done_per_episode():
    env = DummyVecEnv([TwoTasks])
    played = play_episodes(StandStill(), env, 2, seed=0)
    env.close()
    # Each counted from its own episode's start, though the env reports a task done at
    # every step after it was.
    assert played.done_at == [{"kettle": 2, "microwave": 4}] * 2
    assert played.lengths == [5, 5] and played.successes == [1.0, 1.0]
    line = describe_episode({"steps": 280, "done_at": {"kettle": 21}}, ["kettle", "microwave"])
    assert line == "kettle done at step 21; microwave not done in 280 steps"


def test_psnr_of_uint8_frames():
    frame = np.full((1, 4, 4), 100, np.uint8)
    assert psnr(frame, frame)[0] == pytest.approx(100.0)  # an exact copy, capped
    off = frame + np.uint8(51)  # 0.2 of the range everywhere: MSE 0.04
    assert psnr(off, frame)[0] == pytest.approx(-10 * np.log10(0.04))


def _pairs(frames: np.ndarray) -> FramePairs:
    episode = np.repeat([0, 1], len(frames) // 2)
    current = np.array([0, 1, 4, 5])
    return FramePairs(
        frames=frames, frame_episode=episode, current=current, future=current + 2,
        task=np.array([0, 0, -1, 0]), header={"k": 2, "dataset_id": "test/pairs-v0"},
    )  # fmt: skip


def test_dreams_replay_and_lie_beside_the_true_futures(tiny_predictor, tmp_path):
    import imageio.v3 as iio

    rng = np.random.default_rng(0)
    pairs = _pairs(rng.integers(0, 256, (8, 32, 32), dtype=np.uint8))
    dreams = dream_pairs(tiny_predictor, pairs)
    assert dreams.shape == (4, 32, 32) and dreams.dtype == np.uint8
    np.testing.assert_array_equal(dream_pairs(tiny_predictor, pairs), dreams)  # seeded
    path = save_dream_preview(pairs, dreams, tmp_path / "dreams.png", rows=2)
    image = iio.imread(path)
    assert image.shape[0] < image.shape[1] * 1.6  # two rows of three frames


def render_one_frame(argv: list[str]) -> int:
    from src.kitchen.render import KitchenRenderer

    KitchenRenderer(32, "lite").close()
    return 0


def test_a_machine_without_opengl_gets_an_error_line_naming_the_fix(monkeypatch, capsys):
    import src.cli as cli
    from src.kitchen import render

    def no_gl(*args, **kwargs):  # what MuJoCo meets without libEGL
        raise AttributeError("'NoneType' object has no attribute 'eglQueryString'")

    monkeypatch.setattr(render.mujoco, "Renderer", no_gl)
    monkeypatch.setitem(cli.COMMANDS, "frame", (__name__, "render_one_frame", ""))
    assert cli.main(["frame"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: MuJoCo could not create an OpenGL context")
    assert "apt-get install libegl1 libegl-mesa0" in err and "MUJOCO_GL=osmesa" in err
    assert "eglQueryString" in err and "Traceback" not in err
