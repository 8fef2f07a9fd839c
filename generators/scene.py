"""The particle scene of one sequence: draws, advection with periodic boundaries, ground truth.

Per sequence (uniform draws within mean +- spread): lambda_xy, lambda_z, A, the particle count N
and the mean diameter; per particle: its diameter (mean x (1 + N(0, diameter_rel_sigma)), clipped
at 1 % of the mean), the image-size scale p_r ~ U(p_r_min, p_r_max) and a uniform start position in
the domain x in [-0.5, W - 0.5), y in [-0.5, H - 0.5), z in [-z_range/2, z_range/2).

Advection: RK4 with a step of at most ``integrator_step_s`` that divides the ground-truth
interval. A particle leaving the domain re-enters on the opposite side as a new track; one that
would leave again within the next step (a corner) is re-seeded at a uniform random position, also
as a new track. The particle count stays N throughout.

Visibility: the scene marks a sample ``visible`` when the brightest pixel of its spot (centred on a
pixel) can fire by the sensor's rule (`SensorStage.can_fire`; for the DVS an ON event at the
nominal threshold: ln((B + d + E_max) / (B + d)) >= threshold_on, with B the background, d the dark
level and E_max the pixel-integrated peak after the light sheet). The generator keeps that flag as
``can_fire`` and counts an instant visible only where the sensor then left events near the particle
(`visibility.visible_by_events`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pandas as pd

from stella_bench._sort import counting_argsort
from stella_bench.data.track_parts import whole_track_parts

from .flow import AbcFlow
from .optics import centred_peak_pixel, light_sheet, particle_sigma_px, spot_profile
from .params import Param
from .stages import SceneStage

__all__ = ["ABC_PARAMS", "AbcScene", "Scene", "simulate_scene"]

#: The abc scene's parameters: domain, flow (paper eq. 2), particles and their optics (eq. 3).
ABC_PARAMS = (
    Param("n_particles", int, 300, "particles", "mean number of particles in the domain", ">0"),
    Param("n_particles_spread", int, 100, "particles", "half-width of the uniform draw of the count", ">=0"),
    Param("lambda_xy_px", float, 333.3, "px", "in-plane wavelength of the ABC-like field", ">0"),
    Param("lambda_xy_spread_px", float, 56.0, "px", "half-width of its uniform draw", ">=0"),
    Param(
        "lambda_z_px",
        float,
        12.0,
        "px",
        "out-of-plane wavelength (calibrated; the paper prints 0.3: preset abc-literal)",
        ">0",
    ),
    Param("lambda_z_spread_px", float, 0.0, "px", "half-width of its uniform draw", ">=0"),
    Param("amplitude_px_s", float, 500.0, "px/s", "flow amplitude A", ">0"),
    Param("amplitude_spread_px_s", float, 100.0, "px/s", "half-width of its uniform draw", ">=0"),
    Param("a_z", float, 0.03, "", "out-of-plane factor a of eq. 2", ">=0"),
    Param(
        "z_range_px", float, 12.0, "px", "thickness of the periodic domain in z (centred on the sheet)", ">0"
    ),
    Param(
        "sheet_sigma_px",
        float,
        4.0,
        "px",
        "Gaussian standard deviation of the light sheet in z (calibrated on Fig. 7; the earlier 2: "
        "abc-scatter)",
        ">0",
    ),
    Param("integrator_step_s", float, 1e-4, "s", "RK4 step (at most 0.1 ms)", ">0"),
    Param("peak_velocity_px_s", float, 600.0, "px/s", "the data set's peak velocity |U^| (paper)", ">0"),
    Param("diameter_um", float, 35.0, "um", "mean particle diameter", ">0"),
    Param("diameter_spread_um", float, 10.5, "um", "half-width of the uniform draw of the mean", ">=0"),
    Param("diameter_rel_sigma", float, 0.2, "", "per-particle Gaussian spread, relative to the mean", ">=0"),
    Param("magnification", float, 0.05, "", "optical magnification M", ">0"),
    Param("pixel_pitch_um", float, 4.86, "um", "pixel size A_S", ">0"),
    Param("f_number", float, 3.0, "", "aperture f#", ">0"),
    Param("wavelength_um", float, 0.532, "um", "laser wavelength lambda_L", ">0"),
    Param("p_r_min", float, 0.7, "", "lower bound of the uniform image-size scale p_r", ">0"),
    Param("p_r_max", float, 1.3, "", "upper bound of p_r", ">0"),
)


@dataclass
class Scene:
    """Trajectories sampled at the ground-truth rate.

    Attributes
    ----------
    t_s : (S,) ndarray
        Sample times in s, k / gt_rate_hz.
    pos : (S, N, 3) ndarray
        x, y, z in px of each particle at each sample (inside the domain).
    track : (S, N) ndarray of int64
        Ground-truth track id of each particle at each sample.
    sigma_px, diameter_um : (N,) ndarray
        Image size and diameter of each particle.
    flow : AbcFlow
    draws : dict
        The per-sequence draws (lambda_xy_px, lambda_z_px, amplitude_px_s, n_particles, ...).
    """

    t_s: np.ndarray
    pos: np.ndarray
    track: np.ndarray
    sigma_px: np.ndarray
    diameter_um: np.ndarray
    flow: AbcFlow
    draws: dict

    def peak(self, z: np.ndarray, params: dict) -> np.ndarray:
        """Spot peak irradiance (DN) at heights z (px)."""
        return params["peak_irradiance"] * light_sheet(z, params["sheet_sigma_px"])

    def spots_at(self, t_s: float, params: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Spot centres x, y (px), std (px) and peak (DN) at time ``t_s``, linearly interpolated
        between samples; a particle that changes track between two samples takes the nearer one."""
        s = np.clip(np.searchsorted(self.t_s, t_s, side="right") - 1, 0, len(self.t_s) - 2)
        w = np.clip((t_s - self.t_s[s]) / (self.t_s[s + 1] - self.t_s[s]), 0.0, 1.0)
        a, b = self.pos[s], self.pos[s + 1]
        same = self.track[s] == self.track[s + 1]
        p = np.where(same[:, None], a + w * (b - a), a if w < 0.5 else b)
        return p[:, 0], p[:, 1], self.sigma_px, self.peak(p[:, 2], params)

    def fastest_px_s(self) -> float:
        """The largest spot speed between samples in px/s (a re-entry is a jump, not motion)."""
        step = np.diff(self.pos[:, :, :2], axis=0) / np.diff(self.t_s)[:, None, None]
        speed = np.hypot(step[..., 0], step[..., 1])
        same = self.track[1:] == self.track[:-1]
        return float(speed[same].max()) if same.any() else 0.0

    def ground_truth(self, params: dict, can_fire) -> pd.DataFrame:
        """The long-form ground-truth table (docs/guide/data-format.md), sorted by (track_id, t).

        ``can_fire`` (the sensor's rule, `SensorStage.can_fire`) maps each sample's brightest-pixel
        irradiance above the background (DN) to the ``visible`` flag."""
        return next(self.ground_truth_parts(params, can_fire))

    def ground_truth_parts(
        self, params: dict, can_fire, rows_per_part: int | None = None
    ) -> Iterator[pd.DataFrame]:
        """`ground_truth` in parts of whole tracks, in (track_id, t) order: parts of about
        ``rows_per_part`` rows (a track longer than that is a part of its own; None: one part),
        each with a RangeIndex from 0. Their concatenation is `ground_truth`, bit for bit (every
        column is computed row by row). A full abc sequence's table is ~550 MB; a part of a
        million rows ~80 MB."""
        n_s, n_p = self.track.shape
        # Track by track in time order. The samples lie in time order in the (sample, particle)
        # array, so a stable sort by track id alone gives (track_id, t); counting sort, as ids
        # are small integers.
        ids = self.track.ravel()
        order, starts = counting_argsort(ids, int(ids.max()) + 1 if len(ids) else 0, return_starts=True)
        rows = self.pos.reshape(n_s * n_p, 3)  # a view: no copy of the positions
        # The centred spot's profile depends on sigma alone: per particle, not per sample (erf).
        profile0 = spot_profile(np.zeros(n_p), self.sigma_px)
        for a, b in whole_track_parts(starts, rows_per_part):
            part = order[a:b]
            particle = part % n_p
            x, y, z = (rows[part, i] for i in range(3))
            u, v, w = self.flow.velocity(x, y, z)
            sigma = self.sigma_px[particle]
            peak = self.peak(z, params)
            visible = can_fire(centred_peak_pixel(peak, sigma, profile0[particle]))
            yield pd.DataFrame(
                {
                    "track_id": ids[part],
                    "t": self.t_s[part // n_p],
                    "x": x,
                    "y": y,
                    "u": u,
                    "v": v,
                    "z": z,
                    "w": w,
                    "sigma_px": sigma,
                    "peak": peak,
                    "visible": visible,
                },
                copy=False,  # new arrays: no copy into pandas blocks (~0.8 s, ~0.5 GB for a whole table)
            )


def _uniform(rng: np.random.Generator, mean: float, spread: float) -> float:
    return float(rng.uniform(mean - spread, mean + spread)) if spread > 0 else float(mean)


def _random_positions(rng: np.random.Generator, n: int, lo: np.ndarray, size: np.ndarray) -> np.ndarray:
    return lo[:, None] + rng.random((3, n)) * size[:, None]


def simulate_scene(params: dict, rng: np.random.Generator) -> Scene:
    """Draw one sequence's flow and particles from ``params`` and advect them for ``duration_s``."""
    flow = AbcFlow(
        lambda_xy_px=_uniform(rng, params["lambda_xy_px"], params["lambda_xy_spread_px"]),
        lambda_z_px=_uniform(rng, params["lambda_z_px"], params["lambda_z_spread_px"]),
        amplitude_px_s=_uniform(rng, params["amplitude_px_s"], params["amplitude_spread_px_s"]),
        a_z=params["a_z"],
    )
    spread = params["n_particles_spread"]
    n = int(rng.integers(params["n_particles"] - spread, params["n_particles"] + spread + 1))
    mean_d = _uniform(rng, params["diameter_um"], params["diameter_spread_um"])
    diameter = np.maximum(mean_d * (1 + params["diameter_rel_sigma"] * rng.standard_normal(n)), 0.01 * mean_d)
    p_r = rng.uniform(params["p_r_min"], params["p_r_max"], n)
    sigma = particle_sigma_px(
        diameter,
        p_r,
        magnification=params["magnification"],
        pixel_pitch_um=params["pixel_pitch_um"],
        f_number=params["f_number"],
        wavelength_um=params["wavelength_um"],
    )

    lo = np.array([-0.5, -0.5, -0.5 * params["z_range_px"]])
    size = np.array([params["width_px"], params["height_px"], params["z_range_px"]], float)
    hi = lo + size
    gt_dt = 1.0 / params["gt_rate_hz"]
    substeps = max(1, int(np.ceil(gt_dt / params["integrator_step_s"] - 1e-9)))
    h = gt_dt / substeps
    n_samples = int(np.floor(params["duration_s"] * params["gt_rate_hz"] + 1e-9)) + 1

    pos = _random_positions(rng, n, lo, size)
    ids = np.arange(n, dtype=np.int64)
    next_id = n
    out_pos = np.empty((n_samples, n, 3))
    out_track = np.empty((n_samples, n), np.int64)
    out_pos[0], out_track[0] = pos.T, ids
    for k in range(1, n_samples):
        for _ in range(substeps):
            if not flow.step_in_place(pos, h, lo, hi):
                continue
            left = (pos < lo[:, None]) | (pos >= hi[:, None])
            moved = left.any(axis=0)
            wrapped = np.mod(pos - lo[:, None], size[:, None])  # periodic re-entry
            wrapped[wrapped >= size[:, None]] = 0.0  # mod of a tiny negative can round up to size
            pos = lo[:, None] + wrapped
            ahead = pos[:, moved] + h * np.stack(flow.velocity(*pos[:, moved]))
            again = ((ahead < lo[:, None]) | (ahead >= hi[:, None])).any(axis=0)
            if again.any():  # would leave at once: re-seed anywhere in the domain
                reseed = np.flatnonzero(moved)[again]
                pos[:, reseed] = _random_positions(rng, len(reseed), lo, size)
            ids[moved] = next_id + np.arange(int(moved.sum()))
            next_id += int(moved.sum())
        out_pos[k], out_track[k] = pos.T, ids
    draws = {
        "lambda_xy_px": flow.lambda_xy_px,
        "lambda_z_px": flow.lambda_z_px,
        "amplitude_px_s": flow.amplitude_px_s,
        "n_particles": n,
        "mean_diameter_um": mean_d,
    }
    t_s = np.arange(n_samples) * gt_dt
    return Scene(t_s, out_pos, out_track, sigma, diameter, flow, draws)


class AbcScene(SceneStage):
    """The STELLA paper's ABC-like vortex flow (eq. 2) seeded with tracer particles (eq. 3)."""

    name = "abc"
    description = "tracer particles in the ABC-like vortex flow of the STELLA paper (eq. 2)"
    generator = "stella-bench.abc"
    params = ABC_PARAMS
    size_params = ("n_particles", "n_particles_spread", "duration_s", "gt_rate_hz")

    def simulate(self, params: dict, rng: np.random.Generator) -> Scene:
        return simulate_scene(params, rng)

    def peak_velocity_px_s(self, scene: Scene, params: dict) -> float:
        return params["peak_velocity_px_s"]

    def ground_truth_rows(self, params: dict) -> int:
        return super().ground_truth_rows(params) * (params["n_particles"] + params["n_particles_spread"])

    def check(self, params: dict) -> None:
        super().check(params)
        if params["integrator_step_s"] > 1e-4:
            raise ValueError(
                f"integrator_step_s must be at most 1e-4 s (0.1 ms); got {params['integrator_step_s']}"
            )
        if params["n_particles"] - params["n_particles_spread"] < 1:
            raise ValueError(
                f"n_particles - n_particles_spread must be >= 1 so that every sequence has particles; "
                f"got {params['n_particles']} - {params['n_particles_spread']}"
            )
        if params["p_r_max"] < params["p_r_min"]:
            raise ValueError(f"p_r_max must be >= p_r_min; got {params['p_r_max']} < {params['p_r_min']}")
        for name in ("lambda_xy", "lambda_z"):
            if params[f"{name}_spread_px"] >= params[f"{name}_px"]:
                raise ValueError(f"{name}_spread_px must be smaller than {name}_px")
