"""The scripted expert solves kitchen tasks through env.step alone, within [-1, 1]."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from src.kitchen.env import make_franka_kitchen
from src.kitchen.expert import KitchenExpert, run_episode


def _kitchen(tasks: list[str], max_steps: int = 200) -> gym.Env:
    return make_franka_kitchen(tasks, max_steps)


@pytest.mark.parametrize("task", ["kettle", "microwave"])
def test_expert_solves_task_on_a_few_seeds(task):
    env = _kitchen([task])
    expert = KitchenExpert(env, [task])
    results = [run_episode(env, expert, seed) for seed in range(3)]
    assert all(r.solved(task) for r in results), [r.completions for r in results]
    assert all(r.completions[task] < 120 for r in results)


def test_episodes_of_different_seeds_differ():
    env = _kitchen(["kettle"])
    expert = KitchenExpert(env, ["kettle"])
    trajectories = []
    for seed in (0, 1):
        obs, _ = env.reset(seed=seed)
        expert.reset(obs, rng=np.random.default_rng(seed))
        actions = []
        for _ in range(40):
            action = expert.act(obs)
            assert action.shape == (9,)
            actions.append(action)
            obs, *_ = env.step(action)
        trajectories.append(np.array(actions))
    assert not np.allclose(trajectories[0], trajectories[1])


def test_expert_never_writes_the_sim_state(monkeypatch):
    env = _kitchen(["kettle"])
    expert = KitchenExpert(env, ["kettle"])
    obs, _ = env.reset(seed=0)
    expert.reset(obs, rng=np.random.default_rng(0))
    data = env.unwrapped.data
    for _ in range(5):
        before = (data.qpos.copy(), data.qvel.copy())
        expert.act(obs)
        np.testing.assert_array_equal(data.qpos, before[0])
        np.testing.assert_array_equal(data.qvel, before[1])
        obs, *_ = env.step(expert.act(obs))


def test_shuffle_draws_a_task_order_per_episode():
    env = _kitchen(["kettle", "microwave", "light switch"])
    expert = KitchenExpert(env, ["kettle", "microwave", "light switch"], shuffle=True)
    orders = set()
    for seed in range(6):
        obs, _ = env.reset(seed=seed)
        expert.reset(obs, rng=np.random.default_rng(seed))
        orders.add(tuple(expert.order))
        assert sorted(expert.order) == ["kettle", "light switch", "microwave"]
    assert len(orders) > 1


def test_unknown_or_unsolvable_tasks_are_rejected():
    env = _kitchen(["kettle"])
    with pytest.raises(ValueError, match="unknown kitchen task"):
        KitchenExpert(env, ["teleport"])
    with pytest.raises(ValueError, match="cannot solve"):
        KitchenExpert(env, ["hinge cabinet"])


def test_expert_solves_the_multitask_sequence():
    tasks = ["microwave", "kettle", "bottom burner", "light switch"]
    env = _kitchen(tasks, max_steps=500)
    expert = KitchenExpert(env, tasks)
    for seed in range(3):
        result = run_episode(env, expert, seed)
        assert set(result.completions) == set(tasks), result.completions


def test_bench_expert_plays_a_sequence_as_one_episode(capsys):
    import json

    from src.bench.expert import main

    tasks = ["microwave", "kettle"]
    argv = ["--tasks", *tasks, "--sequence", "--seeds", "2", "--max_steps", "300"]
    assert main(argv) == 0
    report = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    sequence = report["sequence"]
    assert sequence["tasks"] == tasks and sequence["success"] == 1.0
    steps = {task: report["tasks"][task]["mean_steps"] for task in tasks}
    # In the order given: the kettle after the microwave, the sequence ending with it.
    assert steps["microwave"] < steps["kettle"] == sequence["mean_steps"]
    assert sequence["mean_steps"] <= sequence["max_steps"] <= 300
