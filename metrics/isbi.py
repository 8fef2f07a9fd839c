"""The ISBI 2012 particle tracking challenge measures (Chenouard et al., Nature Methods 11, 2014).

Tracks are point sets on the evaluation grid (ground truth: its visible instants). With the gate
epsilon = gate_px, the distance between a true track X and a predicted track Y sums over the
instants where either exists: min(|X(t) - Y(t)|, epsilon) where both exist, epsilon where only one
does. Every true track may instead be paired with a dummy (no points): distance epsilon |X|. The
pairing of true tracks to predicted tracks or dummies is one-to-one and minimises the summed
distance d(X, Y); predicted tracks left unpaired are spurious (Y-bar). Then

    alpha     = 1 - d(X, Y) / d(X, dummies)                  (1 = perfect, spurious tracks free)
    beta      = (d(X, dummies) - d(X, Y)) / (d(X, dummies) + d(Y-bar, dummies))
    JSC       = TP / (TP + FN + FP) over points: TP = points of paired tracks closer than epsilon
    JSC_theta = the same over tracks: TP = true tracks paired with a predicted track
    RMSE      = root mean square distance of the TP points (px)

Only track pairs with at least one instant closer than epsilon can beat a dummy, so the
assignment is solved on those candidates, per connected group.
"""

from __future__ import annotations

import numpy as np

from .matching import Candidates, assign, connected_groups
from .sampling import GridSamples

__all__ = ["isbi_finalize", "isbi_stats"]


def _overlap(gt: GridSamples, g: np.ndarray, k_first: np.ndarray, k_last: np.ndarray) -> np.ndarray:
    """Number of samples of true track g[i] with k in [k_first[i], k_last[i]]."""
    k0 = gt.k.min()
    stride = int(gt.k.max() - k0) + 2
    key = gt.track * stride + (gt.k - k0)  # sorted, since gt is sorted by (track, k)
    lo = np.clip(k_first - k0, -1, stride - 1)
    hi = np.clip(k_last - k0, -1, stride - 1)
    return np.searchsorted(key, g * stride + hi, side="right") - np.searchsorted(
        key, g * stride + lo, side="left"
    )


def isbi_stats(pred: GridSamples, gt: GridSamples, cand: Candidates, gate_px: float) -> dict[str, float]:
    """Summable distances and counts: ``isbi_d_xy``, ``isbi_d_x0``, ``isbi_d_ybar0``, ``isbi_tp``,
    ``isbi_n_gt``, ``isbi_n_pred`` (points), ``isbi_sq_sum`` (px^2), ``isbi_tracks_tp``,
    ``isbi_tracks_gt``, ``isbi_tracks_pred``."""
    pred_count = pred.samples_per_track()
    gt_count = gt.samples_per_track()
    d_x0 = gate_px * len(gt)
    stats = {
        "isbi_d_xy": d_x0,
        "isbi_d_x0": d_x0,
        "isbi_d_ybar0": gate_px * len(pred),
        "isbi_tp": 0.0,
        "isbi_n_gt": float(len(gt)),
        "isbi_n_pred": float(len(pred)),
        "isbi_sq_sum": 0.0,
        "isbi_tracks_tp": 0.0,
        "isbi_tracks_gt": float(np.count_nonzero(gt_count)),
        "isbi_tracks_pred": float(np.count_nonzero(pred_count)),
    }
    if len(cand) == 0:
        return stats
    key, pair = np.unique(gt.track[cand.gt] * pred.n_tracks + pred.track[cand.pred], return_inverse=True)
    g, p = key // pred.n_tracks, key % pred.n_tracks
    n_close = np.bincount(pair, minlength=len(key)).astype(float)
    gain_close = np.bincount(pair, gate_px - cand.d, minlength=len(key))  # sum of (epsilon - d) > 0
    sq_sum = np.bincount(pair, cand.d**2, minlength=len(key))

    # Predicted tracks are contiguous on the grid (interpolated over their whole span).
    k_first = np.full(pred.n_tracks, np.iinfo(np.int64).max)
    k_last = np.full(pred.n_tracks, np.iinfo(np.int64).min)
    np.minimum.at(k_first, pred.track, pred.k)
    np.maximum.at(k_last, pred.track, pred.k)
    overlap = _overlap(gt, g, k_first[p], k_last[p])
    # d(X, Y) - d(X, dummy) = epsilon (|Y| - overlap) - sum over close instants of (epsilon - d):
    # pairing helps only where this is negative.
    benefit = gain_close - gate_px * (pred_count[p] - overlap)
    group = connected_groups(g, p, gt.n_tracks, pred.n_tracks)
    chosen = assign(g, p, benefit, group, most_pairs=False)

    paired_pred = np.zeros(pred.n_tracks, bool)
    paired_pred[p[chosen]] = True
    stats["isbi_d_xy"] = d_x0 - float(benefit[chosen].sum())
    stats["isbi_d_ybar0"] = gate_px * float(pred_count[~paired_pred].sum())
    stats["isbi_tp"] = float(n_close[chosen].sum())
    stats["isbi_sq_sum"] = float(sq_sum[chosen].sum())
    stats["isbi_tracks_tp"] = float(chosen.sum())
    return stats


def _ratio(num: float, den: float) -> float:
    return num / den if den > 0 else float("nan")


def isbi_finalize(stats: dict[str, float]) -> dict[str, float]:
    """alpha, beta, JSC, JSC_theta and RMSE from summed `isbi_stats`."""
    d_xy, d_x0, d_ybar0 = stats["isbi_d_xy"], stats["isbi_d_x0"], stats["isbi_d_ybar0"]
    tp = stats["isbi_tp"]
    tracks_tp = stats["isbi_tracks_tp"]
    return {
        "isbi_alpha": 1.0 - _ratio(d_xy, d_x0),
        "isbi_beta": _ratio(d_x0 - d_xy, d_x0 + d_ybar0),
        "isbi_jsc": _ratio(tp, stats["isbi_n_gt"] + stats["isbi_n_pred"] - tp),
        "isbi_jsc_theta": _ratio(tracks_tp, stats["isbi_tracks_gt"] + stats["isbi_tracks_pred"] - tracks_tp),
        "isbi_rmse": float(np.sqrt(stats["isbi_sq_sum"] / tp)) if tp > 0 else float("nan"),
    }
