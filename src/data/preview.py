"""A PNG of a few frame pairs: I_t, I_{t+k} and where they differ."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only: no display on these machines
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from src.data.frame_pairs import FramePairs  # noqa: E402
from src.utils.io import atomic_path  # noqa: E402


def save_pair_preview(pairs: FramePairs, path: str | Path, count: int = 6, seed: int = 0) -> Path:
    """Write ``count`` pairs, spread over the episodes, as rows of a PNG grid."""
    if len(pairs) == 0:
        raise ValueError("no frame pairs to preview")
    rng = np.random.default_rng(seed)
    chosen = np.sort(rng.choice(len(pairs), size=min(count, len(pairs)), replace=False))
    k = pairs.header.get("k", int(pairs.future[0] - pairs.current[0]))
    fig, axes = plt.subplots(len(chosen), 3, figsize=(6.6, 2.2 * len(chosen)), squeeze=False)
    episode_start = {e: int(np.flatnonzero(pairs.frame_episode == e)[0]) for e in pairs.episode_ids}
    for row, index in zip(axes, chosen, strict=True):
        current = pairs.frames[pairs.current[index]]
        future = pairs.frames[pairs.future[index]]
        episode = int(pairs.frame_episode[pairs.current[index]])
        t = int(pairs.current[index]) - episode_start[episode]
        difference = np.abs(future.astype(np.int16) - current.astype(np.int16)).astype(np.uint8)
        titles = (f"episode {episode}, $I_{{{t}}}$", f"$I_{{{t + k}}}$", "|difference|")
        for ax, image, title in zip(row, (current, future, difference), titles, strict=True):
            ax.imshow(image, cmap="gray", vmin=0, vmax=255)
            ax.set_title(title, fontsize=9)
            ax.axis("off")
    fig.suptitle(f"{pairs.header.get('dataset_id', '')}: frame pairs at k = {k}", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path, suffix=".png") as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    plt.close(fig)
    return path
