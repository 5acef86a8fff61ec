import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import src.envs  # noqa: F401  (registers DreamerKitchen-v0)
from src.diffusion.predictor import SubgoalPredictor
from src.envs.rewards import pixel_distance, pixel_distance_reward

SIZE = 32


def _make(predictor=None, **kwargs):
    kwargs.setdefault("image_size", SIZE)
    return gym.make("DreamerKitchen-v0", predictor=predictor, max_episode_steps=20, **kwargs)


def test_pixel_distance_on_float_not_uint8():
    dark = np.full((1, 4, 4), 3, np.uint8)
    bright = np.full((1, 4, 4), 5, np.uint8)
    # uint8 subtraction would give 254 for 3 − 5; the distance must be symmetric and small.
    assert pixel_distance(dark, bright) == pytest.approx(2 / 127.5)
    assert pixel_distance(bright, dark) == pytest.approx(2 / 127.5)


def test_pixel_reward_extremes():
    black = np.zeros((1, 8, 8), np.uint8)
    white = np.full((1, 8, 8), 255, np.uint8)
    assert pixel_distance_reward(black, black) == 0
    assert pixel_distance_reward(black, white) == pytest.approx(-2.0)
    middle = np.full((1, 8, 8), 128, np.uint8)
    assert pixel_distance_reward(black, white) < pixel_distance_reward(black, middle) < 0


def test_pixel_distance_batches_and_rejects_bad_input():
    frames = np.random.default_rng(0).integers(0, 256, (5, 1, 8, 8), dtype=np.uint8)
    batched = pixel_distance(frames, frames[::-1])
    assert batched.shape == (5,)
    np.testing.assert_allclose(
        batched, [pixel_distance(a, b) for a, b in zip(frames, frames[::-1], strict=True)]
    )
    with pytest.raises(TypeError):
        pixel_distance(frames.astype(np.float32), frames.astype(np.float32))
    with pytest.raises(ValueError):
        pixel_distance(frames, frames[:, :, :4])


@pytest.mark.parametrize(
    "goal_source,reward_type",
    [
        ("diffusion", "pixel"),
        ("diffusion", "pixel+sparse"),
        ("current", "pixel"),
        ("current", "sparse"),
        ("none", "sparse"),
    ],
)
def test_variants_step_and_pass_the_checker(tiny_predictor, goal_source, reward_type):
    env = _make(tiny_predictor, goal_source=goal_source, reward_type=reward_type)
    check_env(env.unwrapped, skip_render_check=True)
    # SB3 takes any env with compute_reward for a goal env, and checks the reward against
    # the goal of the *next* observation. A "current" goal is renewed every step, so its
    # pixel reward (towards the previous frame) can only match the goal the step had.
    if goal_source != "none" and (goal_source, reward_type) != ("current", "pixel"):
        sb3_check_env(env.unwrapped, warn=False)
    observation, info = env.reset(seed=0)
    assert env.observation_space.contains(observation)
    observation, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert env.observation_space.contains(observation)
    assert {"is_success", "sparse_reward"} <= set(info)
    if goal_source == "none":
        assert set(observation) == {"observation"}
    else:
        assert observation["achieved_goal"].shape == (1, SIZE, SIZE)
        assert observation["desired_goal"].dtype == np.uint8
        assert "pixel_distance" in info
    env.close()


def test_step_reward_equals_compute_reward(tiny_predictor):
    env = _make(
        tiny_predictor, goal_interval=3, reward_type="pixel+sparse", sparse_reward_scale=2.0
    )
    observation, _ = env.reset(seed=1)
    for _ in range(7):
        goal = observation["desired_goal"]
        observation, reward, _, _, info = env.step(env.action_space.sample())
        expected = env.unwrapped.compute_reward(observation["achieved_goal"], goal, info)
        assert reward == pytest.approx(float(expected), abs=1e-6)
    batch = env.unwrapped.compute_reward(
        np.stack([observation["achieved_goal"]] * 4),
        np.stack([observation["desired_goal"]] * 4),
        [info] * 4,
    )
    assert batch.shape == (4,)


