"""What a frame encoder is scored by, apart from the frames it is scored on: how often an
action is preferred (the ranking rows, with intervals over states), rank correlation, a
linear probe's R², PCA of the pixels (the linear baseline a learned z of the same size
must beat), and the ranking target with the choice between candidates that follows from
it (``bench encoder``)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch
from scipy.stats import bootstrap, spearmanr

from src.encoder.encoder import PREFERENCE_ORDER

# The goals the ranking measures distance to: the true I_{t+k}, and the dream Î.
GOALS = ("true", "dream")
# The ranking target: the expert's action above standing still in this share of the
# states where the expert moves.
STILL_TARGET = 0.9


def preferred(better: np.ndarray, other: np.ndarray) -> np.ndarray:
    """Per element, 1 where ``better``'s distance is below ``other``'s, ½ where they tie,
    0 else (broadcasting)."""
    better, other = np.asarray(better), np.asarray(other)
    return (better < other) + 0.5 * (better == other)


# Intervals over states: scipy's percentile bootstrap of the mean, this many resamples.
BOOTSTRAP_RESAMPLES = 10_000


def mean_interval(
    values: np.ndarray, other: np.ndarray | None = None, seed: int = 0
) -> tuple[float, float]:
    """95 % percentile-bootstrap interval over states of the mean of ``values`` (one
    number per state), or with ``other`` of the mean paired difference ``values −
    other`` (the same states, two scorers): resampling states, the unit the benchmark
    draws. NaN, NaN for fewer than 2 states; the value itself, twice, where every state
    has it (no resample differs)."""
    values = np.asarray(values, np.float64)
    if other is not None:
        values = values - np.asarray(other, np.float64)
    if values.ndim != 1:
        raise ValueError(f"one number per state, got shape {values.shape}")
    if len(values) < 2 or np.ptp(values) == 0:
        return (math.nan, math.nan) if len(values) < 2 else (float(values[0]),) * 2
    result = bootstrap(
        (values,),
        np.mean,
        n_resamples=BOOTSTRAP_RESAMPLES,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    interval = result.confidence_interval
    return float(interval.low), float(interval.high)


def ranking_rows(
    name: str,
    outcomes: dict[str, tuple[np.ndarray, np.ndarray]],
    pixel: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
) -> list[dict[str, Any]]:
    """Per goal: how often the expert's next frame is nearer the goal than a random
    action's, and than the zero action's where the expert moves, each with its 95 %
    interval over states (:func:`mean_interval`); with ``pixel`` (pixel distance's
    outcomes on the same states), the paired difference from it and its interval, what
    tells a gap from the states' noise."""
    rows = []
    for goal in GOALS:
        random, still = outcomes[goal]
        row = {
            "scorer": name,
            "goal": goal,
            "states": len(random),
            "above_random": float(random.mean()),
            "random_95": _rounded(mean_interval(random)),
            "above_still": float(still.mean()) if len(still) else math.nan,
            "still_95": _rounded(mean_interval(still)),
            "moving_states": len(still),
        }
        if pixel is not None:
            for key, mine, theirs in (
                ("random", random, pixel[goal][0]),
                ("still", still, pixel[goal][1]),
            ):
                row[f"{key}_vs_pixel"] = float(np.mean(mine - theirs)) if len(mine) else math.nan
                row[f"{key}_vs_pixel_95"] = _rounded(mean_interval(mine, theirs))
        rows.append(row)
    return rows


def _rounded(interval: tuple[float, float]) -> list[float]:
    return [round(bound, 3) for bound in interval]


def spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman's ρ of two sequences (ties get their average rank), NaN where either is
    constant (no ranking to correlate) or shorter than 2."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(
            f"spearman needs two 1-D sequences of one length, got {x.shape}, {y.shape}"
        )
    if len(x) < 2 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return math.nan
    return float(spearmanr(x, y).statistic)


