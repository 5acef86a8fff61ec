import os
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from src.data import DatasetNotFoundError, FramePairDataModule, FramePairSpec, split_episodes
from src.data.episodes import pair_offsets, truncate_at_last_completion
from src.data.frame_pairs import cache_key, cache_path, load_or_build_frame_pairs
from src.kitchen.tasks import (
    NO_TASK,
    OBS_ELEMENT_GOALS,
    OBS_ELEMENT_INDICES,
    TASKS,
    last_completion_step,
    tasks_in_progress,
)

SIZE = 32
DATASET = "test/kitchen-random-v0"


def _spec(**overrides):
    return FramePairSpec(
        **{"dataset_id": DATASET, "k": 5, "num_episodes": None, "image_size": SIZE, **overrides}
    )


def _set_task_state(observation, task, value):
    """Write ``value`` into the observation's copy of ``task``'s sim joints."""
    qpos_index = OBS_ELEMENT_INDICES[task]
    obs_index = np.where(qpos_index < 9, qpos_index, qpos_index + 9)
    observation[..., obs_index] = value


def test_truncation_at_last_completion():
    observations = np.zeros((20, 59))
    for t in range(20):
        _set_task_state(observations[t], "kettle", OBS_ELEMENT_GOALS["kettle"] + 1.0)
    for t in range(6, 20):  # kettle reaches its goal at step 6, microwave at step 11
        _set_task_state(observations[t], "kettle", OBS_ELEMENT_GOALS["kettle"])
    for t in range(11, 20):
        _set_task_state(observations[t], "microwave", OBS_ELEMENT_GOALS["microwave"])
    assert last_completion_step(observations, ["kettle"]) == 6
    assert last_completion_step(observations, ["kettle", "microwave"]) == 11
    kept, last = truncate_at_last_completion(observations, ["kettle", "microwave"])
    assert last == 11 and len(kept) == 12
    never = np.zeros((7, 59))
    _set_task_state(never[0], "kettle", OBS_ELEMENT_GOALS["kettle"] + 1.0)
    never[:] = never[0]
    kept, last = truncate_at_last_completion(never, ["kettle"])
    assert last is None and len(kept) == 7


def test_pair_offsets():
    np.testing.assert_array_equal(pair_offsets(8, 5), [0, 1, 2])
    assert len(pair_offsets(5, 5)) == 0
    with pytest.raises(ValueError):
        pair_offsets(8, 0)


def test_pair_count_offsets_and_episodes(random_kitchen_dataset, tmp_path):
    pairs, _ = load_or_build_frame_pairs(_spec(), tmp_path, progress=False)
    # 4 episodes of 13 states each (random actions complete no task: nothing truncated).
    assert len(pairs.frames) == 4 * 13
    assert len(pairs) == 4 * (13 - 5)
    np.testing.assert_array_equal(pairs.future - pairs.current, 5)
    np.testing.assert_array_equal(
        pairs.frame_episode[pairs.current], pairs.frame_episode[pairs.future]
    )
    assert sorted(pairs.episode_ids) == [0, 1, 2, 3]
    # Pairs follow the dataset: the future frame is what the state k steps later looks like.
    from src.kitchen.render import KitchenRenderer

    episode = next(random_kitchen_dataset.iterate_episodes(episode_indices=[2]))
    with KitchenRenderer(SIZE, pairs.header["render_preset"]) as renderer:
        expected = renderer.render_observation(episode.observations["observation"][7])
    first_of_episode = int(np.flatnonzero(pairs.frame_episode[pairs.current] == 2)[0])
    np.testing.assert_array_equal(pairs.frames[pairs.future[first_of_episode + 2]], expected)


def test_first_n_episodes(random_kitchen_dataset, tmp_path):
    pairs, _ = load_or_build_frame_pairs(_spec(num_episodes=2, k=3), tmp_path, progress=False)
    assert sorted(pairs.episode_ids) == [0, 1]
    assert len(pairs) == 2 * (13 - 3)


def test_frames_are_not_blank(random_kitchen_dataset, tmp_path):
    pairs, _ = load_or_build_frame_pairs(_spec(num_episodes=1), tmp_path, progress=False)
    assert pairs.frames.dtype == np.uint8
    assert pairs.frames.std(axis=(1, 2)).min() > 20
    assert all(len(np.unique(f)) > 32 for f in pairs.frames)


def test_cache_round_trips_and_is_reused(random_kitchen_dataset, tmp_path, monkeypatch):
    built, path = load_or_build_frame_pairs(_spec(num_episodes=2), tmp_path, progress=False)
    assert path.exists() and path.suffix == ".npz"

    def no_rendering(*args, **kwargs):
        raise AssertionError("a valid cache must not be re-rendered")

    monkeypatch.setattr("src.data.frame_pairs.render_frame_pairs", no_rendering)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loaded, same_path = load_or_build_frame_pairs(
            _spec(num_episodes=2), tmp_path, progress=False
        )
    assert same_path == path
    for name in ("frames", "frame_episode", "current", "future", "task"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(built, name))
        assert getattr(loaded, name).dtype == getattr(built, name).dtype
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind


