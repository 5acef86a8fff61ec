"""Inference API of the subgoal model: frames in, imagined frames k steps ahead out.

This is all the environment knows of the diffusion stage. It loads either a Lightning
checkpoint of :class:`~src.diffusion.module.SubgoalDDPM` (taking its EMA weights) or
the weights-only export written by :meth:`SubgoalPredictor.save_weights` — a
``.safetensors`` file with a ``.json`` config beside it, a few MB, which is how the
project ships its default model.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from src.diffusion.sampling import (
    SAMPLERS,
    check_prediction_target,
    make_scheduler,
    sample_subgoal,
)
from src.diffusion.unet import ConditionalUNet
from src.utils.frames import frames_to_unit_range, unit_range_to_frames
from src.utils.io import atomic_paths, missing_file
from src.utils.lightning_checkpoint import read_lightning_checkpoint
from src.utils.precision import bfloat16_is_native
from src.utils.shipped import shipped_file

# A SubgoalDDPM checkpoint carries this entry (architecture and noise schedule); the
# weights-only export carries the same dict as JSON. Its presence marks the file as ours.
# Defined here, not beside the LightningModule, so inference never imports Lightning.
CHECKPOINT_KEY = "subgoal_model"
CHECKPOINT_FORMAT = "dreamer-subgoal-ddpm/1"
_EMA_PREFIX = "ema.module."
# "auto": bf16 where the device multiplies bfloat16 natively, else 32 (src/utils/precision.py).
PRECISIONS = ("auto", "32", "bf16")
# What runs the network: PyTorch, or ONNX Runtime (float32 on the CPU, where it saves
# PyTorch's per-operator overhead at batch 1: src/diffusion/onnx_runtime.py); "auto":
# ONNX Runtime where it can run, i.e. on the CPU in float32, else PyTorch.
RUNTIMES = ("auto", "torch", "onnx")
# The env's default subgoal model (checkpoints/README.md): what DreamerKitchen-v0 loads
# without a ``checkpoint`` kwarg. Since 2026-12-24 the distilled student of the dream-cost
# study (results/dream_cost/README.md): a quarter of the FLOPs of subgoal_cpu's dream
# (0.596 against 2.42 GFLOP), PPO on DreamerKitchen-v0 1.39× as fast under ONNX Runtime
# (0.317 against 0.228 × ppo_state), 2.0 dB higher PSNR and test-split task direction
# 0.81; its validation direction, 0.787, is one state of 61 below the 0.8 asked (the
# teacher's own is 0.803). A policy trained with another model pins it by name and
# hash (env.kwargs.checkpoint and the sha256 lines export_policy writes; checked by
# src/rl/evaluate.py).
SHIPPED_MODEL_NAME = "subgoal_patch2_distill.safetensors"
# The default until 2026-12-24, the task-conditioned `cpu` preset: the teacher the default
# learned its task conditioning from, the network bench subgoal_nets' cheaper candidates
# are changes of, and the model the shipped agent was trained with (it pins it:
# checkpoints/ppo_dreamer_kettle.yaml). Named for what it is, so that those uses do not
# move with the default.
TEACHER_MODEL_NAME = "subgoal_cpu.safetensors"


# The default subgoal model that ships with the project, and how it imagines unless told
# otherwise, chosen with bench sampler and bench env (the measurements:
# docs/subgoal_model.md, "Why these inference defaults"): DDIM-1, as the residual x0
# model is close to deterministic, so one network pass from pure noise (the conditional
# mean) scores as well as more steps; no guidance (w ≠ 1 costs a second pass and did not
# raise the task-direction score); float32 under ONNX Runtime on the CPU (runtime
# "auto": the same dreams, in less time).
#
# Precision "32", not "auto" (bf16 where the CPU has bfloat16 units), since 2026-12-24:
# ONNX Runtime runs float32 only, so "auto" would dream in bf16 under PyTorch on a CPU
# with AMX and in float32 under ONNX Runtime on one without: two dreams (bf16 and float32
# dreams differ by 0.154 grey levels on average, 4 at most: docs/performance.md) and two
# runtimes for one default. "32" gives one dream on every CPU, as the rl variants built
# on configs/rl/ppo_dreamer.yaml already pin, and the one the default model was trained
# (float32) and measured in. What bf16 under PyTorch would save on an AMX CPU against
# float32 under ONNX Runtime for this network was not measured; "auto" or "bf16" still
# asks for it (and on a GPU, where ONNX Runtime does not run, for bf16 autocast).
SHIPPED_CHECKPOINT = shipped_file(SHIPPED_MODEL_NAME)
TEACHER_CHECKPOINT = shipped_file(TEACHER_MODEL_NAME)
INFERENCE_DEFAULTS = {
    "sampler": "ddim",
    "steps": 1,
    "precision": "32",
    "guidance_scale": 1.0,
    "runtime": "auto",
}
# The data-module settings that define the frames and the validation split.
DATA_CONFIG_KEYS = (
    "dataset_id",
    "k",
    "num_episodes",
    "image_size",
    "render_preset",
    "tasks",
    "val_fraction",
    "test_fraction",
    "split_seed",
)


def resolve_device(device: str | torch.device = "auto") -> torch.device:
    """``"auto"`` picks CUDA, then Apple MPS, then the CPU; ``ValueError`` for a name
    that is no torch device, or a device this machine does not have."""
    if str(device) != "auto":
        try:
            resolved = torch.device(device)
        except RuntimeError:
            raise ValueError(
                f"device {device!r} is not a torch device: cpu, cuda, cuda:N, mps, or auto"
            ) from None
        available = {"cuda": torch.cuda.is_available, "mps": torch.backends.mps.is_available}
        if resolved.type in available and not available[resolved.type]():
            raise ValueError(
                f"device {device!r}: this machine's torch has no {resolved.type} device; "
                "use cpu, or auto (the best device there is)"
            )
        return resolved
    if torch.cuda.is_available():
        return torch.device("cuda")
    if torch.backends.mps.is_available():
        return torch.device("mps")
    return torch.device("cpu")


def resolve_runtime(runtime: str, device: torch.device, precision: str) -> str:
    """``runtime`` with "auto" resolved for a predictor on ``device`` at ``precision``
    ("32" or "bf16", itself resolved): ONNX Runtime runs float32 on the CPU only."""
    if runtime not in RUNTIMES:
        raise ValueError(f"runtime must be one of {RUNTIMES}, got {runtime!r}")
    onnx_can_run = device.type == "cpu" and precision == "32"
    if runtime == "auto":
        return "onnx" if onnx_can_run else "torch"
    if runtime == "onnx" and not onnx_can_run:
        raise ValueError(
            f"runtime='onnx' runs float32 on the CPU, but this predictor is set to "
            f"precision {precision!r} on {device}; use runtime='torch' (or 'auto'), "
            "or precision='32' and device='cpu'"
        )
    return runtime


class SubgoalPredictor:
    """Imagines I_{t+k} from I_t (and the task in progress) with the EMA network and a
    fast sampler.

    ``predict`` takes either uint8 frames (B, H, W) — NumPy or torch — and returns
    uint8 frames of the same shape and kind, or float tensors (B, 1, H, W) in [-1, 1]
    and returns the same. H = W = :attr:`image_size`. A task-conditioned model
    (:attr:`task_vocabulary` not None) also takes one task name (or None) per frame;
    ``guidance_scale`` w ≠ 1 applies classifier-free guidance (two network passes).
    """

    def __init__(
        self,
        net: ConditionalUNet,
        noise_scheduler_config: Mapping[str, Any],
        device: str | torch.device = "auto",
        sampler: str = "ddim",
        steps: int = 10,
        data_config: Mapping[str, Any] | None = None,
        prediction_target: str = "frame",
        precision: str = "32",
        guidance_scale: float = 1.0,
        runtime: str = "torch",
    ) -> None:
        if precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {PRECISIONS}, got {precision!r}")
        self.guidance_scale = float(guidance_scale)
        if not math.isfinite(self.guidance_scale):  # NaN or ∞ would dream black frames
            raise ValueError(f"guidance_scale must be a finite number, got {guidance_scale}")
        self.device = resolve_device(device)
        if precision == "auto":
            precision = "bf16" if bfloat16_is_native(self.device) else "32"
        runtime = resolve_runtime(runtime, self.device, precision)
        # What runs, "auto" resolved: benchmarks report it.
        self.precision, self.runtime = precision, runtime
        self.net = net.to(self.device).eval().requires_grad_(False)
        # What the samplers call: the network itself, or its ONNX Runtime session.
        self._forward = self.net
        if runtime == "onnx":
            from src.diffusion.onnx_runtime import OnnxNet

            self._forward = OnnxNet(self.net)
        self.noise_scheduler_config = dict(noise_scheduler_config)
        # The frame pairs the model was trained on (dataset, k, render preset, split), so
        # a benchmark scores the same validation episodes and an env renders alike.
        self.data_config = dict(data_config or {})
        self.prediction_target = check_prediction_target(prediction_target)
        self.set_sampler(sampler, steps)

    def with_runtime(self, runtime: str) -> SubgoalPredictor:
        """A predictor of the same network and settings, run by ``runtime``."""
        return SubgoalPredictor(
            self.net,
            self.noise_scheduler_config,
            device=self.device,
            sampler=self.sampler,
            steps=self.steps,
            data_config=self.data_config,
            prediction_target=self.prediction_target,
            precision=self.precision,
            guidance_scale=self.guidance_scale,
            runtime=runtime,
        )

    @property
    def image_size(self) -> int:
        return self.net.sample_size

    @property
    def task_vocabulary(self) -> list[str] | None:
        """The tasks the model can be conditioned on; None for an unconditioned model."""
        return self.net.task_vocabulary

    def set_sampler(self, sampler: str, steps: int) -> None:
        if sampler not in SAMPLERS:
            raise ValueError(f"unknown sampler {sampler!r}; choose one of {', '.join(SAMPLERS)}")
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps}")
        self.sampler, self.steps = sampler, steps
        self._scheduler = make_scheduler(sampler, self.noise_scheduler_config)

    # -- loading and saving ------------------------------------------------------------

    @classmethod
    def from_checkpoint(
        cls,
        path: str | Path,
        device: str | torch.device = "auto",
        sampler: str = "ddim",
        steps: int = 10,
        precision: str = "32",
        guidance_scale: float = 1.0,
        runtime: str = "torch",
    ) -> SubgoalPredictor:
        """Load a ``.ckpt`` from training or a ``.safetensors`` export (config beside it).

        ``precision="bf16"`` runs the network under bfloat16 autocast (faster on CPUs
        with bfloat16 units, far slower on CPUs without them: docs/performance.md,
        "Precision"); ``"auto"`` chooses it only where the device has them. The
        sampler's arithmetic stays in float32.
        ``runtime="onnx"`` runs the network with ONNX Runtime (float32, CPU); ``"auto"``
        chooses it wherever it can run."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(missing_file(path, "subgoal model"))
        if path.suffix == ".safetensors":
            meta, state_dict = _read_export(path)
        elif path.suffix == ".zip":  # the other kind of file in checkpoints/
            raise ValueError(
                f"{path} is a policy (.zip), not a subgoal model: a subgoal model is a fit "
                ".ckpt or an exported .safetensors; a policy goes to evaluate or export_policy"
            )
        else:
            meta, state_dict = _read_lightning_checkpoint(path)
        config_source = _config_path(path) if path.suffix == ".safetensors" else path
        net = _load_net(meta, state_dict, path, config_source)
        return cls(
            net,
            meta["noise_scheduler"],
            device=device,
            sampler=sampler,
            steps=steps,
            data_config=meta.get("data"),
            # Checkpoints from before the option existed diffused the frame itself.
            prediction_target=meta.get("prediction_target", "frame"),
            precision=precision,
            guidance_scale=guidance_scale,
            runtime=runtime,
        )

    def save_weights(self, path: str | Path) -> Path:
        """Write the weights to ``path`` (.safetensors) and the config to ``path``.json."""
        path = Path(path)
        if path.suffix != ".safetensors":
            raise ValueError(f"weights go to a .safetensors file, got {path}")
        state_dict = {k: v.detach().cpu().contiguous() for k, v in self.net.state_dict().items()}
        meta = {
            "format": CHECKPOINT_FORMAT,
            "net": self.net.config,
            "noise_scheduler": self.noise_scheduler_config,
            "data": self.data_config,
            "prediction_target": self.prediction_target,
        }
        with atomic_paths([path, _config_path(path)]) as (weights, config):
            save_file(state_dict, str(weights))
            config.write_text(json.dumps(meta, indent=2) + "\n")
        return path

    # -- inference ---------------------------------------------------------------------

    @torch.inference_mode()
    def predict(
        self,
        frames: np.ndarray | torch.Tensor,
        generator: torch.Generator | None = None,
        tasks: Sequence[str | None] | None = None,
    ) -> np.ndarray | torch.Tensor:
        """Imagined futures of ``frames``, in the same form as ``frames``.

        ``generator`` seeds the sampling noise; the same seed gives the same frames.
        ``tasks``: one task name per frame (None: no task) for a task-conditioned model;
        leaving it out predicts without a task (the null task).
        """
        as_numpy = isinstance(frames, np.ndarray)
        tensor = torch.from_numpy(frames) if as_numpy else frames
        task = None
        if tasks is not None:
            if len(tasks) != tensor.shape[0]:
                raise ValueError(f"got {len(tasks)} tasks for {tensor.shape[0]} frames")
            task = self.net.task_ids(list(tasks), device=self.device)
        if tensor.dtype == torch.uint8:
            if tensor.ndim != 3:
                raise ValueError(f"uint8 frames must be (B, H, W), got shape {tuple(tensor.shape)}")
            self._check_size(tensor.shape[-2:])
            current = frames_to_unit_range(tensor.to(self.device))
            out = unit_range_to_frames(self._imagine(current, generator, task)).to(tensor.device)
        elif tensor.is_floating_point():
            if tensor.ndim != 4 or tensor.shape[1] != self.net.image_channels:
                raise ValueError(
                    f"float frames must be (B, {self.net.image_channels}, H, W) in [-1, 1], "
                    f"got shape {tuple(tensor.shape)}"
                )
            self._check_size(tensor.shape[-2:])
            if not torch.isfinite(tensor).all():
                # The network would turn them into all-NaN dreams, and NaN rewards.
                raise ValueError("float frames contain NaN or infinite values")
            if tensor.numel() and (tensor.min() < -1.001 or tensor.max() > 1.001):
                raise ValueError(
                    f"float frames must lie in [-1, 1], got [{tensor.min().item():.3g}, "
                    f"{tensor.max().item():.3g}] (uint8 frames go in as uint8)"
                )
            current = tensor.to(self.device, torch.float32)
            out = self._imagine(current, generator, task).to(tensor.device, tensor.dtype)
        else:
            raise TypeError(
                f"frames must be uint8 (B, H, W) or float (B, 1, H, W), got dtype {tensor.dtype}"
            )
        return out.numpy() if as_numpy else out

    def _imagine(
        self,
        current: torch.Tensor,
        generator: torch.Generator | None,
        task: torch.Tensor | None,
    ) -> torch.Tensor:
        with torch.autocast(
            self.device.type, dtype=torch.bfloat16, enabled=self.precision == "bf16"
        ):
            imagined = sample_subgoal(
                self._forward,
                self._scheduler,
                current,
                self.steps,
                generator=generator,
                prediction_target=self.prediction_target,
                task=task,
                guidance_scale=self.guidance_scale,
                null_task=self.net.null_task if self.task_vocabulary is not None else None,
            )
        return imagined.float()

    def _check_size(self, size: torch.Size) -> None:
        if tuple(size) != (self.image_size, self.image_size):
            raise ValueError(
                f"frames are {size[0]}x{size[1]} but this model was trained on "
                f"{self.image_size}x{self.image_size} frames; render at {self.image_size} px"
            )


