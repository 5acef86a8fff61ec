"""``DreamerKitchen-v0`` in a frame encoder's latent: goals shown as z, the goal reward and
the shaping potential measured in z, HER's recomputed reward, renders only where needed.

Expected values are computed from what the observations show (or from the encoder on the
frames the env rendered), with the distance written out below in float64 rather than the
env's own ``latent_distance``."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from conftest import record_episode

import src.envs  # noqa: F401  (registers DreamerKitchen-v0)
from src.envs.wrappers import make_dreamer_vec_env

SIZE = 32
GAMMA = 0.9
SCALE = 2.0
INTERVAL = 3


def _distance(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.sqrt(np.sum((a - b) ** 2) / a.shape[-1]))


def _make(predictor, encoder, max_episode_steps: int = 20, **kwargs):
    return gym.make(
        "DreamerKitchen-v0",
        predictor=predictor,
        frame_encoder=encoder,
        image_size=SIZE,
        goal_interval=INTERVAL,
        max_episode_steps=max_episode_steps,
        **kwargs,
    )


def test_latent_goals_are_the_encoders_z_of_frame_and_dream(tiny_predictor, tiny_encoder):
    env = _make(tiny_predictor, tiny_encoder, goal_representation="latent", reward_type="sparse")
    space = env.observation_space
    assert space["desired_goal"].shape == (8,) and space["desired_goal"].dtype == np.float32
    assert space["achieved_goal"].shape == (8,)
    observation, _ = env.reset(seed=0)
    base = env.unwrapped
    np.testing.assert_array_equal(
        observation["achieved_goal"], tiny_encoder.encode(base.current_frame()[None])[0]
    )
    np.testing.assert_array_equal(
        observation["desired_goal"], tiny_encoder.encode(base._goal[None])[0]
    )
    assert not np.allclose(observation["achieved_goal"], observation["desired_goal"])
    env.close()
    env = _make(
        tiny_predictor,
        tiny_encoder,
        goal_representation="latent",
        reward_type="sparse",
        include_achieved_goal=False,
    )
    assert set(env.observation_space.spaces) == {"observation", "desired_goal"}
    env.close()


def test_latent_goal_reward_is_step_and_compute_reward_alike(tiny_predictor, tiny_encoder):
    env = _make(
        tiny_predictor,
        tiny_encoder,
        goal_representation="latent",
        reward_type="pixel+sparse",
        pixel_reward_scale=SCALE,
    )
    observations, rewards, infos, _ = record_episode(env, 2 * INTERVAL + 1, seed=1)
    base = env.unwrapped
    for t, info in enumerate(infos):
        achieved = observations[t + 1]["achieved_goal"]
        desired = observations[t]["desired_goal"]  # the dream the step was taken toward
        expected = info["sparse_reward"] - SCALE * _distance(achieved, desired)
        assert rewards[t] == pytest.approx(expected, abs=1e-5)
        assert info["latent_distance"] == pytest.approx(_distance(achieved, desired), abs=1e-6)
        # What HER recomputes from a stored (achieved, desired) pair is what step paid.
        assert float(base.compute_reward(achieved, desired, info)) == pytest.approx(rewards[t])
    achieved = np.stack([o["achieved_goal"] for o in observations[1:]])
    desired = np.stack([o["desired_goal"] for o in observations[:-1]])
    batch = base.compute_reward(achieved, desired, infos)
    assert batch.shape == (len(infos),)
    np.testing.assert_allclose(batch, rewards, atol=1e-5)
    env.close()


def _latent_potential(encoder, observation) -> float:
    """Φ = −‖z(I) − z(Î)‖₂/√d from a pixel observation's frames."""
    z = encoder.encode(np.stack([observation["achieved_goal"], observation["desired_goal"]]))
    return -_distance(z[0], z[1])


