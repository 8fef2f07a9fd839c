"""Bootstrap intervals over sequences for pooled metrics.

A data set's sequences are the independent units: a resample draws as many sequences as there are,
with replacement, and pools them exactly as `pool` does (statistics summed, per-pair errors taken
together). The interval is the percentile interval of the resampled metric.

Each resample is a vector of multiplicities m (one per sequence), so nothing is concatenated: the
summable statistics are m @ S, and an order statistic of the pooled errors (the value at rank r of
the multiset in which sequence i's errors appear m_i times) is found by bisection over the sorted
union of all errors, counting with one ``searchsorted`` per sequence. This is exact (the same
medians and percentiles ``numpy`` gives on the concatenation) and vectorised across resamples.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .evaluate import _ERROR_KEYS, SequenceScores, stat_metrics
from .specs import METRICS

__all__ = ["bootstrap_intervals", "pooled_order_statistics"]


class _PooledErrors:
    """One error key's per-sequence errors, ready for order statistics under multiplicities."""

    def __init__(self, per_sequence: Sequence[np.ndarray]) -> None:
        self.sorted = [np.sort(np.asarray(e, np.float64)) for e in per_sequence]
        self.union = np.sort(np.concatenate(self.sorted)) if self.sorted else np.empty(0)
        self.n = np.array([len(e) for e in self.sorted], np.int64)
        self.sum = np.array([e.sum() for e in self.sorted])
        self.sum_sq = np.array([(e * e).sum() for e in self.sorted])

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
        a = self.at_rank(m[has], below)
        b = self.at_rank(m[has], np.minimum(below + 1, total[has] - 1))
        out[has] = a + frac * (b - a)
        return out

    def mean_std(self, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        total = (m @ self.n).astype(float)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = (m @ self.sum) / total
            var = np.maximum((m @ self.sum_sq) / total - mean * mean, 0.0)
        return mean, np.sqrt(var)


def pooled_order_statistics(errors: Sequence[np.ndarray], m: np.ndarray, q: float) -> np.ndarray:
    """Percentile ``q`` of the errors of several sequences pooled with multiplicities ``m`` (B, S)."""
    return _PooledErrors(errors).percentile(np.atleast_2d(m), q)


def _error_metric_samples(pooled: dict[str, _PooledErrors], m: np.ndarray) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for key in ("xy", "u"):
        p25, median, p75 = (pooled[key].percentile(m, q) for q in (25, 50, 75))
        mean, std = pooled[key].mean_std(m)
        with np.errstate(invalid="ignore", divide="ignore"):
            skew = np.where(std > 0, 3.0 * (mean - median) / std, np.nan)
        out.update(
            {f"medae_{key}": median, f"medae_{key}_p25": p25, f"medae_{key}_p75": p75, f"skew_{key}": skew}
        )
    out["medae_u_rel"] = pooled["u_rel"].percentile(m, 50)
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
    samples: dict[str, np.ndarray] = {}
    if any(k in wanted for k in METRICS if k.startswith(("medae_", "skew_"))):
        pooled = {key: _PooledErrors([s.errors[key] for s in scores]) for key in _ERROR_KEYS}
        samples.update(_error_metric_samples(pooled, m))
    stat_keys = [k for k in wanted if k not in samples]
    if stat_keys:
        stacked = {
            key: np.stack([np.asarray(s.stats[key], np.float64) for s in scores]) for key in scores[0].stats
        }
        rows = []
        for b in range(n_boot):
            pooled_stats = {key: np.tensordot(m[b], value, axes=1) for key, value in stacked.items()}
            rows.append(stat_metrics(pooled_stats))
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
