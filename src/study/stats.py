"""compare's interval estimates: the stratified bootstrap of rliable (Agarwal et al. 2021),
exact where it can be, and the verdict a study's rule reads from them.

**The bootstrap.** Each variant's runs are resampled with replacement, n draws from its
n runs, independently of every other variant's (rliable's ``StratifiedBootstrap`` with
one task, and its ``StratifiedIndependentBootstrap`` for two variants). A resample is
then a multiset of the runs: with 5 runs there are only C(9, 5) = 126 of them, and
rliable's 2,000 random resamples draw from those 126 (×126 for a pair of variants) with
Monte-Carlo noise enough to move a bound across a threshold: the four-task study's upper
bound of P(AUC > ``ppo_state_four_tasks``) read 0.52 at bootstrap seed 0 and 0.48 at
seeds 1, 2 and 5, where its exact value is 0.50.

- **Exact** (at most :data:`EXACT_RESAMPLES` distinct resamples: up to 12 runs for an
  IQM, 7 against 7 for P): every multiset k_1..k_n (k_i draws of run i, Σ k_i = n) once,
  weighted by its probability n! / ∏ k_i! / n^n. The interval's bounds are the 2.5 % and
  97.5 % quantiles of that weighted distribution: for q, the least value v with F(v) ≥ q
  (F the distribution function). That is the limit of rliable's percentile interval
  (``np.percentile`` over its resamples) as its resamples grow, wherever F steps over q;
  where F(v) = q exactly no limit exists (the percentile falls on v or on the next value,
  each with probability ½), and the bound is the mean of the two. F is summed in
  integers, so "exactly" is exact.
- **Monte Carlo** (beyond that): resamples drawn by NumPy's generator from ``seed``, at
  least ``reps``, four times as many until the Monte-Carlo standard error of each bound is
  below :data:`MC_STANDARD_ERROR` (in the figure's unit; where the runs' values span more
  than one unit, as steps do, that much of their span), at most :data:`MC_MAX_REPS`. The
  standard error of the q-quantile of R resamples is the spread of the ⌈Rq⌉-th of R
  draws from the resamples' own distribution (a bootstrap of the Monte Carlo, in closed
  form: that order statistic is ≤ u when Binomial(R, F̂(u)) ≥ ⌈Rq⌉).

The IQM is rliable's ``aggregate_iqm``, SciPy's 25 % trimmed mean: int(n/4) values off
each end of the sorted resample, the mean of the rest. P(X > Y) is rliable's
``probability_of_improvement`` for one task: the Mann-Whitney U over the n·m pairs, a
tie counting ½.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

# 95 % intervals: the 2.5 % and 97.5 % quantiles, as fractions (exact comparisons).
QUANTILES = (Fraction(1, 40), Fraction(39, 40))
# Distinct resamples enumerated at most (per variant for an IQM, pairs for P): 7 runs
# against 7 are 1716² ≈ 2.9 million, a (1716, 1716) integer matrix.
EXACT_RESAMPLES = 3_000_000
MC_STANDARD_ERROR = 0.005
MC_MAX_REPS = 2_000_000
MC_CHUNK = 200_000
EXACT = "exact"
MONTE_CARLO = "monte carlo"
# A verdict is borderline when a bound lies this close to its threshold.
BORDERLINE = 0.01
VERDICTS = ("helps", "hurts", "no evidence either way")


@dataclass(frozen=True)
class Interval:
    """A point estimate with its 95 % interval, and how the interval was found:
    ``method`` EXACT (``resamples`` distinct resamples, ``mc_se`` 0) or MONTE_CARLO
    (``resamples`` draws, ``mc_se`` the larger standard error of its two bounds)."""

    point: float
    low: float
    high: float
    method: str
    resamples: int
    mc_se: float = 0.0


def iqm(values: np.ndarray) -> float:
    """The interquartile mean (rliable's ``aggregate_iqm``: SciPy's 25 % trimmed mean)."""
    ordered = np.sort(np.asarray(values, dtype=float))
    cut = int(0.25 * len(ordered))
    return float(ordered[cut : len(ordered) - cut].mean())


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(a run of X > a run of Y) over every pair, a tie counting ½."""
    return float(_half_wins(x, y).sum() / (2 * len(x) * len(y)))


