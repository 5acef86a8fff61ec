"""A run's nested config as flat hyperparameters: for TensorBoard's HParams view and a
Markdown table."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


def flat_hyperparameters(config: Mapping[str, Any]) -> dict[str, Any]:
    """A nested config as ``{dotted.key: value}``, values as TensorBoard's HParams view
    takes them (numbers, booleans and strings; anything else as its text)."""
    flat: dict[str, Any] = {}

    def walk(prefix: str, value: Any) -> None:
        if isinstance(value, Mapping) and value:
            for key, item in value.items():
                walk(f"{prefix}.{key}" if prefix else str(key), item)
        else:
            flat[prefix] = value if isinstance(value, (bool, int, float, str)) else str(value)

    walk("", config)
    return flat


def hyperparameter_table(config: Mapping[str, Any]) -> str:
    """A Markdown table of a nested config, one dotted key per row (CleanRL's layout)."""
    rows = [f"|{key}|{value}|" for key, value in flat_hyperparameters(config).items()]
    return "|param|value|\n|-|-|\n" + "\n".join(rows)
