"""The frame encoder φ as one LightningModule, :class:`FrameEncoder`, with three objectives.

- ``autoencoder``: a convolutional encoder and its mirror decoder reconstruct every frame
  of the training episodes; ``beta`` > 0 makes it a β-VAE (z is then the mean of
  q(z | frame)), the representation RIG (Nair et al., 2018) measures goal distance in.
- ``time_contrastive``: the same encoder trained by VIP's objective on segments of the
  expert's episodes (:func:`~src.encoder.losses.vip_loss`): the latent distance to a goal
  frame is trained to fall by a unit per expert step toward it.
- ``unet_pooled``: the shipped subgoal UNet's down path and mid block, frozen and pooled
  (:class:`~src.encoder.nets.UNetPooledEncoder`). There is nothing to train, so there is
  nothing to fit: ``fit`` refuses it with the command that exports it directly from its
  preset (``export_encoder --config``), which builds this module and writes its network.

The trained objectives keep an exponential moving average of their networks (the
subgoal model's :class:`~src.diffusion.module.ExponentialMovingAverage`); validation,
test, :meth:`FrameEncoder.encode` and the export use it (``ema_decay: 0`` exports the
last weights as they are). Batches are the dicts of
:class:`~src.encoder.data.EpisodeSegments` (``data.class_path:
src.encoder.data.EncoderFrameDataModule``).
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import lightning.pytorch as pl
import torch
from lightning.pytorch.cli import OptimizerCallable
from torch import nn

from src.diffusion.module import ExponentialMovingAverage
from src.diffusion.predictor import DATA_CONFIG_KEYS, SubgoalPredictor
from src.encoder.data import SEGMENT_KEYS
from src.encoder.encoder import CHECKPOINT_KEY, ENCODER_FORMAT, FrameEncoderModel
from src.encoder.losses import latent_distance, vae_loss, vip_loss
from src.encoder.nets import DEFAULT_CHANNELS, ConvDecoder, ConvEncoder, UNetPooledEncoder
from src.utils.io import file_sha256
from src.utils.shipped import shipped_file

Objective = Literal["autoencoder", "time_contrastive", "unet_pooled"]
OBJECTIVES = ("autoencoder", "time_contrastive", "unet_pooled")


def encoder_adamw(params: Iterable[torch.Tensor]) -> torch.optim.Optimizer:
    """AdamW at lr 3e-4 (a named function, so configs can print it): the usual rate for
    small convolutional encoders trained from scratch with Adam."""
    return torch.optim.AdamW(params, lr=3e-4)


def resolve_subgoal_model(path: str) -> Path:
    """``path``, or the shipped model of that bare file name (``subgoal_cpu.safetensors``)
    where no such file is here: the rule the env applies to its ``checkpoint``."""
    candidate = Path(path)
    if not candidate.exists() and candidate.name == path and shipped_file(path).is_file():
        return shipped_file(path)
    return candidate


class FrameEncoder(pl.LightningModule):
    """φ: frame (B, 1, H, W) in [−1, 1] → z (B, ``latent_dim``), trained by ``objective``.

    Convolutional objectives: ``channels`` per stride-2 level (``image_size`` must be a
    multiple of 2**levels), GroupNorm of ``norm_groups``. ``beta`` (autoencoder only): the
    KL weight of a β-VAE, 0 for a plain autoencoder. ``gamma`` and ``negatives``
    (time_contrastive only): VIP's discount and shuffled-negative rounds.
    ``unet_pooled``: ``subgoal_model`` (a subgoal ``.safetensors`` or ``.ckpt``; a bare
    shipped name such as ``subgoal_cpu.safetensors`` is the shipped file), the diffusion
    ``unet_timestep`` it sees (default: its last training time, where its one-step dream
    runs) and the seed of its fixed projection to ``latent_dim``.
    """

    def __init__(
        self,
        objective: Objective = "autoencoder",
        image_size: int = 64,
        latent_dim: int = 64,
        channels: Sequence[int] = DEFAULT_CHANNELS,
        norm_groups: int = 8,
        beta: float = 0.0,
        gamma: float = 0.98,
        negatives: int = 3,
        subgoal_model: str | None = None,
        unet_timestep: int | None = None,
        projection_seed: int = 0,
        optimizer: OptimizerCallable = encoder_adamw,
        ema_decay: float = 0.995,
        eval_seed: int = 0,
    ) -> None:
        super().__init__()
        self._check_settings(objective, latent_dim, beta, gamma, negatives, subgoal_model)
        self.save_hyperparameters(ignore=["optimizer"])
        self.optimizer_factory = optimizer
        self.source: dict[str, Any] = {"objective": objective}
        nets: dict[str, nn.Module] = {}
        if objective == "unet_pooled":
            nets["encoder"] = self._unet_pooled(
                subgoal_model, image_size, latent_dim, unet_timestep, projection_seed
            )
        else:
            nets["encoder"] = ConvEncoder(
                image_size, latent_dim, channels, norm_groups, variational=beta > 0
            )
            if objective == "autoencoder":
                nets["decoder"] = ConvDecoder(image_size, latent_dim, channels, norm_groups)
        self.nets = nn.ModuleDict(nets)
        self.ema = None
        if objective != "unet_pooled":
            self.ema = ExponentialMovingAverage(self.nets, decay=ema_decay)

    @staticmethod
    def _check_settings(
        objective: str,
        latent_dim: int,
        beta: float,
        gamma: float,
        negatives: int,
        subgoal_model: str | None,
    ) -> None:
        if objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
        if latent_dim < 1:
            raise ValueError(f"latent_dim must be ≥ 1, got {latent_dim}")
        if beta < 0 or (beta > 0 and objective != "autoencoder"):
            raise ValueError(
                f"beta (the β-VAE's KL weight) must be ≥ 0, and > 0 only with objective "
                f"autoencoder; got beta={beta} with objective {objective!r}"
            )
        if not 0.0 < gamma < 1.0:
            raise ValueError(f"gamma must be in (0, 1), got {gamma}")
        if negatives < 0:
            raise ValueError(f"negatives must be ≥ 0, got {negatives}")
        if (objective == "unet_pooled") != (subgoal_model is not None):
            raise ValueError(
                "subgoal_model (the subgoal UNet to pool) is set with objective unet_pooled "
                f"and only with it; got objective {objective!r}, subgoal_model {subgoal_model!r}"
            )

    def _unet_pooled(
        self,
        subgoal_model: str,
        image_size: int,
        latent_dim: int,
        timestep: int | None,
        projection_seed: int,
    ) -> UNetPooledEncoder:
        path = resolve_subgoal_model(subgoal_model)
        predictor = SubgoalPredictor.from_checkpoint(
            path, device="cpu", precision="32", runtime="torch"
        )
        net = predictor.net
        if net.sample_size != image_size:
            raise ValueError(
                f"the subgoal model {path} takes {net.sample_size} px frames and image_size is "
                f"{image_size}: set model.init_args.image_size to {net.sample_size}"
            )
        if timestep is None:
            timestep = int(predictor.noise_scheduler_config["num_train_timesteps"]) - 1
        self.source.update({"subgoal_model": str(path), "subgoal_sha256": file_sha256(path)})
        # The frames the UNet was trained on are the encoder's too.
        self.source["data"] = dict(predictor.data_config)
        return UNetPooledEncoder(net, timestep, latent_dim, projection_seed)

    # -- what the encoder is ------------------------------------------------------------

    @property
    def kind(self) -> str:
        """The candidate: ``autoencoder``, ``beta_vae``, ``time_contrastive`` or
        ``unet_pooled``."""
        objective = self.hparams.objective
        if objective == "autoencoder" and self.hparams.beta > 0:
            return "beta_vae"
        return objective

    def _evaluated(self, name: str) -> nn.Module:
        """The network ``name`` that evaluation and export use: the EMA copy if any."""
        return (self.ema.module if self.ema is not None else self.nets)[name]

    @torch.no_grad()
    def encode(self, frames: torch.Tensor) -> torch.Tensor:
        """z (B, d) of float frames (B, 1, H, W) in [−1, 1], by the network exported."""
        return self._evaluated("encoder")(frames)

    def to_model(self, data_config: Mapping[str, Any] | None = None) -> FrameEncoderModel:
        """The encoder for inference, as the export writes it (a copy on the CPU).

        Its ``data`` record (the frames and split it was trained on, which ``bench
        encoder`` holds out) is ``data_config`` (the data module's settings), or for the
        UNet-pooled encoder the subgoal model's own."""
        net = copy.deepcopy(self._evaluated("encoder")).cpu()
        data = self.source.get("data") or dict(data_config or {})
        meta = {
            "format": ENCODER_FORMAT,
            "kind": self.kind,
            "objective": self.hparams.objective,
            "hparams": {k: v for k, v in self.hparams.items() if not k.startswith("_")},
            "data": {key: data[key] for key in DATA_CONFIG_KEYS if key in data},
            "source": {k: v for k, v in self.source.items() if k != "data"},
        }
        return FrameEncoderModel(net, meta)

    # -- training ------------------------------------------------------------------------

    def setup(self, stage: str) -> None:
        if self.hparams.objective == "unet_pooled":
            raise ValueError(
                "objective unet_pooled is the subgoal UNet frozen: nothing to fit, validate "
                "or test through Lightning. Export it directly from its preset: python -m "
                "src.cli export_encoder --config configs/encoder/unet_pooled.yaml [--out PATH or "
                "--overwrite] (then score it with python -m src.cli bench encoder)"
            )

    def _check_batch(self, batch: Any) -> Mapping[str, torch.Tensor]:
        if not isinstance(batch, Mapping) or not set(SEGMENT_KEYS) <= set(batch):
            raise ValueError(
                f"a FrameEncoder batch is a dict with {list(SEGMENT_KEYS)} (episode segments), "
                f"got a {type(batch).__name__}: set data.class_path to "
                "src.encoder.data.EncoderFrameDataModule"
            )
        size = self.hparams.image_size
        for key in SEGMENT_KEYS:
            if tuple(batch[key].shape[1:]) != (1, size, size):
                raise ValueError(
                    f"batch[{key!r}] has shape {tuple(batch[key].shape)} but the encoder takes "
                    f"(B, 1, {size}, {size}): set data.init_args.image_size and "
                    f"model.init_args.image_size to the same value"
                )
        return batch

    def objective_loss(
        self,
        batch: Mapping[str, torch.Tensor],
        nets: Mapping[str, nn.Module],
        generator: torch.Generator | None = None,
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The objective's loss on one batch with ``nets`` (the trained ones or the EMA's)
        and its parts; ``generator`` draws the β-VAE's noise and VIP's shuffles."""
        encoder = nets["encoder"]
        if self.hparams.objective == "autoencoder":
            frames = batch["frame"]
            mean, log_variance = encoder.distribution(frames)
            z = mean
            if log_variance is not None:
                noise = torch.randn(
                    mean.shape, generator=generator, device=mean.device, dtype=mean.dtype
                )
                z = mean + (0.5 * log_variance).exp() * noise
            reconstruction = nets["decoder"](z)
            return vae_loss(reconstruction, frames, mean, log_variance, self.hparams.beta)
        # One pass over the four frames of each segment: BatchNorm-free nets, so this is
        # the same as four passes, and faster.
        keys = ("start", "current", "next", "goal")
        z = encoder(torch.cat([batch[key] for key in keys])).chunk(len(keys))
        return vip_loss(
            *z, gamma=self.hparams.gamma, negatives=self.hparams.negatives, generator=generator
        )

    def training_step(self, batch: Any, batch_idx: int) -> torch.Tensor:
        batch = self._check_batch(batch)
        loss, parts = self.objective_loss(batch, self.nets)
        if not torch.isfinite(loss):
            raise FloatingPointError(
                f"training loss is {loss.item()} at epoch {self.current_epoch}, step "
                f"{self.global_step}: check the frames for NaN/inf or lower the learning rate"
            )
        size = batch["frame"].shape[0]
        self.log("train/loss", loss, prog_bar=True, batch_size=size)
        for name, value in parts.items():
            self.log(f"train/{name}", value, batch_size=size)
        return loss

    def optimizer_step(self, *args: Any, **kwargs: Any) -> None:
        super().optimizer_step(*args, **kwargs)
        self.ema.update(self.nets)

    def configure_optimizers(self) -> torch.optim.Optimizer:
        return self.optimizer_factory(self.nets.parameters())

    # -- evaluation ----------------------------------------------------------------------

    def _evaluation_step(self, batch: Any, batch_idx: int, stage: str) -> None:
        batch = self._check_batch(batch)
        # Seeded by batch index: the same segments see the same noise every epoch.
        generator = torch.Generator(device=self.device).manual_seed(
            self.hparams.eval_seed + batch_idx
        )
        nets = self.ema.module
        loss, parts = self.objective_loss(batch, nets, generator)
        size = batch["frame"].shape[0]
        self.log(f"{stage}/loss", loss, prog_bar=True, batch_size=size, sync_dist=True)
        for name, value in parts.items():
            self.log(f"{stage}/{name}", value, batch_size=size, sync_dist=True)
        # The same question for every objective: is the frame after the expert's step
        # nearer the segment's goal in z than the frame before it (ties count half)?
        z_current, z_next, z_goal = nets["encoder"](
            torch.cat([batch["current"], batch["next"], batch["goal"]])
        ).chunk(3)
        before = latent_distance(z_current, z_goal)
        after = latent_distance(z_next, z_goal)
        closer = (after < before).float() + 0.5 * (after == before).float()
        self.log(f"{stage}/closer_after_step", closer.mean(), batch_size=size, sync_dist=True)

    def validation_step(self, batch: Any, batch_idx: int) -> None:
        self._evaluation_step(batch, batch_idx, "val")

    def test_step(self, batch: Any, batch_idx: int) -> None:
        self._evaluation_step(batch, batch_idx, "test")

    def predict_step(self, batch: Any, batch_idx: int) -> torch.Tensor:
        frames = batch["frame"] if isinstance(batch, Mapping) else batch
        return self.encode(frames)

    # -- checkpoints ---------------------------------------------------------------------

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        # What the export needs besides the EMA weights: plain values only, so that the
        # checkpoint loads with torch.load(weights_only=True).
        checkpoint[CHECKPOINT_KEY] = {
            "format": ENCODER_FORMAT,
            "net": self._evaluated("encoder").config,
            "kind": self.kind,
            "objective": self.hparams.objective,
            "hparams": {k: v for k, v in self.hparams.items() if not k.startswith("_")},
            "source": dict(self.source),
        }
