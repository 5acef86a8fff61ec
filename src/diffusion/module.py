"""The conditional DDPM as a LightningModule: ε-prediction training, EMA, evaluation.

Training follows Ho et al. (2020) as the paper sets it: pick t uniformly in [0, T),
noise the true future frame with diffusers' ``DDPMScheduler``, and regress the noise
from (noisy future, t, current frame) with an MSE. Validation, testing and prediction
use the exponential moving average of the weights, which samples far cleaner than the
raw weights of a short run.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable
from typing import Any, Literal

import lightning.pytorch as pl
import torch
import torch.nn.functional as F
from lightning.pytorch.cli import LRSchedulerCallable, OptimizerCallable
from lightning.pytorch.loggers import TensorBoardLogger
from torch import nn
from torchmetrics import MetricCollection

from src.diffusion.metrics import dream_metrics
from src.diffusion.predictor import CHECKPOINT_FORMAT, CHECKPOINT_KEY, SubgoalPredictor
from src.diffusion.sampling import (
    SAMPLERS,
    check_prediction_target,
    diffusion_target,
    make_scheduler,
    make_training_scheduler,
    sample_subgoal,
)
from src.diffusion.unet import ConditionalUNet
from src.kitchen.tasks import TASKS


def paper_adamw(params: Iterable[torch.Tensor]) -> torch.optim.Optimizer:
    """The paper's optimizer, AdamW at lr 1e-4 (a named function so configs can print it)."""
    return torch.optim.AdamW(params, lr=1e-4)


class ExponentialMovingAverage(nn.Module):
    """A frozen copy of ``model`` whose weights trail the trained ones.

    The decay warms up as ``min(decay, (1 + n) / (10 + n))`` after n updates, so the
    average tracks the fast early changes instead of being dominated by the random
    initialisation for the first ~1/(1 - decay) steps. Being a submodule, the copy and
    its update count are part of the LightningModule's state dict and resume with it.
    It only ever runs in evaluation loops, where Lightning has switched dropout off.
    """

    def __init__(self, model: nn.Module, decay: float = 0.999) -> None:
        super().__init__()
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"EMA decay must be in [0, 1), got {decay}")
        self.decay = decay
        self.module = copy.deepcopy(model).requires_grad_(False)
        self.register_buffer("num_updates", torch.zeros((), dtype=torch.long))

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.num_updates += 1
        n = int(self.num_updates)
        decay = min(self.decay, (1 + n) / (10 + n))
        for averaged, current in zip(self.module.parameters(), model.parameters(), strict=True):
            averaged.lerp_(current.detach(), 1.0 - decay)
        for averaged, current in zip(self.module.buffers(), model.buffers(), strict=True):
            averaged.copy_(current)

    def forward(self, *args: Any, **kwargs: Any) -> Any:
        return self.module(*args, **kwargs)