def test_her_batched_call_shape(tiny_predictor):
    env = _make(tiny_predictor, goal_source="current")
    frames = np.random.default_rng(0).integers(0, 256, (6, 1, SIZE, SIZE), dtype=np.uint8)
    rewards = env.unwrapped.compute_reward(frames, frames[::-1], [{}] * 6)
    assert rewards.shape == (6,) and rewards.dtype == np.float32
    assert rewards[0] == pytest.approx(-float(pixel_distance(frames[0], frames[-1])))


def test_goal_interval(tiny_predictor):
    env = _make(tiny_predictor, goal_interval=3)
    observation, _ = env.reset(seed=2)
    goals = [observation["desired_goal"]]
    for _ in range(6):
        observation, *_ = env.step(env.action_space.sample())
        goals.append(observation["desired_goal"])
    # Dreams are renewed at steps 0, 3 and 6 and held in between.
    for t, goal in enumerate(goals):
        np.testing.assert_array_equal(goal, goals[t - t % 3])


def test_current_goal_is_the_current_frame_every_step(tiny_predictor):
    env = _make(tiny_predictor, goal_source="current", goal_interval=3)
    renderer = env.unwrapped.renderer
    observation, _ = env.reset(seed=2)
    for _ in range(5):
        true_frame = renderer.render_env(env.unwrapped.kitchen)[None]
        np.testing.assert_array_equal(observation["achieved_goal"], true_frame)
        np.testing.assert_array_equal(observation["desired_goal"], true_frame)
        observation, *_ = env.step(env.action_space.sample())


def test_same_seed_same_episode(tiny_predictor):
    def rollout(seed):
        env = _make(tiny_predictor, goal_interval=2)
        env.action_space.seed(0)
        observation, _ = env.reset(seed=seed)
        out = [observation["desired_goal"]]
        for _ in range(4):
            observation, reward, *_ = env.step(env.action_space.sample())
            out += [observation["desired_goal"], np.float32(reward)]
        return out

    first, again, other = rollout(5), rollout(5), rollout(6)
    for a, b in zip(first, again, strict=True):
        np.testing.assert_array_equal(a, b)
    assert any(not np.array_equal(a, b) for a, b in zip(first, other, strict=True))


def test_image_only_observation(tiny_predictor):
    env = _make(tiny_predictor, include_state=False)
    observation, _ = env.reset(seed=0)
    assert set(observation) == {"achieved_goal", "desired_goal"}


def test_wrong_size_and_bad_kwargs(tiny_predictor):
    with pytest.raises(ValueError, match="32x32"):
        _make(tiny_predictor, image_size=64)
    with pytest.raises(ValueError, match="goal_source"):
        _make(tiny_predictor, goal_source="dream")
    with pytest.raises(ValueError, match="reward_type='sparse'"):
        _make(tiny_predictor, goal_source="none", reward_type="pixel")
    with pytest.raises(ValueError, match="unknown kitchen task"):
        _make(tiny_predictor, tasks_to_complete=["dishes"])
    trained_on_full = SubgoalPredictor(
        tiny_predictor.net, tiny_predictor.noise_scheduler_config, device="cpu", steps=2,
        data_config={"render_preset": "full", "image_size": SIZE},
    )  # fmt: skip
    with pytest.raises(ValueError, match="render_preset='full'"):
        _make(trained_on_full, render_preset="fast")
    env = _make(trained_on_full)  # unset: the model's own preset
    assert env.unwrapped.render_preset == env.unwrapped.renderer.preset_name == "full"
    env.close()
    with pytest.raises(FileNotFoundError, match="no subgoal model"):
        _make(None, checkpoint="/nonexistent/model.safetensors")


class RecordingPredictor:
    """Delegates to a real predictor and records the tasks of every call."""

    def __init__(self, predictor):
        self.predictor = predictor
        self.image_size = predictor.image_size
        self.task_vocabulary = predictor.task_vocabulary
        self.data_config = predictor.data_config
        self.calls = []

    def predict(self, frames, generator=None, tasks=None):
        self.calls.append(None if tasks is None else list(tasks))
        return self.predictor.predict(frames, generator=generator, tasks=tasks)


