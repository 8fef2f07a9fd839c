"""Bootstrap intervals over sequences for pooled metrics.

A data set's sequences are the independent units: a resample draws as many sequences as there are,
with replacement, and pools them exactly as `pool` does (statistics summed, per-pair errors taken
together). The interval is the percentile interval of the resampled metric.

Each resample is a vector of multiplicities m (one per sequence), so nothing is concatenated: the
summable statistics are m @ S, and an order statistic of the pooled errors (the value at rank r of
the multiset in which sequence i's errors appear m_i times) is found by bisection over the sorted
union of all errors, counting with one ``searchsorted`` per sequence; the value at the next rank,
which a percentile interpolates towards, takes one more search. This is exact (the same order
statistics ``numpy`` finds on the concatenation) and vectorised across resamples. Only the metrics
asked for are resampled: a leaderboard's intervals need two medians of the nine order statistics,
and the abc board's largest row (41.7 M error pairs) took 14 s before that, 3.1 s after.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np

from .evaluate import _ERROR_METRICS, SequenceScores, stat_metrics
from .specs import METRICS

__all__ = ["bootstrap_intervals", "pooled_order_statistics"]


class _PooledErrors:
    """One error key's per-sequence errors, ready for order statistics under multiplicities."""

    def __init__(self, per_sequence: Sequence[np.ndarray]) -> None:
        # Sorted in their own type (the stored errors are float32: half the memory traffic of
        # float64), then widened; widening is exact and keeps the order.
        own = [np.sort(np.asarray(e)) for e in per_sequence]
        self.sorted = [e.astype(np.float64) for e in own]
        self.union = np.sort(np.concatenate(own)).astype(np.float64) if own else np.empty(0)
        del own
        self.n = np.array([len(e) for e in self.sorted], np.int64)

    @functools.cached_property
    def _sums(self) -> tuple[np.ndarray, np.ndarray]:
        """Each sequence's sum and sum of squares: made only where a skewness is asked for (a
        leaderboard asks for none; on the abc board's largest row they took 0.08 s a key)."""
        return np.array([e.sum() for e in self.sorted]), np.array([(e * e).sum() for e in self.sorted])

    def at_rank(self, m: np.ndarray, rank: np.ndarray) -> np.ndarray:
        """Value at 0-based ``rank`` (B,) of each resample's multiset (multiplicities m, (B, S))."""
        lo = np.zeros(len(rank), np.int64)
        hi = np.full(len(rank), len(self.union) - 1, np.int64)
        while np.any(lo < hi):
            mid = (lo + hi) // 2
            v = self.union[mid]
            count = sum(m[:, i] * np.searchsorted(s, v, side="right") for i, s in enumerate(self.sorted))
            left = count > rank  # the value at this rank is union[mid] or before it
            active = lo < hi
            hi = np.where(active & left, mid, hi)
            lo = np.where(active & ~left, mid + 1, lo)
        return self.union[lo]

    def count_and_next(self, m: np.ndarray, value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each resample (B,): how many of its pooled errors are <= ``value``, and the least of
        them above it (inf where none is)."""
        count = np.zeros(len(value), np.int64)
        larger = np.full(len(value), np.inf)
        for i, s in enumerate(self.sorted):
            position = np.searchsorted(s, value, side="right")
            count += m[:, i] * position
            drawn = (m[:, i] > 0) & (position < len(s))
            larger[drawn] = np.minimum(larger[drawn], s[position[drawn]])
        return count, larger

    def percentile(self, m: np.ndarray, q: float) -> np.ndarray:
        """numpy's default (linear) percentile ``q`` of each resample's pooled errors; NaN if empty."""
        total = m @ self.n
        out = np.full(len(m), np.nan)
        has = total > 0
        if not has.any():
            return out
        position = q / 100.0 * (total[has] - 1)
        below = np.floor(position).astype(np.int64)
        frac = position - below
        m, total = m[has], total[has]
        a = self.at_rank(m, below)
        # The value at the next rank without a second bisection: a again where it occurs more
        # often than up to that rank, else the least larger error drawn; a itself at the top.
        count, larger = self.count_and_next(m, a)
        b = np.where((below + 1 < count) | (below + 1 >= total), a, larger)
        out[has] = a + frac * (b - a)
        return out

    def mean_std(self, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        total = (m @ self.n).astype(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            sums, squares = self._sums
            mean = (m @ sums) / total
            var = np.maximum((m @ squares) / total - mean * mean, 0.0)
        return mean, np.sqrt(var)


def pooled_order_statistics(errors: Sequence[np.ndarray], m: np.ndarray, q: float) -> np.ndarray:
    """Percentile ``q`` of the errors of several sequences pooled with multiplicities ``m`` (B, S)."""
    return _PooledErrors(errors).percentile(np.atleast_2d(m), q)


def _error_metric_samples(
    scores: Sequence[SequenceScores], m: np.ndarray, wanted: Sequence[str]
) -> dict[str, np.ndarray]:
    """The resampled values of the ``wanted`` order-statistic metrics; only their error keys are
    sorted and only their percentiles searched (a leaderboard wants two medians of the nine)."""
    needed = {name: _ERROR_METRICS[name] for name in wanted if name in _ERROR_METRICS}
    keys = dict.fromkeys(key for key, _ in needed.values())  # each once, in the metrics' order
    pooled = {key: _PooledErrors([s.errors[key] for s in scores]) for key in keys}
    percentiles: dict[tuple[str, float], np.ndarray] = {}

    def percentile(key: str, q: float) -> np.ndarray:
        if (key, q) not in percentiles:
            percentiles[key, q] = pooled[key].percentile(m, q)
        return percentiles[key, q]

    out: dict[str, np.ndarray] = {}
    for name, (key, what) in needed.items():
        if what == "skew":
            median = percentile(key, 50.0)
            mean, std = pooled[key].mean_std(m)
            with np.errstate(invalid="ignore", divide="ignore"):
                out[name] = np.where(std > 0, 3.0 * (mean - median) / std, np.nan)
        else:
            out[name] = percentile(key, what)
    return out


def _weighted_sums(m: np.ndarray, per_sequence: np.ndarray) -> np.ndarray:
    """Each resample's sum of the sequences' statistics (S, ...) with multiplicities m (B, S):
    (B, ...), added sequence by sequence (a fixed order, whatever BLAS is installed; counts,
    which most statistics are, come out exact)."""
    out = np.zeros((len(m), *per_sequence.shape[1:]))
    for i, value in enumerate(per_sequence):
        out += m[:, i].reshape(-1, *(1,) * value.ndim) * value
    return out


def bootstrap_intervals(
    scores: Sequence[SequenceScores],
    *,
    n_boot: int = 1000,
    level: float = 0.95,
    seed: int = 0,
    metrics: Sequence[str] | None = None,
) -> dict[str, tuple[float, float]]:
    """Percentile bootstrap intervals over sequences of pooled metrics.

    Parameters
    ----------
    scores : sequence of SequenceScores
        One per sequence (as `evaluate` returns them, or as stored by the runner).
    n_boot : int
        Number of resamples.
    level : float
        Coverage of the interval (0.95: the 2.5th to 97.5th percentile of the resampled metric).
    seed : int
        Seed of the resampling; the same seed gives the same intervals.
    metrics : sequence of str, optional
        The metrics wanted (default: all of `METRICS`).

    Returns
    -------
    dict of str to (low, high)
        NaN bounds where the metric is undefined in too many resamples (more than 1 - level of them).
    """
    scores = list(scores)
    if not scores:
        raise ValueError("bootstrap_intervals needs at least one SequenceScores; got none")
    if not 0 < level < 1:
        raise ValueError(f"level must lie in (0, 1); got {level!r}")
    if isinstance(n_boot, bool) or not isinstance(n_boot, int) or n_boot < 1:
        raise ValueError(f"n_boot must be an integer >= 1; got {n_boot!r}")
    wanted = list(METRICS) if metrics is None else list(metrics)
    unknown = [m for m in wanted if m not in METRICS]
    if unknown:
        raise ValueError(f"unknown metric(s) {unknown}; valid: {', '.join(METRICS)}")
    rng = np.random.default_rng(seed)
    n = len(scores)
    m = rng.multinomial(n, np.full(n, 1.0 / n), size=n_boot)  # (B, S) multiplicities
    samples = _error_metric_samples(scores, m, wanted)
    stat_keys = [k for k in wanted if k not in samples]
    if stat_keys:
        pooled_stats = {
            key: _weighted_sums(m, np.stack([np.asarray(s.stats[key], np.float64) for s in scores]))
            for key in scores[0].stats
        }
        rows = [stat_metrics({key: value[b] for key, value in pooled_stats.items()}) for b in range(n_boot)]
        for key in stat_keys:
            samples[key] = np.array([row[key] for row in rows], float)
    tail = 100.0 * (1 - level) / 2
    out = {}
    for key in wanted:
        values = samples[key]
        finite = np.isfinite(values)
        if finite.mean() < level:
            out[key] = (float("nan"), float("nan"))
        else:
            lo, hi = np.percentile(values[finite], [tail, 100.0 - tail])
            out[key] = (float(lo), float(hi))
    return out
