"""HOTA, DetA, AssA and LocA (Luiten et al., IJCV 2021) for point tracks.

Similarity of a (prediction, truth) pair at one instant: S = max(0, 1 - d / gate_px). The
computation follows the reference implementation (TrackEval) step by step, so that values agree
with it: a global alignment score per track pair from IoU-normalised similarities, one assignment
per instant maximising alignment x similarity, then for each alpha in 0.05, 0.10, .., 0.95 the
assigned pairs with S >= alpha count as true positives. As in TrackEval, LocA at an alpha with no
true positive is 1, and the final scores are means over the 19 alphas.

Only pairs with S > 0 (d < gate) can match, so the per-instant assignment is solved on the gated
candidate pairs, group by group (`stella_bench.metrics.matching`).
"""

from __future__ import annotations

import numpy as np

from .matching import Candidates, assign
from .sampling import GridSamples

__all__ = ["ALPHAS", "hota_finalize", "hota_stats"]

#: The 19 localisation thresholds, exactly as TrackEval builds them.
ALPHAS = np.arange(0.05, 0.99, 0.05)
_EPS = np.finfo(float).eps


def hota_stats(pred: GridSamples, gt: GridSamples, cand: Candidates, gate_px: float) -> dict[str, np.ndarray]:
    """Summable statistics per alpha: ``hota_tp``, ``hota_loc_sum``, ``hota_ass_sum`` (each (19,)),
    and the instant counts ``hota_n_gt``, ``hota_n_pred``."""
    n_alpha = len(ALPHAS)
    stats = {
        "hota_tp": np.zeros(n_alpha),
        "hota_loc_sum": np.zeros(n_alpha),
        "hota_ass_sum": np.zeros(n_alpha),
        "hota_n_gt": np.float64(len(gt)),
        "hota_n_pred": np.float64(len(pred)),
    }
    if len(cand) == 0:
        return stats
    sim = 1.0 - cand.d / gate_px
    row = np.bincount(cand.gt, sim, minlength=len(gt))
    col = np.bincount(cand.pred, sim, minlength=len(pred))
    denom = row[cand.gt] + col[cand.pred] - sim
    sim_iou = np.divide(sim, denom, out=np.zeros_like(sim), where=denom > _EPS)

    gt_track, pred_track = gt.track[cand.gt], pred.track[cand.pred]
    pair_key, pair = np.unique(gt_track * pred.n_tracks + pred_track, return_inverse=True)
    gt_count = gt.samples_per_track()[pair_key // pred.n_tracks].astype(float)
    pred_count = pred.samples_per_track()[pair_key % pred.n_tracks].astype(float)
    potential = np.bincount(pair, sim_iou, minlength=len(pair_key))
    alignment = potential / (gt_count + pred_count - potential)

    matched = assign(cand.pred, cand.gt, alignment[pair] * sim, cand.group, most_pairs=False)
    for a, alpha in enumerate(ALPHAS):
        hit = matched & (sim >= alpha - _EPS)
        stats["hota_tp"][a] = hit.sum()
        stats["hota_loc_sum"][a] = sim[hit].sum()
        matches = np.bincount(pair[hit], minlength=len(pair_key)).astype(float)
        stats["hota_ass_sum"][a] = np.sum(
            matches * matches / np.maximum(1.0, gt_count + pred_count - matches)
        )
    return stats


def hota_finalize(stats: dict[str, np.ndarray]) -> dict[str, float]:
    """HOTA, DetA, AssA, LocA (means over alphas) from summed `hota_stats`."""
    tp = stats["hota_tp"]
    fn = stats["hota_n_gt"] - tp
    fp = stats["hota_n_pred"] - tp
    det_a = tp / np.maximum(1.0, tp + fn + fp)
    ass_a = stats["hota_ass_sum"] / np.maximum(1.0, tp)
    loc_a = np.maximum(1e-10, stats["hota_loc_sum"]) / np.maximum(1e-10, tp)
    return {
        "hota": float(np.mean(np.sqrt(det_a * ass_a))),
        "deta": float(np.mean(det_a)),
        "assa": float(np.mean(ass_a)),
        "loca": float(np.mean(loc_a)),
    }
