"""Track filters after the paper's validation step: track quality, and a neighbourhood test.

STELLA validates a tracker's tracks before it reports them: it removes tracks too short to trust
and samples whose motion no particle in the flow could have. Two filters do that here, each a
registered ``Filter`` (`stella_bench.plugins.Filter`) that a chain names after its tracker
(``run --filters``):

- ``track-quality`` judges each track by itself. A sample is removed where its speed or its
  acceleration exceeds a factor times the median over every sample of the sequence, or where it
  lies farther than ``max_jump_px`` from where its track's previous sample, moved on by that
  sample's velocity, puts it; then a track left with fewer than ``min_samples`` samples, or
  spanning less than ``min_duration_s``, is removed whole. The sample rules are judged on the
  tracker's table, in one pass.
- ``uod`` judges each sample against its neighbours: the universal outlier detection of PIV
  (Westerweel and Scarano 2005, Exp. Fluids 39, 1096), on scattered tracks. The neighbours of a
  sample are the other tracks with a sample within ``radius_px`` and ``window_s`` of it, each
  counted once by its sample nearest in time. For each velocity component c, with c_m the median
  of the neighbours' values and r_m the median of their residuals |c_j - c_m|, the normalised
  residual is r_0 = |c - c_m| / (r_m + eps); the sample is removed where r_0 exceeds
  ``threshold`` for either component (their 2, with eps the noise level of the velocity: their
  0.1 px of a displacement). A sample with fewer than ``min_neighbours`` neighbours cannot be
  judged and is kept.

  With ``reference="affine"`` the neighbours' velocity is not summed up by its median but by
  the plane c = c_0 + a dx + b dy fitted to them by least squares (dx, dy their offsets from the
  sample): the sample's reference is c_0 and the residuals are the neighbours' distances from
  the plane. A median is exact only where the flow is uniform over the neighbourhood or the
  neighbours lie symmetrically about the sample; scattered tracks in a rotation or a shear bias
  it (on the disc's ground truth, 15-17 % of the exact samples fail the median test at 128 px).
  The plane is exact in any linear field, at the price of three fitted parameters: a sample
  needs `AFFINE_MIN_NEIGHBOURS` neighbours (and ``min_neighbours``) to be judged so.

Neither ever moves a sample or adds one: the output is a subset of the input's rows, in its order.
The defaults are fixed by the rules above and the PIV literature, not tuned on any data set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from stella_bench.plugins import Filter, Range, check_fields, param

__all__ = [
    "AFFINE_MIN_NEIGHBOURS",
    "UOD_CHUNK_SAMPLES",
    "UOD_REFERENCES",
    "NeighbourhoodFilter",
    "TrackQualityFilter",
    "sample_steps",
    "uod_residuals",
]


def sample_steps(tracks: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's acceleration magnitude (px/s^2: its velocity's change from its track's
    previous sample over the time between them) and jump (px: its distance from the previous
    sample moved on by that sample's velocity), in the table's row order. A track's first sample
    takes its second's acceleration and a jump of 0; a one-sample track's are NaN and 0.

    ``tracks`` is a `TRACK_COLUMNS` table (any row order; samples of a track ordered by ``t``)."""
    order = np.lexsort((tracks["t"].to_numpy(), tracks["track_id"].to_numpy()))
    ids = tracks["track_id"].to_numpy()[order]
    t, x, y, u, v = (tracks[c].to_numpy(np.float64)[order] for c in ("t", "x", "y", "u", "v"))
    same = np.zeros(len(ids), bool)
    same[1:] = ids[1:] == ids[:-1]  # the row before is of the same track
    dt = np.zeros(len(ids))
    dt[1:] = t[1:] - t[:-1]
    accel = np.full(len(ids), np.nan)
    jump = np.zeros(len(ids))
    i = np.flatnonzero(same)
    accel[i] = np.hypot(u[i] - u[i - 1], v[i] - v[i - 1]) / dt[i]
    jump[i] = np.hypot(x[i] - (x[i - 1] + u[i - 1] * dt[i]), y[i] - (y[i - 1] + v[i - 1] * dt[i]))
    first = np.flatnonzero(~same)
    has_next = first[(first + 1 < len(ids))]
    has_next = has_next[same[has_next + 1]]
    accel[has_next] = accel[has_next + 1]
    out_accel, out_jump = np.empty(len(ids)), np.empty(len(ids))
    out_accel[order], out_jump[order] = accel, jump
    return out_accel, out_jump


