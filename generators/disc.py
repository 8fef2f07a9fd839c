"""The rotating disc (STELLA paper, section 3.2): printed particle images on concentric rings of a
disc turning at a constant rate in front of an EVK4 (1280 x 720 px).

Geometry. The pivot is the sensor's centre. The pattern's own centre sits ``disc_eccentricity_px``
from the pivot (a drawn direction): the mounting is never perfect. Ring k (k = 1 .. K) has the
nominal radius r_k = disc_r_max_px k / K about the pattern centre and holds particles evenly spaced
in angle (a drawn offset per ring), in proportion to r_k, for the pattern's total count:

    PI1 48, PI2 96, PI3 192, PI4 384 particle images.

A particle's true radius r and phase theta are about the pivot (eccentricity included), so its
position follows the paper's eq. 4 exactly:

    x = x_c + r cos(theta + omega t),   y = y_c + r sin(theta + omega t),   omega = 2 pi rate,
    u = -r omega sin(theta + omega t),  v = r omega cos(theta + omega t).

The peak intensity falls around the circumference from full (just past the marker line) to
``disc_intensity_min`` of it (just before the line), so the disc carries bright and faint images. The
data set's peak velocity is r_max omega (16.43 px/ms at 10 Hz). Spots are Gaussians of
``disc_sigma_px``; events come from the analytic route, whose sub-steps of at most 0.5 px keep
fast discs exact.

The marker line (`MarkerLine`) is a thin printed radial line at the pattern angle where the
intensity falloff wraps, from ``disc_marker_r_in_rel`` r_max to just beyond the outer ring; on
every ring one image leads it by a quarter of the spacing, and the next trails it by three
quarters. It is drawn as a chain of Gaussian spots one line-sigma apart, whose sum is a line of
Gaussian cross profile (the ripple of such a sum is below 1e-8 of its peak). An image inside the
line's mask is not visible in the ground truth. The line's events are removed after the readout
(the camera reads them out; the paper masks them afterwards) unless ``disc_keep_marker``; the
line's geometry is stored with the data set.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .optics import centred_peak_pixel
from .params import Param
from .stages import SceneStage

__all__ = [
    "DISC_PARAMS",
    "DISC_PATTERNS",
    "DiscScene",
    "DiscStage",
    "MarkerLine",
    "eq4_ground_truth",
    "rotate",
    "simulate_disc",
]

#: Particle images per pattern.
DISC_PATTERNS = {"PI1": 48, "PI2": 96, "PI3": 192, "PI4": 384}

#: The disc scene's parameters.
DISC_PARAMS = (
    Param("disc_pattern", str, "PI1", "", "printed pattern: PI1 48 .. PI4 384 images", tuple(DISC_PATTERNS)),
    Param("disc_rate_hz", float, 10.0, "Hz", "rotation rate", ">0"),
    Param("disc_r_max_px", float, 261.5, "px", "radius of the outer ring", ">0"),
    Param("disc_rings", int, 6, "rings", "concentric rings, at r_max k / K", ">0"),
    Param("disc_eccentricity_px", float, 2.0, "px", "pattern centre's distance from the pivot", ">=0"),
    Param("disc_intensity_min", float, 0.25, "", "peak at the end of the circumference, relative", "0..1"),
    Param("disc_sigma_px", float, 1.5, "px", "Gaussian std of a printed image", ">0"),
    Param("disc_marker", bool, True, "", "draw the thin radial marker line"),
    Param("disc_marker_sigma_px", float, 0.7, "px", "Gaussian std of the line's cross profile", ">0"),
    Param("disc_marker_peak_rel", float, 0.25, "", "line peak over peak_irradiance", ">0"),
    Param("disc_marker_r_in_rel", float, 0.5, "", "line's inner end over disc_r_max_px", "0..1"),
    Param(
        "disc_keep_marker",
        bool,
        False,
        "",
        "keep the line's events (by default they are removed before detection, as the paper masks them)",
    ),
    Param("disc_marker_mask_px", float, 3.0, "px", "mask half-width about the line, ahead of it", ">=0"),
    Param(
        "disc_marker_mask_us",
        float,
        1000.0,
        "us",
        "mask trail behind the line: how long after it passed its events are removed (pixel lag)",
        ">=0",
    ),
)


def rotate(vx: np.ndarray, vy: np.ndarray, angle: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Vectors (vx, vy) turned by ``angle`` rad (counter-clockwise in image coordinates, y down)."""
    c, s = np.cos(angle), np.sin(angle)
    return c * vx - s * vy, s * vx + c * vy


