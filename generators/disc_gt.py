"""Ground truth for a recording of a rotating disc (STELLA paper, section 3.2, eq. 4).

Steps, each on the events alone:

1. `disc_fit.fit_rotation`: the pivot and the angular rate omega (contrast maximisation).
2. The events turned back into the disc's frame (t = 0) make a sharp image of the pattern. Its
   blobs (a smoothed count image above a share of its brightest blobs, 8-connected) are the printed
   images; a long blob pointing at the pivot is the marker line. A particle's radius r and phase
   theta are those of its events' centroid in that frame.
3. Rings: the radii, grouped where they jump. Each image sits on its ring's circle about the
   pattern centre, which an eccentric mounting puts off the pivot: one linear least-squares fit of
   |p|^2 = 2 p . e + c_k over every image gives the eccentricity e, and the radii about e group
   tightly. With ``rings`` given, the rings are the ``rings`` groups split at the widest gaps, and
   rings whose gaps are not clearly wider than their own spread are refused.
4. Ground truth by eq. 4: x = x_c + r cos(theta + omega t), y = y_c + r sin(theta + omega t).

What the ground truth means. The centroid of a particle's events lies where the events are, and a
real pixel answers late (its photoreceptor low-pass and refractory period): at speed v the events
trail the image by about v x latency. The ground truth follows the events unless ``latency_us``
gives the sensor's latency, which advances every phase by omega x latency. Radii are unaffected.
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import ndimage
from scipy.spatial import cKDTree

from stella_bench._progress import progress_bar
from stella_bench._validation import check_finite_number, check_positive
from stella_bench._version import __version__
from stella_bench.data.diagnostics import READOUT_RATIO_MIN, readout_ok, row_timestamp_ratio
from stella_bench.data.events import EventStream
from stella_bench.formats.convert import (
    check_empty_output,
    read_recording_for_dataset,
    write_recording_dataset,
)

from .disc import MarkerLine, eq4_ground_truth, rotate
from .disc_fit import RotationFit, fit_rotation

__all__ = ["DiscGroundTruth", "DiscNotFoundError", "disc_ground_truth", "estimate_disc", "write_disc_dataset"]

GENERATOR_NAME = "stella-bench.disc-gt"

_BIN_PX = 0.5  # the disc-frame image: fine enough to split neighbouring images
_BLOB_SHARE = 0.1  # blob pixels: above this share of the brightest blobs' peaks
_MIN_GAIN = 1.8  # turned back, a disc's ON events sharpen 2x (dense, fast) to 10x; a flow or noise 1-1.3x
_MARKER_TRAIL_US = 1000.0  # OFF events trail the line for about this long (pixel low-pass, readout)


class DiscNotFoundError(ValueError):
    """The events do not show a rotating disc (or not a usable one); the message gives the best
    estimate found."""


@dataclass
class DiscGroundTruth:
    """A disc fitted to a recording.

    Attributes
    ----------
    fit : RotationFit
    r_px, theta : (N,) ndarray
        Each image's radius about the pivot (px) and phase at t = 0 (rad).
    ring : (N,) ndarray of int
        Ring 1 (innermost) .. K.
    ring_radii_px : (K,) ndarray
        Ring radii about the fitted pattern centre.
    eccentricity_px : (2,) ndarray
        The pattern centre's offset from the pivot.
    sigma_px : (N,) ndarray
        Radial standard deviation of each image's events (about its image size).
    events_per_rotation : (N,) ndarray
    marker : MarkerLine or None
        The marker line, if one was found.
    rotations : float
        Rotations the recording covers.
    row_timestamp_ratio : float
        The readout diagnostic of the recording (`stella_bench.data.diagnostics`).
    warnings : list of str
    """

    fit: RotationFit
    r_px: np.ndarray
    theta: np.ndarray
    ring: np.ndarray
    ring_radii_px: np.ndarray
    eccentricity_px: np.ndarray
    sigma_px: np.ndarray
    events_per_rotation: np.ndarray
    marker: MarkerLine | None
    rotations: float
    row_timestamp_ratio: float = float("nan")
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> dict:
        """JSON-ready: what was fitted, in named units."""
        return {
            "pivot_px": list(self.fit.pivot_px),
            "omega_rad_s": self.fit.omega,
            "rate_hz": self.fit.rate_hz,
            "contrast_gain": self.fit.contrast_gain,
            "rotations": self.rotations,
            "n_images": len(self.r_px),
            "ring_radii_px": self.ring_radii_px.tolist(),
            "ring_counts": np.bincount(self.ring, minlength=len(self.ring_radii_px) + 1)[1:].tolist(),
            "eccentricity_px": self.eccentricity_px.tolist(),
            "marker": self.marker.to_dict() if self.marker is not None else None,
            "warnings": list(self.warnings),
        }

    def ground_truth(
        self, duration_s: float, gt_rate_hz: float, width: int, height: int, latency_us: float = 0.0
    ) -> pd.DataFrame:
        """Eq. 4 at ``gt_rate_hz`` over [0, duration_s]: the `GROUND_TRUTH_COLUMNS` plus ``ring`` and
        ``events_per_rotation``. ``peak`` is 0: a recording does not tell the irradiance."""
        return eq4_ground_truth(
            self.fit.pivot_px,
            self.fit.omega,
            self.r_px,
            self.theta,
            duration_s=duration_s,
            gt_rate_hz=gt_rate_hz,
            width=width,
            height=height,
            sigma_px=self.sigma_px,
            peak=np.zeros(len(self.r_px)),
            ring=self.ring,
            extra={"events_per_rotation": self.events_per_rotation},
            lead_s=latency_us * 1e-6,  # a latency advances every phase by omega x latency
        )


def _blobs(events_xy: np.ndarray, radius: float) -> tuple[np.ndarray, int]:
    """Label each disc-frame event (offsets from the pivot, px) with its blob (0: none)."""
    n = int(np.ceil(2 * radius / _BIN_PX)) + 2
    ij = np.floor((events_xy + radius) / _BIN_PX).astype(np.int64)
    inside = np.all((ij >= 0) & (ij < n), axis=1)  # events farther out belong to no blob
    ij = ij[inside]
    counts = np.zeros((n, n))
    np.add.at(counts, (ij[:, 1], ij[:, 0]), 1.0)
    smooth = ndimage.gaussian_filter(counts, 1.0 / _BIN_PX)  # 1 px
    peaks = ndimage.maximum_filter(smooth, size=int(4 / _BIN_PX)) == smooth
    peak_values = np.sort(smooth[peaks & (smooth > 0)])[::-1]
    labels = np.zeros(len(events_xy), np.int64)
    if len(peak_values) == 0:
        return labels, 0
    # The tenth brightest peak: a disc has more images than that, and stray events (noise, however
    # many) make only faint peaks; one bright outlier does not set the scale.
    reference = peak_values[min(9, len(peak_values) - 1)]
    image_labels, n_labels = ndimage.label(smooth > _BLOB_SHARE * reference, structure=np.ones((3, 3)))
    labels[inside] = image_labels[ij[:, 1], ij[:, 0]]
    return labels, n_labels


def _disc_frame(events: EventStream, fit: RotationFit) -> np.ndarray:
    """(N, 2) offsets (px) from the pivot of each event turned back to t = 0."""
    qx, qy = rotate(events.x - fit.pivot_px[0], events.y - fit.pivot_px[1], -fit.omega * (events.t * 1e-6))
    return np.column_stack([qx, qy])


def _is_marker(q: np.ndarray) -> bool:
    """A blob is the marker line when it is long (over 30 px) and thin, and points at the pivot."""
    if len(q) < 10:
        return False
    centre = q.mean(axis=0)
    values, vectors = np.linalg.eigh(np.cov((q - centre).T))
    length, width = np.sqrt(12 * values[1]), np.sqrt(12 * max(values[0], 1e-12))
    radial = abs(vectors[:, 1] @ centre) / max(np.hypot(*centre), 1e-9)
    return bool(length > 30 and length > 5 * width and radial > 0.95)


def _marker_line(q: np.ndarray, fit: RotationFit) -> MarkerLine:
    """The marker line through its events' disc-frame offsets ``q`` (px from the pivot)."""
    centre = q.mean(axis=0)
    direction = centre / np.hypot(*centre)
    _, vectors = np.linalg.eigh(np.cov((q - centre).T))
    axis = vectors[:, 1] if vectors[:, 1] @ direction > 0 else -vectors[:, 1]
    foot = centre - (centre @ axis) * axis  # the line's point nearest the pivot
    along = (q - foot) @ axis
    across = (q - foot) @ np.array([-axis[1], axis[0]])
    return MarkerLine(
        pivot_px=fit.pivot_px,
        omega=fit.omega,
        pattern_centre_px=(float(foot[0]), float(foot[1])),
        angle_rad=float(np.arctan2(axis[1], axis[0])),
        r_in_px=float(np.percentile(along, 0.5)),
        r_out_px=float(np.percentile(along, 99.5)),
        sigma_px=float(np.std(across)),
        peak=0.0,
        mask_px=float(np.percentile(np.abs(across), 99.5)) + 1.0,  # the ON events' own band
        mask_us=_MARKER_TRAIL_US,
    )