def test_cache_key_separates_settings(random_kitchen_dataset):
    base = cache_key(_spec(), 4, 48, ["kettle"])
    for change in ({"k": 3}, {"image_size": 64}, {"num_episodes": 2}, {"render_preset": "full"}):
        other = cache_key(_spec(**change), 4, 48, ["kettle"])
        assert cache_path("c", other) != cache_path("c", base)
    assert cache_path("c", cache_key(_spec(), 5, 60, ["kettle"])) != cache_path("c", base)
    # The task condition is part of the content: its vocabulary and the task list are keyed.
    assert base["task_vocabulary"] == list(TASKS)
    assert cache_path("c", cache_key(_spec(), 4, 48, ["kettle", "microwave"])) != cache_path(
        "c", base
    )


def test_a_count_past_the_dataset_shares_the_cache_of_all_episodes():
    """num_episodes of the dataset's size or more takes every episode: one content, so
    one cache file, not a copy per count asked for."""
    every = cache_path("c", cache_key(_spec(num_episodes=None), 4, 48, ["kettle"]))
    for count in (4, 1000):
        assert cache_path("c", cache_key(_spec(num_episodes=count), 4, 48, ["kettle"])) == every
    assert cache_path("c", cache_key(_spec(num_episodes=3), 4, 48, ["kettle"])) != every


def test_tasks_in_progress_follow_the_completions():
    observations = np.zeros((12, 59))
    for task in ("kettle", "microwave"):
        _set_task_state(observations, task, OBS_ELEMENT_GOALS[task] + 1.0)  # not done
    _set_task_state(observations[4:], "microwave", OBS_ELEMENT_GOALS["microwave"])
    _set_task_state(observations[9:], "kettle", OBS_ELEMENT_GOALS["kettle"])
    labels = tasks_in_progress(observations, ["kettle", "microwave"])
    np.testing.assert_array_equal(labels, [1] * 4 + [0] * 5 + [NO_TASK] * 3)


def test_pairs_carry_the_task_in_progress(random_kitchen_dataset, tmp_path):
    pairs, path = load_or_build_frame_pairs(_spec(), tmp_path, progress=False)
    assert pairs.task.shape == pairs.current.shape and pairs.task.dtype == np.int64
    # Random actions complete nothing: every pair is labelled "no task".
    assert (pairs.task == NO_TASK).all()
    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    arrays["task"] = np.full_like(arrays["task"], len(TASKS))  # out of the vocabulary
    np.savez(path, **arrays)
    with pytest.warns(UserWarning, match="task labels"):
        load_or_build_frame_pairs(_spec(), tmp_path, progress=False)