@dataclass(frozen=True)
class TrackQualityParams:
    min_samples: int = param(3, "", "a track left with fewer samples is removed", search=Range(1, 20))
    min_duration_s: float = param(
        0.005,
        "s",
        "a track spanning less time (last sample minus first) is removed; 0: no limit",
        search=Range(0.0, 0.05),
    )
    max_speed_factor: float = param(
        0.0,
        "",
        "a sample faster than this times the median speed of the sequence's samples is removed; 0: no limit",
        search=Range(0.0, 10.0),
    )
    max_accel_factor: float = param(
        0.0,
        "",
        "a sample whose acceleration exceeds this times the median of the sequence's samples is removed; "
        "0: no limit",
        search=Range(0.0, 50.0),
    )
    max_jump_px: float = param(
        0.0,
        "px",
        "a sample farther than this from where its track's previous sample, moved on by its velocity, "
        "puts it is removed; 0: no limit",
        search=Range(0.0, 10.0),
    )

    def __post_init__(self) -> None:
        check_fields(self, at_least_one=("min_samples",))
        check_fields(
            self, non_negative=("min_duration_s", "max_speed_factor", "max_accel_factor", "max_jump_px")
        )


class TrackQualityFilter(Filter):
    """Tracks too short to trust, and samples faster, more accelerated or farther off their
    track's course than the sequence's flow allows, removed (see the module docstring)."""

    name = "track-quality"
    description = "removes short tracks and samples whose speed, acceleration or jump is out of range"
    Params = TrackQualityParams

    def _filter(self, tracks: pd.DataFrame, clusters: pd.DataFrame | None) -> pd.DataFrame:
        p = self.params
        keep = np.ones(len(tracks), bool)
        if p.max_speed_factor > 0:
            speed = np.hypot(tracks["u"].to_numpy(), tracks["v"].to_numpy())
            keep &= speed <= p.max_speed_factor * np.median(speed)
        if p.max_accel_factor > 0 or p.max_jump_px > 0:
            accel, jump = sample_steps(tracks)
            if p.max_accel_factor > 0 and np.isfinite(accel).any():
                limit = p.max_accel_factor * np.nanmedian(accel)
                keep &= ~(accel > limit)  # NaN (a one-sample track) is not judged here
            if p.max_jump_px > 0:
                keep &= jump <= p.max_jump_px
        kept = tracks[keep]
        groups = kept.groupby("track_id", sort=False)["t"]
        long_enough = (groups.transform("size") >= p.min_samples) & (
            groups.transform("max") - groups.transform("min") >= p.min_duration_s
        )
        return kept[long_enough.to_numpy()]


#: Samples judged at a time by `uod_residuals`: its memory is this times the neighbours' samples of
#: one (each neighbour track's samples within the window), not the whole table's pairs at once
#: (232,000 samples of a dense disc sequence held 7.1 GB that way).
UOD_CHUNK_SAMPLES = 4096
#: What a sample's velocity is compared with: its neighbours' median, or the plane fitted to them.
UOD_REFERENCES = ("median", "affine")
#: Neighbours a sample needs to be judged against a fitted plane: twice its three parameters, so
#: that the residuals' median is not that of a fit with nothing left over.
AFFINE_MIN_NEIGHBOURS = 6