def _half_wins(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(n, m): 2 where x_i > y_j, 1 where they tie, 0 else (in half-wins, integers)."""
    x, y = np.asarray(x, dtype=float)[:, None], np.asarray(y, dtype=float)[None, :]
    return 2 * (x > y).astype(np.int64) + (x == y).astype(np.int64)


def distinct_resamples(n: int) -> int:
    """The number of multisets of n draws from n runs: C(2n − 1, n)."""
    return math.comb(2 * n - 1, n)


@functools.lru_cache(maxsize=4)
def multisets(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every resample of n runs as (counts, weights): counts (M, n), k_i draws of run i;
    weights (M,), the number of the n^n ordered resamples that give it, n! / ∏ k_i!."""
    flat = itertools.chain.from_iterable(itertools.combinations_with_replacement(range(n), n))
    rows = np.fromiter(flat, dtype=np.int16).reshape(-1, n)  # sorted run indices
    counts = np.stack([(rows == run).sum(axis=1) for run in range(n)], axis=1)
    factorial = np.array([math.factorial(k) for k in range(n + 1)], dtype=np.int64)
    weights = factorial[n] // np.prod(factorial[counts], axis=1)
    counts = counts.astype(np.int8)  # kept for later calls: 1.35 million rows at 12 runs
    counts.setflags(write=False)
    weights.setflags(write=False)
    return counts, weights


def _exact_bounds(values: np.ndarray, weights: np.ndarray) -> tuple[float, float]:
    """The 2.5 % and 97.5 % quantiles (the module's definition) of ``values`` drawn with
    integer ``weights``."""
    distinct, inverse = np.unique(values, return_inverse=True)
    # Each weight sum is an integer below 2^53, which float64 holds exactly.
    mass = np.rint(np.bincount(inverse.ravel(), weights=weights.ravel().astype(float)))
    return _weighted_quantiles(distinct, mass.astype(np.int64))


def _weighted_quantiles(distinct: np.ndarray, mass: np.ndarray) -> tuple[float, float]:
    cumulative = np.cumsum(mass)
    total = int(cumulative[-1])
    if total >= (1 << 62) // QUANTILES[1].denominator:
        raise OverflowError(f"{total} resamples: too many to sum exactly in int64")
    bounds = []
    for q in QUANTILES:
        scaled = cumulative * q.denominator
        target = q.numerator * total
        k = int(np.searchsorted(scaled, target, side="left"))
        if scaled[k] == target and k + 1 < len(distinct):
            bounds.append(float((distinct[k] + distinct[k + 1]) / 2))
        else:
            bounds.append(float(distinct[k]))
    return bounds[0], bounds[1]


def _order_statistic_se(ordered: np.ndarray, q: float) -> float:
    """The Monte-Carlo standard error of the q-quantile of ``ordered`` (R sorted draws):
    the spread of the ⌈Rq⌉-th of R draws from the draws' own distribution, which is ≤ a
    value u when at least ⌈Rq⌉ draws are, a binomial event. Where the statistic takes
    few values (P over 5 runs against 5 is a multiple of 1/50) this sees the chance of
    landing on the neighbouring value, which a band of order statistics around Rq
    misses when it falls on one value."""
    from scipy.stats import binom

    count = len(ordered)
    rank = max(1, math.ceil(count * q))
    distinct, repeats = np.unique(ordered, return_counts=True)
    below = np.cumsum(repeats)
    # Only values within 10 binomial deviations of the rank can be the quantile.
    reach = 10 * math.sqrt(count * q * (1 - q)) + 1
    near = np.flatnonzero(np.abs(below - rank) <= reach + repeats)
    at_most = binom.sf(rank - 1, count, below[near] / count)  # P(quantile ≤ value)
    # Below the window the chance is nil (10 deviations), so the first value takes it all.
    chance = np.diff(np.concatenate([[0.0], at_most]))
    values = distinct[near]
    mean = np.sum(chance * values) / np.sum(chance)
    return float(math.sqrt(np.sum(chance * (values - mean) ** 2) / np.sum(chance)))


def _monte_carlo(
    draw: Callable[[np.random.Generator, int], np.ndarray],
    point: float,
    reps: int,
    tolerance: float,
    seed: int,
    max_reps: int,
) -> Interval:
    """The percentile interval of ``draw``'s statistics (``draw(rng, k)``: k resampled
    statistics), grown until both bounds' standard errors are below ``tolerance``."""
    rng = np.random.default_rng(seed)
    drawn: list[np.ndarray] = []
    size, wanted = 0, min(reps, max_reps)
    while True:
        while size < wanted:
            chunk = draw(rng, min(MC_CHUNK, wanted - size))
            drawn.append(chunk)
            size += len(chunk)
        ordered = np.sort(np.concatenate(drawn))
        low, high = np.percentile(ordered, [2.5, 97.5])
        se = max(_order_statistic_se(ordered, float(q)) for q in QUANTILES)
        if se < tolerance or wanted >= max_reps:
            return Interval(point, float(low), float(high), MONTE_CARLO, size, se)
        wanted = min(4 * wanted, max_reps)


def _indices(rng: np.random.Generator, count: int, n: int) -> np.ndarray:
    return rng.integers(0, n, size=(count, n))


def _counts_of(indices: np.ndarray, n: int) -> np.ndarray:
    """(k, n) draws → (k, n) counts of each run."""
    offsets = (indices + n * np.arange(len(indices))[:, None]).ravel()
    return np.bincount(offsets, minlength=len(indices) * n).reshape(len(indices), n)


def _tolerance(values: np.ndarray) -> float:
    """The Monte-Carlo standard error allowed for an IQM of ``values``: one unit's
    :data:`MC_STANDARD_ERROR`, or that share of their span where it is wider."""
    span = float(np.max(values) - np.min(values)) if len(values) else 0.0
    return MC_STANDARD_ERROR * max(1.0, span)


def iqm_interval(
    values: np.ndarray, reps: int = 2000, seed: int = 0, max_reps: int = MC_MAX_REPS
) -> Interval:
    """The IQM of ``values`` (one per run) with its 95 % bootstrap interval: exact for
    at most :data:`EXACT_RESAMPLES` distinct resamples, else Monte Carlo (at least
    ``reps`` resamples, at most ``max_reps``)."""
    values = np.asarray(values, dtype=float)
    n = len(values)
    point = iqm(values)
    cut = int(0.25 * n)
    ordered = np.sort(values)
    if distinct_resamples(n) <= EXACT_RESAMPLES:
        counts, weights = multisets(n)
        # A multiset's sorted resample is each run's value repeated k_i times, in order:
        # its trimmed mean sums the values at ranks cut … n − cut − 1 of that sequence.
        statistics = np.empty(len(counts))
        for start in range(0, len(counts), MC_CHUNK):
            block = counts[start : start + MC_CHUNK]
            expanded = np.repeat(
                np.broadcast_to(ordered, block.shape).ravel(), block.ravel()
            ).reshape(len(block), n)
            statistics[start : start + len(block)] = expanded[:, cut : n - cut].mean(axis=1)
        low, high = _exact_bounds(statistics, weights)
        return Interval(point, low, high, EXACT, len(counts))

    def draw(rng: np.random.Generator, count: int) -> np.ndarray:
        resampled = np.sort(ordered[_indices(rng, count, n)], axis=1)
        return resampled[:, cut : n - cut].mean(axis=1)

    return _monte_carlo(draw, point, reps, _tolerance(values), seed, max_reps)


def improvement_interval(
    x: np.ndarray, y: np.ndarray, reps: int = 2000, seed: int = 0, max_reps: int = MC_MAX_REPS
) -> Interval:
    """P(X > Y) with its 95 % bootstrap interval, X and Y resampled independently: exact
    for at most :data:`EXACT_RESAMPLES` pairs of resamples, else Monte Carlo."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    n, m = len(x), len(y)
    half_wins = _half_wins(x, y)
    point = float(half_wins.sum() / (2 * n * m))
    if distinct_resamples(n) * distinct_resamples(m) <= EXACT_RESAMPLES:
        counts_x, weights_x = multisets(n)
        counts_y, weights_y = multisets(m)
        # Half-wins of every pair of resamples, 0 … 2nm: P is that over 2nm.
        wins = (counts_x @ half_wins) @ counts_y.T
        mass = np.zeros(2 * n * m + 1, dtype=np.int64)
        for row, weight in zip(wins, weights_x, strict=True):
            mass += np.bincount(row, weights=weight * weights_y, minlength=len(mass)).astype(
                np.int64
            )
        present = np.flatnonzero(mass)
        low, high = _weighted_quantiles(present / (2 * n * m), mass[present])
        return Interval(point, low, high, EXACT, len(counts_x) * len(counts_y))

    def draw(rng: np.random.Generator, count: int) -> np.ndarray:
        counts_x = _counts_of(_indices(rng, count, n), n)
        counts_y = _counts_of(_indices(rng, count, m), m)
        return np.einsum("ri,ij,rj->r", counts_x, half_wins, counts_y) / (2 * n * m)

    return _monte_carlo(draw, point, reps, MC_STANDARD_ERROR, seed, max_reps)


@dataclass
class VerdictRule:
    """A study's rule for "helps", on P(AUC of a run of the variant > AUC of a run of
    the baseline) and its 95 % interval, on the comparison's metric: as each study's
    PLAN.md states it ("What counts as helps"), so the code, not a reader, applies it."""

    # helps: the interval's lower bound above this.
    helps_above: float = 0.5
    # hurts: its upper bound below this.
    hurts_below: float = 0.5
    # helps also needs P over this metric's AUC (a per-run CSV column, such as
    # rollout_success_rate), its point estimate, above helps_above: "points the same way".
    confirm_metric: str | None = None
    # Variants whose verdict is reported but decides nothing (a plan's exploratory arm).
    exploratory: list[str] = field(default_factory=list)

    def check(self) -> VerdictRule:
        """``ValueError`` for thresholds outside (0, 1), or ones that let a variant both
        help and hurt (helps_above below hurts_below)."""
        for name in ("helps_above", "hurts_below"):
            if not 0 < getattr(self, name) < 1:
                raise ValueError(f"verdict {name} {getattr(self, name):g}: a probability in (0, 1)")
        if self.helps_above < self.hurts_below:
            raise ValueError(
                f"verdict helps_above {self.helps_above:g} is below hurts_below "
                f"{self.hurts_below:g}: a variant could both help and hurt"
            )
        return self

    def describe(self, baseline: str, metric: str) -> str:
        """The rule in words, for beside the tables."""
        helps = f"the lower bound of P(AUC > {baseline}) on {metric} is above {self.helps_above:g}"
        if self.confirm_metric:
            helps += (
                f" and P(AUC > {baseline}) on {self.confirm_metric} points the same way "
                f"(its point estimate above {self.helps_above:g})"
            )
        text = (
            f"helps when {helps}; hurts when the upper bound is below {self.hurts_below:g}; "
            f"no evidence either way otherwise; borderline where a bound lies within "
            f"{BORDERLINE:g} of its threshold"
        )
        if self.exploratory:
            text += f". Exploratory, deciding nothing: {', '.join(self.exploratory)}"
        return text


def verdict(
    rule: VerdictRule, interval: Interval, confirm_point: float | None = None
) -> tuple[str, list[str]]:
    """The word (one of :data:`VERDICTS`) for P's ``interval`` under ``rule``, and where
    it is borderline, the bounds that lie within :data:`BORDERLINE` of their threshold."""
    helps = interval.low > rule.helps_above
    if rule.confirm_metric is not None:
        if confirm_point is None:
            raise ValueError(f"the rule needs P on {rule.confirm_metric} to say helps")
        helps = helps and confirm_point > rule.helps_above
    word = "helps" if helps else "hurts" if interval.high < rule.hurts_below else VERDICTS[2]
    close = []
    # 1e-9: 0.51 − 0.5 is 0.010000000000000009 in floats.
    if abs(interval.low - rule.helps_above) <= BORDERLINE + 1e-9:
        close.append(
            f"lower bound {interval.low:.3f} within {BORDERLINE:g} of {rule.helps_above:g}"
        )
    if abs(interval.high - rule.hurts_below) <= BORDERLINE + 1e-9:
        close.append(
            f"upper bound {interval.high:.3f} within {BORDERLINE:g} of {rule.hurts_below:g}"
        )
    return word, close