@dataclass(frozen=True)
class MarkerLine:
    """A straight radial line printed on the disc, turning with it.

    At t = 0 the line runs from ``pattern_centre_px + r_in_px d`` to ``pattern_centre_px +
    r_out_px d`` with d = (cos angle, sin angle); the whole disc turns by omega t about ``pivot_px``.
    Offsets (px) are about the pivot, angles in rad, in image coordinates.
    """

    pivot_px: tuple[float, float]
    omega: float
    pattern_centre_px: tuple[float, float]
    angle_rad: float
    r_in_px: float
    r_out_px: float
    sigma_px: float
    peak: float
    mask_px: float
    mask_us: float

    def to_dict(self) -> dict:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, data: dict) -> MarkerLine:
        return cls(
            **{
                **data,
                "pivot_px": tuple(data["pivot_px"]),
                "pattern_centre_px": tuple(data["pattern_centre_px"]),
            }
        )

    def spots_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The line as Gaussian spots one sigma apart: x, y (px), sigma (px), peak (DN) each (M,).

        Spots of peak a spaced h apart sum to a line of peak a sqrt(2 pi) sigma / h."""
        s = np.arange(self.r_in_px, self.r_out_px + 1e-9, self.sigma_px)
        ox = self.pattern_centre_px[0] + s * np.cos(self.angle_rad)
        oy = self.pattern_centre_px[1] + s * np.sin(self.angle_rad)
        rx, ry = rotate(ox, oy, self.omega * t_s)
        spot_peak = self.peak / np.sqrt(2 * np.pi)  # h = sigma
        return (
            self.pivot_px[0] + rx,
            self.pivot_px[1] + ry,
            np.full(len(s), self.sigma_px),
            np.full(len(s), spot_peak),
        )

    def fastest_px_s(self) -> float:
        far = np.hypot(*self.pattern_centre_px) + self.r_out_px
        return float(abs(self.omega) * far)

    def mask(self, x: np.ndarray, y: np.ndarray, t_us: np.ndarray) -> np.ndarray:
        """True for events (x, y in px, t in us) the line may have caused: within ``mask_px`` ahead
        of it, or behind it by up to ``mask_px`` plus the distance it turned in ``mask_us`` (a pixel's
        low-pass and refractory period make its events trail the line), along its length."""
        # Into the disc's frame at t = 0, about the pattern centre.
        qx, qy = rotate(
            np.asarray(x, float) - self.pivot_px[0],
            np.asarray(y, float) - self.pivot_px[1],
            -self.omega * np.asarray(t_us) * 1e-6,
        )
        qx, qy = qx - self.pattern_centre_px[0], qy - self.pattern_centre_px[1]
        along = qx * np.cos(self.angle_rad) + qy * np.sin(self.angle_rad)
        ahead = np.sign(self.omega) * (-qx * np.sin(self.angle_rad) + qy * np.cos(self.angle_rad))
        trail = self.mask_px + abs(self.omega) * np.maximum(along, 0.0) * self.mask_us * 1e-6
        return (
            (along >= self.r_in_px - self.mask_px)
            & (along <= self.r_out_px + self.mask_px)
            & (ahead <= self.mask_px)
            & (ahead >= -trail)
        )


@dataclass
class DiscScene:
    """A disc's particles: each with its true radius r (px) and phase theta (rad) about the pivot.

    Attributes
    ----------
    centre : (2,) ndarray
        The pivot (x_c, y_c) in px.
    omega : float
        Angular rate in rad/s (positive: counter-clockwise in image coordinates, y down).
    r_px, theta : (N,) ndarray
    ring : (N,) ndarray of int
        Ring of each particle (1 .. K).
    nominal_r_px : (N,) ndarray
        The ring's radius about the pattern centre.
    sigma_px, peak : (N,) ndarray
        Image size (Gaussian std, px) and peak irradiance (DN) of each particle.
    draws : dict
    marker : MarkerLine or None
    """

    centre: np.ndarray
    omega: float
    r_px: np.ndarray
    theta: np.ndarray
    ring: np.ndarray
    nominal_r_px: np.ndarray
    sigma_px: np.ndarray
    peak: np.ndarray
    draws: dict
    marker: MarkerLine | None = None

    def positions(self, t_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """x, y (px) of every particle at times ``t_s``: shape (..., N)."""
        angle = self.theta + self.omega * np.asarray(t_s, float)[..., None]
        return self.centre[0] + self.r_px * np.cos(angle), self.centre[1] + self.r_px * np.sin(angle)

    def spots_at(self, t_s: float, params: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        x, y = self.positions(t_s)
        if self.marker is None:
            return x, y, self.sigma_px, self.peak
        line = self.marker.spots_at(t_s)
        return tuple(
            np.concatenate([a, b]) for a, b in zip((x, y, self.sigma_px, self.peak), line, strict=True)
        )

    def fastest_px_s(self) -> float:
        fastest = float(abs(self.omega) * self.r_px.max()) if len(self.r_px) else 0.0
        return max(fastest, self.marker.fastest_px_s()) if self.marker is not None else fastest

    def ground_truth(self, params: dict, can_fire) -> pd.DataFrame:
        """Eq. 4 sampled at ``gt_rate_hz``; one track per particle (it never leaves the disc), visible
        where its image lies on the sensor, is bright enough to fire (``can_fire``, the sensor's
        rule on the brightest pixel's irradiance above the background) and lies outside the marker
        line's mask (unless the line's events are kept)."""
        bright = can_fire(centred_peak_pixel(self.peak, self.sigma_px))
        marker = None if params["disc_keep_marker"] else self.marker

        def hidden(x, y, t_us):  # an image inside the marker's mask has its events removed with the line's
            return (~bright)[None, :] | (marker.mask(x, y, t_us) if marker is not None else False)

        return eq4_ground_truth(
            self.centre,
            self.omega,
            self.r_px,
            self.theta,
            duration_s=params["duration_s"],
            gt_rate_hz=params["gt_rate_hz"],
            width=params["width_px"],
            height=params["height_px"],
            sigma_px=self.sigma_px,
            peak=self.peak,
            ring=self.ring,
            hidden=hidden,
        )


def eq4_ground_truth(
    pivot_px,
    omega: float,
    r_px: np.ndarray,
    theta: np.ndarray,
    *,
    duration_s: float,
    gt_rate_hz: float,
    width: int,
    height: int,
    sigma_px: np.ndarray,
    peak: np.ndarray,
    ring: np.ndarray,
    hidden=None,
    extra: dict[str, np.ndarray] | None = None,
    lead_s: float = 0.0,
) -> pd.DataFrame:
    """The long-form ground-truth table of N particles on circles about ``pivot_px`` (paper eq. 4).

    Sampled at t_k = k / gt_rate_hz over [0, duration_s]; particle i is track i at radius r_px[i]
    (px) and phase theta[i] + omega t (rad), with u = -r omega sin, v = r omega cos (px/s).
    ``sigma_px``, ``peak``, ``ring`` and each array of ``extra`` hold one value per particle. A
    sample is visible where it lies on the ``width`` x ``height`` sensor and ``hidden(x, y, t_us)``
    (arrays of shape (S, N)) is False. ``lead_s`` moves every particle ahead along its circle by the
    arc it turns in that time (a sensor's latency, for ground truth taken from events).
    """
    n_samples = int(np.floor(duration_s * gt_rate_hz + 1e-9)) + 1
    t = np.arange(n_samples) / gt_rate_hz
    angle = theta + omega * (t[:, None] + lead_s)  # (S, N)
    x, y = pivot_px[0] + r_px * np.cos(angle), pivot_px[1] + r_px * np.sin(angle)
    visible = (x >= -0.5) & (x < width - 0.5) & (y >= -0.5) & (y < height - 0.5)
    if hidden is not None:
        visible &= ~hidden(x, y, np.broadcast_to(t[:, None] * 1e6, x.shape))
    n = len(r_px)

    def per_track(values):
        return np.repeat(np.asarray(values), n_samples)

    columns = {
        "track_id": per_track(np.arange(n, dtype=np.int64)),
        "t": np.tile(t, n),
        "x": x.T.ravel(),
        "y": y.T.ravel(),
        "u": (-r_px * omega * np.sin(angle)).T.ravel(),
        "v": (r_px * omega * np.cos(angle)).T.ravel(),
        "z": np.zeros(n * n_samples),
        "w": np.zeros(n * n_samples),
        "sigma_px": per_track(sigma_px),
        "peak": per_track(peak),
        "visible": visible.T.ravel(),
        "ring": per_track(ring),
    }
    columns.update({name: per_track(values) for name, values in (extra or {}).items()})
    return pd.DataFrame(columns)


def simulate_disc(params: dict, rng: np.random.Generator) -> DiscScene:
    """One disc from ``params``: its eccentric mounting and ring offsets drawn from ``rng``."""
    n_total = DISC_PATTERNS[params["disc_pattern"]]
    k = params["disc_rings"]
    nominal = params["disc_r_max_px"] * np.arange(1, k + 1) / k
    counts = np.maximum(1, np.round(n_total * nominal / nominal.sum()).astype(int))
    counts[-1] += n_total - counts.sum()  # the outer ring takes the rounding
    if counts[-1] < 1:
        raise ValueError(
            f"disc_rings={k} is too many for pattern {params['disc_pattern']} ({n_total} images): "
            "every ring needs one"
        )
    # The marker line's pattern angle is drawn. On every ring an image leads the line by a quarter
    # of the ring's spacing and the next trails it by three quarters: the line's events trail it
    # (and are masked over that trail), so the wider gap lies behind it.
    marker_angle = rng.uniform(0, 2 * np.pi)
    offsets = marker_angle + 0.5 * np.pi / counts
    direction = rng.uniform(0, 2 * np.pi)
    e = params["disc_eccentricity_px"] * np.array([np.cos(direction), np.sin(direction)])
    ring = np.repeat(np.arange(1, k + 1), counts)
    rho = np.repeat(nominal, counts)
    phi = np.concatenate([offsets[i] + 2 * np.pi * np.arange(c) / c for i, c in enumerate(counts)])
    phi = np.mod(phi, 2 * np.pi)
    px, py = e[0] + rho * np.cos(phi), e[1] + rho * np.sin(phi)  # about the pivot
    after_line = np.mod(phi - marker_angle, 2 * np.pi)  # full just past the line, faintest before it
    falloff = 1.0 - (1.0 - params["disc_intensity_min"]) * after_line / (2 * np.pi)
    centre = np.array([(params["width_px"] - 1) / 2, (params["height_px"] - 1) / 2])
    omega = 2 * np.pi * params["disc_rate_hz"]
    marker = None
    if params["disc_marker"]:
        marker = MarkerLine(
            pivot_px=(float(centre[0]), float(centre[1])),
            omega=omega,
            pattern_centre_px=(float(e[0]), float(e[1])),
            angle_rad=float(marker_angle),
            r_in_px=params["disc_marker_r_in_rel"] * params["disc_r_max_px"],
            r_out_px=params["disc_r_max_px"] + 3 * params["disc_sigma_px"],
            sigma_px=params["disc_marker_sigma_px"],
            peak=params["disc_marker_peak_rel"] * params["peak_irradiance"],
            mask_px=params["disc_marker_mask_px"],
            mask_us=params["disc_marker_mask_us"],
        )
    draws = {
        "n_particles": int(n_total),
        "ring_counts": counts.tolist(),
        "eccentricity_direction_rad": float(direction),
        "eccentricity_px": e.tolist(),
        "marker": marker.to_dict() if marker is not None else None,
    }
    return DiscScene(
        centre=centre,
        omega=omega,
        r_px=np.hypot(px, py),
        theta=np.arctan2(py, px),
        ring=ring,
        nominal_r_px=rho,
        sigma_px=np.full(n_total, params["disc_sigma_px"]),
        peak=params["peak_irradiance"] * falloff,
        draws=draws,
        marker=marker,
    )


class DiscStage(SceneStage):
    """The rotating disc of the paper's experiment (section 3.2)."""

    name = "disc"
    description = "printed particle images on a disc turning in front of the sensor (paper eq. 4)"
    generator = "stella-bench.disc"
    params = DISC_PARAMS
    routes = ("analytic",)  # 1 kHz frames cannot follow a fast disc

    def simulate(self, params: dict, rng: np.random.Generator) -> DiscScene:
        return simulate_disc(params, rng)

    def peak_velocity_px_s(self, scene: DiscScene, params: dict) -> float:
        return params["disc_r_max_px"] * scene.omega  # r_max omega: the data set's |U^|

    def after_readout(self, scene: DiscScene, events, params: dict):
        # After the readout: the camera reads the line's events out; the paper masks them afterwards.
        if scene.marker is None or params["disc_keep_marker"]:
            return events, {}
        on_line = scene.marker.mask(events.x, events.y, events.t)
        events = events.select(~on_line) if on_line.any() else events
        return events, {"marker_masked_events": int(on_line.sum())}
