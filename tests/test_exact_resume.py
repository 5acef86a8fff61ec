"""Exact resume: a run killed at a checkpoint and resumed is the run that was never
stopped, bit for bit: its evaluations, its rollout statistics, its weights and
optimizer state, its normalisation statistics."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3.common.save_util import load_from_zip_file
from test_rl import TINY_SAC_THREADS

from src.rl.evaluations import EVALUATIONS_CSV, read_evaluations
from src.rl.runs.checkpoints import load_latest_checkpoint
from src.rl.train import main
from src.utils.state_file import load_state, save_state

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs" / "rl"
# Episodes end inside rollouts and between checkpoints: a resume lands mid-episode.
COMMON = [
    "--eval.gif_freq", "0",
    "--checkpoint_freq", "256",
    "--progress_bar", "false",
    "--ppo.batch_size", "64",
    "--ppo.n_epochs", "2",
]  # fmt: skip


def _ppo_state(run_dir: Path) -> list[str]:
    return [
        "--config", str(CONFIGS / "ppo_state.yaml"), *COMMON,
        "--env.n_envs", "1", "--env.vec_env", "dummy",
        "--env.max_episode_steps", "50",
        "--total_timesteps", "1024", "--ppo.n_steps", "128",
        "--eval.freq", "512", "--eval.episodes", "2",
        "--output_dir", str(run_dir),
    ]  # fmt: skip


def _ppo_dreamer(run_dir: Path, model: Path) -> list[str]:
    # The shipped layout: 2 envs in 2 worker processes, each dreaming with its own copy
    # of the model; evaluations sample their actions, as the shipped agent's config does.
    return [
        "--config", str(CONFIGS / "ppo_dreamer.yaml"), *COMMON,
        "--env.n_envs", "2", "--env.vec_env", "subproc",
        "--env.kwargs.checkpoint", str(model), "--env.kwargs.sampler_steps", "1",
        "--env.max_episode_steps", "40",
        "--total_timesteps", "768", "--ppo.n_steps", "64",
        "--eval.freq", "384", "--eval.episodes", "1", "--eval.deterministic", "false",
        "--output_dir", str(run_dir),
    ]  # fmt: skip


def _kill_after_checkpoint(args: list[str], run_dir: Path, step: int) -> int:
    """Run ``args`` in a process of its own and SIGKILL it once it has saved a checkpoint
    at ``step`` or later; the step of the checkpoint it left."""
    pointer = run_dir / "checkpoints" / "latest.json"
    process = subprocess.Popen(
        [sys.executable, "-m", "src.cli", "rl", *args],
        cwd=ROOT,
        env={**os.environ, "OMP_NUM_THREADS": os.environ.get("OMP_NUM_THREADS", "1")},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        while process.poll() is None:
            try:
                if json.loads(pointer.read_text())["step"] >= step:
                    process.kill()
                    break
            except (FileNotFoundError, json.JSONDecodeError):
                pass  # not written yet (the pointer is replaced atomically)
            time.sleep(0.02)
        _, stderr = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == -9, stderr.decode()[-2000:]  # killed, not finished
    return load_latest_checkpoint(run_dir)["step"]


def _tensors_equal(a, b, where: str) -> None:
    if isinstance(a, torch.Tensor):
        assert torch.equal(a, b), where
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _tensors_equal(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for index, (x, y) in enumerate(zip(a, b, strict=True)):
            _tensors_equal(x, y, f"{where}[{index}]")
    else:
        assert a == b, where


def _assert_same_run(straight: Path, resumed: Path) -> None:
    def rows(run_dir):  # less the wall-clock, which no two runs share
        return [
            {key: value for key, value in row.items() if key != "wall_clock_s"}
            for row in read_evaluations(run_dir / EVALUATIONS_CSV)
        ]

    assert rows(resumed) == rows(straight)
    a, b = load_latest_checkpoint(straight), load_latest_checkpoint(resumed)
    assert a["step"] == b["step"]
    # Rollout statistics: the window of last episodes they average (less their times).
    for entry in (a, b):
        for info in entry["episodes"]["infos"]:
            info.pop("t")
    assert a["episodes"] == b["episodes"]
    _, params_a, _ = load_from_zip_file(a["model"], load_data=False)
    _, params_b, _ = load_from_zip_file(b["model"], load_data=False)
    _tensors_equal(params_a, params_b, "params")  # policy and optimizer state dicts
    assert ("normalization" in a) == ("normalization" in b)
    if "normalization" in a:
        with np.load(a["normalization"]) as x, np.load(b["normalization"]) as y:
            assert x.files == y.files
            for name in x.files:
                np.testing.assert_array_equal(x[name], y[name], err_msg=name)


@pytest.mark.slow
def test_ppo_state_killed_and_resumed_is_the_uninterrupted_run(tmp_path):
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    assert main(_ppo_state(straight)) == 0
    killed_at = _kill_after_checkpoint(_ppo_state(resumed), resumed, 384)
    assert 384 <= killed_at < 1024
    assert main([*_ppo_state(resumed), "--resume", "true"]) == 0
    _assert_same_run(straight, resumed)


@pytest.mark.slow
def test_ppo_dreamer_killed_and_resumed_is_the_uninterrupted_run(tiny_models, tmp_path):
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    assert main(_ppo_dreamer(straight, tiny_models[32])) == 0
    killed_at = _kill_after_checkpoint(_ppo_dreamer(resumed, tiny_models[32]), resumed, 384)
    assert 384 <= killed_at < 768
    assert main([*_ppo_dreamer(resumed, tiny_models[32]), "--resume", "true"]) == 0
    _assert_same_run(straight, resumed)


@pytest.mark.parametrize(
    "variant", ["sac_state", "sac_her_dreamer", "sac_dreamer_shaped", "sac_her_dreamer_latent"]
)
def test_sac_split_at_a_checkpoint_is_the_uninterrupted_run(
    variant, tiny_models, tiny_encoder_files, tmp_path
):
    """SAC resumes exactly with its replay buffer (HER's with the episode in progress
    open, the dreams' batched generator with it; under the shaped reward, the refresh
    charges of the episodes under way, which their logged returns include): run to 96
    steps and on to 160 from that checkpoint, against 160 straight."""
    config, model = variant, []
    if variant != "sac_state":
        model = ["--env.kwargs.checkpoint", str(tiny_models[32]), "--env.kwargs.sampler_steps", "1"]
    if variant == "sac_dreamer_shaped":  # HER cannot recompute the shaped reward
        config = "sac_her_dreamer"
        model += ["--sac.her", "false", "--env.kwargs.reward_type", "shaped"]
    if variant == "sac_her_dreamer_latent":  # latent goals in the replay and the env state
        model += ["--env.kwargs.encoder", str(tiny_encoder_files[32])]

    def args(run_dir: Path, steps: int) -> list[str]:
        return [
            "--config", str(CONFIGS / f"{config}.yaml"), *model,
            "--env.n_envs", "1", "--env.vec_env", "dummy",
            "--env.max_episode_steps", "20",
            "--total_timesteps", str(steps),
            "--eval.freq", "32", "--eval.episodes", "1", "--eval.gif_freq", "0",
            "--checkpoint_freq", "32", "--progress_bar", "false",
            "--sac.learning_starts", "24", "--sac.buffer_size", "400", "--sac.batch_size", "16",
            *TINY_SAC_THREADS,
            "--output_dir", str(run_dir),
        ]  # fmt: skip

    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    assert main(args(straight, 160)) == 0
    assert main(args(resumed, 96)) == 0
    assert main([*args(resumed, 160), "--resume", "true"]) == 0
    _assert_same_run(straight, resumed)


def test_a_checkpoint_without_the_run_state_is_not_resumed(tiny_models, tmp_path, capsys):
    """A checkpoint of a version that kept only the weights (no envs, no generators)
    would go on as some other run: refused, with what to do instead."""
    run_dir = tmp_path / "run"
    args = _ppo_state(run_dir)
    args[args.index("--total_timesteps") + 1] = "128"
    assert main(args) == 0
    pointer = run_dir / "checkpoints" / "latest.json"
    entry = json.loads(pointer.read_text())
    del entry["run_state"]
    pointer.write_text(json.dumps(entry))
    capsys.readouterr()
    assert main([*args, "--total_timesteps", "256", "--resume", "true"]) == 2
    err = capsys.readouterr().err
    assert "did not save the envs' and random generators' state" in err
    assert "start a new run" in err and "Traceback" not in err


def test_a_run_state_of_another_layout_is_refused(tmp_path, capsys):
    run_dir = tmp_path / "run"
    args = _ppo_state(run_dir)
    args[args.index("--total_timesteps") + 1] = "128"
    assert main(args) == 0
    state_path = load_latest_checkpoint(run_dir)["run_state"]
    state = load_state(state_path)
    state["vec_env"][-1]["state"]["envs"].append(state["vec_env"][-1]["state"]["envs"][0])
    save_state(state, state_path)
    capsys.readouterr()
    assert main([*args, "--total_timesteps", "256", "--resume", "true"]) == 2
    assert "saved with another env.n_envs" in capsys.readouterr().err


def test_state_files_round_trip_without_pickle(tmp_path):
    state = {
        "big": 2**100,
        "none": None,
        "nested": [{"a": np.arange(3, dtype=np.uint32)}, (1.5, "x", True)],
        "scalar": np.float32(0.25),
    }
    path = tmp_path / "state.npz"
    save_state(state, path)
    loaded = load_state(path)
    assert loaded["big"] == 2**100 and loaded["none"] is None and loaded["scalar"] == 0.25
    np.testing.assert_array_equal(loaded["nested"][0]["a"], np.arange(3, dtype=np.uint32))
    assert loaded["nested"][1] == [1.5, "x", True]
    with np.load(path, allow_pickle=False) as raw:  # plain arrays only
        assert all(raw[name].dtype != object for name in raw.files)
    with pytest.raises(TypeError, match="cannot store a set"):
        save_state({"tasks": {"kettle"}}, tmp_path / "bad.npz")


def test_a_saved_state_of_other_layers_is_refused_before_anything_is_put_back():
    """The env's wrappers and the VecEnv's layers are checked by one rule: saved layer
    types that are not the stack's are a ValueError naming both, and nothing is set."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from src.envs.env_state import set_env_state
    from src.rl.runs.resume_state import restore_vec_env_state

    env = gym.make("CartPole-v1")
    saved = [{"type": "TimeLimit", "state": {}}, {"type": "CartPoleEnv", "state": {}}]
    with pytest.raises(ValueError, match=r"of the wrappers \['TimeLimit', 'CartPoleEnv'\]"):
        set_env_state(env, saved)
    venv = VecNormalize(DummyVecEnv([lambda: gym.make("CartPole-v1")]))
    returns = venv.returns.copy()
    saved = [{"type": "VecNormalize", "state": {"returns": returns + 1}}]
    with pytest.raises(ValueError, match=r"VecEnv layers \['VecNormalize'\], this run's env "):
        restore_vec_env_state(venv, saved)
    assert np.array_equal(venv.returns, returns)