def linear_probe_r2(
    train_x: np.ndarray,
    train_y: np.ndarray,
    test_x: np.ndarray,
    test_y: np.ndarray,
    min_range: float = 0.0,
) -> np.ndarray:
    """R² on (``test_x``, ``test_y``) of the least-squares affine map fitted on the training
    pairs, per target column: 1 − SS_res / SS_tot. NaN for a column that does not vary
    on the test set by more than ``min_range`` (max − min): a joint that only jitters
    with the sim's noise has no motion to explain, and dividing by that noise's variance
    would turn any error into an R² of minus millions."""
    train_x, test_x = np.asarray(train_x, np.float64), np.asarray(test_x, np.float64)
    train_y, test_y = np.asarray(train_y, np.float64), np.asarray(test_y, np.float64)
    if train_x.ndim != 2 or test_x.ndim != 2 or train_x.shape[1] != test_x.shape[1]:
        raise ValueError(f"features must be (N, d) alike, got {train_x.shape}, {test_x.shape}")
    if len(train_x) != len(train_y) or len(test_x) != len(test_y):
        raise ValueError("each feature row needs one target row")
    ones = np.ones((len(train_x), 1))
    # lstsq's minimum-norm solution: well defined when features outnumber frames too.
    weights, *_ = np.linalg.lstsq(np.hstack([train_x, ones]), train_y, rcond=None)
    predicted = np.hstack([test_x, np.ones((len(test_x), 1))]) @ weights
    residual = ((test_y - predicted) ** 2).sum(axis=0)
    total = ((test_y - test_y.mean(axis=0)) ** 2).sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        r2 = 1.0 - residual / total
    varies = (total > 1e-12 * len(test_y)) & (np.ptp(test_y, axis=0) > min_range)
    return np.where(varies, r2, np.nan)


class PixelPCA:
    """The first ``components`` principal axes of flattened frames (float pixels in
    [−1, 1]), fitted by :func:`torch.pca_lowrank` (randomized, seeded)."""

    def __init__(self, frames: np.ndarray, components: int, seed: int = 0) -> None:
        pixels = self.pixels(frames)
        count = min(components, *pixels.shape)
        if count < 1:
            raise ValueError(
                f"PCA needs components ≥ 1 and frames, got {components}, {pixels.shape}"
            )
        self.components = count
        self.mean = pixels.mean(dim=0)
        torch.manual_seed(seed)
        # Oversampled by 10 axes and 4 power iterations: close to exact for the leading axes.
        _, _, axes = torch.pca_lowrank(
            pixels - self.mean, q=min(count + 10, *pixels.shape), center=False, niter=4
        )
        self.axes = axes[:, :count]

    @staticmethod
    def pixels(frames: np.ndarray) -> torch.Tensor:
        """uint8 frames (N, H, W) → float (N, H·W) in [−1, 1]."""
        frames = torch.from_numpy(np.ascontiguousarray(frames))
        return frames.reshape(len(frames), -1).float() / 127.5 - 1.0

    def transform(self, frames: np.ndarray) -> np.ndarray:
        return ((self.pixels(frames) - self.mean) @ self.axes).numpy()


def meets_target(ranking: Sequence[Mapping[str, Any]], name: str) -> bool:
    """Above pixel distance's expert-above-random on both goals, and the expert above
    standing still in ≥ 90 % of its moving states on both."""
    by = {(row["scorer"], row["goal"]): row for row in ranking}
    for goal in GOALS:
        mine, pixel = by[name, goal], by["pixel", goal]
        if not mine["above_random"] > pixel["above_random"]:
            return False
        if not mine["above_still"] >= STILL_TARGET:  # NaN (no moving state) fails
            return False
    return True


def choose(summary_rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The candidate chosen from per-candidate rows (``scorer``, ``kind``,
    ``meets_target``, ``rank_dream``; a ``pixel`` row is the baseline, never chosen): the
    best ``rank_dream`` of those that meet the target, else the first in
    :data:`PREFERENCE_ORDER`; with the rule that chose it."""
    candidates = [row for row in summary_rows if row["scorer"] != "pixel"]
    meeting = [row for row in candidates if row["meets_target"]]
    if meeting:
        best = max(meeting, key=lambda row: row["rank_dream"])
        return {
            "encoder": best["scorer"],
            "kind": best["kind"],
            "meets_target": True,
            "reason": "meets the ranking target; of those that do, the best expert-above-"
            "random toward the dream",
        }
    order = {kind: i for i, kind in enumerate(PREFERENCE_ORDER)}
    first = min(candidates, key=lambda row: order.get(row["kind"], len(order)))
    return {
        "encoder": first["scorer"],
        "kind": first["kind"],
        "meets_target": False,
        "reason": "no candidate meets the ranking target: chosen by the order stated before "
        f"measuring ({', '.join(PREFERENCE_ORDER)}; docs/encoder.md)",
    }
