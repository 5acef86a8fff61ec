"""The frame models ``DreamerKitchen-v0`` uses, each behind one contract.

- the **subgoal model** (:class:`SubgoalModel`), which imagines the frame k steps ahead
  of the current one, optionally toward a task. The env, the batched imagination wrapper
  (:class:`src.envs.wrappers.BatchedImagination`) and the fit checks below read nothing
  of it beyond this contract, so any object that has it can stand in for the shipped
  :class:`src.diffusion.predictor.SubgoalPredictor` (a test double, a recording wrapper,
  another network);
- the **frame encoder** (:class:`FrameEncoder`), frame → z ∈ R^d, in whose space the env
  shows and rewards the dream with ``goal_representation="latent"`` or
  ``potential="latent"``; the shipped one is :class:`src.encoder.FrameEncoderModel` from
  ``checkpoints/`` (:data:`DEFAULT_ENCODER`, chosen in results/encoder/README.md).

The env resolves both in one place (``DreamerKitchenEnv._resolve_frame_models``).

How the env's subgoal model is loaded is :class:`ImaginationSettings`, built once from
the env's flat ``make()`` kwargs (``checkpoint``, ``device``, ``sampler``,
``sampler_steps``, ``sampler_precision``, ``guidance_scale``, ``sampler_runtime``: the
names configs and the command line use).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol, get_args, runtime_checkable

import numpy as np
import torch

from src.diffusion.predictor import INFERENCE_DEFAULTS, SHIPPED_CHECKPOINT
from src.utils.io import missing_file
from src.utils.shipped import shipped_file

DEFAULT_CHECKPOINT = SHIPPED_CHECKPOINT
# The frame encoder the env measures in unless told otherwise: the time-contrastive (VIP)
# one, chosen by `bench encoder` on the held-out episodes and the order stated before
# measuring (results/encoder/README.md).
DEFAULT_ENCODER_NAME = "encoder_time_contrastive.safetensors"
DEFAULT_ENCODER = shipped_file(DEFAULT_ENCODER_NAME)
# How subgoals are imagined unless the caller says otherwise: the shipped model's
# inference defaults (chosen with bench sampler and bench env; docs/env.md).
DEFAULT_SAMPLER = INFERENCE_DEFAULTS["sampler"]
DEFAULT_SAMPLER_STEPS = INFERENCE_DEFAULTS["steps"]
DEFAULT_PRECISION = INFERENCE_DEFAULTS["precision"]
DEFAULT_GUIDANCE_SCALE = INFERENCE_DEFAULTS["guidance_scale"]
DEFAULT_RUNTIME = INFERENCE_DEFAULTS["runtime"]

# "task": dream toward the task in progress (the first requested task not yet done);
# "none": the model's unconditioned dream; "auto": "task" when the model knows tasks.
SubgoalCondition = Literal["auto", "task", "none"]
SUBGOAL_CONDITIONS: tuple[str, ...] = get_args(SubgoalCondition)


@runtime_checkable
class SubgoalModel(Protocol):
    """What the env needs of a subgoal model.

    - ``image_size``: the side of the square frames it takes and imagines;
    - ``task_vocabulary``: the task names it can be conditioned on, None for a model
      trained without tasks;
    - ``data_config``: how its training frames were made; the env reads
      ``render_preset`` (absent: the project's default preset) to render alike;
    - ``predict(frames, generator, tasks=None)``: uint8 frames (B, H, W) → the imagined
      uint8 frames (B, H, W); the env passes its one frame as (1, H, W). ``generator``
      seeds the noise (same seed, same dreams); ``tasks`` is one task name per frame
      for a task-conditioned dream, None for an unconditioned one.
    """

    @property
    def image_size(self) -> int: ...

    @property
    def task_vocabulary(self) -> list[str] | None: ...

    @property
    def data_config(self) -> Mapping[str, Any]: ...

    def predict(
        self,
        frames: np.ndarray,
        generator: torch.Generator | None,
        tasks: Sequence[str | None] | None = None,
    ) -> np.ndarray: ...


# What check_subgoal_model names when a model lacks some of it: the contract's own members.
SUBGOAL_MODEL_MEMBERS = tuple(name for name in vars(SubgoalModel) if not name.startswith("_"))


def check_subgoal_model(model: Any) -> None:
    """Raise a ``TypeError`` naming what ``model`` lacks of :class:`SubgoalModel`."""
    if isinstance(model, SubgoalModel):
        return
    missing = [name for name in SUBGOAL_MODEL_MEMBERS if not hasattr(model, name)]
    raise TypeError(
        f"the subgoal model (a {type(model).__name__}) lacks {', '.join(missing)}: a "
        "predictor= passed to DreamerKitchen-v0 needs image_size, task_vocabulary (None "
        "without tasks), data_config (a mapping, {} will do) and predict(frames, "
        "generator, tasks=None) (SubgoalModel, src/envs/frame_models.py)"
    )


def resolve_condition(subgoal_condition: str, model: SubgoalModel | None) -> str:
    """``subgoal_condition`` with ``"auto"`` resolved: ``"task"`` when ``model`` has a
    task vocabulary, else ``"none"`` (no model: ``"none"``); an unknown value is a
    ``ValueError``."""
    if subgoal_condition not in SUBGOAL_CONDITIONS:
        raise ValueError(
            f"subgoal_condition must be one of {SUBGOAL_CONDITIONS}, got {subgoal_condition!r}"
        )
    if subgoal_condition != "auto":
        return subgoal_condition
    known = model is not None and model.task_vocabulary is not None
    return "task" if known else "none"


def check_model_fit(model: SubgoalModel, kwargs: Mapping[str, Any]) -> None:
    """Raise a ``ValueError`` naming the kwarg when the env ``kwargs`` (its make()
    kwargs, ``tasks_to_complete`` among them) do not fit the subgoal ``model``: its
    frame size, the render preset it was trained on, and for task-conditioned dreams
    the tasks it knows; a ``TypeError`` when ``model`` is no :class:`SubgoalModel`."""
    check_subgoal_model(model)
    size = model.image_size
    image_size = kwargs.get("image_size")
    if size is not None and image_size is not None and image_size != size:
        raise ValueError(
            f"image_size={image_size} but the subgoal model imagines {size}x{size} "
            f"frames; leave image_size unset or pass image_size={size}"
        )
    model_preset = model.data_config.get("render_preset")
    render_preset = kwargs.get("render_preset")
    if model_preset is not None and render_preset is not None and render_preset != model_preset:
        raise ValueError(
            f"render_preset={render_preset!r} but the subgoal model was trained on "
            f"{model_preset!r} frames; pass render_preset={model_preset!r} or leave it unset"
        )
    condition = resolve_condition(kwargs.get("subgoal_condition", "auto"), model)
    if kwargs.get("goal_source", "diffusion") != "diffusion" or condition != "task":
        return
    vocabulary = model.task_vocabulary
    if vocabulary is None:
        raise ValueError(
            "subgoal_condition='task' needs a task-conditioned subgoal model, and this one "
            "was trained without tasks; pass subgoal_condition='none'"
        )
    unknown = [t for t in kwargs["tasks_to_complete"] if t not in vocabulary]
    if unknown:
        raise ValueError(
            f"the subgoal model was not trained on task(s) {unknown} (it knows {vocabulary}); "
            "pass subgoal_condition='none' to dream without a task"
        )


# The env's make() kwargs (and config keys) → the fields of ImaginationSettings.
ENV_KWARGS = {
    "checkpoint": "checkpoint",
    "device": "device",
    "sampler": "sampler",
    "sampler_steps": "sampler_steps",
    "sampler_precision": "precision",
    "guidance_scale": "guidance_scale",
    "sampler_runtime": "runtime",
}


@dataclass(frozen=True)
class ImaginationSettings:
    """Which subgoal model imagines, and how: the checkpoint (None: the shipped one; see
    :func:`subgoal_checkpoint_path`), the device, the sampler and its steps, the
    precision ("auto", "32" or "bf16"; a config's number 32 too), the classifier-free
    guidance scale, and the runtime ("auto", "torch" or "onnx")."""

    checkpoint: str | None = None
    device: str = "cpu"
    sampler: str = DEFAULT_SAMPLER
    sampler_steps: int = DEFAULT_SAMPLER_STEPS
    precision: str | int = DEFAULT_PRECISION
    guidance_scale: float = DEFAULT_GUIDANCE_SCALE
    runtime: str = DEFAULT_RUNTIME

    @classmethod
    def from_env_kwargs(cls, kwargs: Mapping[str, Any]) -> ImaginationSettings:
        """The settings that the env's make() ``kwargs`` name (:data:`ENV_KWARGS`; any
        other key is not the model's and is left out), the defaults for the rest."""
        return cls(**{field: kwargs[key] for key, field in ENV_KWARGS.items() if key in kwargs})

    def load(self):
        """The subgoal model, a :class:`~src.diffusion.predictor.SubgoalPredictor`, with a
        clear error when its file is not there."""
        from src.diffusion.predictor import SubgoalPredictor

        path = subgoal_checkpoint_path(self.checkpoint)
        if not path.is_file():
            hint = (
                "the shipped default model is missing from checkpoints/; reinstall from a "
                "clone that has it, or train one (python -m src.cli fit --config "
                "configs/diffusion/cpu.yaml)"
                if self.checkpoint is None
                else "name a .ckpt from `fit` or a .safetensors export (the env's checkpoint=, "
                "a benchmark's --checkpoint)"
            )
            raise FileNotFoundError(f"{missing_file(path, 'subgoal model')}: {hint}")
        return SubgoalPredictor.from_checkpoint(
            path,
            device=self.device,
            sampler=self.sampler,
            steps=self.sampler_steps,
            precision=str(self.precision),  # a config's 32 is the precision "32"
            guidance_scale=self.guidance_scale,
            runtime=self.runtime,
        )


def subgoal_checkpoint_path(checkpoint: str | None = None) -> Path:
    """The file the env's ``checkpoint`` names: None is the shipped default model; a bare
    file name that is no file here but is one of the shipped models (``checkpoints/``, e.g.
    ``subgoal_cpu.safetensors``) is that shipped file, so a config can pin a shipped model
    wherever the project is installed; anything else is a path."""
    return _shipped_or_path(checkpoint, DEFAULT_CHECKPOINT)


def encoder_path(encoder: str | None = None) -> Path:
    """The file the env's ``encoder`` names, as :func:`subgoal_checkpoint_path` resolves a
    subgoal model's: None is :data:`DEFAULT_ENCODER`, a bare shipped name
    (``encoder_beta_vae.safetensors``) the shipped file, anything else a path."""
    return _shipped_or_path(encoder, DEFAULT_ENCODER)


def _shipped_or_path(name: str | None, default: Path) -> Path:
    if name is None:
        return default
    path = Path(name)
    if path.name == name and not path.exists() and shipped_file(name).is_file():
        return shipped_file(name)
    return path


@runtime_checkable
class FrameEncoder(Protocol):
    """What the env needs of a frame encoder.

    - ``image_size``: the side of the square frames it takes;
    - ``latent_dim``: d, the length of z;
    - ``encode(frames)``: uint8 frames (B, 1, H, W) → z, float32 (B, d); deterministic
      (the same frame, the same z), so a latent reward HER recomputes is the one ``step``
      paid.
    """

    @property
    def image_size(self) -> int: ...

    @property
    def latent_dim(self) -> int: ...

    def encode(self, frames: np.ndarray) -> np.ndarray: ...


FRAME_ENCODER_MEMBERS = tuple(name for name in vars(FrameEncoder) if not name.startswith("_"))


def check_frame_encoder(model: Any, image_size: int) -> None:
    """Raise a ``TypeError`` naming what ``model`` lacks of :class:`FrameEncoder`, and a
    ``ValueError`` when it takes frames of another size than the env's ``image_size``."""
    if not isinstance(model, FrameEncoder):
        missing = [name for name in FRAME_ENCODER_MEMBERS if not hasattr(model, name)]
        raise TypeError(
            f"the frame encoder (a {type(model).__name__}) lacks {', '.join(missing)}: a "
            "frame_encoder= passed to DreamerKitchen-v0 needs image_size, latent_dim and "
            "encode(frames) (FrameEncoder, src/envs/frame_models.py)"
        )
    if model.image_size != image_size:
        raise ValueError(
            f"the frame encoder takes {model.image_size}x{model.image_size} frames but the "
            f"env renders {image_size}x{image_size}; pass an encoder trained at {image_size} "
            f"px (encoder=...) or image_size={model.image_size}"
        )


def load_frame_encoder(encoder: str | None = None, device: str = "cpu") -> FrameEncoder:
    """The frame encoder the env's ``encoder`` names (:func:`encoder_path`), with a clear
    error when its file is not there."""
    from src.encoder.encoder import FrameEncoderModel

    path = encoder_path(encoder)
    if not path.is_file():
        hint = (
            "the shipped default encoder is missing from checkpoints/; reinstall from a "
            "clone that has it, or train one (python -m src.cli fit --config "
            "configs/encoder/tcn.yaml, then export_encoder)"
            if encoder is None
            else "name an exported .safetensors (the env's encoder=, a benchmark's option; "
            "python -m src.cli export_encoder makes one)"
        )
        raise FileNotFoundError(f"{missing_file(path, 'frame encoder')}: {hint}")
    return FrameEncoderModel.from_file(path, device=device)


def load_subgoal_predictor(
    checkpoint: str | None = None,
    device: str = "cpu",
    sampler: str = DEFAULT_SAMPLER,
    steps: int = DEFAULT_SAMPLER_STEPS,
    precision: str | int = DEFAULT_PRECISION,
    guidance_scale: float = DEFAULT_GUIDANCE_SCALE,
    runtime: str = DEFAULT_RUNTIME,
):
    """:meth:`ImaginationSettings.load` for callers that hold the settings apart."""
    return ImaginationSettings(
        checkpoint, device, sampler, steps, precision, guidance_scale, runtime
    ).load()
