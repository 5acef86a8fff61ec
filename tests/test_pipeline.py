"""The stages together: expert data from ``collect`` feeds the frame-pair DataModule,
and the quickstart runs end to end."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from src.data import FramePairDataModule
from src.kitchen.collect import CollectConfig, collect_dataset
from src.kitchen.tasks import TASKS, task_completed

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

EXPERT_ID = "dreamer/kitchen-pipeline-test-v0"


@pytest.fixture(scope="module")
def expert_dataset(minari_store):
    config = CollectConfig(
        dataset_id=EXPERT_ID,
        tasks=["kettle", "microwave"],
        episodes=3,
        max_steps=200,
        progress=False,
    )
    return collect_dataset(config)[0]


def test_datamodule_trains_on_collected_expert_data(expert_dataset, tmp_path):
    dm = FramePairDataModule(
        dataset_id=EXPERT_ID, k=5, num_episodes=None, image_size=32, val_fraction=0.34,
        batch_size=4, cache_dir=str(tmp_path),
    )  # fmt: skip
    dm.prepare_data()
    dm.setup("fit")
    header = dm.pairs.header
    assert header["tasks"] == ["kettle", "microwave"]  # read from the dataset's desired_goal
    for episode_info, episode in zip(
        header["episodes"], expert_dataset.iterate_episodes(), strict=True
    ):
        observations = episode.observations["observation"]
        last = episode_info["last_completion"]
        # Truncated exactly at the last task completion, by the kitchen's own test.
        assert episode_info["kept_length"] == last + 1 <= len(observations)
        assert all(task_completed(observations[last], t) for t in ("kettle", "microwave"))
        assert not all(task_completed(observations[last - 1], t) for t in ("kettle", "microwave"))
    assert len(dm.val_episodes) == 1 and len(dm.train_episodes) == 2
    current, future, task = next(iter(dm.train_dataloader()))
    assert current.shape == (4, 1, 32, 32) and future.dtype == torch.float32
    # Every kept pair precedes a completion, so each is labelled with a task of the data.
    labels = {TASKS[i] for i in dm.pairs.task}
    assert labels <= {"kettle", "microwave"} and labels and (task >= 0).all()
    metadata = next(iter(expert_dataset.storage.get_episode_metadata([0])))
    first = dm.pairs.current[dm.pairs.pair_episode == 0]
    np.testing.assert_array_equal(  # the cache agrees with the dataset's own labels
        dm.pairs.task[dm.pairs.pair_episode == 0], np.asarray(metadata["task_in_progress"])[first]
    )
    # The expert moves things: pairs differ somewhere in the frame.
    assert (current - future).abs().amax(dim=(1, 2, 3)).min() > 0
    assert np.isin(dm.pairs.pair_episode, dm.val_episodes).sum() == len(dm.val_dataset)


# Collect, render pairs and roll out for real: ≈ 50 s on 2 busy cores.
@pytest.mark.slow
def test_quickstart_end_to_end(minari_store, tiny_models, tmp_path, capsys):
    from src.cli import main

    argv = [
        "quickstart", "--collect_config", "configs/data/quickstart.yaml",
        "--cache_dir", str(tmp_path / "cache"), "--out", str(tmp_path / "out"),
        "--agent", "expert", "--checkpoint", str(tiny_models[32]), "--rollout_steps", "12",
    ]  # fmt: skip
    assert main(argv) == 0
    first = capsys.readouterr().out
    import imageio.v3 as iio

    # Step 2 dreams on the new episodes' pairs, rendered at the model's 32 px: rows of
    # current | true I_t+k | dream.
    assert "pairs from 5 episodes: dream PSNR" in first
    assert (tmp_path / "out" / "dreams.png").read_bytes().startswith(b"\x89PNG")
    gif = iio.imread(tmp_path / "out" / "rollout.gif", index=None)
    assert gif.shape[0] == 12 and gif.shape[1:3] == (32 * 3, 64 * 3)  # current | imagined
    # 12 steps are too few for the expert to move the kettle: the line says so.
    assert "episode 0 (the GIF): kettle not done in 12 steps" in first
    assert main(argv) == 0  # a second run reuses the dataset and the cache
    assert "already in the local Minari store" in capsys.readouterr().out


@pytest.fixture(scope="module")
def conditioned_model(expert_dataset, tmp_path_factory):
    """An untrained task-conditioned export whose recorded data is the expert dataset."""
    from conftest import TINY_NET

    from src.diffusion.predictor import SubgoalPredictor
    from src.diffusion.sampling import make_training_scheduler
    from src.diffusion.unet import ConditionalUNet

    torch.manual_seed(0)
    net = ConditionalUNet(**TINY_NET, task_vocabulary=["kettle", "microwave"])
    data = {"dataset_id": EXPERT_ID, "k": 5, "num_episodes": None, "image_size": 32}
    data.update(val_fraction=0.34, test_fraction=0.0, split_seed=0)
    model = SubgoalPredictor(net, dict(make_training_scheduler().config), "cpu", data_config=data)
    return model.save_weights(tmp_path_factory.mktemp("model") / "conditioned.safetensors")


def test_bench_sampler_scores_tasks_on_held_out_expert_episodes(
    conditioned_model, tmp_path, capsys
):
    import json

    from src.bench.sampler import main as bench_main

    path = conditioned_model
    args = ["--checkpoint", str(path), "--cache_dir", str(tmp_path / "cache"), "--pairs", "16"]
    args += ["--ddpm_pairs", "0", "--samplers", "ddim", "--steps", "1", "--default_steps", "1"]
    assert bench_main([*args, "--direction_pairs", "6", "--timing_repeats", "1"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    report = json.loads(out[-1])
    assert report["condition"] == "task" and report["split"] == "val"
    assert set(report["per_task"]) <= {"kettle", "microwave"} and report["per_task"]
    for scores in report["per_task"].values():
        assert {"psnr", "psnr_moving", "copy_psnr", "copy_psnr_moving", "pairs"} <= set(scores)
    # The val episode does both tasks: its early states have two left to choose between.
    assert 1 <= report["task_direction_states"] <= 6 and report["task_direction_chance"] == 0.5
    # A count of hits over those states, not a mean distance or score.
    hits = report["task_direction"] * report["task_direction_states"]
    assert hits == pytest.approx(round(hits), abs=1e-9)
    assert any(line.startswith("| task") for line in out)


def test_dreams_gallery_shows_each_task_from_a_held_out_reset(conditioned_model, tmp_path):
    from src.cli import main

    out = tmp_path / "dreams.png"
    argv = ["dreams", "--checkpoint", str(conditioned_model), "--out", str(out), "--chain", "2"]
    assert main([*argv, "--steps", "1", "--cache_dir", str(tmp_path / "cache")]) == 0
    import imageio.v3 as iio

    image = iio.imread(out)
    assert image.shape[1] > image.shape[0]  # 4 columns (I_0, kettle, microwave, no task)
