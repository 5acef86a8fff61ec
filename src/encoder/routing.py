"""Which LightningCLI a ``fit`` / ``validate`` / ``test`` / ``predict`` command line is for:
the frame encoder's or the subgoal model's. Reads the command line and its YAML configs
only (no torch, no Lightning), so ``python -m src.cli`` can ask before importing either.

The rule: an encoder command names its model's class, :class:`FrameEncoder`, as
``model.class_path`` in one of its ``--config`` files (every ``configs/encoder/`` preset
does) or on the command line (``--model …FrameEncoder`` or ``--model.class_path …``);
the subgoal model's class is fixed, so its configs never name one. Anything else, a
config that cannot be read included, goes to the subgoal model's CLI, which reports
what is wrong with it as before.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import yaml

from src.utils.yaml_files import load_yaml_naming_the_file

ENCODER_CLI = "src.encoder.cli"
SUBGOAL_CLI = "src.diffusion.cli"
ENCODER_CLASS = "FrameEncoder"


def _option_values(argv: Sequence[str], names: Sequence[str]) -> Iterator[str]:
    """The values of the options ``names`` in ``argv``, as ``--name value`` or ``--name=value``."""
    for index, argument in enumerate(argv):
        for name in names:
            if argument == name and index + 1 < len(argv):
                yield argv[index + 1]
            elif argument.startswith(name + "="):
                yield argument[len(name) + 1 :]


def _names_encoder(class_path: object) -> bool:
    return isinstance(class_path, str) and class_path.rsplit(".", 1)[-1] == ENCODER_CLASS


def _read_yaml(path: str) -> object:
    try:
        return load_yaml_naming_the_file(Path(path).read_text(), path)
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None


def _config_names_encoder(path: str) -> bool:
    config = _read_yaml(path)
    model = config.get("model") if isinstance(config, dict) else None
    return isinstance(model, dict) and _names_encoder(model.get("class_path"))


def _model_option_names_encoder(value: str) -> bool:
    """``--model`` takes a class path, or a YAML file (or string) with one."""
    if _names_encoder(value):
        return True
    model = _read_yaml(value) if Path(value).is_file() else None
    return isinstance(model, dict) and _names_encoder(model.get("class_path"))


def is_encoder_command(argv: Sequence[str]) -> bool:
    """Whether ``argv`` (a Lightning subcommand and its options, or the options alone)
    configures a :class:`FrameEncoder`."""
    if any(_names_encoder(v) for v in _option_values(argv, ("--model.class_path",))):
        return True
    if any(_model_option_names_encoder(v) for v in _option_values(argv, ("--model",))):
        return True
    return any(_config_names_encoder(path) for path in _option_values(argv, ("--config", "-c")))


def lightning_cli_module(argv: Sequence[str]) -> str:
    """The module whose ``main(argv)`` runs this Lightning command line."""
    return ENCODER_CLI if is_encoder_command(argv) else SUBGOAL_CLI