@pytest.fixture(scope="module")
def conditioned_predictor():
    import torch
    from conftest import TINY_NET

    from src.diffusion.sampling import make_training_scheduler
    from src.diffusion.unet import ConditionalUNet

    torch.manual_seed(0)
    net = ConditionalUNet(**TINY_NET, task_vocabulary=["kettle", "microwave", "light switch"])
    return SubgoalPredictor(net, dict(make_training_scheduler().config), "cpu", steps=1)


def _complete(env, task):
    """Put ``task``'s object at its goal in the sim of a DreamerKitchenEnv: the next step
    counts it done."""
    from gymnasium_robotics.envs.franka_kitchen.kitchen_env import (
        OBS_ELEMENT_GOALS,
        OBS_ELEMENT_INDICES,
    )

    env.kitchen.data.qpos[OBS_ELEMENT_INDICES[task]] = OBS_ELEMENT_GOALS[task]


def test_dreams_follow_the_first_task_not_yet_done(conditioned_predictor):
    recording = RecordingPredictor(conditioned_predictor)
    env = _make(recording, tasks_to_complete=["microwave", "kettle"], goal_interval=1)
    assert env.unwrapped.subgoal_condition == "task"  # auto: the model knows tasks
    env.reset(seed=0)
    env.step(env.action_space.sample())
    assert recording.calls == [["microwave"], ["microwave"]]
    _complete(env.unwrapped, "microwave")
    *_, info = env.step(np.zeros(9))
    assert info["tasks_completed"] == ["microwave"]
    assert recording.calls[-1] == ["kettle"]
    env.reset(seed=1)  # a new episode starts again from the first task
    assert recording.calls[-1] == ["microwave"]
    env.close()

    unconditioned = RecordingPredictor(conditioned_predictor)
    env = _make(unconditioned, subgoal_condition="none")
    env.reset(seed=0)
    assert unconditioned.calls == [None]
    env.close()


def test_task_condition_must_fit_the_model(tiny_predictor, conditioned_predictor):
    with pytest.raises(ValueError, match="trained without tasks"):
        _make(tiny_predictor, subgoal_condition="task")
    assert _make(tiny_predictor).unwrapped.subgoal_condition == "none"
    with pytest.raises(ValueError, match=r"not trained on task\(s\) \['slide cabinet'\]"):
        _make(conditioned_predictor, tasks_to_complete=["kettle", "slide cabinet"])
    with pytest.raises(ValueError, match="subgoal_condition"):
        _make(conditioned_predictor, subgoal_condition="always")


def test_auto_condition_is_resolved_by_the_models_vocabulary(tiny_predictor, conditioned_predictor):
    """One rule for "auto", used by the env, the fit checks and the batched wrapper."""
    from src.envs.frame_models import resolve_condition
    from src.envs.wrappers import make_dreamer_vec_env

    assert resolve_condition("auto", conditioned_predictor) == "task"
    assert resolve_condition("auto", tiny_predictor) == "none"
    assert resolve_condition("auto", None) == "none"
    assert resolve_condition("none", conditioned_predictor) == "none"
    assert resolve_condition("task", tiny_predictor) == "task"  # the fit check refuses it
    with pytest.raises(ValueError, match=r"subgoal_condition must be one of \('auto', "):
        resolve_condition("always", conditioned_predictor)
    for predictor, expected in ((conditioned_predictor, "task"), (tiny_predictor, "none")):
        venv = make_dreamer_vec_env(env_kwargs={"predictor": predictor}, max_episode_steps=5)
        assert venv.get_attr("subgoal_condition") == [expected]
        venv.close()


def test_a_model_without_the_contract_is_refused_by_name(tiny_predictor):
    class SizeOnly:
        image_size = SIZE

        def predict(self, frames, generator=None, tasks=None):
            return tiny_predictor.predict(frames, generator=generator, tasks=tasks)

    with pytest.raises(TypeError, match=r"SizeOnly\) lacks task_vocabulary, data_config: "):
        _make(SizeOnly())


