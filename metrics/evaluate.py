"""Score predicted tracks against ground truth: every metric of `METRIC_SPECS`, per sequence and pooled.

Procedure (per sequence):

1. Outlier rule: drop every predicted track whose maximum speed exceeds ``outlier_factor`` x the
   median speed of all predicted samples. All later steps see only the kept tracks.
2. Resample predictions and ground truth on t_k = k * eval_dt_s (linear interpolation inside each
   track's own span); ground truth only where visible.
3. At each t_k, pair predictions one-to-one with true particles closer than ``gate_px``: the
   pairing with the most pairs and, among those, the smallest summed distance.
4. MedAE_xy, MedAE_u (and relative to the peak velocity), percentiles and skewness over the pairs;
   t_covered = pairs / visible truth instants; N_tracks/N_GT = kept tracks / truth tracks with a
   visible instant; detection precision, recall and F1 from the same pairs. HOTA, CLEAR, IDF1 and
   the ISBI measures use the same gate (their own matching rules, see their modules).

Every score is a function of summable statistics plus the per-pair errors, so pooling sequences
(`pool`) gives the exact pooled values: medians of all pairs of all sequences, not medians of
medians. The per-pair errors are kept as float32 (relative round-off below 6e-8) to bound memory.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from stella_bench._validation import check_positive
from stella_bench.data.schema import validate_tracks

from .clear import clear_stats, identity_stats
from .disc import disc_finalize, disc_stats
from .hota import hota_finalize, hota_stats
from .isbi import isbi_finalize, isbi_stats
from .matching import Candidates, assign, candidate_pairs
from .paper import error_summary, outlier_track_ids
from .sampling import GridSamples, resample
from .specs import METRICS
from .truth import TruthOnGrid, truth_on_grid

__all__ = ["InstantPairs", "SequenceScores", "evaluate", "pair_instants", "pool", "pool_stats"]

#: Each metric that is an order statistic of the per-pair errors (the names `error_metrics`
#: returns): its error key and what it is of them, a percentile or "skew" (the median skewness).
#: The bootstrap (`intervals`) resamples these from it.
_ERROR_METRICS: dict[str, tuple[str, float | str]] = {
    **{
        name: (key, what)
        for key in ("xy", "u")
        for name, what in (
            (f"medae_{key}", 50.0),
            (f"medae_{key}_p25", 25.0),
            (f"medae_{key}_p75", 75.0),
            (f"skew_{key}", "skew"),
        )
    },
    "medae_u_rel": ("u_rel", 50.0),
}
#: The per-pair errors a `SequenceScores` holds, in the metrics' order: xy, u, u_rel.
_ERROR_KEYS = tuple(dict.fromkeys(key for key, _ in _ERROR_METRICS.values()))


@dataclass
class SequenceScores:
    """The scores of one sequence, with what it takes to pool them with others.

    Attributes
    ----------
    metrics : dict of str to float
        Every metric of `METRIC_SPECS` (NaN where undefined, e.g. errors without any pair).
    stats : dict of str to float or ndarray
        Summable statistics (counts, sums, per-alpha arrays).
    errors : dict of str to ndarray of float32
        Per-pair errors: ``xy`` (px), ``u`` (px/s), ``u_rel`` (u divided by the peak velocity).
    params : dict
        The evaluation parameters used.
    """

    metrics: dict[str, float]
    stats: dict[str, float | np.ndarray]
    errors: dict[str, np.ndarray]
    params: dict[str, float | None] = field(default_factory=dict)


@dataclass(frozen=True)
class InstantPairs:
    """Steps 1-3 of the procedure: the kept predictions and the visible truth on the grid, their
    candidate pairs, and which of them are paired.

    Attributes
    ----------
    pred, gt : GridSamples
        Kept predicted tracks and visible ground truth on the evaluation grid.
    cand : Candidates
        Every (pred, gt) sample pair closer than the gate at the same instant.
    paired : (E,) ndarray of bool
        The candidates chosen by the one-to-one pairing.
    dropped : ndarray of int64
        The ids of the predicted tracks the outlier rule dropped.
    """

    pred: GridSamples
    gt: GridSamples
    cand: Candidates
    paired: np.ndarray
    dropped: np.ndarray

    @property
    def ip(self) -> np.ndarray:
        """Index into ``pred`` of each pair."""
        return self.cand.pred[self.paired]

    @property
    def ig(self) -> np.ndarray:
        """Index into ``gt`` of each pair."""
        return self.cand.gt[self.paired]

    @property
    def d(self) -> np.ndarray:
        """Distance of each pair, px."""
        return self.cand.d[self.paired]


def _on_grid(gt: pd.DataFrame | TruthOnGrid, eval_dt_s: float) -> TruthOnGrid:
    """``gt`` prepared for the grid of ``eval_dt_s``: resampled from a table, or checked to be on it."""
    if not isinstance(gt, TruthOnGrid):
        return truth_on_grid(gt, eval_dt_s)
    if gt.eval_dt_s != eval_dt_s:
        raise ValueError(
            f"gt was prepared on a grid of eval_dt_s={gt.eval_dt_s!r} s; scoring asks for {eval_dt_s!r} s"
        )
    return gt


def pair_instants(
    pred: pd.DataFrame,
    gt: pd.DataFrame | TruthOnGrid,
    *,
    gate_px: float,
    eval_dt_s: float,
    outlier_factor: float | None,
) -> InstantPairs:
    """The outlier rule, the resampling and the per-instant pairing that every metric starts from
    (steps 1-3 of the module docstring), for callers that study the pairs themselves. ``gt`` is a
    ground-truth table or the same prepared by `truth_on_grid`."""
    dropped = outlier_track_ids(pred, outlier_factor)
    kept = pred[~pred["track_id"].isin(dropped)] if len(dropped) else pred
    p = resample(kept, eval_dt_s)
    g = _on_grid(gt, eval_dt_s).samples
    cand = candidate_pairs(p, g, gate_px)
    paired = assign(cand.pred, cand.gt, cand.d, cand.group, most_pairs=True)
    return InstantPairs(p, g, cand, paired, dropped)


def _ratio(num: float, den: float) -> float:
    return float(num) / float(den) if den > 0 else float("nan")


def error_metrics(errors: dict[str, np.ndarray]) -> dict[str, float]:
    """The metrics that are order statistics of the per-pair errors (medians, percentiles, skewness)."""
    return {
        **error_summary(errors["xy"], "xy"),
        **error_summary(errors["u"], "u"),
        "medae_u_rel": float(np.median(errors["u_rel"])) if len(errors["u_rel"]) else float("nan"),
    }


def stat_metrics(stats: dict) -> dict[str, float]:
    """The metrics that are functions of the summable statistics alone."""
    n_pairs, n_gt, n_pred = stats["n_pairs"], stats["n_gt_instants"], stats["n_pred_instants"]
    return {
        "t_covered": _ratio(n_pairs, n_gt),
        "n_tracks_over_n_gt": _ratio(stats["n_pred_tracks"], stats["n_gt_tracks"]),
        "n_dropped_outliers": int(stats["n_dropped_outliers"]),
        "n_pred_tracks": int(stats["n_pred_tracks"]),
        "n_gt_tracks": int(stats["n_gt_tracks"]),
        "n_pairs": int(n_pairs),
        "det_precision": _ratio(n_pairs, n_pred),
        "det_recall": _ratio(n_pairs, n_gt),
        "det_f1": _ratio(2 * n_pairs, n_gt + n_pred),
        **hota_finalize(stats),
        "mota": 1.0
        - _ratio(n_gt - stats["clear_tp"] + n_pred - stats["clear_tp"] + stats["clear_idsw"], n_gt),
        "idsw": int(stats["clear_idsw"]),
        "frag": int(stats["clear_frag"]),
        "idf1": _ratio(2 * stats["id_tp"], n_gt + n_pred),
        **isbi_finalize(stats),
        **disc_finalize(stats),
    }


def _finalize(stats: dict, errors: dict[str, np.ndarray]) -> dict[str, float]:
    metrics = {**error_metrics(errors), **stat_metrics(stats)}
    return {name: metrics[name] for name in METRICS}


def _check_params(peak_velocity_px_s, gate_px, eval_dt_s, outlier_factor) -> dict[str, float | None]:
    params = {
        "peak_velocity_px_s": check_positive("peak_velocity_px_s", peak_velocity_px_s),
        "gate_px": check_positive("gate_px", gate_px),
        "eval_dt_s": check_positive("eval_dt_s", eval_dt_s),
        "outlier_factor": None
        if outlier_factor is None
        else check_positive("outlier_factor", outlier_factor),
    }
    return params


def evaluate(
    pred: pd.DataFrame,
    gt: pd.DataFrame | TruthOnGrid,
    *,
    peak_velocity_px_s: float,
    gate_px: float = 5.0,
    eval_dt_s: float = 1e-3,
    outlier_factor: float | None = 2.5,
) -> SequenceScores:
    """Score one sequence's predicted tracks against its ground truth.

    Parameters
    ----------
    pred : pandas.DataFrame
        Predicted tracks (`stella_bench.data.schema.TRACK_COLUMNS`: track_id, t s, x, y px, u, v px/s).
    gt : pandas.DataFrame or TruthOnGrid
        Ground truth (`GROUND_TRUTH_COLUMNS`); only ``visible`` instants count. Or the same
        prepared once by `truth_on_grid` for the same ``eval_dt_s`` (for many predictions of one
        sequence: the same scores without resampling the table each time).
    peak_velocity_px_s : float
        The data set's peak velocity ``|U^|`` in px/s (divides MedAE_u into ``medae_u_rel``).
    gate_px : float, default 5.0
        Pairs must be closer than this, in px (strictly).
    eval_dt_s : float, default 1e-3
        Evaluation grid step in s.
    outlier_factor : float or None, default 2.5
        Drop predicted tracks faster than this x the median sample speed; None keeps all.

    Returns
    -------
    SequenceScores

    References
    ----------
    Sachs et al., STELLA, section 4.1; Luiten et al. 2021 (HOTA); Bernardin and Stiefelhagen 2008
    (CLEAR MOT); Ristani et al. 2016 (IDF1); Chenouard et al. 2014 (ISBI 2012).
    """
    params = _check_params(peak_velocity_px_s, gate_px, eval_dt_s, outlier_factor)
    validate_tracks(pred)
    gate_px, dt = params["gate_px"], params["eval_dt_s"]
    truth = _on_grid(gt, dt)

    pairs = pair_instants(pred, truth, gate_px=gate_px, eval_dt_s=dt, outlier_factor=params["outlier_factor"])
    p, g, cand, dropped = pairs.pred, pairs.gt, pairs.cand, pairs.dropped
    ip, ig, d = pairs.ip, pairs.ig, pairs.d
    du = np.hypot(p.u[ip] - g.u[ig], p.v[ip] - g.v[ig])

    stats: dict[str, float | np.ndarray] = {
        "n_pairs": float(len(d)),
        "n_gt_instants": float(len(g)),
        "n_pred_instants": float(len(p)),
        "n_pred_tracks": float(p.n_tracks),
        "n_gt_tracks": float(np.count_nonzero(g.samples_per_track())),
        "n_dropped_outliers": float(len(dropped)),
        **hota_stats(p, g, cand, gate_px),
        **clear_stats(p, g, cand, gate_px),
        **identity_stats(p, g, cand),
        **isbi_stats(p, g, cand, gate_px),
        **disc_stats(np.hypot(p.u[ip], p.v[ip]), np.hypot(g.u[ig], g.v[ig]), truth.ring[g.track[ig]]),
    }
    exact = {"xy": d, "u": du, "u_rel": du / params["peak_velocity_px_s"]}
    return SequenceScores(
        metrics=_finalize(stats, exact),
        stats=stats,
        errors={key: exact[key].astype(np.float32) for key in _ERROR_KEYS},
        params=params,
    )


def pool_stats(scores: list[SequenceScores]) -> dict[str, np.ndarray]:
    """The summed statistics of several sequences (a statistic a sequence lacks counts as 0: scores
    stored before it existed)."""
    keys = dict.fromkeys(k for s in scores for k in s.stats)
    return {key: sum(np.asarray(s.stats[key], np.float64) for s in scores if key in s.stats) for key in keys}


def pool(scores: Iterable[SequenceScores]) -> dict[str, float]:
    """Metrics of several sequences taken together (exact pooled medians and ratios).

    Statistics are summed and per-pair errors concatenated before any score is formed; pooling a
    single sequence reproduces its metrics up to the float32 rounding of its errors.
    """
    scores = list(scores)
    if not scores:
        raise ValueError("pool needs at least one SequenceScores; got none")
    stats = pool_stats(scores)
    errors = {key: np.concatenate([s.errors[key] for s in scores]).astype(np.float64) for key in _ERROR_KEYS}
    return _finalize(stats, errors)
