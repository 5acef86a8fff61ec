"""YAML config files read the way jsonargparse reads them, with the file's own name in
syntax errors where PyYAML would say ``<unicode string>``."""

from __future__ import annotations

import yaml
from jsonargparse import get_loader

# Captured when this module is first imported, before src.cli registers
# load_yaml_naming_the_file as jsonargparse's loader: this is jsonargparse's own.
_JSONARGPARSE_YAML_LOAD = get_loader("yaml")


class NotAMappingError(yaml.YAMLError):
    """A config file whose YAML is a list or a scalar, not keys and their values;
    ``reason`` says so without the file's name."""

    def __init__(self, path: str, kind: str):
        self.reason = f"a config file must be a mapping of keys, got a {kind}"
        super().__init__(f"{path}: {self.reason}")


def load_yaml_naming_the_file(stream: str, path: str = "") -> object:
    """jsonargparse's YAML loader, with ``path`` (the config file being read) in place of
    PyYAML's ``<unicode string>`` in syntax errors."""
    try:
        loaded = _JSONARGPARSE_YAML_LOAD(stream)
    except yaml.MarkedYAMLError as error:
        if path:  # libyaml's marks are read-only: replace them with named copies
            for attribute in ("context_mark", "problem_mark"):
                mark = getattr(error, attribute)
                if mark is not None:
                    named = yaml.Mark(str(path), mark.index, mark.line, mark.column, None, None)
                    setattr(error, attribute, named)
        raise
    # A config file (``path`` given: a value on the command line has none) is keys and
    # their values; jsonargparse would print a list's lines as "Unexpected config".
    if path and loaded is not None and not isinstance(loaded, dict):
        kind = "list" if isinstance(loaded, list) else type(loaded).__name__
        raise NotAMappingError(path, kind)
    return loaded
