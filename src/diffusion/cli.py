"""``fit`` / ``validate`` / ``test`` / ``predict`` of the subgoal model through LightningCLI.

The model class is fixed (:class:`SubgoalDDPM`); the data module is named by class
path in the config (``data: {class_path: src.data.FramePairDataModule, ...}``), so
this module imports the data stage only when a config asks for it. Every checkpoint
is written atomically: a crash mid-write leaves the previous ``last.ckpt`` intact,
and ``fit --ckpt_path last`` can always resume.
"""

from __future__ import annotations

import os
from typing import Any

import torch
from lightning.fabric.utilities.types import _PATH
from lightning.pytorch.cli import LightningCLI
from lightning.pytorch.plugins.io import TorchCheckpointIO

from src.diffusion.module import SubgoalDDPM
from src.utils.io import atomic_path


class AtomicCheckpointIO(TorchCheckpointIO):
    """``torch.save`` to a temporary file beside the target, then ``os.replace`` it."""

    def save_checkpoint(
        self, checkpoint: dict[str, Any], path: _PATH, storage_options: Any | None = None
    ) -> None:
        if storage_options is not None:
            raise TypeError(f"{type(self).__name__} takes no storage_options")
        with atomic_path(os.fspath(path), suffix=".ckpt.tmp") as tmp:
            torch.save(checkpoint, tmp)


def make_cli(argv: list[str], run: bool = True) -> LightningCLI:
    """LightningCLI of :class:`SubgoalDDPM`; with ``run=False``, ``argv`` has no subcommand
    and the returned CLI holds the configured ``model``, ``datamodule`` and ``trainer``."""
    return LightningCLI(
        SubgoalDDPM,
        datamodule_class=None,
        subclass_mode_data=True,
        trainer_defaults={"plugins": {"class_path": f"{__name__}.AtomicCheckpointIO"}},
        # The configuration is written beside each run; a resumed run may reuse its dir.
        save_config_kwargs={"overwrite": True},
        auto_configure_optimizers=False,
        args=argv,
        run=run,
    )


def main(argv: list[str]) -> int:
    """Run LightningCLI on ``argv`` (the subcommand first, e.g. ``["fit", "--config", …]``)."""
    make_cli(argv)
    return 0