def test_bad_literal_values_are_refused_by_the_config_parser_and_by_the_env(tiny_predictor):
    """The config parser refuses them by the env's annotations; gymnasium.make checks no
    types, so the env refuses them itself, from the same Literal."""
    from typing import get_args, get_type_hints

    from src.envs.dreamer_kitchen import DreamerKitchenEnv
    from src.rl.config import parse_config

    hints = get_type_hints(DreamerKitchenEnv.__init__)
    for key, bad, allowed in (
        ("reward_type", "bogus", ("sparse", "pixel", "pixel+sparse", "shaped")),
        ("goal_source", "dream", ("diffusion", "current", "none")),
        ("subgoal_condition", "always", ("auto", "task", "none")),
    ):
        assert get_args(hints[key]) == allowed
        argv = ["--config", "configs/rl/ppo_dreamer.yaml", f"--env.kwargs.{key}", bad]
        with pytest.raises(ValueError, match=f"env.kwargs.{key} for DreamerKitchenEnv") as error:
            parse_config(argv)
        assert all(repr(value) in str(error.value) for value in allowed)
        assert f"Got value: {bad}" in str(error.value)
        with pytest.raises(ValueError, match=rf"{key} must be one of .*got '{bad}'"):
            _make(tiny_predictor, **{key: bad})


def test_imagination_settings_are_read_from_the_make_kwargs(tiny_models):
    from src.envs.frame_models import ImaginationSettings

    settings = ImaginationSettings.from_env_kwargs(
        {"checkpoint": str(tiny_models[32]), "sampler_steps": 3, "sampler_precision": 32,
         "sampler_runtime": "torch", "goal_interval": 2, "tasks_to_complete": ["kettle"]}
    )  # fmt: skip
    assert settings == ImaginationSettings(
        checkpoint=str(tiny_models[32]), sampler_steps=3, precision=32, runtime="torch"
    )
    predictor = settings.load()
    assert (predictor.steps, predictor.precision, predictor.runtime) == (3, "32", "torch")
    assert predictor.device.type == "cpu"


def test_batched_imagination_passes_each_envs_task(conditioned_predictor):
    from src.envs.wrappers import make_dreamer_vec_env

    recording = RecordingPredictor(conditioned_predictor)
    venv = make_dreamer_vec_env(
        n_envs=2,
        env_kwargs={
            "predictor": recording,
            "goal_interval": 1,
            "tasks_to_complete": ["microwave", "kettle"],
        },
        seed=0,
        max_episode_steps=20,
    )
    venv.reset()
    assert recording.calls == [["microwave", "microwave"]]
    _complete(venv.venv.envs[1].unwrapped, "microwave")
    venv.step(np.zeros((2, 9)))
    assert recording.calls[-1] == ["microwave", "kettle"]
    venv.close()


class CountingPredictor:
    """Delegates to a real predictor and records the batch size of every call."""

    def __init__(self, predictor):
        self.predictor = predictor
        self.image_size = predictor.image_size
        self.task_vocabulary = predictor.task_vocabulary
        self.data_config = predictor.data_config
        self.batches = []

    def predict(self, frames, generator=None, tasks=None):
        self.batches.append(len(frames))
        return self.predictor.predict(frames, generator=generator, tasks=tasks)


def test_vec_env_imagines_in_one_batch(tiny_predictor):
    from src.envs.wrappers import make_dreamer_vec_env

    counting = CountingPredictor(tiny_predictor)
    venv = make_dreamer_vec_env(
        n_envs=3,
        env_kwargs={"predictor": counting, "goal_interval": 2},
        seed=0,
        max_episode_steps=20,
    )
    observations = venv.reset()
    assert counting.batches == [3]
    for _ in range(4):
        observations, rewards, dones, infos = venv.step(np.stack([venv.action_space.sample()] * 3))
        assert rewards.shape == (3,)
    # A new subgoal every 2 steps for all three envs at once: after steps 2 and 4.
    assert counting.batches == [3, 3, 3]
    installed = venv.get_attr("_goal")
    for index in range(3):
        np.testing.assert_array_equal(observations["desired_goal"][index], installed[index])
    venv.close()


def test_flatten_goal_observation(tiny_predictor):
    from src.envs.wrappers import FlattenGoalObservation

    env = FlattenGoalObservation(_make(tiny_predictor))
    observation, _ = env.reset(seed=0)
    assert observation.shape == (59 + SIZE * SIZE,) and observation.dtype == np.float32
    assert env.observation_space.contains(observation)
    assert observation[59:].min() >= -1 and observation[59:].max() <= 1