def _config_path(weights_path: Path) -> Path:
    return weights_path.with_suffix(".json")


def _check_meta(meta: Any, source: Path) -> dict[str, Any]:
    if not isinstance(meta, Mapping) or meta.get("format") != CHECKPOINT_FORMAT:
        found = meta.get("format") if isinstance(meta, Mapping) else type(meta).__name__
        raise ValueError(
            f"{source} is not a subgoal-model checkpoint: expected format "
            f"{CHECKPOINT_FORMAT!r}, found {found!r}"
        )
    return dict(meta)


def _read_export(path: Path) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    config_path = _config_path(path)
    if not config_path.is_file():
        raise FileNotFoundError(
            f"{path} needs its config {config_path.name} beside it (python -m src.cli export "
            "writes both)"
        )
    try:
        meta = json.loads(config_path.read_text())
    except ValueError as error:  # JSONDecodeError, or bytes that are not text
        raise ValueError(
            f"{config_path} is not valid JSON ({error}): the config of {path.name} is damaged; "
            "export the model again (python -m src.cli export)"
        ) from error
    meta = _check_meta(meta, config_path)
    try:
        state_dict = load_file(str(path))
    except SafetensorError as error:
        raise ValueError(
            f"{path} is not a readable safetensors file ({error}): truncated or damaged; "
            "export the model again (python -m src.cli export)"
        ) from error
    return meta, state_dict


