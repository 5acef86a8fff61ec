"""``reward_type="shaped"``: the sparse reward plus λ(γΦ(s') − Φ(s)), Φ = −d(I, Î).

Every expected value here is computed from the frames and dreams the observations show,
with a distance written out below rather than the env's own ``pixel_distance``."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from conftest import load_analysis_script, record_episode

import src.envs  # noqa: F401  (registers DreamerKitchen-v0)

SIZE = 32
GAMMA = 0.9  # far from 1, so a Φ that is off by one step does not hide in γ ≈ 1
SCALE = 2.0
SPARSE_SCALE = 1.5
INTERVAL = 3
CONFIGS = Path(__file__).resolve().parents[1] / "configs" / "rl"


def _potential(observation: dict[str, np.ndarray]) -> float:
    """−‖I − Î‖₂ / √(H·W) on frames mapped to [−1, 1], in float64."""
    frame = observation["achieved_goal"].astype(np.float64) / 127.5 - 1
    dream = observation["desired_goal"].astype(np.float64) / 127.5 - 1
    return -float(np.sqrt(np.sum((frame - dream) ** 2) / frame.size))


def _make(predictor, max_episode_steps: int, **kwargs):
    return gym.make(
        "DreamerKitchen-v0",
        predictor=predictor,
        image_size=SIZE,
        goal_interval=INTERVAL,
        reward_type="shaped",
        shaping_gamma=GAMMA,
        shaping_scale=SCALE,
        sparse_reward_scale=SPARSE_SCALE,
        max_episode_steps=max_episode_steps,
        **kwargs,
    )


def _complete_kettle(env) -> None:
    """Put the kettle at its goal in the sim: the next step counts it done."""
    from gymnasium_robotics.envs.franka_kitchen.kitchen_env import (
        OBS_ELEMENT_GOALS,
        OBS_ELEMENT_INDICES,
    )

    env.kitchen.data.qpos[OBS_ELEMENT_INDICES["kettle"]] = OBS_ELEMENT_GOALS["kettle"]


def _record(env, steps: int, seed: int, complete_at: int | None = None):
    """One episode (:func:`conftest.record_episode`), the kettle completed in the sim
    before step ``complete_at`` when given."""

    def complete(t: int) -> None:
        if t == complete_at:
            _complete_kettle(env.unwrapped)

    return record_episode(env, steps, seed, before_step=complete)


def _expected(observations, infos, ends) -> list[float]:
    """sparse + λ(γΦ(s_{t+1}) − Φ(s_t)), Φ(s_{t+1}) = 0 where the step terminated."""
    expected = []
    for t, info in enumerate(infos):
        terminated = ends[t][0]
        next_potential = 0.0 if terminated else _potential(observations[t + 1])
        shaping = GAMMA * next_potential - _potential(observations[t])
        expected.append(SPARSE_SCALE * info["sparse_reward"] + SCALE * shaping)
    return expected


def test_shaped_return_is_the_sparse_return_plus_the_telescoped_potentials(tiny_predictor):
    steps = 3 * INTERVAL  # truncated at the step limit, on a dream refresh
    env = _make(tiny_predictor, steps)
    observations, rewards, infos, ends = _record(env, steps, seed=4)
    env.close()
    assert len(rewards) == steps and ends[-1] == (False, True)
    np.testing.assert_allclose(rewards, _expected(observations, infos, ends), atol=1e-5)
    discounts = GAMMA ** np.arange(steps)
    shaped_return = float(np.sum(discounts * rewards))
    sparse_return = float(np.sum(discounts * [SPARSE_SCALE * i["sparse_reward"] for i in infos]))
    telescoped = GAMMA**steps * _potential(observations[-1]) - _potential(observations[0])
    assert shaped_return == pytest.approx(sparse_return + SCALE * telescoped, abs=1e-5)


def test_truncation_keeps_the_real_potential(tiny_predictor):
    steps = 4
    env = _make(tiny_predictor, steps)
    observations, rewards, infos, ends = _record(env, steps, seed=5)
    env.close()
    assert ends[-1] == (False, True)
    last = _potential(observations[-1])
    assert last < -1e-3  # a Φ of 0 here would be the terminal one
    expected = SCALE * (GAMMA * last - _potential(observations[-2]))
    assert rewards[-1] == pytest.approx(expected + SPARSE_SCALE * infos[-1]["sparse_reward"])


def test_termination_zeroes_the_potential(tiny_predictor):
    env = _make(tiny_predictor, 50)
    observations, rewards, infos, ends = _record(env, 50, seed=6, complete_at=4)
    env.close()
    assert ends[-1] == (True, False) and len(rewards) == 5
    assert infos[-1]["sparse_reward"] == 1.0
    # The terminal observation still shows a frame and a dream, at a distance: Φ = 0 is
    # the episode's end, not that distance.
    assert _potential(observations[-1]) < -1e-3
    expected = SPARSE_SCALE * 1.0 - SCALE * _potential(observations[-2])
    assert rewards[-1] == pytest.approx(expected, abs=1e-5)


def test_a_refresh_step_is_charged_exactly_the_change_of_dream(tiny_predictor):
    steps = 2 * INTERVAL + 1
    env = _make(tiny_predictor, steps + 1)
    observations, rewards, infos, ends = _record(env, steps, seed=7)
    env.close()
    for t in range(steps):
        before, after = observations[t], observations[t + 1]
        # Φ of the new frame against the dream the step started with: what the step would
        # pay had the dream stayed.
        kept = _potential({**after, "desired_goal": before["desired_goal"]})
        charge = rewards[t] - SPARSE_SCALE * infos[t]["sparse_reward"]
        charge -= SCALE * (GAMMA * kept - _potential(before))
        refreshed = (t + 1) % INTERVAL == 0
        assert refreshed != np.array_equal(before["desired_goal"], after["desired_goal"])
        change = SCALE * GAMMA * (_potential(after) - kept)
        assert charge == pytest.approx(change if refreshed else 0.0, abs=1e-5)
        if refreshed:
            assert abs(change) > 1e-3


def test_batched_imagination_charges_the_refresh_to_the_step_before(tiny_predictor):
    """Dreams imagined outside the envs arrive after their step: BatchedImagination adds
    the step's charge for them, truncation is scored on the terminal observation, and the
    episode return the Monitor reports (SB3's ep_rew_mean) is the sum of these rewards."""
    from src.envs.wrappers import make_dreamer_vec_env

    steps = 2 * INTERVAL  # truncated on a refresh: the terminal view keeps its old dream
    venv = make_dreamer_vec_env(
        n_envs=2,
        env_kwargs={
            "predictor": tiny_predictor,
            "image_size": SIZE,
            "goal_interval": INTERVAL,
            "reward_type": "shaped",
            "shaping_gamma": GAMMA,
            "shaping_scale": SCALE,
            "sparse_reward_scale": SPARSE_SCALE,
        },
        seed=8,
        max_episode_steps=steps,
    )
    observations = venv.reset()
    venv.action_space.seed(8)
    returns = np.zeros(2)
    for t in range(steps):
        before = [{k: v[i] for k, v in observations.items()} for i in range(2)]
        observations, rewards, dones, infos = venv.step(
            np.stack([venv.action_space.sample() for _ in range(2)])
        )
        returns += rewards
        for i in range(2):
            if dones[i]:
                assert infos[i]["episode"]["r"] == pytest.approx(returns[i], abs=1e-4)
                returns[i] = 0.0
            after = infos[i].get("terminal_observation")
            if after is None:
                after = {k: v[i] for k, v in observations.items()}
            assert dones[i] == (t == steps - 1)
            expected = SPARSE_SCALE * infos[i]["sparse_reward"]
            expected += SCALE * (GAMMA * _potential(after) - _potential(before[i]))
            assert rewards[i] == pytest.approx(expected, abs=1e-5)
    venv.close()


def test_a_monitor_csv_of_batched_shaped_dreams_is_refused(tiny_predictor, tmp_path):
    """Monitor writes its CSV row inside the env, before BatchedImagination adds the
    refresh charges: that file's returns would not be what the agent was paid."""
    from src.envs.wrappers import make_dreamer_vec_env

    kwargs = {"predictor": tiny_predictor, "reward_type": "shaped", "shaping_gamma": GAMMA}
    with pytest.raises(ValueError, match="imagination='in_env'"):
        make_dreamer_vec_env(env_kwargs=kwargs, monitor_dir=str(tmp_path))
    assert not list(tmp_path.iterdir())
    # Without the charges (another reward) the CSV is the returns, and is written.
    venv = make_dreamer_vec_env(
        env_kwargs={**kwargs, "reward_type": "sparse"}, monitor_dir=str(tmp_path)
    )
    venv.close()
    assert list(tmp_path.glob("*.monitor.csv"))


def test_her_compute_reward_refuses_the_shaped_reward(tiny_predictor):
    env = _make(tiny_predictor, 5)
    observation, _ = env.reset(seed=0)
    frames = observation["achieved_goal"][None]
    with pytest.raises(ValueError, match="cannot recompute reward_type='shaped'"):
        env.unwrapped.compute_reward(frames, frames, [{}])
    env.close()


def test_shaped_needs_a_discount_and_a_dream(tiny_predictor):
    with pytest.raises(ValueError, match="needs shaping_gamma"):
        gym.make("DreamerKitchen-v0", predictor=tiny_predictor, reward_type="shaped")
    with pytest.raises(ValueError, match="needs goal_source='diffusion'"):
        gym.make(
            "DreamerKitchen-v0", goal_source="current", reward_type="shaped", shaping_gamma=0.9
        )


def _shaped_config(tiny_models, *extra: str):
    from src.rl.config import parse_config

    return parse_config(
        [
            "--config",
            str(CONFIGS / "ppo_dreamer_input.yaml"),
            "--env.kwargs.reward_type",
            "shaped",
            "--env.kwargs.checkpoint",
            str(tiny_models[32]),
            "--env.kwargs.sampler_steps",
            "1",
            *extra,
        ]
    )[0]


def test_the_env_discounts_with_the_agents_gamma(tiny_models):
    from src.rl.factories import make_env

    config = _shaped_config(tiny_models, "--ppo.gamma", "0.93")
    venv = make_env(config, 1, seed=0, evaluation=True)
    assert venv.get_attr("shaping_gamma") == [0.93]
    venv.close()
    with pytest.raises(ValueError, match="env.kwargs.shaping_gamma is not allowed"):
        _shaped_config(tiny_models, "--env.kwargs.shaping_gamma", "0.5")


def test_her_refuses_the_shaped_reward_in_the_config(tiny_models):
    from src.rl.config import parse_config

    with pytest.raises(ValueError, match="sac.her relabels rewards"):
        parse_config(
            [
                "--config",
                str(CONFIGS / "sac_her_dreamer.yaml"),
                "--env.kwargs.reward_type",
                "shaped",
                "--env.kwargs.checkpoint",
                str(tiny_models[32]),
            ]
        )


def test_reward_alignment_scores_the_same_episodes_by_either_reward(
    tiny_models, tmp_path, monkeypatch, capsys
):
    import json
    import sys

    from src.rl.config import parse_config

    module = load_analysis_script("reward_alignment")
    _, dumped = parse_config(
        [
            "--config",
            str(CONFIGS / "ppo_dreamer.yaml"),
            "--env.kwargs.checkpoint",
            str(tiny_models[32]),
            "--env.kwargs.sampler_steps",
            "1",
            "--env.max_episode_steps",
            "8",
        ]
    )
    config = tmp_path / "config.yaml"
    config.write_text(dumped)
    reports = {}
    for reward in ("pixel", "shaped"):
        out = tmp_path / f"{reward}.json"
        argv = ["--config", str(config), "--reward_type", reward, "--episodes", "2"]
        argv += ["--seed", "3", "--out", str(out)]
        monkeypatch.setattr(sys, "argv", ["reward_alignment.py", *argv])
        module.main()
        printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
        assert json.loads(out.read_text()) == printed
        assert printed["reward_type"] == reward
        reports[reward] = {row["behaviour"]: row for row in printed["rows"]}
    assert list(reports["shaped"]) == ["expert", "still", "random"]
    for name, shaped in reports["shaped"].items():
        pixel = reports["pixel"][name]
        # The reward changes nothing an actor sees: the same episodes, other returns.
        for key in ("length", "success", "sparse_return"):
            assert shaped[key] == pixel[key]
        assert shaped["return"] != pixel["return"]
        # The pixel reward holds no sparse term: all of it is the dense part.
        assert pixel["dense_return"] == pytest.approx(pixel["return"])
        assert pixel["return"] < 0 and shaped["dense_abs_per_step"] > 0


def test_shaping_action_ranking_branches_each_step_from_the_same_state(
    tiny_models, tmp_path, monkeypatch, capsys
):
    """Each step of the expert's episode is branched from one restored state: the real
    step pays what the expert's branch paid (else the script stops), the refresh step is
    told apart, and without the restore the check fires."""
    import json
    import sys

    from src.rl.config import parse_config

    module = load_analysis_script("shaping_action_ranking")
    _, dumped = parse_config(
        [
            "--config", str(CONFIGS / "ppo_dreamer_shaped.yaml"),
            "--env.kwargs.checkpoint", str(tiny_models[32]),
            "--env.kwargs.sampler_steps", "1",
            "--env.max_episode_steps", "8",
        ]
    )  # fmt: skip
    config = tmp_path / "config.yaml"
    config.write_text(dumped)
    out = tmp_path / "ranking.json"
    argv = ["--config", str(config), "--episodes", "1", "--random", "2", "--out", str(out)]
    monkeypatch.setattr(sys, "argv", ["shaping_action_ranking.py", *argv])
    module.main()
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert json.loads(out.read_text()) == printed
    rows = {row["steps"]: row for row in printed["rows"]}
    # 8 steps, a new dream after every 5th (configs/rl/ppo_dreamer.yaml's goal_interval).
    assert rows["within an interval"]["n"] == 7 and rows["refresh"]["n"] == 1
    for row in rows.values():
        assert 0 <= row["expert_above_random"] <= 1 and 0 <= row["expert_above_still"] <= 1
    monkeypatch.setattr(module, "set_env_state", lambda env, state: None)
    with pytest.raises(RuntimeError, match="restoring the env's state missed something"):
        module.main()


def test_shaping_action_ranking_counts_ties_half_and_leaves_out_the_last_step():
    module = load_analysis_script("shaping_action_ranking")
    steps = [
        {"kind": "within an interval", "expert": 1.0, "still": 1.0, "random": [0.0, 1.0, 2.0, 1.0],
         "terminated": False},
        {"kind": "within an interval", "expert": 0.0, "still": -1.0, "random": [1.0, 1.0, 1.0, 1.0],
         "terminated": False},
        {"kind": "refresh", "expert": 5.0, "still": 0.0, "random": [0.0, 0.0, 0.0, 0.0],
         "terminated": True},
    ]  # fmt: skip
    (row,) = module.summarise(steps)
    assert row["steps"] == "within an interval" and row["n"] == 2
    # (1 + ½ + 0 + ½)/4 on the first step, 0 on the second.
    assert row["expert_above_random"] == pytest.approx(0.25)
    assert row["expert_above_still"] == pytest.approx(0.75)  # a tie, then above
    assert row["expert_shaping"] == pytest.approx(0.5)
    assert row["random_shaping"] == pytest.approx(1.0)
