"""Minari dataset ids, checked before any work: ``collect`` names the dataset it records,
and everything that reads one (``pairs``, the data module, ``bench render``) names the
dataset it opens. Minari's own check comes when the dataset is saved or opened: for
``collect``, only after every episode has been recorded."""

from __future__ import annotations

from minari.dataset.minari_dataset import parse_dataset_id


def check_dataset_id(dataset_id: str) -> str:
    """``dataset_id``, or ``ValueError`` when Minari would refuse it."""
    try:
        parse_dataset_id(dataset_id)
    except (ValueError, TypeError):  # TypeError: an id without its version, "name"
        raise ValueError(
            f"{dataset_id!r} is not a Minari dataset id: one is (namespace/)name-vN, such as "
            "dreamer/kitchen-expert-v1"
        ) from None
    return dataset_id