@pytest.mark.parametrize("representation", ["pixels", "latent"])
def test_latent_shaping_telescopes(tiny_predictor, tiny_encoder, representation):
    steps = 3 * INTERVAL  # truncated at the step limit, on a dream refresh
    env = _make(
        tiny_predictor,
        tiny_encoder,
        max_episode_steps=steps,
        reward_type="shaped",
        potential="latent",
        goal_representation=representation,
        shaping_gamma=GAMMA,
        shaping_scale=SCALE,
    )
    observations, rewards, infos, ends = record_episode(env, steps, seed=4)
    env.close()
    assert ends[-1] == (False, True)
    if representation == "latent":
        potentials = [-_distance(o["achieved_goal"], o["desired_goal"]) for o in observations]
    else:
        potentials = [_latent_potential(tiny_encoder, o) for o in observations]
    assert min(abs(p) for p in potentials) > 1e-4
    expected = [
        info["sparse_reward"] + SCALE * (GAMMA * potentials[t + 1] - potentials[t])
        for t, info in enumerate(infos)
    ]
    np.testing.assert_allclose(rewards, expected, atol=1e-5)
    discounts = GAMMA ** np.arange(steps)
    shaped = float(np.sum(discounts * rewards))
    sparse = float(np.sum(discounts * [i["sparse_reward"] for i in infos]))
    telescoped = GAMMA**steps * potentials[-1] - potentials[0]
    assert shaped == pytest.approx(sparse + SCALE * telescoped, abs=1e-5)


def test_a_variant_without_the_current_frame_renders_only_when_it_dreams(
    tiny_predictor, tiny_encoder
):
    env = _make(
        tiny_predictor,
        tiny_encoder,
        goal_representation="latent",
        reward_type="sparse",
        include_achieved_goal=False,
    )
    base = env.unwrapped
    renders = []
    render_env = base.renderer.render_env
    base.renderer.render_env = lambda kitchen: renders.append(1) or render_env(kitchen)
    env.reset(seed=2)
    env.action_space.seed(2)
    for _ in range(2 * INTERVAL):
        env.step(env.action_space.sample())
    # One frame at the reset, one at each of the two refreshes: not one a step.
    assert len(renders) == 3
    env.close()
    pixels = _make(tiny_predictor, None, reward_type="sparse")
    assert pixels.unwrapped._frame_every_step  # the paper's env renders every step
    pixels.close()


def test_latent_options_that_cannot_work_are_refused(tiny_predictor, tiny_encoder):
    with pytest.raises(ValueError, match="potential='latent' is the shaped reward's"):
        _make(tiny_predictor, tiny_encoder, reward_type="pixel", potential="latent")
    with pytest.raises(ValueError, match="goal_source='none'"):
        _make(
            None,
            tiny_encoder,
            goal_source="none",
            reward_type="sparse",
            goal_representation="latent",
        )
    with pytest.raises(ValueError, match="goal_representation must be one of"):
        _make(tiny_predictor, tiny_encoder, goal_representation="z")
    with pytest.raises(ValueError, match="takes 32x32 frames but the env renders 64x64"):
        gym.make(
            "DreamerKitchen-v0",
            goal_source="current",
            reward_type="sparse",
            image_size=64,
            goal_representation="latent",
            frame_encoder=tiny_encoder,
        )

    class NoEncode:
        image_size, latent_dim = SIZE, 8

    with pytest.raises(TypeError, match="lacks encode"):
        _make(tiny_predictor, NoEncode(), goal_representation="latent")
    with pytest.raises(FileNotFoundError, match="no frame encoder at"):
        gym.make(
            "DreamerKitchen-v0",
            goal_source="current",
            reward_type="sparse",
            goal_representation="latent",
            encoder="missing_encoder.safetensors",
        )


def test_latent_env_resumes_exactly(tiny_predictor, tiny_encoder):
    kwargs = dict(goal_representation="latent", reward_type="pixel", max_episode_steps=50)
    env = _make(tiny_predictor, tiny_encoder, **kwargs)
    env.reset(seed=3)
    env.action_space.seed(3)
    for _ in range(INTERVAL + 1):
        env.step(env.action_space.sample())
    state = env.unwrapped.get_state()
    actions = [env.action_space.sample() for _ in range(2 * INTERVAL)]
    first = [env.step(a)[:2] for a in actions]
    other = _make(tiny_predictor, tiny_encoder, **kwargs)
    other.reset(seed=99)
    other.unwrapped.set_state(state)
    second = [other.step(a)[:2] for a in actions]
    for (obs_a, reward_a), (obs_b, reward_b) in zip(first, second, strict=True):
        assert reward_a == reward_b
        for key in obs_a:
            np.testing.assert_array_equal(obs_a[key], obs_b[key])
    env.close()
    other.close()