def uod_residuals(
    tracks: pd.DataFrame, *, radius_px: float, window_s: float, eps_px_s: float, reference: str = "median"
) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's normalised residual (the larger of its two velocity components'; see the
    module docstring) and its number of neighbours, in the table's row order; NaN where it has
    none (and, with ``reference="affine"``, where it has fewer than `AFFINE_MIN_NEIGHBOURS` or
    they lie on a line, so that no plane is fixed by them).

    ``radius_px`` (px) and ``window_s`` (s) bound the neighbourhood, ``eps_px_s`` (px/s) is the
    residual's floor, ``reference`` one of `UOD_REFERENCES`. Samples are judged
    `UOD_CHUNK_SAMPLES` at a time (each sample's result depends on its own neighbours only, so
    the chunks change nothing)."""
    n = len(tracks)
    ids = tracks["track_id"].to_numpy()
    t, x, y = (tracks[c].to_numpy(np.float64) for c in ("t", "x", "y"))
    velocity = [tracks[c].to_numpy(np.float64) for c in ("u", "v")]
    # The box |dx|, |dy| <= radius, |dt| <= window, as a unit box in scaled coordinates.
    scaled = np.column_stack([x / radius_px, y / radius_px, t / window_s])
    tree = cKDTree(scaled)
    worst, count = np.full(n, np.nan), np.zeros(n, np.int64)
    for lo in range(0, n, UOD_CHUNK_SAMPLES):
        rows = np.arange(lo, min(n, lo + UOD_CHUNK_SAMPLES))
        pairs = cKDTree(scaled[rows]).sparse_distance_matrix(tree, 1.0, p=np.inf, output_type="ndarray")
        a, b = rows[pairs["i"]], pairs["j"]
        near = (ids[a] != ids[b]) & (np.hypot(x[a] - x[b], y[a] - y[b]) <= radius_px)
        a, b = a[near], b[near]
        # Each neighbour track once, by its sample nearest in time (ties: the earlier row).
        order = np.lexsort((b, np.abs(t[a] - t[b]), ids[b], a))
        a, b = a[order], b[order]
        first = np.ones(len(a), bool)
        first[1:] = (a[1:] != a[:-1]) | (ids[b][1:] != ids[b][:-1])
        a, b = a[first], b[first]
        count[rows] = np.bincount(a - lo, minlength=len(rows))
        if reference == "affine":
            dx, dy = x[b] - x[a], y[b] - y[a]
            planes = _planes(a - lo, dx, dy, len(rows), count[rows])
        for c in velocity:
            # Each sample's reference (``ref``, by its row in the chunk) and what it predicts at
            # each of the sample's neighbours (``fit``, by pair): the median predicts itself.
            if reference == "affine":
                coef = _fitted(planes, c[b])  # (len(rows), 3): c_0, a, b of each sample's plane
                ref = coef[:, 0]
                fit = ref[a - lo] + coef[a - lo, 1] * dx + coef[a - lo, 2] * dy
            else:
                median = pd.DataFrame({"i": a, "c": c[b]}).groupby("i")["c"].median()
                ref = np.full(len(rows), np.nan)
                ref[median.index.to_numpy() - lo] = median.to_numpy()
                fit = ref[a - lo]
            spread = pd.DataFrame({"i": a, "r": np.abs(c[b] - fit)}).groupby("i")["r"].median()
            at = spread.index.to_numpy()
            r0 = np.abs(c[at] - ref[at - lo]) / (spread.to_numpy() + eps_px_s)
            worst[at] = np.fmax(worst[at], r0)
    return worst, count


def _planes(sample, dx, dy, n, count):
    """The least-squares normal matrices of each of ``n`` samples' planes c = c_0 + a dx + b dy
    over its neighbours (pairs: ``sample`` index, the neighbour's offsets ``dx``, ``dy`` px), and
    the pairs' design rows; a sample whose neighbours are too few or on a line gets no plane
    (NaN). np.linalg solves them all at once: no loop per sample."""
    design = np.column_stack([np.ones(len(dx)), dx, dy])
    normal = np.zeros((n, 3, 3))
    for i in range(3):
        for j in range(3):
            normal[:, i, j] = np.bincount(sample, weights=design[:, i] * design[:, j], minlength=n)
    # Too few neighbours, or a matrix so near singular (neighbours on a line) that no plane is
    # fixed: not judged. The condition number is that of offsets in px, independent of the units.
    fixed = count >= AFFINE_MIN_NEIGHBOURS
    fixed[fixed] = np.linalg.cond(normal[fixed]) < 1e10
    return sample, design, normal, fixed


def _fitted(planes, values):
    """Each sample's plane (c_0, a, b) through its neighbours' ``values`` (NaN where none)."""
    sample, design, normal, fixed = planes
    n = len(normal)
    rhs = np.column_stack([np.bincount(sample, weights=design[:, i] * values, minlength=n) for i in range(3)])
    coef = np.full((n, 3), np.nan)
    coef[fixed] = np.linalg.solve(normal[fixed], rhs[fixed][:, :, None])[:, :, 0]
    return coef


@dataclass(frozen=True)
class NeighbourhoodParams:
    radius_px: float = param(
        64.0,
        "px",
        "a neighbour is another track with a sample this close",
        search=Range(8.0, 256.0, log=True),
    )
    window_s: float = param(
        0.002,
        "s",
        "... and this near in time (each neighbour track counted once, by its nearest sample)",
        search=Range(5e-4, 0.01, log=True),
    )
    threshold: float = param(
        2.0,
        "",
        "a sample whose normalised residual exceeds this is removed (Westerweel and Scarano: 2)",
        search=Range(1.0, 5.0),
    )
    eps_px_s: float = param(
        10.0,
        "px/s",
        "the residuals' floor: the velocity's noise level (their 0.1 px of a displacement)",
        search=Range(1.0, 100.0, log=True),
    )
    min_neighbours: int = param(
        4, "", "a sample with fewer neighbours cannot be judged and is kept", search=Range(2, 12)
    )
    reference: str = param(
        "median",
        "",
        "the neighbours' median (Westerweel and Scarano) or the plane fitted to them (exact in a linear "
        "field; judges samples with 6 neighbours or more)",
        search=Range(choices=UOD_REFERENCES),
    )

    def __post_init__(self) -> None:
        check_fields(self, positive=("radius_px", "window_s", "threshold", "eps_px_s"))
        check_fields(self, at_least_one=("min_neighbours",))
        if self.reference not in UOD_REFERENCES:
            raise ValueError(f"reference must be one of {', '.join(UOD_REFERENCES)}; got {self.reference!r}")


class NeighbourhoodFilter(Filter):
    """Samples whose velocity departs from their neighbours' by more than ``threshold`` robust
    deviations removed: the universal outlier detection of PIV on tracks (see the module
    docstring)."""

    name = "uod"
    description = "removes samples whose velocity is an outlier among their neighbours' (PIV's UOD)"
    Params = NeighbourhoodParams

    def _filter(self, tracks: pd.DataFrame, clusters: pd.DataFrame | None) -> pd.DataFrame:
        p = self.params
        r0, count = uod_residuals(
            tracks, radius_px=p.radius_px, window_s=p.window_s, eps_px_s=p.eps_px_s, reference=p.reference
        )
        outlier = (count >= p.min_neighbours) & (r0 > p.threshold)
        return tracks[~outlier]