def test_subprocess_vec_env_shares_one_predictor(tiny_predictor):
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from src.envs.wrappers import VecFlattenGoalObservation, make_dreamer_vec_env

    venv = make_dreamer_vec_env(
        n_envs=2, env_kwargs={"predictor": tiny_predictor}, seed=0, vec_env_cls=SubprocVecEnv,
        max_episode_steps=10,
    )  # fmt: skip
    flat = VecFlattenGoalObservation(venv)
    observations = flat.reset()
    assert observations.shape == (2, 59 + SIZE * SIZE)
    goals = venv.get_attr("_goal")
    np.testing.assert_allclose(
        observations[:, 59:], np.stack(goals).reshape(2, -1) / 127.5 - 1, atol=1e-6
    )
    flat.close()


def test_in_env_imagination_dreams_in_each_subprocess_worker(tiny_models):
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from src.envs.wrappers import BatchedImagination, make_dreamer_vec_env

    def goals_after_reset_and_step(seed: int) -> tuple[np.ndarray, np.ndarray]:
        venv = make_dreamer_vec_env(
            n_envs=2,
            env_kwargs={"checkpoint": str(tiny_models[32]), "sampler_steps": 1},
            seed=seed,
            vec_env_cls=SubprocVecEnv,
            max_episode_steps=10,
            imagination="in_env",
            torch_threads=1,
        )
        try:
            # Each worker holds its own model: no wrapper imagines for it.
            assert not isinstance(venv, BatchedImagination)
            assert venv.get_attr("external_imagination") == [False, False]
            first = venv.reset()["desired_goal"]
            np.testing.assert_array_equal(first, np.stack(venv.get_attr("_goal")))
            venv.step(np.zeros((2, *venv.action_space.shape), np.float32))
            return first, venv.get_attr("_goal")
        finally:
            venv.close()

    first, after = goals_after_reset_and_step(seed=0)
    assert first.shape == (2, 1, SIZE, SIZE) and first.std() > 0
    # Each env's dream noise follows its own seed: the same seed, the same dreams.
    again, _ = goals_after_reset_and_step(seed=0)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first[0], first[1])


def test_make_dreamer_vec_env_rejects_an_unknown_imagination_mode(tiny_predictor):
    from src.envs.wrappers import make_dreamer_vec_env

    with pytest.raises(ValueError, match="imagination must be one of batched, in_env"):
        make_dreamer_vec_env(env_kwargs={"predictor": tiny_predictor}, imagination="gpu")


def test_make_with_no_kwargs_uses_the_shipped_model():
    from src.envs.frame_models import DEFAULT_CHECKPOINT

    assert DEFAULT_CHECKPOINT.is_file(), "the default subgoal model must ship in checkpoints/"
    env = gym.make("DreamerKitchen-v0")
    observation, _ = env.reset(seed=0)
    size = env.unwrapped.predictor.image_size
    assert observation["desired_goal"].shape == (1, size, size)
    assert env.spec.max_episode_steps == 280 and env.unwrapped.tasks == ["kettle"]
    observation, reward, *_ = env.step(env.action_space.sample())
    assert -2.0 <= reward <= 0.0
    env.close()


def test_module_syntax_makes_the_env_without_an_import():
    """And an env that never dreams, in a process with the training entry point loaded,
    leaves diffusers unimported (seconds of start-up in every such process: a sweep's
    ppo_state trials, their workers)."""
    import subprocess
    import sys

    code = (
        "import sys, gymnasium as gym, src.rl.train; "
        "env = gym.make('src.envs:DreamerKitchen-v0', goal_source='current', image_size=32); "
        "print(env.reset(seed=0)[0]['achieved_goal'].shape); "
        "print('diffusers' in sys.modules)"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    )
    shape, diffusers_loaded = result.stdout.strip().splitlines()[-2:]
    assert shape.endswith("(1, 32, 32)") and diffusers_loaded == "False"


