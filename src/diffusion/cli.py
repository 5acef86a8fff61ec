"""``fit`` / ``validate`` / ``test`` / ``predict`` of the subgoal model through LightningCLI.

The model class is fixed (:class:`SubgoalDDPM`); the data module is named by class
path in the config (``data: {class_path: src.data.FramePairDataModule, ...}``), so
this module imports the data stage only when a config asks for it. Every checkpoint
is written atomically by Lightning's own ``TorchCheckpointIO`` (it serialises to memory,
then writes through an fsspec transaction: a temporary file moved into place), so a
crash mid-write leaves the previous ``last.ckpt`` intact and ``fit --ckpt_path last``
can always resume. Where there is no last checkpoint,
``--ckpt_path last`` is an error naming the directory (Lightning only warns and trains
from step 0, so a wrong directory would silently start over); ``--allow_missing_ckpt
true`` asks for "resume if present".
"""

from __future__ import annotations

import warnings
from argparse import ArgumentError

from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.cli import LightningArgumentParser, LightningCLI
from lightning.pytorch.utilities import rank_zero_warn

from src.diffusion.module import SubgoalDDPM
from src.utils.errors import debugging
from src.utils.precision import bfloat16_is_native


class SubgoalCLI(LightningCLI):
    """LightningCLI that refuses ``--ckpt_path last`` when no last checkpoint exists, and
    warns of bf16 precision on a device that only emulates bfloat16."""

    def add_arguments_to_parser(self, parser: LightningArgumentParser) -> None:
        parser.add_argument(
            "--allow_missing_ckpt",
            type=bool,
            default=False,
            help="with --ckpt_path last: start from scratch when there is no last checkpoint",
        )

    def _require_last_checkpoint(self) -> None:
        config = self.config_init[self.subcommand]
        if config.get("ckpt_path") != "last" or config.get("allow_missing_ckpt"):
            return
        callbacks = [c for c in self.trainer.checkpoint_callbacks if isinstance(c, ModelCheckpoint)]
        # Lightning's own search for "last", as its checkpoint connector runs it.
        if any(callback._find_last_checkpoints(self.trainer) for callback in callbacks):
            return
        directories = sorted({str(c.dirpath) for c in callbacks if c.dirpath is not None})
        where = ", ".join(directories) or (
            "a new logger version directory (set ModelCheckpoint's dirpath, so a rerun "
            "looks where the last run wrote)"
        )
        raise FileNotFoundError(
            f"--ckpt_path last: no last checkpoint (last*.ckpt) in {where}; check the "
            "directory, leave out --ckpt_path to start a new run, or add "
            "--allow_missing_ckpt true to resume only if one exists"
        )

    def _warn_of_emulated_bfloat16(self) -> None:
        precision, device = str(self.trainer.precision), self.trainer.strategy.root_device
        if precision.startswith("bf16") and not bfloat16_is_native(device):
            rank_zero_warn(
                f"--trainer.precision {precision} on a {device.type} without bfloat16 units "
                "(AMX or AVX512-BF16 on a CPU): torch emulates bfloat16 there, far slower "
                "than float32 (python -m src.cli bench precision measures how much); pass "
                "--trainer.precision 32-true"
            )

    def _before_run(self) -> None:
        self._require_last_checkpoint()
        self._warn_of_emulated_bfloat16()

    before_fit = before_validate = before_test = before_predict = _before_run


def make_cli(
    argv: list[str],
    run: bool = True,
    cli_class: type[SubgoalCLI] = SubgoalCLI,
    model_class: type = SubgoalDDPM,
    subclass_mode_model: bool = False,
) -> LightningCLI:
    """LightningCLI of :class:`SubgoalDDPM` (or, for another of the project's models, of
    ``model_class`` through ``cli_class``: the frame encoder's); with ``run=False``,
    ``argv`` has no subcommand and the returned CLI holds the configured ``model``,
    ``datamodule`` and ``trainer``."""
    with warnings.catch_warnings():
        # Lightning warns whenever args= is given while sys.argv has arguments too: here
        # they are the same command line, handed on by python -m src.cli.
        warnings.filterwarnings("ignore", message="LightningCLI's args parameter")
        try:
            return cli_class(
                model_class,
                subclass_mode_model=subclass_mode_model,
                datamodule_class=None,
                subclass_mode_data=True,
                # The configuration is written beside each run; a resumed run may reuse its dir.
                save_config_kwargs={"overwrite": True},
                auto_configure_optimizers=False,
                # A parse error raises instead of printing the whole usage (about 70 lines)
                # and a tip naming cli.py: it becomes the project's one error line below.
                parser_kwargs={"prog": "python -m src.cli", "exit_on_error": False},
                args=argv,
                run=run,
            )
        except ArgumentError as error:
            # --debug keeps jsonargparse's own traceback as the cause.
            cause = error if debugging() else None
            raise ValueError(_parse_error_message(str(error), argv, run)) from cause


def _parse_error_message(message: str, argv: list[str], run: bool) -> str:
    """jsonargparse's message, with the command that lists the accepted options."""
    subcommand = argv[0] if run and argv else "fit"  # run=False: argv has no subcommand
    return f"{message.strip()}\n  (the accepted options: python -m src.cli {subcommand} --help)"


def main(argv: list[str]) -> int:
    """Run LightningCLI on ``argv`` (the subcommand first, e.g. ``["fit", "--config", …]``)."""
    make_cli(argv)
    return 0
