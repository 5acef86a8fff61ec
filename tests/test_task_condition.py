"""Task-conditioned subgoal model: the task reaches the network, the null task is the
unconditioned model, guidance combines the two, and old unconditioned models still load."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from conftest import TINY_NET

from src.diffusion.module import SubgoalDDPM
from src.diffusion.predictor import SHIPPED_CHECKPOINT, SubgoalPredictor
from src.diffusion.sampling import make_training_scheduler
from src.diffusion.unet import ConditionalUNet
from src.kitchen.tasks import NO_TASK, TASKS

VOCABULARY = ["kettle", "microwave"]
SHIPPED = SHIPPED_CHECKPOINT


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _squares(task: torch.Tensor, size: int = 32) -> tuple[torch.Tensor, torch.Tensor]:
    """A square that moves right for kettle (0) and down for microwave (1)."""
    n = len(task)
    current = torch.full((n, 1, size, size), -1.0)
    future = current.clone()
    for i in range(n):
        x, y = 4 + (3 * i) % 12, 4 + (5 * i) % 12
        current[i, :, y : y + 8, x : x + 8] = 1.0
        dx, dy = (6, 0) if task[i] == TASKS.index("kettle") else (0, 6)
        future[i, :, y + dy : y + dy + 8, x + dx : x + dx + 8] = 1.0
    return current, future


@pytest.fixture(scope="module")
def trained():
    """A tiny task-conditioned DDPM after 40 optimizer steps on task-dependent motion."""
    torch.manual_seed(0)
    net = ConditionalUNet(**TINY_NET, task_vocabulary=VOCABULARY)
    model = SubgoalDDPM(
        net, prediction_target="residual", prediction_type="sample", condition_dropout=0.2
    )
    optimizer = torch.optim.AdamW(model.net.parameters(), lr=2e-3)
    kettle, microwave = TASKS.index("kettle"), TASKS.index("microwave")
    for _ in range(40):
        labels = torch.tensor([kettle, microwave] * 4)
        loss = model.model_step((*_squares(labels), labels), model.net, drop_condition=True)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    scheduler = dict(model.noise_scheduler.config)
    return SubgoalPredictor(
        model.net, scheduler, "cpu", steps=2, prediction_target="residual"
    ), model


def test_the_task_changes_the_dream(trained):
    predictor, _ = trained
    current, _ = _squares(torch.zeros(4, dtype=torch.long))
    dreams = {
        task: predictor.predict(current, torch.Generator().manual_seed(1), tasks=[task] * 4)
        for task in VOCABULARY
    }
    assert (dreams["kettle"] - dreams["microwave"]).abs().mean() > 0.01
    with pytest.raises(ValueError, match="unknown task"):
        predictor.predict(current, tasks=["toaster"] * 4)
    with pytest.raises(ValueError, match="4 frames"):
        predictor.predict(current, tasks=["kettle"])


def test_the_null_task_is_unconditioned_prediction(trained):
    predictor, _ = trained
    frames = np.random.default_rng(0).integers(0, 256, (3, 32, 32), dtype=np.uint8)
    without = predictor.predict(frames, torch.Generator().manual_seed(2))
    null = predictor.predict(frames, torch.Generator().manual_seed(2), tasks=[None] * 3)
    np.testing.assert_array_equal(without, null)


def test_guidance_interpolates_between_null_and_task(trained):
    predictor, _ = trained
    current, _ = _squares(torch.zeros(2, dtype=torch.long))

    def dream(scale, tasks):
        predictor.guidance_scale = scale
        try:
            return predictor.predict(current, torch.Generator().manual_seed(5), tasks=tasks)
        finally:
            predictor.guidance_scale = 1.0

    # w = 0 is the null prediction, w = 1 the plain conditional one, w = 3 goes further.
    torch.testing.assert_close(dream(0.0, ["kettle"] * 2), dream(1.0, [None] * 2))
    torch.testing.assert_close(dream(1.0, ["kettle"] * 2), dream(1.0, ["kettle"] * 2))
    assert (dream(3.0, ["kettle"] * 2) - dream(1.0, ["kettle"] * 2)).abs().max() > 0


def test_labels_map_to_the_network_and_dropout_uses_the_null_task(trained):
    _, model = trained
    null = model.net.null_task
    labels = torch.tensor([TASKS.index("microwave"), TASKS.index("kettle"), NO_TASK])
    np.testing.assert_array_equal(model.task_condition(labels).numpy(), [1, 0, null])
    # A kitchen task the network was not trained on counts as no task.
    other = torch.tensor([TASKS.index("light switch")])
    assert model.task_condition(other).item() == null
    model.hparams.condition_dropout = 1.0
    try:
        assert (model.task_condition(labels, drop=True) == null).all()
    finally:
        model.hparams.condition_dropout = 0.2


def test_checkpoint_records_the_vocabulary(trained, tmp_path):
    predictor, _ = trained
    path = predictor.save_weights(tmp_path / "conditioned.safetensors")
    loaded = SubgoalPredictor.from_checkpoint(path, device="cpu", steps=2)
    assert loaded.task_vocabulary == VOCABULARY
    frames = np.zeros((1, 32, 32), np.uint8)
    np.testing.assert_array_equal(
        loaded.predict(frames, torch.Generator().manual_seed(0), tasks=["kettle"]),
        predictor.predict(frames, torch.Generator().manual_seed(0), tasks=["kettle"]),
    )


def test_unconditioned_models_still_load_and_predict(tmp_path):
    net = ConditionalUNet(**TINY_NET)
    old = SubgoalPredictor(net, dict(make_training_scheduler().config), "cpu", steps=1)
    path = old.save_weights(tmp_path / "old.safetensors")
    config = path.with_suffix(".json")
    # An export from before task conditioning: no task_vocabulary key at all.
    meta = json.loads(config.read_text())
    del meta["net"]["task_vocabulary"]
    config.write_text(json.dumps(meta))
    assert "task_vocabulary" not in config.read_text()
    loaded = SubgoalPredictor.from_checkpoint(path, device="cpu", steps=1)
    assert loaded.task_vocabulary is None
    size = loaded.image_size
    out = loaded.predict(np.zeros((2, size, size), np.uint8))
    assert out.shape == (2, size, size) and out.dtype == np.uint8
    with pytest.raises(ValueError, match="not task-conditioned"):
        loaded.predict(np.zeros((1, size, size), np.uint8), tasks=["kettle"])


def test_the_shipped_model_dreams_toward_the_experts_tasks():
    from src.kitchen.expert import SOLVABLE_TASKS

    shipped = SubgoalPredictor.from_checkpoint(SHIPPED, device="cpu", steps=1)
    assert sorted(shipped.task_vocabulary) == sorted(SOLVABLE_TASKS)
    assert shipped.data_config["render_preset"] == "lite"
    frames = np.zeros((2, shipped.image_size, shipped.image_size), np.uint8)
    out = shipped.predict(frames, torch.Generator().manual_seed(0), tasks=["kettle", None])
    assert out.shape == frames.shape and out.dtype == np.uint8