class SubgoalDDPM(pl.LightningModule):
    """Learns p(I_{t+k} | I_t, task) over frame pairs ``(current, future)`` in [-1, 1].

    Batches are ``(current, future)`` float tensors (B, C, H, W) with H = W =
    ``net.sample_size``, optionally followed by ``task``: int64 (B,) indices into the
    kitchen's task list (:data:`~src.kitchen.tasks.TASKS`, −1 for none), as
    :class:`~src.data.FramePairDataset` yields them. A task-conditioned network
    (``net.task_vocabulary``) learns from them, with the task replaced by the null task
    with probability ``condition_dropout`` so the same weights predict unconditioned
    too (classifier-free guidance); an unconditioned network ignores them.

    Validation and test log the ε-MSE of the EMA network and, on ``eval_samples`` pairs
    spread evenly over the whole split (every episode, not just the first pairs), PSNR /
    SSIM / MSE of frames sampled with ``eval_sampler`` at ``eval_steps`` steps,
    conditioned on the true task at ``eval_guidance_scale``; every
    ``image_every_n_epochs`` a current | imagined | true grid goes to TensorBoard.

    ``teacher`` (a subgoal model file, ``.safetensors`` or ``.ckpt``) adds distillation
    of the task conditioning: each training pair is also predicted toward another task
    of the vocabulary, drawn at random, from the same kind of noisy input, and regressed
    onto what the frozen teacher predicts for that task, weighted by ``distill_weight``.
    The frames have a true future only for the task in progress; the teacher supplies
    what the other tasks would look like, so a smaller student learns how the dream
    should change with the task, not only how it looks for the task the data shows.
    The teacher is read weights-only and is not part of the student's checkpoints.

    ``train_timesteps`` [low, high) limits the diffusion times trained on (and scored by
    the val/test loss). ``[T - 1, T]`` makes a one-step model: DDIM-1 (trailing spacing)
    calls the network once, at t = T − 1, where x_t is almost pure noise, so a model of
    ``prediction_type="sample"`` trained only there learns the conditional mean that DDIM-1
    returns, with all of its capacity, and nothing for the multi-step samplers.
    """

    def __init__(
        self,
        net: ConditionalUNet,
        num_train_timesteps: int = 1000,
        beta_start: float = 1e-4,
        beta_end: float = 0.02,
        beta_schedule: str = "linear",
        optimizer: OptimizerCallable = paper_adamw,
        lr_scheduler: LRSchedulerCallable | None = None,
        lr_scheduler_interval: Literal["step", "epoch"] = "epoch",
        ema_decay: float = 0.999,
        gradient_checkpointing: bool = False,
        eval_sampler: str = "ddim",
        eval_steps: int = 10,
        eval_samples: int = 16,
        image_every_n_epochs: int = 5,
        image_samples: int = 8,
        eval_seed: int = 0,
        prediction_target: str = "frame",
        prediction_type: str = "epsilon",
        condition_dropout: float = 0.1,
        eval_guidance_scale: float = 1.0,
        train_timesteps: tuple[int, int] | None = None,
        teacher: str | None = None,
        distill_weight: float = 1.0,
    ) -> None:
        super().__init__()
        check_prediction_target(prediction_target)
        if train_timesteps is not None and not (
            0 <= train_timesteps[0] < train_timesteps[1] <= num_train_timesteps
        ):
            raise ValueError(
                f"train_timesteps must be [low, high) with 0 ≤ low < high ≤ "
                f"num_train_timesteps = {num_train_timesteps}, got {list(train_timesteps)}"
            )
        if not 0.0 <= condition_dropout <= 1.0:
            raise ValueError(f"condition_dropout must be in [0, 1], got {condition_dropout}")
        if eval_sampler not in SAMPLERS:
            raise ValueError(f"eval_sampler must be one of {SAMPLERS}, got {eval_sampler!r}")
        if eval_samples < 1:
            raise ValueError("eval_samples must be >= 1: val/psnr is the checkpoint metric")
        # The network arrives as a module outside LightningCLI and as a config dict inside
        # it; keep its plain config, so checkpoints load with torch.load(weights_only=True)
        # and the logger shows the architecture.
        self.save_hyperparameters(ignore=["net", "optimizer", "lr_scheduler"])
        self.save_hyperparameters({**self.hparams, "net": net.config})
        self.net = net
        if gradient_checkpointing:
            self.net.enable_gradient_checkpointing()
        self.ema = ExponentialMovingAverage(net, decay=ema_decay)
        self.noise_scheduler = make_training_scheduler(
            num_train_timesteps, beta_start, beta_end, beta_schedule, prediction_type
        )
        self.optimizer_factory = optimizer
        self.lr_scheduler_factory = lr_scheduler
        # Kitchen task index (the data's labels; −1 = none, the last entry) → the
        # network's class id; tasks outside the network's vocabulary count as none.
        if net.task_vocabulary is not None:
            names = [t if t in net.task_vocabulary else None for t in TASKS] + [None]
            self.register_buffer("task_lookup", net.task_ids(names), persistent=False)
        else:
            self.task_lookup = None
        self._teacher: tuple[nn.Module, torch.Tensor] | None = None
        if teacher is not None:
            self._teacher = self._load_teacher(teacher, distill_weight)

        metrics = dream_metrics()
        self.val_metrics = metrics.clone(prefix="val/")
        self.test_metrics = metrics.clone(prefix="test/")
        self._eval_offset = 0
        self._eval_stride = 1
        self._grid_rows: list[torch.Tensor] = []

    # -- the one step shared by train / val / test ------------------------------------

    def task_condition(
        self,
        labels: torch.Tensor | None,
        drop: bool = False,
        generator: torch.Generator | None = None,
    ) -> torch.Tensor | None:
        """The network's class ids for the data's task labels; with ``drop``, each is
        replaced by the null task with probability ``condition_dropout``."""
        if self.task_lookup is None or labels is None:
            return None
        ids = self.task_lookup[labels]
        if drop and self.hparams.condition_dropout > 0:
            draw = torch.rand(ids.shape, generator=generator, device=ids.device)
            ids = torch.where(draw < self.hparams.condition_dropout, self.net.null_task, ids)
        return ids

    def _load_teacher(self, path: str, weight: float) -> tuple[nn.Module, torch.Tensor]:
        """The frozen teacher network and, per student class id, the teacher's id of the
        same task; every way the two models cannot be distilled is an error naming it."""
        if weight <= 0:
            raise ValueError(f"distill_weight must be > 0 with a teacher, got {weight}")
        if self.task_lookup is None:
            raise ValueError(
                "distillation from a teacher teaches the task conditioning, but this "
                "network is not task-conditioned: set model.net.init_args.task_vocabulary"
            )
        if len(self.net.task_vocabulary) < 2:
            raise ValueError(
                "distillation teaches the dreams toward the other tasks, but the student's "
                f"task_vocabulary has one task only ({self.net.task_vocabulary})"
            )
        teacher = SubgoalPredictor.from_checkpoint(path, device="cpu", precision="32")
        student_type = self.noise_scheduler.config.prediction_type
        teacher_type = teacher.noise_scheduler_config.get("prediction_type")
        problems = []
        if (teacher.net.sample_size, teacher.net.image_channels) != (
            self.net.sample_size,
            self.net.image_channels,
        ):
            problems.append(
                f"it dreams {teacher.net.image_channels}×{teacher.net.sample_size} px frames, "
                f"the student {self.net.image_channels}×{self.net.sample_size}"
            )
        if teacher.prediction_target != self.hparams.prediction_target:
            problems.append(
                f"it predicts the {teacher.prediction_target}, the student the "
                f"{self.hparams.prediction_target} (prediction_target)"
            )
        if teacher_type != "sample" or student_type != "sample":
            problems.append(
                f"both must predict the frame itself (prediction_type 'sample'), so the "
                f"teacher's output is a target for the student's; teacher {teacher_type!r}, "
                f"student {student_type!r}"
            )
        missing = sorted(set(self.net.task_vocabulary) - set(teacher.task_vocabulary or ()))
        if missing:
            problems.append(f"it knows no task {missing} of the student's vocabulary")
        if problems:
            raise ValueError(f"teacher {path} cannot teach this student: " + "; ".join(problems))
        ids = teacher.net.task_ids(self.net.task_vocabulary)
        return teacher.net, ids

    def _noisy_target(
        self,
        current: torch.Tensor,
        future: torch.Tensor,
        generator: torch.Generator | None,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(noisy target, its diffusion times, the target, the noise) for one batch, at
        times drawn uniformly from ``train_timesteps`` (default: all)."""
        noise = torch.randn(
            future.shape, generator=generator, device=future.device, dtype=future.dtype
        )
        low, high = self.hparams.train_timesteps or (
            0,
            self.noise_scheduler.config.num_train_timesteps,
        )
        timesteps = torch.randint(
            low,
            high,
            (future.shape[0],),
            generator=generator,
            device=future.device,
        )
        target = diffusion_target(current, future, self.hparams.prediction_target)
        noisy = self.noise_scheduler.add_noise(target, noise, timesteps)
        return noisy, timesteps, target, noise

    def model_step(
        self,
        batch: tuple[torch.Tensor, ...],
        net: nn.Module,
        generator: torch.Generator | None = None,
        drop_condition: bool = False,
    ) -> torch.Tensor:
        """MSE of ``net``'s ε (or x0, with ``prediction_type="sample"``) on one batch, at
        diffusion times drawn uniformly from ``train_timesteps`` (default: all); the task
        is dropped at random when training."""
        current, future, labels = self._check_batch(batch)
        noisy, timesteps, target, noise = self._noisy_target(current, future, generator)
        task = self.task_condition(labels, drop=drop_condition, generator=generator)
        prediction = net(noisy, timesteps, current, task)
        wanted = noise if self.hparams.prediction_type == "epsilon" else target
        return F.mse_loss(prediction.float(), wanted.float())

    def distillation_step(
        self, batch: tuple[torch.Tensor, ...], generator: torch.Generator | None = None
    ) -> torch.Tensor | None:
        """MSE between the student's and the teacher's predictions toward another task
        than each pair's own (uniform over the rest of the vocabulary), from the same
        noisy input; None when no pair of the batch has a task."""
        if self._teacher is None:
            raise RuntimeError("distillation_step needs a teacher (model.teacher)")
        teacher, teacher_ids = self._teacher
        current, future, labels = self._check_batch(batch)
        task = self.task_condition(labels)
        if task is None:
            return None
        has_task = task != self.net.null_task
        if not has_task.any():
            return None
        current, future, task = current[has_task], future[has_task], task[has_task]
        size = len(self.net.task_vocabulary)
        shift = torch.randint(1, size, task.shape, generator=generator, device=task.device)
        other = (task + shift) % size
        noisy, timesteps, _, _ = self._noisy_target(current, future, generator)
        teacher.to(current.device)
        with torch.no_grad():
            wanted = teacher(noisy, timesteps, current, teacher_ids.to(task.device)[other])
        prediction = self.net(noisy, timesteps, current, other)
        return F.mse_loss(prediction.float(), wanted.float())

    def _check_batch(
        self, batch: tuple[torch.Tensor, ...]
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        if len(batch) not in (2, 3):
            raise ValueError(
                f"a batch is (current, future) or (current, future, task), got {len(batch)} items"
            )
        current, future = batch[0], batch[1]
        labels = batch[2] if len(batch) == 3 else None
        expected = (self.net.image_channels, self.net.sample_size, self.net.sample_size)
        for name, frames in (("current", current), ("future", future)):
            if frames.ndim != 4 or tuple(frames.shape[1:]) != expected:
                raise ValueError(
                    f"{name} frames have shape {tuple(frames.shape)}, but the model expects "
                    f"(B, {expected[0]}, {expected[1]}, {expected[2]}): set the data's "
                    f"image_size and model.net.sample_size to the same value"
                )
        return current, future, labels

    # -- training ----------------------------------------------------------------------

    def training_step(self, batch: tuple[torch.Tensor, ...], batch_idx: int):
        batch_size = batch[0].shape[0]
        loss = self.model_step(batch, self.net, drop_condition=True)
        if self._teacher is not None:
            distill = self.distillation_step(batch)
            if distill is not None:
                self.log("train/loss_data", loss, batch_size=batch_size)
                self.log("train/loss_distill", distill, batch_size=batch_size)
                loss = loss + self.hparams.distill_weight * distill
        if not torch.isfinite(loss):
            raise FloatingPointError(
                f"training loss is {loss.item()} at epoch {self.current_epoch}, step "
                f"{self.global_step}: check the frames for NaN/inf, lower the learning "
                f"rate, or train in bf16-mixed / 32 rather than 16-mixed"
            )
        self.log("train/loss", loss, prog_bar=True, batch_size=batch_size)
        return loss

    def optimizer_step(self, *args: Any, **kwargs: Any) -> None:
        # After the weights change, once per optimizer step (not per accumulated batch).
        super().optimizer_step(*args, **kwargs)
        self.ema.update(self.net)

    def configure_optimizers(self) -> Any:
        optimizer = self.optimizer_factory(self.net.parameters())
        if self.lr_scheduler_factory is None:
            return optimizer
        return {
            "optimizer": optimizer,
            "lr_scheduler": {
                "scheduler": self.lr_scheduler_factory(optimizer),
                "interval": self.hparams.lr_scheduler_interval,
                "monitor": "val/loss",
            },
        }

    # -- evaluation --------------------------------------------------------------------

    @torch.no_grad()
    def sample(
        self,
        current: torch.Tensor,
        sampler: str | None = None,
        steps: int | None = None,
        generator: torch.Generator | None = None,
        labels: torch.Tensor | None = None,
        guidance_scale: float | None = None,
    ) -> torch.Tensor:
        """Imagined futures for ``current`` from the EMA network, toward the tasks
        ``labels`` (the data's kitchen task indices; None: unconditioned)."""
        scheduler = make_scheduler(
            sampler or self.hparams.eval_sampler, self.noise_scheduler.config
        )
        steps = steps or self.hparams.eval_steps
        return sample_subgoal(
            self.ema,
            scheduler,
            current,
            steps,
            generator=generator,
            prediction_target=self.hparams.prediction_target,
            task=self.task_condition(labels),
            guidance_scale=(
                self.hparams.eval_guidance_scale if guidance_scale is None else guidance_scale
            ),
            null_task=self.net.null_task if self.task_lookup is not None else None,
        )

    def on_validation_epoch_start(self) -> None:
        self._start_evaluation(self.trainer.val_dataloaders)

    def on_test_epoch_start(self) -> None:
        self._start_evaluation(self.trainer.test_dataloaders)

    def _start_evaluation(self, loader: Any) -> None:
        """Spread the ``eval_samples`` sampled pairs evenly over the split: pairs are in
        episode order, so a stride reaches every episode, not only the first."""
        self._grid_rows = []
        self._eval_offset = 0
        total = len(loader.dataset) if hasattr(loader, "dataset") else None
        self._eval_stride = max(1, (total or 0) // self.hparams.eval_samples)

    def validation_step(self, batch: tuple[torch.Tensor, ...], batch_idx: int) -> None:
        self._evaluation_step(batch, batch_idx, "val", self.val_metrics)

    def test_step(self, batch: tuple[torch.Tensor, ...], batch_idx: int) -> None:
        self._evaluation_step(batch, batch_idx, "test", self.test_metrics)

    def _evaluation_step(
        self,
        batch: tuple[torch.Tensor, ...],
        batch_idx: int,
        stage: str,
        metrics: MetricCollection,
    ) -> None:
        # Noise seeded by batch index: the same pairs see the same noise every epoch, so
        # epoch-to-epoch changes in val/loss are the model's, not the draw's.
        generator = torch.Generator(device=self.device).manual_seed(
            self.hparams.eval_seed + batch_idx
        )
        loss = self.model_step(batch, self.ema, generator=generator)
        batch_size = batch[0].shape[0]
        self.log(f"{stage}/loss", loss, prog_bar=True, sync_dist=True, batch_size=batch_size)

        # Positions in the split of this batch's pairs; score those on the stride.
        positions = self._eval_offset + torch.arange(batch_size, device=batch[0].device)
        self._eval_offset += batch_size
        chosen = positions % self._eval_stride == 0
        if not chosen.any():
            return
        current, future, labels = self._check_batch(batch)
        current, future = current[chosen], future[chosen]
        labels = labels[chosen] if labels is not None else None
        imagined = self.sample(current, generator=generator, labels=labels)
        metrics.update(_unit(imagined).float(), _unit(future).float())
        self.log_dict(metrics, batch_size=len(current))
        room = self.hparams.image_samples - sum(len(r) for r in self._grid_rows)
        if room > 0:
            self._grid_rows.append(
                torch.cat([current[:room], imagined[:room], future[:room]], dim=-1).cpu()
            )

    def on_validation_epoch_end(self) -> None:
        if self.trainer.sanity_checking or not self._grid_rows:
            return
        if (self.current_epoch + 1) % self.hparams.image_every_n_epochs:
            return
        if isinstance(self.logger, TensorBoardLogger):
            # Rows of current | imagined | true future, stacked vertically.
            grid = _unit(torch.cat(list(torch.cat(self._grid_rows)), dim=-2).float())
            self.logger.experiment.add_image(
                "val/current_imagined_true", grid, self.global_step, dataformats="CHW"
            )

    def predict_step(self, batch: Any, batch_idx: int) -> torch.Tensor:
        if isinstance(batch, (tuple, list)):
            labels = batch[2] if len(batch) == 3 else None
            return self.sample(batch[0], labels=labels)
        return self.sample(batch)

    # -- checkpoints -------------------------------------------------------------------

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint[CHECKPOINT_KEY] = {
            "format": CHECKPOINT_FORMAT,
            "net": self.net.config,
            "noise_scheduler": dict(self.noise_scheduler.config),
            "prediction_target": self.hparams.prediction_target,
        }


def _unit(frames: torch.Tensor) -> torch.Tensor:
    """[-1, 1] → [0, 1]."""
    return ((frames + 1.0) / 2.0).clamp(0.0, 1.0)