def _read_lightning_checkpoint(path: Path) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    checkpoint = read_lightning_checkpoint(
        path,
        "subgoal-model",
        "SubgoalDDPM",
        CHECKPOINT_KEY,
        "written by SubgoalDDPM in training; a frame encoder's .ckpt goes to export_encoder",
    )
    meta = _check_meta(checkpoint[CHECKPOINT_KEY], path)
    datamodule = checkpoint.get("datamodule_hyper_parameters") or {}
    meta["data"] = {key: datamodule[key] for key in DATA_CONFIG_KEYS if key in datamodule}
    state_dict = {
        key[len(_EMA_PREFIX) :]: value
        for key, value in checkpoint["state_dict"].items()
        if key.startswith(_EMA_PREFIX)
    }
    return meta, state_dict


def _load_net(
    meta: Mapping[str, Any],
    state_dict: Mapping[str, torch.Tensor],
    path: Path,
    config_source: Path,
) -> ConditionalUNet:
    """The network ``meta`` describes, with the weights of ``path``; a config that does not
    fit itself or the weights is a ``ValueError`` naming the file and what is wrong, where
    torch's state-dict error would list every tensor."""
    try:
        net = ConditionalUNet.from_config(meta["net"])
    except (KeyError, TypeError, ValueError) as error:
        raise ValueError(f"{config_source}: its net config builds no network ({error})") from error
    image_size = (meta.get("data") or {}).get("image_size")
    if image_size is not None and image_size != net.sample_size:
        raise ValueError(
            f"{config_source}: net.sample_size is {net.sample_size} but data.image_size is "
            f"{image_size}; a model is trained on frames of its own size, so one of them is wrong"
        )
    expected = net.state_dict()
    reshaped = [
        f"{key} {tuple(state_dict[key].shape)} where the config makes {tuple(tensor.shape)}"
        for key, tensor in expected.items()
        if key in state_dict and state_dict[key].shape != tensor.shape
    ]
    missing = [key for key in expected if key not in state_dict]
    unexpected = [key for key in state_dict if key not in expected]
    problems = [_first(reshaped)] if reshaped else []
    problems += [f"missing {_first(missing)}"] if missing else []
    problems += [f"unexpected {_first(unexpected)}"] if unexpected else []
    if problems:
        raise ValueError(
            f"{path}: its weights do not fit the network that {config_source.name} describes "
            f"(compare its image_channels, block_out_channels, layers_per_block and "
            f"task_vocabulary with the training config): " + "; ".join(problems)
        )
    net.load_state_dict(state_dict)
    return net


def _first(items: Sequence[str], count: int = 2) -> str:
    more = f" and {len(items) - count} more" if len(items) > count else ""
    return "; ".join(items[:count]) + more