def test_refresh_charges_of_another_env_count_are_refused(tiny_predictor):
    """A BatchedImagination state with the charges of another number of envs names
    env.n_envs; one from before the charges were kept resumes with none owed."""
    from src.envs.env_state import ResumableEnv
    from src.envs.wrappers import make_dreamer_vec_env
    from src.rl.runs.resume_state import restore_vec_env_state, vec_env_state

    kwargs = {"predictor": tiny_predictor, "image_size": 32, "reward_type": "shaped"}
    venv = make_dreamer_vec_env(
        2, {**kwargs, "shaping_gamma": 0.9}, max_episode_steps=10, wrapper_class=ResumableEnv
    )
    venv.reset()
    states = vec_env_state(venv)
    states[0]["state"]["charged"] = np.zeros(3)
    with pytest.raises(ValueError, match="refresh charges of 3 envs, this run has 2: saved "):
        restore_vec_env_state(venv, states)
    venv.charged[:] = 1.0
    del states[0]["state"]["charged"]
    restore_vec_env_state(venv, states)
    assert np.array_equal(venv.charged, np.zeros(2))
    venv.close()


def test_a_dreamer_envs_state_round_trips_to_the_same_next_steps(tiny_predictor, tmp_path):
    """``get_state`` in the middle of an episode, through a state file, ``set_state`` into
    another env of the same kwargs (after an episode of its own): the same observations,
    rewards and ends as the env it came from, dreams and shaped-reward potentials too.
    Its keys are those of the checkpoints written before the env owned its state."""
    import gymnasium as gym

    import src.envs  # noqa: F401  (registers DreamerKitchen-v0)

    kwargs = {
        "predictor": tiny_predictor, "image_size": 32, "goal_interval": 3,
        "reward_type": "shaped", "shaping_gamma": 0.9, "max_episode_steps": 30,
    }  # fmt: skip
    source, target = (
        gym.make("DreamerKitchen-v0", **kwargs),
        gym.make("DreamerKitchen-v0", **kwargs),
    )
    actions = np.random.default_rng(0).uniform(-1, 1, (12, *source.action_space.shape))
    source.reset(seed=3)
    for action in actions[:4].astype(np.float32):  # a resume lands between two dreams
        source.step(action)
    state = source.unwrapped.get_state()
    # The keys of the checkpoints written before the env owned its state, and the two
    # latents added since, which an older state lacks (and set_state then takes as None).
    assert set(state) == {
        "_frame", "_goal", "_steps_since_goal", "_potential", "_refresh_owed", "_completed",
        "np_random", "np_random_seed", "generator", "kitchen",
        "_frame_latent", "_goal_latent",
    }  # fmt: skip
    older = {k: v for k, v in state.items() if k not in ("_frame_latent", "_goal_latent")}
    gym.make("DreamerKitchen-v0", **kwargs).unwrapped.set_state(older)
    assert state["_steps_since_goal"] == 1 and state["_potential"] is not None
    save_state(state, tmp_path / "env.npz")
    target.reset(seed=99)
    target.step(actions[-1].astype(np.float32))
    target.unwrapped.set_state(load_state(tmp_path / "env.npz"))
    for action in actions[4:].astype(np.float32):
        expected, got = source.step(action), target.step(action)
        for key in expected[0]:
            np.testing.assert_array_equal(got[0][key], expected[0][key], err_msg=key)
        assert got[1:4] == expected[1:4]
        assert got[4] == expected[4]
    # The next episode's seed comes from the restored generator too.
    np.testing.assert_array_equal(
        source.reset()[0]["desired_goal"], target.reset()[0]["desired_goal"]
    )
    source.close()
    target.close()
