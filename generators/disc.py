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

The peak intensity falls around the circumference from full (at pattern angle 0) to
``disc_intensity_min`` of it (just before 2 pi), so the disc carries bright and faint images. The
data set's peak velocity is r_max omega (16.43 px/ms at 10 Hz). Spots are Gaussians of
``disc_sigma_px``; events come from the analytic route, whose sub-steps of at most 0.5 px keep
fast discs exact. The marker line is not drawn yet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from .optics import centred_peak_pixel

__all__ = ["DISC_PATTERNS", "DiscScene", "simulate_disc"]

#: Particle images per pattern.
DISC_PATTERNS = {"PI1": 48, "PI2": 96, "PI3": 192, "PI4": 384}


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

    def positions(self, t_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """x, y (px) of every particle at times ``t_s``: shape (..., N)."""
        angle = self.theta + self.omega * np.asarray(t_s, float)[..., None]
        return self.centre[0] + self.r_px * np.cos(angle), self.centre[1] + self.r_px * np.sin(angle)

    def spots_at(self, t_s: float, params: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        x, y = self.positions(t_s)
        return x, y, self.sigma_px, self.peak

    def fastest_px_s(self) -> float:
        return float(abs(self.omega) * self.r_px.max()) if len(self.r_px) else 0.0

    def ground_truth(self, params: dict) -> pd.DataFrame:
        """Eq. 4 sampled at ``gt_rate_hz``; one track per particle (it never leaves the disc), visible
        where its image lies on the sensor and is bright enough to trigger an ON event."""
        n_samples = int(np.floor(params["duration_s"] * params["gt_rate_hz"] + 1e-9)) + 1
        t = np.arange(n_samples) / params["gt_rate_hz"]
        angle = self.theta + self.omega * t[:, None]  # (S, N)
        x = self.centre[0] + self.r_px * np.cos(angle)
        y = self.centre[1] + self.r_px * np.sin(angle)
        u = -self.r_px * self.omega * np.sin(angle)
        v = self.r_px * self.omega * np.cos(angle)
        level = params["background"] + params["dark_level"]
        bright = np.log1p(centred_peak_pixel(self.peak, self.sigma_px) / level) >= params["threshold_on"]
        inside = (x >= -0.5) & (x < params["width_px"] - 0.5) & (y >= -0.5) & (y < params["height_px"] - 0.5)
        n = len(self.r_px)
        return pd.DataFrame(
            {
                "track_id": np.repeat(np.arange(n, dtype=np.int64), n_samples),
                "t": np.tile(t, n),
                "x": x.T.ravel(),
                "y": y.T.ravel(),
                "u": u.T.ravel(),
                "v": v.T.ravel(),
                "z": np.zeros(n * n_samples),
                "w": np.zeros(n * n_samples),
                "sigma_px": np.repeat(self.sigma_px, n_samples),
                "peak": np.repeat(self.peak, n_samples),
                "visible": (inside & bright[None, :]).T.ravel(),
            }
        )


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
    offsets = rng.uniform(0, 2 * np.pi, k)
    direction = rng.uniform(0, 2 * np.pi)
    e = params["disc_eccentricity_px"] * np.array([np.cos(direction), np.sin(direction)])
    ring = np.repeat(np.arange(1, k + 1), counts)
    rho = np.repeat(nominal, counts)
    phi = np.concatenate([offsets[i] + 2 * np.pi * np.arange(c) / c for i, c in enumerate(counts)])
    phi = np.mod(phi, 2 * np.pi)
    px, py = e[0] + rho * np.cos(phi), e[1] + rho * np.sin(phi)  # about the pivot
    falloff = 1.0 - (1.0 - params["disc_intensity_min"]) * phi / (2 * np.pi)
    centre = np.array([(params["width_px"] - 1) / 2, (params["height_px"] - 1) / 2])
    draws = {
        "n_particles": int(n_total),
        "ring_counts": counts.tolist(),
        "eccentricity_direction_rad": float(direction),
        "eccentricity_px": e.tolist(),
    }
    return DiscScene(
        centre=centre,
        omega=2 * np.pi * params["disc_rate_hz"],
        r_px=np.hypot(px, py),
        theta=np.arctan2(py, px),
        ring=ring,
        nominal_r_px=rho,
        sigma_px=np.full(n_total, params["disc_sigma_px"]),
        peak=params["peak_irradiance"] * falloff,
        draws=draws,
    )