def _group(values: np.ndarray, gap: float) -> np.ndarray:
    """Group sorted-order labels 1.. of ``values``, a new group wherever the sorted values jump by more
    than ``gap``."""
    order = np.argsort(values)
    starts = np.concatenate([[True], np.diff(values[order]) > gap])
    labels = np.empty(len(values), np.int64)
    labels[order] = np.cumsum(starts)
    return labels


def _eccentricity(p: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Least squares of |p|^2 = 2 p . e + c_k (c_k = rho_k^2 - |e|^2): the pattern centre e."""
    k = ring.max()
    design = np.zeros((len(p), 2 + k))
    design[:, :2] = 2 * p
    design[np.arange(len(p)), 1 + ring] = 1.0
    solution, *_ = np.linalg.lstsq(design, np.sum(p * p, axis=1), rcond=None)
    return solution[:2]


def _rings(p: np.ndarray, n_rings: int | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ring labels (1 innermost), ring radii about the pattern centre and the eccentricity, for the
    images' disc-frame offsets p (px from the pivot). Without ``n_rings`` a new ring starts where the
    sorted radii jump by more than a quarter of their widest jump (and at least 3 px)."""
    e = np.zeros(2)
    for _ in range(3):  # group, fit the pattern centre, regroup about it: the rings tighten
        rho = np.hypot(*(p - e).T)
        if n_rings is None:
            jumps = np.diff(np.sort(rho))
            ring = _group(rho, max(3.0, 0.25 * float(jumps.max(initial=0.0))))
        else:
            ring = _split_at_widest_gaps(rho, n_rings)
        if len(p) >= 3:
            e = _eccentricity(p, ring)
    rho = np.hypot(*(p - e).T)
    radii = np.array([rho[ring == k].mean() for k in range(1, ring.max() + 1)])
    return ring, radii, e


def _split_at_widest_gaps(rho: np.ndarray, n_rings: int) -> np.ndarray:
    if n_rings > len(rho):
        raise DiscNotFoundError(f"--rings {n_rings} is more than the {len(rho)} particle images found")
    order = np.argsort(rho)
    gaps = np.diff(rho[order])
    cuts = np.sort(np.argsort(gaps)[::-1][: n_rings - 1])
    labels = np.empty(len(rho), np.int64)
    labels[order] = np.searchsorted(cuts, np.arange(len(rho)), side="left") + 1
    if n_rings > 1:
        spread = max(float(np.ptp(rho[labels == k])) for k in range(1, n_rings + 1))
        narrowest = float(gaps[cuts].min())
        if narrowest < max(3 * spread, 2.0):
            raise DiscNotFoundError(
                f"the {n_rings} rings cannot be separated: the narrowest gap between rings is "
                f"{narrowest:.2f} px, against a spread of {spread:.2f} px within a ring"
            )
    return labels


def estimate_disc(
    events: EventStream,
    *,
    rings: int | None = None,
    rate_hint_hz: float | None = None,
    max_rate_hz: float = 100.0,
) -> DiscGroundTruth:
    """Fit a rotating disc to a recording's events: pivot, rate, images, rings, marker line.

    Raises
    ------
    DiscNotFoundError
        When the events do not sharpen under any rotation (no disc), cover less than one rotation,
        show no images, or ``rings`` cannot be separated; the message gives the best estimate.
    """
    if rings is not None and (
        isinstance(rings, bool) or not isinstance(rings, int | np.integer) or rings < 1
    ):
        raise ValueError(f"rings must be a positive integer or None; got {rings!r}")
    if rate_hint_hz is not None and check_finite_number("rate_hint_hz", rate_hint_hz) == 0:
        raise ValueError("rate_hint_hz must not be 0 (give None for no hint)")
    if len(events) < 1000:
        raise DiscNotFoundError(f"{len(events)} events are too few to fit a disc (at least 1000)")
    # ON events only: they come from an image's brightening front, within a few px of it and with
    # little lag; OFF events trail far behind (the photoreceptor relaxes slowly in the dark), which
    # smears fast images into arcs.
    on = events.on() if events.n_on >= 1000 else events
    t_s = on.t * 1e-6
    x, y = on.x.astype(float), on.y.astype(float)
    fit = fit_rotation(x, y, t_s, max_rate_hz=max_rate_hz, rate_hint_hz=rate_hint_hz)
    found = f"best estimate: {fit.rate_hz:.4g} Hz about ({fit.pivot_px[0]:.1f}, {fit.pivot_px[1]:.1f}) px"
    if fit.contrast_gain < _MIN_GAIN:
        raise DiscNotFoundError(
            f"no rotating disc found: turning the events back sharpens them only {fit.contrast_gain:.2f}x "
            f"(a disc gives over {_MIN_GAIN:g}x); {found}"
        )
    span_s = float(t_s[-1] - t_s[0])
    rotations = fit.rate_hz * span_s
    if rotations < 1.0 - 1e-3:
        raise DiscNotFoundError(
            f"the recording covers {rotations:.2f} rotations; a disc's ground truth needs one full "
            f"rotation ({found})"
        )
    notes = []
    ratio = row_timestamp_ratio(events)
    if not readout_ok(ratio):
        notes.append(
            f"row timestamp ratio {ratio:.3f} <= {READOUT_RATIO_MIN}: the readout saturated (the paper drops "
            "such recordings); timestamps are delayed and events lost, so expect a poorer ground truth"
        )
    if rate_hint_hz is not None and abs(fit.rate_hz / abs(rate_hint_hz) - 1) > 0.05:
        notes.append(
            f"rate hint {rate_hint_hz:g} Hz is far from the estimate {fit.rate_hz:.4g} Hz; the estimate "
            "is used (it sharpens the events more)"
        )

    # Images are found among the ON events in the disc's frame (compact blobs); each image's
    # position is then the centroid of every event, of both polarities, nearer to it than half the
    # distance to its nearest neighbour. That centroid lags the image by a delay common to all
    # images, where ON events alone lead it by a distance that grows with brightness.
    q_on = _disc_frame(on, fit)
    labels, n_labels = _blobs(q_on, fit.radius_px + 4.0)  # events beyond it belong to no image
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(n_labels + 2))
    centres, marker = [], None
    for k in range(1, n_labels + 1):
        qk = q_on[order[bounds[k] : bounds[k + 1]]]
        if marker is None and _is_marker(qk):
            marker = _marker_line(qk, fit)
        else:
            centres.append((qk.mean(axis=0), len(qk)))
    counts = np.array([n for _, n in centres], float)
    if not len(counts):
        raise DiscNotFoundError(f"no particle images found in the disc's frame ({found})")
    keep = counts >= 0.05 * np.percentile(counts, 90)  # a few stray events are not an image
    on_centres = np.array([c for c, _ in centres])[keep]
    if len(on_centres) < 2:
        raise DiscNotFoundError(f"{len(on_centres)} particle image found; a disc has many ({found})")

    q = _disc_frame(events, fit)
    tree = cKDTree(on_centres)
    distance, nearest = tree.query(q)
    spacing = tree.query(on_centres, k=2)[0][:, 1]
    assigned = distance < 0.5 * spacing[nearest]
    if marker is not None:
        assigned &= ~marker.mask(events.x, events.y, events.t)
    order = np.argsort(np.where(assigned, nearest, -1), kind="stable")[int(np.count_nonzero(~assigned)) :]
    bounds = np.searchsorted(nearest[order], np.arange(len(on_centres) + 1))
    images = [q[order[bounds[k] : bounds[k + 1]]] for k in range(len(on_centres))]
    images = [qk for qk in images if len(qk)]  # (a blob whose every event lies on the marker line)
    p = np.array([qk.mean(axis=0) for qk in images])
    sigma = np.array([np.std(np.hypot(*qk.T)) for qk in images])
    per_rotation = np.array([len(qk) for qk in images], float) / rotations
    ring, ring_radii, e = _rings(p, rings)
    r = np.hypot(p[:, 0], p[:, 1])
    return DiscGroundTruth(
        fit=fit,
        r_px=r,
        theta=np.arctan2(p[:, 1], p[:, 0]),
        ring=ring,
        ring_radii_px=ring_radii,
        eccentricity_px=e,
        sigma_px=sigma,
        events_per_rotation=per_rotation,
        marker=marker,
        rotations=rotations,
        row_timestamp_ratio=ratio,
        warnings=notes,
    )