def test_bench_env_runs_in_a_tiny_form(tiny_models, capsys):
    import json

    from src.bench.env import main as bench_env

    assert bench_env(["--checkpoint", str(tiny_models[32]), "--steps", "6", "--n_envs", "2"]) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert report["kitchen_sps"] > 0 and report["ratio"] > 0
    assert report["n_envs"] == 2 and report["dreamer_subproc_sps"] > 0
    assert report["render_preset"] == "lite"  # an untrained model records none: the default


def test_env_frames_and_training_frames_come_from_the_same_preset(tiny_predictor):
    from src.data import FramePairDataModule
    from src.kitchen.render import DEFAULT_RENDER_PRESET, KitchenRenderer

    data = FramePairDataModule(image_size=SIZE)
    env = _make(tiny_predictor)  # a model that records no preset: the default
    assert data.spec.render_preset == env.unwrapped.render_preset == DEFAULT_RENDER_PRESET
    observation, _ = env.reset(seed=0)
    with KitchenRenderer(SIZE, data.spec.render_preset) as renderer:
        training_frame = renderer.render_env(env.unwrapped.kitchen)
    np.testing.assert_array_equal(observation["achieved_goal"][0], training_frame)
    env.close()


def test_a_configs_precision_32_read_as_a_number_is_the_precision_32(tiny_models):
    """YAML and the command line read ``sampler_precision: 32`` as the number 32: the rl
    config accepts it, and the env's model then dreams in float32."""
    from src.envs.frame_models import load_subgoal_predictor
    from src.rl.config import parse_config

    config, _ = parse_config(
        ["--config", "configs/rl/ppo_dreamer_input.yaml", "--env.kwargs.sampler_precision", "32"]
    )
    assert config.env.kwargs["sampler_precision"] == 32
    predictor = load_subgoal_predictor(str(tiny_models[32]), precision=32)
    assert predictor.precision == "32"


def test_the_state_only_kitchen_reports_what_dreamer_kitchen_reports(tiny_predictor):
    """One evaluation scores every variant: the state-only env's ``info`` has
    DreamerKitchen-v0's scoring names, with the same values for the same episode."""
    from src.envs.wrappers import make_kitchen_state_env

    tasks = ["microwave", "kettle"]
    state_env = make_kitchen_state_env(tasks, max_episode_steps=20)
    dreamer_env = _make(tiny_predictor, tasks_to_complete=tasks)
    state_env.reset(seed=0)
    dreamer_env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (3, *state_env.action_space.shape))
    for action in actions.astype(np.float32):
        state_info = state_env.step(action)[-1]
        dreamer_info = dreamer_env.step(action)[-1]
        for key in ("is_success", "sparse_reward", "tasks_completed"):
            assert state_info[key] == dreamer_info[key], key
        assert isinstance(state_info["tasks_completed"], list)
    state_env.close()
    dreamer_env.close()


def test_a_bad_kwarg_in_subprocess_workers_is_an_error_line_not_a_dropped_connection():
    """A worker that cannot build its env says why as a command would, and the main
    process says its workers stopped: a user's error, not a ConnectionResetError. In a
    process of its own: workers come from a forkserver, which keeps the stderr of the
    process that started it (pytest's capture would miss a later test's worker)."""
    import subprocess
    import sys

    script = (
        "from stable_baselines3.common.vec_env import SubprocVecEnv\n"
        "from src.envs.wrappers import make_dreamer_vec_env\n"
        "from src.utils.errors import exit_status\n"
        "kwargs = {'goal_source': 'current', 'goal_interval': -3}\n"
        "raise SystemExit(exit_status(lambda: make_dreamer_vec_env(\n"
        "    1, kwargs, vec_env_cls=SubprocVecEnv, max_episode_steps=5)))\n"
    )
    env = {**os.environ, "DREAMER_DEBUG": "0"}
    done = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        env=env,
        timeout=300,
        cwd=Path(__file__).resolve().parents[1],
    )
    assert done.returncode == 2, done.stderr
    assert "error: goal_interval must be an int ≥ 1, got -3" in done.stderr
    assert "error: the env's subprocess workers stopped while building their envs" in done.stderr
    assert "Traceback" not in done.stderr