@pytest.mark.parametrize("damage", ["truncate", "flip_byte", "garbage"])
def test_corrupt_cache_is_rebuilt_with_warning(random_kitchen_dataset, tmp_path, damage):
    built, path = load_or_build_frame_pairs(_spec(num_episodes=1), tmp_path, progress=False)
    raw = bytearray(path.read_bytes())
    if damage == "truncate":
        raw = raw[: len(raw) // 2]
    elif damage == "flip_byte":
        raw[len(raw) // 2] ^= 0xFF  # inside the frames array
    else:
        raw = bytearray(b"not a cache at all")
    path.write_bytes(bytes(raw))
    with pytest.warns(UserWarning, match="rebuilding"):
        rebuilt, _ = load_or_build_frame_pairs(_spec(num_episodes=1), tmp_path, progress=False)
    np.testing.assert_array_equal(rebuilt.frames, built.frames)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_or_build_frame_pairs(_spec(num_episodes=1), tmp_path, progress=False)


def test_stale_cache_is_rebuilt_with_warning(random_kitchen_dataset, tmp_path):
    _, path = load_or_build_frame_pairs(_spec(num_episodes=1), tmp_path, progress=False)
    import json

    with np.load(path) as archive:
        arrays = {name: archive[name] for name in archive.files}
    header = json.loads(str(arrays["header"]))
    header["states_sha256"] = "0" * 64  # as if the dataset had been re-made under the same id
    arrays["header"] = np.array(json.dumps(header))
    np.savez(path, **arrays)
    with pytest.warns(UserWarning, match="stale"):
        load_or_build_frame_pairs(_spec(num_episodes=1), tmp_path, progress=False)


def test_split_by_episode_is_seeded_and_disjoint():
    ids = np.arange(10)
    train, val, test = split_episodes(ids, 0.2, seed=1)
    assert len(val) == 2 and len(train) == 8 and len(test) == 0
    assert not set(train) & set(val) and set(train) | set(val) == set(ids)
    np.testing.assert_array_equal(split_episodes(ids, 0.2, seed=1)[1], val)
    assert any(not np.array_equal(split_episodes(ids, 0.2, seed=s)[1], val) for s in range(2, 8))
    assert len(split_episodes(np.arange(2), 0.01, 0)[1]) == 1
    train, val, test = split_episodes(ids, 0.2, seed=1, test_fraction=0.1)
    assert (len(train), len(val), len(test)) == (7, 2, 1)
    assert set(train) | set(val) | set(test) == set(ids)
    assert not (set(train) & set(test) or set(val) & set(test))
    # Three episodes still give one to each split.
    assert [len(part) for part in split_episodes(np.arange(3), 0.1, 0, test_fraction=0.1)] == [
        1,
        1,
        1,
    ]
    with pytest.raises(ValueError):
        split_episodes(ids, 1.0, 0)
    with pytest.raises(ValueError, match="< 1"):
        split_episodes(ids, 0.5, 0, test_fraction=0.5)


def test_datamodule_serves_pairs_split_by_episode(random_kitchen_dataset, tmp_path):
    dm = FramePairDataModule(
        dataset_id=DATASET,
        k=5,
        num_episodes=None,
        image_size=SIZE,
        val_fraction=0.25,
        batch_size=3,
        cache_dir=str(tmp_path),
    )
    dm.prepare_data()
    dm.setup("fit")
    dm.setup("fit")  # idempotent
    assert len(dm.val_episodes) == 1 and len(dm.train_episodes) == 3
    train_episodes = set(dm.pairs.frame_episode[dm.train_dataset.current.numpy()])
    val_episodes = set(dm.pairs.frame_episode[dm.val_dataset.current.numpy()])
    assert not train_episodes & val_episodes
    assert len(dm.train_dataset) == 3 * 8 and len(dm.val_dataset) == 8
    current, future, task = next(iter(dm.train_dataloader()))
    assert current.shape == future.shape == (3, 1, SIZE, SIZE)
    assert task.shape == (3,) and task.dtype == torch.int64
    assert current.dtype == torch.float32
    assert current.min() >= -1 and current.max() <= 1 and current.std() > 0.1
    val_current, *_ = next(iter(dm.val_dataloader()))
    expected = (
        torch.from_numpy(dm.pairs.frames[dm.val_dataset.current[0].item()]).float() / 127.5 - 1
    )
    torch.testing.assert_close(val_current[0, 0], expected)


def test_missing_dataset_names_the_id_and_the_fix(minari_store, tmp_path):
    dm = FramePairDataModule(
        dataset_id="nobody/absent-v0", image_size=SIZE, cache_dir=str(tmp_path)
    )
    with pytest.raises(DatasetNotFoundError, match=r"nobody/absent-v0.*collect"):
        dm.prepare_data()


def test_bad_settings_fail_early():
    with pytest.raises(ValueError, match="k"):
        FramePairSpec(k=0)
    with pytest.raises(ValueError, match="preset"):
        FramePairSpec(render_preset="ultra")
    with pytest.raises(ValueError, match="unknown kitchen task"):
        FramePairSpec(tasks=("kettle", "dishwasher"))


def test_pairs_command_writes_cache_and_preview(
    random_kitchen_dataset, tmp_path, capsys, monkeypatch
):
    from src.cli import main

    argv = [
        "pairs", "--config", "configs/data/frame_pairs.yaml",
        "--pairs.dataset_id", DATASET, "--pairs.image_size", str(SIZE),
        "--pairs.num_episodes", "2", "--cache_dir", str(tmp_path / "cache"),
        "--preview", str(tmp_path / "preview.png"),
    ]  # fmt: skip
    assert main(argv) == 0
    assert "16 pairs (k = 5) from 2 episodes" in capsys.readouterr().out
    png = (tmp_path / "preview.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 10_000
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 1

    # A cache this process may not write in (a shared, read-only one: root writes through
    # a chmod, so the refusal is simulated) serves its hits; a miss is refused before
    # any frame is rendered, naming the cache.
    cache, access = tmp_path / "cache", os.access
    monkeypatch.setattr(os, "access", lambda path, mode: Path(path) != cache and access(path, mode))
    monkeypatch.setattr(
        "src.data.frame_pairs.render_frame_pairs", lambda *_, **__: pytest.fail("rendered")
    )
    assert main(argv[:-2]) == 0
    assert "16 pairs (k = 5) from 2 episodes" in capsys.readouterr().out
    miss = [*argv[:-2], "--pairs.k", "4"]
    assert main(miss) == 2
    error = capsys.readouterr().err
    assert f"error: {tmp_path / 'cache'} holds no frame pairs for these settings (" in error
    assert "cannot be cached there: " in error and "is not writable" in error
    assert "Traceback" not in error


def test_a_task_asked_for_that_labels_no_pair_is_warned_of(random_kitchen_dataset, tmp_path):
    # Random actions complete nothing, so no pair is ever labelled kettle.
    spec = _spec(tasks=("kettle",))
    for _ in range(2):  # built, then from the cache: said both times
        with pytest.warns(UserWarning, match="no frame pair of .* is labelled kettle"):
            load_or_build_frame_pairs(spec, tmp_path, progress=False)