def test_batched_imagination_shows_the_latent_of_each_envs_dream(tiny_predictor, tiny_encoder):
    class Counting:
        """The tiny encoder, recording the batch size of every call."""

        image_size, latent_dim = tiny_encoder.image_size, tiny_encoder.latent_dim

        def __init__(self):
            self.batches = []

        def encode(self, frames):
            self.batches.append(len(frames))
            return tiny_encoder.encode(frames)

    counting = Counting()
    venv = make_dreamer_vec_env(
        2,
        {
            "predictor": tiny_predictor,
            "frame_encoder": counting,
            "image_size": SIZE,
            "goal_interval": INTERVAL,
            "goal_representation": "latent",
            "reward_type": "pixel",
            "include_achieved_goal": False,
        },
        seed=0,
        max_episode_steps=20,
    )
    observations = venv.reset()
    # Both envs' first dreams were encoded in one batch, where they were dreamed.
    assert counting.batches[-1] == 2
    for _ in range(INTERVAL + 1):
        for index in range(2):
            dream = venv.env_method("get_wrapper_attr", "_goal", indices=[index])[0]
            expected = tiny_encoder.encode(dream[None])[0]
            # Encoded in a batch of two, not alone: the same z up to float rounding.
            np.testing.assert_allclose(
                observations["desired_goal"][index], expected, rtol=1e-5, atol=1e-6
            )
        observations, *_ = venv.step(np.zeros((2, *venv.action_space.shape)))
    assert not np.allclose(observations["desired_goal"][0], observations["desired_goal"][1])
    venv.close()


# -- the latent variants, trained for a few dozen steps on tiny models ------------------

LATENT_VARIANTS = (
    "ppo_image_latent",
    "ppo_dreamer_latent",
    "ppo_dreamer_latent_shaped",
    "sac_her_dreamer_latent",
    "ppo_vision",
    "ppo_vision_dreamer",
)
TINY_RUN = [
    "--env.n_envs", "1", "--env.vec_env", "dummy", "--total_timesteps", "32",
    "--env.max_episode_steps", "8", "--eval.freq", "16", "--eval.episodes", "1",
    "--eval.gif_freq", "0", "--checkpoint_freq", "16", "--progress_bar", "false",
    "--env.kwargs.image_size", "32",
]  # fmt: skip
TINY_ALGO = {
    "ppo": ["--ppo.n_steps", "16", "--ppo.batch_size", "16", "--ppo.n_epochs", "1"],
    "sac": [
        "--sac.learning_starts", "8", "--sac.buffer_size", "200", "--sac.batch_size", "8",
        "--torch_threads", "1",
    ],
}  # fmt: skip


def _latent_args(variant, tiny_models, tiny_encoder_files) -> list[str]:
    from pathlib import Path

    config = Path(__file__).resolve().parents[1] / "configs" / "rl" / f"{variant}.yaml"
    algo = "sac" if variant.startswith("sac") else "ppo"
    args = ["--config", str(config), *TINY_RUN, *TINY_ALGO[algo]]
    args += ["--env.kwargs.encoder", str(tiny_encoder_files[32])]
    if "dreamer" in variant:
        args += ["--env.kwargs.checkpoint", str(tiny_models[32])]
    return args


@pytest.mark.parametrize("variant", LATENT_VARIANTS)
def test_latent_variants_train_and_fingerprint_their_encoder(
    variant, tiny_models, tiny_encoder_files, tmp_path
):
    import json

    from src.rl.evaluations import SAMPLED_COLUMNS, read_evaluations
    from src.rl.train import main
    from src.utils.io import file_sha256

    run_dir = tmp_path / variant
    args = [*_latent_args(variant, tiny_models, tiny_encoder_files), "--eval.sampled", "true"]
    assert main([*args, "--output_dir", str(run_dir)]) == 0
    rows = read_evaluations(run_dir / "evaluations.csv")
    assert [row["step"] for row in rows] == [16, 32]
    assert all(0 <= row[column] <= 1 for row in rows for column in SAMPLED_COLUMNS[:1])
    recorded = json.loads((run_dir / "fingerprint.json").read_text())
    (parts,) = recorded["fingerprints"].values()
    model = parts["model"]
    encoder = tiny_encoder_files[32]
    assert model["encoder_safetensors"] == file_sha256(encoder)
    assert model["encoder_json"] == file_sha256(encoder.with_suffix(".json"))
    assert ("safetensors" in model) == ("dreamer" in variant)  # the subgoal model's


