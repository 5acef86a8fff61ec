"""Nested run state (dicts, lists, numbers, strings, NumPy arrays) as one ``.npz`` that is
read back without unpickling anything: the arrays as themselves, everything else as JSON
text in the entry ``__json__``, where each array stands as ``{"__array__": name}``.

What a resumed run needs of its envs, generators and SB3 model (:mod:`src.rl.runs.resume_state`)
is made of these; ``np.savez`` of the raw objects would pickle the nested ones, and a
checkpoint a user was handed must never run code when it is read.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from src.utils.io import atomic_path

JSON_ENTRY = "__json__"
ARRAY_KEY = "__array__"


def save_state(state: Any, path: Path) -> None:
    """Write ``state`` to ``path`` (atomically). Tuples come back as lists; NumPy scalars
    as Python numbers; anything else that is not JSON is a ``TypeError`` here, not a file
    that cannot be read later."""
    arrays: dict[str, np.ndarray] = {}

    def encode(value: Any) -> Any:
        if isinstance(value, np.ndarray):
            if value.dtype == object:
                raise TypeError("an object array would be pickled; store its items instead")
            name = f"a{len(arrays)}"
            arrays[name] = value
            return {ARRAY_KEY: name}
        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, dict):
            if not all(isinstance(key, str) for key in value):
                raise TypeError(f"state dict keys must be strings, got {list(value)}")
            return {key: encode(item) for key, item in value.items()}
        if isinstance(value, list | tuple):
            return [encode(item) for item in value]
        if value is None or isinstance(value, bool | int | float | str):
            return value
        raise TypeError(f"cannot store a {type(value).__name__} in a state file")

    text = json.dumps(encode(state))
    arrays[JSON_ENTRY] = np.frombuffer(text.encode(), dtype=np.uint8)
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)


def load_state(path: Path) -> Any:
    """What :func:`save_state` wrote; ``ValueError`` for a file that is not one of its
    state files (the zip reader's and JSON's own errors propagate for a damaged one)."""
    with np.load(path, allow_pickle=False) as saved:
        if JSON_ENTRY not in saved.files:
            raise ValueError(f"{path} is not a state file: it has no {JSON_ENTRY} entry")
        arrays = {name: saved[name] for name in saved.files}
    tree = json.loads(arrays.pop(JSON_ENTRY).tobytes().decode())

    def decode(value: Any) -> Any:
        if isinstance(value, dict):
            if set(value) == {ARRAY_KEY}:
                if value[ARRAY_KEY] not in arrays:
                    raise ValueError(f"{path} names an array {value[ARRAY_KEY]!r} it does not hold")
                return arrays[value[ARRAY_KEY]]
            return {key: decode(item) for key, item in value.items()}
        if isinstance(value, list):
            return [decode(item) for item in value]
        return value

    return decode(tree)
