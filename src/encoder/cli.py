"""``fit`` / ``validate`` / ``test`` / ``predict`` of the frame encoder through LightningCLI.

The same CLI as the subgoal model's (:class:`~src.diffusion.cli.SubgoalCLI`: atomic
checkpoints, ``--ckpt_path last`` refused where there is no last checkpoint unless
``--allow_missing_ckpt true``, a warning for bf16 where bfloat16 is emulated), with the
model named by class path, ``model: {class_path: src.encoder.module.FrameEncoder,
init_args: {...}}``: that name is how ``python -m src.cli fit`` tells an encoder config
from a subgoal-model one (:func:`src.encoder.routing.lightning_cli_module`). Options
still take the short form, ``--model.latent_dim 32``.
"""

from __future__ import annotations

from lightning.pytorch.cli import LightningCLI

from src.diffusion.cli import SubgoalCLI
from src.diffusion.cli import make_cli as subgoal_cli
from src.encoder.module import FrameEncoder


class EncoderCLI(SubgoalCLI):
    """:class:`SubgoalCLI` for :class:`FrameEncoder`: its checkpoint and precision checks
    are the model's trainer's, not the model's, so they apply unchanged."""


def make_cli(argv: list[str], run: bool = True) -> LightningCLI:
    """LightningCLI of :class:`FrameEncoder` (its presets name the class, as
    ``model.class_path``); with ``run=False``, ``argv`` has no subcommand and the returned
    CLI holds the configured ``model``, ``datamodule`` and ``trainer``."""
    return subgoal_cli(argv, run, EncoderCLI, FrameEncoder, subclass_mode_model=True)


def main(argv: list[str]) -> int:
    """Run LightningCLI on ``argv`` (the subcommand first, e.g. ``["fit", "--config", …]``)."""
    make_cli(argv)
    return 0
