"""Distilling the task conditioning from a teacher subgoal model (``SubgoalDDPM(teacher=)``):
the student is also trained toward the other tasks, onto the teacher's predictions."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F
from conftest import TINY_NET

from src.diffusion.module import SubgoalDDPM
from src.diffusion.predictor import SubgoalPredictor
from src.diffusion.sampling import make_training_scheduler
from src.diffusion.unet import ConditionalUNet
from src.kitchen.tasks import TASKS

VOCABULARY = ["kettle", "microwave", "light switch"]


def _teacher(tmp_path, vocabulary=VOCABULARY, prediction_type="sample", size=32, seed=1):
    torch.manual_seed(seed)
    net = ConditionalUNet(**{**TINY_NET, "sample_size": size}, task_vocabulary=vocabulary)
    scheduler = dict(make_training_scheduler(prediction_type=prediction_type).config)
    predictor = SubgoalPredictor(net, scheduler, "cpu", prediction_target="residual")
    return predictor.save_weights(tmp_path / f"teacher_{prediction_type}_{size}.safetensors")


class Recorder(ConditionalUNet):
    """Remembers the class ids each forward pass was given."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.tasks: list[torch.Tensor] = []

    def forward(self, noisy, timestep, current, task=None):
        self.tasks.append(task.clone())
        return super().forward(noisy, timestep, current, task)


def _student(teacher_path, net=None, **kwargs):
    torch.manual_seed(0)
    net = net or ConditionalUNet(**TINY_NET, task_vocabulary=VOCABULARY)
    return SubgoalDDPM(
        net,
        prediction_type="sample",
        prediction_target="residual",
        train_timesteps=(999, 1000),
        teacher=str(teacher_path),
        **kwargs,
    )


def _batch(tasks):
    torch.manual_seed(2)
    frames = torch.rand(len(tasks), 1, 32, 32) * 2 - 1
    labels = torch.tensor([TASKS.index(t) if t else -1 for t in tasks])
    return frames, frames.roll(1, dims=-1), labels


def test_the_student_is_trained_toward_other_tasks_onto_the_teachers_prediction(tmp_path):
    teacher_path = _teacher(tmp_path)
    student = _student(teacher_path, net=Recorder(**TINY_NET, task_vocabulary=VOCABULARY))
    batch = _batch(["kettle", "microwave", None, "light switch", "kettle", "microwave"])

    loss = student.distillation_step(batch, torch.Generator().manual_seed(3))

    # Only the pairs with a task, each toward another task of the vocabulary.
    true_ids = student.task_condition(batch[2])
    with_task = true_ids != student.net.null_task
    other = student.net.tasks[-1]
    assert len(other) == int(with_task.sum()) == 5
    assert (other != true_ids[with_task]).all()
    # Over more draws, each task is taught toward every other task of the vocabulary and
    # toward nothing else: the draw reaches all of the rest, never one outside it.
    drawn: dict[int, set[int]] = {i: set() for i in range(len(VOCABULARY))}
    for seed in range(8):
        student.distillation_step(batch, torch.Generator().manual_seed(100 + seed))
        taught = student.net.tasks[-1].tolist()
        for true, task in zip(true_ids[with_task].tolist(), taught, strict=True):
            drawn[true].add(task)
    assert drawn == {i: set(range(len(VOCABULARY))) - {i} for i in range(len(VOCABULARY))}

    # The loss is the MSE to what the teacher predicts for those tasks from the same input.
    generator = torch.Generator().manual_seed(3)
    torch.randint(1, len(VOCABULARY), (5,), generator=generator)  # the draw of the tasks
    current, future = batch[0][with_task], batch[1][with_task]
    noisy, timesteps, _, _ = student._noisy_target(current, future, generator)
    teacher = SubgoalPredictor.from_checkpoint(teacher_path, device="cpu").net
    names = [VOCABULARY[i] for i in other.tolist()]
    with torch.no_grad():
        wanted = teacher(noisy, timesteps, current, teacher.task_ids(names))
        student.net.eval()  # TINY_NET has no dropout, so eval mode changes nothing here
        mine = student.net(noisy, timesteps, current, other)
    assert torch.allclose(loss, F.mse_loss(mine, wanted), atol=1e-6)


def test_tasks_are_matched_by_name_across_vocabularies(tmp_path):
    # The teacher knows more tasks, in another order: ids are translated by name.
    teacher_path = _teacher(
        tmp_path, vocabulary=["slide cabinet", "light switch", "kettle", "microwave"]
    )
    student = _student(teacher_path)
    _, teacher_ids = student._teacher
    assert teacher_ids.tolist() == [2, 3, 1]


def test_training_adds_the_weighted_distillation_loss_and_keeps_the_teacher_out_of_checkpoints(
    tmp_path,
):
    student = _student(_teacher(tmp_path), distill_weight=0.5)
    logged = {}
    student.log = lambda name, value, **kwargs: logged.__setitem__(name, value)
    batch = _batch(["kettle", "microwave", "light switch", "kettle"])
    total = student.training_step(batch, 0)
    assert torch.allclose(total, logged["train/loss_data"] + 0.5 * logged["train/loss_distill"])
    assert total.requires_grad
    total.backward()
    teacher, _ = student._teacher
    assert all(p.grad is None for p in teacher.parameters())
    assert not any(key.startswith("_teacher") for key in student.state_dict())
    assert student.hparams.teacher.endswith(".safetensors")


def test_a_batch_without_tasks_trains_on_the_data_alone(tmp_path):
    student = _student(_teacher(tmp_path))
    assert student.distillation_step(_batch([None, None])) is None
    logged = {}
    student.log = lambda name, value, **kwargs: logged.__setitem__(name, value)
    student.training_step(_batch([None, None]), 0)
    assert "train/loss_distill" not in logged


def test_a_teacher_that_cannot_teach_the_student_is_refused_with_the_reason(tmp_path):
    with pytest.raises(ValueError, match="prediction_type 'sample'"):
        _student(_teacher(tmp_path, prediction_type="epsilon"))
    with pytest.raises(ValueError, match="1×64 px frames, the student 1×32"):
        _student(_teacher(tmp_path, size=64))
    with pytest.raises(ValueError, match=r"knows no task \['light switch'\]"):
        _student(_teacher(tmp_path, vocabulary=["kettle", "microwave"]))
    with pytest.raises(ValueError, match="not task-conditioned"):
        _student(_teacher(tmp_path), net=ConditionalUNet(**TINY_NET))
    with pytest.raises(ValueError, match="has one task only"):
        _student(_teacher(tmp_path), net=ConditionalUNet(**TINY_NET, task_vocabulary=["kettle"]))
    with pytest.raises(ValueError, match="distill_weight must be > 0"):
        _student(_teacher(tmp_path), distill_weight=0.0)
    with pytest.raises(FileNotFoundError, match="no subgoal model"):
        _student(tmp_path / "missing.safetensors")