def disc_ground_truth(events: EventStream, **options) -> DiscGroundTruth:
    """`estimate_disc`, with its warnings raised as `UserWarning`."""
    result = estimate_disc(events, **options)
    for note in result.warnings:
        warnings.warn(note, UserWarning, stacklevel=2)
    return result


def write_disc_dataset(
    recording: str | os.PathLike,
    out: str | os.PathLike,
    *,
    rings: int | None = None,
    rate_hint_hz: float | None = None,
    latency_us: float = 0.0,
    keep_marker: bool = False,
    gt_rate_hz: float = 10_000.0,
    from_format: str = "auto",
    name: str | None = None,
    progress: bool = False,
) -> tuple[Path, DiscGroundTruth]:
    """A data set of one sequence from a disc recording, with ground truth by eq. 4.

    The marker line's events (when a marker is found) are removed unless ``keep_marker``; the fit
    (pivot, rate, rings, eccentricity, marker) is stored in the sequence's ``params['disc_gt']``.

    Returns
    -------
    (manifest path, DiscGroundTruth)
    """
    recording, out = Path(recording), Path(out)
    check_empty_output(out)
    check_positive("gt_rate_hz", gt_rate_hz)
    check_finite_number("latency_us", latency_us)
    bar = progress_bar(total=4, desc="disc-gt", unit="stage", progress=progress, leave=False)
    bar.set_postfix_str("reading")
    events, attrs = read_recording_for_dataset(recording, from_format)
    bar.update()
    bar.set_postfix_str("fitting the disc")
    disc = disc_ground_truth(events, rings=rings, rate_hint_hz=rate_hint_hz)
    bar.update()
    bar.set_postfix_str("ground truth")
    masked = 0
    if disc.marker is not None and not keep_marker:
        on_line = disc.marker.mask(events.x, events.y, events.t)
        masked = int(on_line.sum())
        events = events.select(~on_line)
    gt = disc.ground_truth(attrs["duration_s"], gt_rate_hz, events.width, events.height, latency_us)
    options = {
        "rings": rings,
        "rate_hint_hz": rate_hint_hz,
        "latency_us": latency_us,
        "keep_marker": keep_marker,
    }
    params = {
        "source_file": recording.name,
        "source_format": attrs["source_format"],
        "disc_gt": disc.summary(),
        **options,
    }
    attrs.update(
        peak_velocity_px_s=float(disc.r_px.max() * abs(disc.fit.omega)),
        gt_rate_hz=gt_rate_hz,
        generator=GENERATOR_NAME,
        generator_version=__version__,
        params=params,
        marker_masked_events=masked,
        row_timestamp_ratio=disc.row_timestamp_ratio,
    )
    bar.update()
    bar.set_postfix_str("writing")
    manifest = write_recording_dataset(
        out,
        name or recording.stem,
        events,
        gt,
        attrs,
        generator=GENERATOR_NAME,
        generator_version=__version__,
        params=params,
    )
    bar.update()
    bar.close()
    return manifest, disc
