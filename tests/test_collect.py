"""``collect`` writes a Minari dataset atomically, refuses to overwrite, and the data
looks like D4RL kitchen's (59-dim observation plus goal dicts)."""

from __future__ import annotations

import minari
import numpy as np
import pytest

from src.kitchen import collect as collect_module
from src.kitchen.collect import CollectConfig, DatasetExistsError, collect_dataset, main
from src.kitchen.tasks import NO_TASK, TASKS, first_completion_steps

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

DATASET_ID = "dreamer/kitchen-test-v0"


@pytest.fixture
def minari_root(tmp_path, monkeypatch):
    root = tmp_path / "datasets"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def _tiny(**overrides) -> CollectConfig:
    values = dict(dataset_id=DATASET_ID, tasks=["kettle"], episodes=2, max_steps=80, progress=False)
    values.update(overrides)
    return CollectConfig(**values)


def _visible_entries(root):
    return sorted(p.name for p in root.iterdir() if not p.name.startswith("."))


def test_collect_writes_a_kitchen_dataset(minari_root):
    dataset, _ = collect_dataset(_tiny(author="Test Author", description="tiny test set"))
    reloaded = minari.load_dataset(DATASET_ID)
    assert reloaded.total_episodes == 2
    assert reloaded.storage.metadata["author"] == {"Test Author"}
    assert reloaded.storage.metadata["description"] == "tiny test set"
    for episode in reloaded.iterate_episodes():
        obs = episode.observations
        assert set(obs) == {"observation", "achieved_goal", "desired_goal"}
        assert set(obs["achieved_goal"]) == set(obs["desired_goal"]) == {"kettle"}
        steps = len(episode.actions)
        assert obs["observation"].shape == (steps + 1, 59)
        assert obs["achieved_goal"]["kettle"].shape == (steps + 1, 7)
        # The expert gets the kettle moved well within the step limit; the env
        # terminates there, so no idle frames follow.
        assert episode.terminations[-1] and not episode.truncations[-1]
        assert steps < 80
    env = dataset.recover_environment()
    assert env.spec.id == "FrankaKitchen-v1"
    assert env.spec.kwargs["tasks_to_complete"] == ["kettle"]
    assert env.spec.max_episode_steps == 80
    env.close()
    # Only the dataset's namespace is left behind, no staging directories.
    assert [p.name for p in minari_root.iterdir()] == ["dreamer"]


def test_second_collect_refuses_without_overwrite(minari_root, capsys):
    collect_dataset(_tiny(episodes=1))
    before = minari.load_dataset(DATASET_ID).total_steps
    with pytest.raises(DatasetExistsError, match="--overwrite"):
        collect_dataset(_tiny(episodes=2))
    args = ["--dataset_id", DATASET_ID, "--tasks", "[kettle]", "--episodes", "1"]
    assert main([*args, "--max_steps", "80", "--no_progress"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and DATASET_ID in err and "usage:" not in err
    assert minari.load_dataset(DATASET_ID).total_steps == before

    replaced, _ = collect_dataset(_tiny(episodes=2, overwrite=True))
    assert replaced.total_episodes == 2
    assert minari.load_dataset(DATASET_ID).total_episodes == 2


def test_interrupted_collect_leaves_nothing_under_the_id(minari_root, monkeypatch):
    calls = {"n": 0}
    act = collect_module.KitchenExpert.act

    def failing_act(self, obs=None):
        calls["n"] += 1
        if calls["n"] > 60:
            raise KeyboardInterrupt
        return act(self, obs)

    monkeypatch.setattr(collect_module.KitchenExpert, "act", failing_act)
    with pytest.raises(KeyboardInterrupt):
        collect_dataset(_tiny(episodes=3))
    assert not (minari_root / DATASET_ID).exists()
    assert _visible_entries(minari_root) == []
    assert not [p for p in minari_root.rglob("*") if p.name.startswith(".collect-")]
    with pytest.raises(FileNotFoundError):
        minari.load_dataset(DATASET_ID)


def test_config_file_and_print_config(minari_root, tmp_path, capsys):
    config = tmp_path / "tiny.yaml"
    config.write_text(
        f"dataset_id: {DATASET_ID}\ntasks: [kettle]\nepisodes: 1\nmax_steps: 80\nprogress: false\n"
    )
    with pytest.raises(SystemExit) as exit_info:
        main(["--config", str(config), "--print_config"])
    assert exit_info.value.code == 0
    assert "dataset_id: dreamer/kitchen-test-v0" in capsys.readouterr().out
    assert main(["--config", str(config)]) == 0
    assert minari.load_dataset(DATASET_ID).total_episodes == 1


def test_bad_config_is_rejected():
    with pytest.raises(ValueError, match="cannot solve"):
        CollectConfig(tasks=["hinge cabinet"])
    with pytest.raises(ValueError, match="tasks_per_episode"):
        CollectConfig(tasks=["kettle", "microwave"], tasks_per_episode=(1, 3))
    with pytest.raises(ValueError, match="unknown kitchen task"):
        CollectConfig(tasks=["toaster"])


def test_overwrite_flag_on_the_command_line(minari_root):
    args = ["--dataset_id", DATASET_ID, "--tasks", "[kettle]", "--max_steps", "80", "--no_progress"]
    assert main([*args, "--episodes", "1"]) == 0
    assert main([*args, "--episodes", "2", "--overwrite"]) == 0
    assert minari.load_dataset(DATASET_ID).total_episodes == 2


def test_episodes_draw_task_subsets_and_label_the_task_in_progress(minari_root):
    config = _tiny(
        tasks=["kettle", "microwave", "light switch"],
        shuffle_tasks=True,
        tasks_per_episode=(1, 2),
        episodes=4,
        max_steps=250,
    )
    dataset, coverage = collect_dataset(config)
    orders = [config.episode_order(np.random.default_rng(s)) for s in range(20)]
    assert {len(order) for order in orders} == {1, 2}
    assert len({tuple(order) for order in orders}) > 3  # subsets and orders vary
    vocabulary = list(TASKS)
    metadata = list(dataset.storage.get_episode_metadata(range(dataset.total_episodes)))
    for episode, meta in zip(dataset.iterate_episodes(), metadata, strict=True):
        labels = np.asarray(meta["task_in_progress"])
        assert list(meta["task_vocabulary"]) == vocabulary
        assert labels.shape == (len(episode.actions) + 1,)
        completions = first_completion_steps(episode.observations["observation"], vocabulary)
        assert completions  # the expert does its tasks
        # Before each completion the label names that task; the last state has none.
        for task, step in completions.items():
            assert labels[step - 1] == vocabulary.index(task)
        assert labels[-1] == NO_TASK
        # Episodes end at their last completion: no idle frames after it.
        assert max(completions.values()) == len(labels) - 1
    assert sum(c["from_reset"] for c in coverage.values()) == dataset.total_episodes
