"""CLEAR MOT (MOTA, identity switches, fragmentations) and the identity score IDF1.

Pairs qualify when d < gate_px. CLEAR (Bernardin and Stiefelhagen 2008, as TrackEval computes it):
at each instant the assignment first keeps the matches of the previous instant, then maximises
the similarity 1 - d / gate. An identity switch is a true track matched to another prediction
than at its last matched instant; a fragmentation is a matched true track that was unmatched (or
absent) at the instant before, after its first such segment. MOTA = 1 - (FN + FP + IDSW) / N_gt.

IDF1 (Ristani et al. 2016): each true track is paired with at most one predicted track for the
whole sequence so as to maximise IDTP, the number of instants at which the paired tracks are
within the gate; IDF1 = 2 IDTP / (N_gt + N_pred).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .matching import Candidates, assign, connected_groups
from .sampling import GridSamples

__all__ = ["clear_stats", "identity_stats"]

_CONTINUATION_BONUS = 1000.0  # outweighs any sum of similarities (each <= 1) in one group


def _previous_instant(samples: GridSamples) -> np.ndarray:
    """Index of the same track's sample at the instant before, or -1 (samples sorted by track, k)."""
    prev = np.full(len(samples), -1, np.int64)
    if len(samples) > 1:
        same = (samples.track[1:] == samples.track[:-1]) & (samples.k[1:] == samples.k[:-1] + 1)
        prev[1:][same] = np.flatnonzero(same)
    return prev


@njit(cache=True)
def _rounds(group, gt, prev, group_of):  # pragma: no cover - numba
    """The round of each edge's group: 0 when no particle of the group was in a group of several
    edges at the instant before, else one more than the latest such group's. ``group``, ``gt``:
    the edges' group and truth sample, in time order; ``prev``: each truth sample's sample at the
    instant before (-1: none); ``group_of``: each truth sample's group among these (-1: none).
    Numba: a loop over the edges in time order."""
    round_of = np.zeros(group.max() + 1 if len(group) else 0, np.int64)
    for e in range(len(group)):
        before = prev[gt[e]]
        if before >= 0 and group_of[before] >= 0:
            round_of[group[e]] = max(round_of[group[e]], round_of[group_of[before]] + 1)
    out = np.empty(len(group), np.int64)
    for e in range(len(group)):
        out[e] = round_of[group[e]]
    return out


def clear_stats(pred: GridSamples, gt: GridSamples, cand: Candidates, gate_px: float) -> dict[str, float]:
    """Summable ``clear_tp``, ``clear_idsw``, ``clear_frag``, ``clear_n_gt``, ``clear_n_pred``."""
    stats = {
        "clear_tp": 0.0,
        "clear_idsw": 0.0,
        "clear_frag": 0.0,
        "clear_n_gt": float(len(gt)),
        "clear_n_pred": float(len(pred)),
    }
    if len(cand) == 0:
        return stats
    sim = 1.0 - cand.d / gate_px
    match = np.full(len(gt), -1, np.int64)  # matched predicted track of each truth sample
    size = np.bincount(cand.group)[cand.group]
    single = size == 1  # the only choice, whatever the previous instant
    match[cand.gt[single]] = pred.track[cand.pred[single]]

    prev = _previous_instant(gt)
    rest = np.flatnonzero(~single)
    if len(rest):
        # A group's weights need the matches of its particles at the instant before, so it is
        # solved after the groups holding them. Groups are solved in rounds (`_rounds`): each
        # round's groups need only earlier rounds' matches, so they are solved together, as
        # solving them one by one in time order would (a Python loop per group cost a third
        # of a full abc sequence's scoring).
        rest = rest[np.lexsort((cand.group[rest], cand.k[rest]))]
        group_of = np.full(len(gt), -1, np.int64)
        group_of[cand.gt[rest]] = cand.group[rest]
        rounds = _rounds(cand.group[rest], cand.gt[rest], prev, group_of)
        order = np.argsort(rounds, kind="stable")
        bounds = np.flatnonzero(np.diff(rounds[order])) + 1
        for idx in np.split(rest[order], bounds):
            before = prev[cand.gt[idx]]
            kept = (before >= 0) & (match[np.maximum(before, 0)] == pred.track[cand.pred[idx]])
            weight = _CONTINUATION_BONUS * kept + sim[idx]
            _, local = np.unique(cand.group[idx], return_inverse=True)
            chosen = idx[assign(cand.pred[idx], cand.gt[idx], weight, local, most_pairs=False)]
            match[cand.gt[chosen]] = pred.track[cand.pred[chosen]]

    matched = np.flatnonzero(match >= 0)
    track, partner = gt.track[matched], match[matched]
    stats["clear_tp"] = float(len(matched))
    stats["clear_idsw"] = float(np.sum((track[1:] == track[:-1]) & (partner[1:] != partner[:-1])))
    before = prev[matched]
    starts = ~((before >= 0) & (match[np.maximum(before, 0)] >= 0))
    segments = np.bincount(track[starts], minlength=gt.n_tracks)
    stats["clear_frag"] = float(np.sum(np.maximum(segments - 1, 0)))
    return stats


def identity_stats(pred: GridSamples, gt: GridSamples, cand: Candidates) -> dict[str, float]:
    """Summable ``id_tp``, ``id_n_gt``, ``id_n_pred``."""
    stats = {"id_tp": 0.0, "id_n_gt": float(len(gt)), "id_n_pred": float(len(pred))}
    if len(cand) == 0:
        return stats
    key, count = np.unique(gt.track[cand.gt] * pred.n_tracks + pred.track[cand.pred], return_counts=True)
    g, p = key // pred.n_tracks, key % pred.n_tracks
    group = connected_groups(g, p, gt.n_tracks, pred.n_tracks)
    chosen = assign(g, p, count.astype(float), group, most_pairs=False)
    stats["id_tp"] = float(count[chosen].sum())
    return stats
