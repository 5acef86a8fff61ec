"""A Lightning ``.ckpt`` read as weights only: nothing in the file is run.

Both of the project's LightningModules (the subgoal model, the frame encoder) keep only
plain values and tensors in their checkpoints, so a file that needs arbitrary unpickling
is not one of theirs, and it is refused rather than loaded with ``weights_only=False``
(torch's own advice, which would run the file's code).
"""

from __future__ import annotations

import pickle
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch


def read_lightning_checkpoint(
    path: Path, kind: str, model: str, key: str, origin: str
) -> Mapping[str, Any]:
    """The checkpoint at ``path`` of the project's ``model`` (its class name; ``kind``
    names it for people: "subgoal-model"), which must hold the entry ``key`` (``origin``
    says what writes it); ``ValueError`` naming the file for one that is damaged, holds
    pickled code or lacks the entry."""
    try:
        checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as error:
        raise ValueError(
            f"{path} is not a {kind} checkpoint: torch.load cannot read it as weights "
            f"only, so it is damaged or holds pickled code ({model}'s checkpoints never do)"
        ) from error
    except (RuntimeError, EOFError, KeyError, IndexError, ValueError, TypeError) as error:
        # What torch.load's unpickler raises on bytes that are no checkpoint: a short text
        # file ("junk") is read as pickle opcodes and fails on a KeyError of its bytes.
        reason = str(error).split(". ")[0]
        reason = f"{type(error).__name__}: {reason}" if reason else type(error).__name__
        raise ValueError(
            f"{path} is not a {kind} checkpoint: torch.load cannot read it, so it is "
            f"truncated or damaged ({reason})"
        ) from error
    if not isinstance(checkpoint, Mapping) or key not in checkpoint:
        raise ValueError(f"{path} is not a {kind} checkpoint: it has no {key!r} entry ({origin})")
    return checkpoint