def test_her_relabels_latent_goals_with_the_reward_step_pays(tiny_models, tiny_encoder_files):
    """SAC + HER on latent goals: the replay holds d floats a goal, and every sampled
    reward, real or relabelled, is compute_reward of the sampled (achieved, desired)."""
    from src.rl.config import parse_config
    from src.rl.factories import build_model, make_env, silent_logger

    config, _ = parse_config(
        _latent_args("sac_her_dreamer_latent", tiny_models, tiny_encoder_files)
    )
    venv = make_env(config, 1, seed=0, evaluation=False)
    model = build_model(config, venv)
    model.set_logger(silent_logger())
    model.learn(48)
    buffer = model.replay_buffer
    assert buffer.observations["desired_goal"].shape[-1] == 8  # z, not 32 x 32 frames
    samples = buffer.sample(64)
    achieved = samples.next_observations["achieved_goal"].numpy()
    desired = samples.observations["desired_goal"].numpy()
    expected = venv.env_method("compute_reward", achieved, desired, None, indices=[0])[0]
    np.testing.assert_allclose(samples.rewards.numpy()[:, 0], expected, atol=1e-5)
    # Relabelled: some sampled goals are achieved z's of later steps, not the dreams.
    stored = buffer.observations["desired_goal"][: buffer.pos].reshape(-1, 8)
    relabelled = [not np.isclose(stored, goal, atol=1e-6).all(1).any() for goal in desired]
    assert 0 < sum(relabelled) < len(relabelled)
    venv.close()


def test_an_exported_latent_policy_pins_its_encoder_by_hash(
    tiny_models, tiny_encoder_files, tmp_path
):
    """export_policy records the frame encoder beside the subgoal model, and a policy
    whose encoder file has another hash than the one recorded is refused."""
    import shutil

    from src.rl.evaluate import load_policy
    from src.rl.export_policy import export_policy
    from src.rl.train import main
    from src.utils.io import file_sha256

    run_dir = tmp_path / "run"
    encoder = tmp_path / "encoder.safetensors"  # a copy the test may spoil
    shutil.copy(tiny_encoder_files[32], encoder)
    shutil.copy(tiny_encoder_files[32].with_suffix(".json"), encoder.with_suffix(".json"))
    args = _latent_args("ppo_dreamer_latent", tiny_models, tiny_encoder_files)
    args[args.index(str(tiny_encoder_files[32]))] = str(encoder)
    assert main([*args, "--output_dir", str(run_dir)]) == 0
    out = tmp_path / "policy.zip"
    written = export_policy(run_dir, out)
    assert written["frame_encoder"] == {
        encoder.name: file_sha256(encoder),
        encoder.with_suffix(".json").name: file_sha256(encoder.with_suffix(".json")),
    }
    text = out.with_suffix(".yaml").read_text()
    assert f"# sha256 {file_sha256(encoder)} {encoder.name}" in text
    load_policy(out, seed=0)[1].close()  # the recorded files: it plays
    # Quickstart shows it as it shows the shipped agent: current | imagined, in pixels,
    # though the policy reads the dream as the encoder's z (the shipping protocol's demo).
    from src.quickstart import policy_rollout

    gif = tmp_path / "rollout.gif"
    shown = policy_rollout(gif, out, seed=0)
    assert len(shown["episodes"]) == 1
    import imageio.v3 as iio

    first = iio.imread(gif, index=0)
    height, width = first.shape[:2]
    assert width == 2 * height  # current | imagined, side by side
    assert first[:, width // 2 :].std() > 0  # the dream's pixels, not a blank panel
    encoder.write_bytes(encoder.read_bytes()[:-4] + b"\0\0\0\0")
    with pytest.raises(ValueError, match="the frame encoder file .* has sha256"):
        load_policy(out, seed=0)
