"""The DVS pixel model (ESIM/v2e style, in natural-log units), fed interval by interval.

Per pixel, for each interval [t0, t1] over which the input log irradiance L = ln(E + dark) changes
linearly from L0 to L1:

1. Photoreceptor low-pass (optional): dy/dt = (L - y) / tau, integrated exactly for the linear
   input over the interval; tau = tau_ref * E_ref / E at the interval's mean irradiance, clipped
   to [tau_min, tau_max]. Without it, y = L.
2. The reference level is ``base + n_on theta_on - n_off theta_off`` with integer counts (no
   round-off drift however many events fire); theta_on, theta_off are fixed per pixel (Gaussian
   mismatch, clipped at 10 % of nominal).
3. Each crossing of ``reference + theta_on`` (ON) or ``reference - theta_off`` (OFF) is
   time-stamped by linear interpolation of y between the interval's ends; several crossings in one
   interval give several events.
4. Refractory period: a crossing within ``refractory_us`` of the pixel's last event fires when the
   period ends, if the signal is still beyond the level; otherwise it is lost.

Only the pixels whose input changed, whose filter has not settled, or that wait out a refractory
period are processed. Background noise and the final 1 us quantisation are applied by
`finish_events`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numba import njit

from stella_bench.data.events import EventStream

from .params import Param
from .stages import SensorStage

__all__ = ["DVS_PARAMS", "DvsSensor", "PixelArray", "SensorConfig", "finish_events"]

#: The DVS pixel model's parameters.
DVS_PARAMS = (
    Param("dark_level", float, 1.0, "DN", "dark level added before the log", ">0"),
    Param("threshold_on", float, 0.2, "log", "ON contrast threshold (natural log)", ">0"),
    Param("threshold_off", float, 0.2, "log", "OFF contrast threshold", ">0"),
    Param("threshold_sigma", float, 0.03, "log", "per-pixel Gaussian threshold mismatch", ">=0"),
    Param("mismatch", bool, True, "", "draw per-pixel thresholds (off: every pixel nominal)"),
    Param("lowpass", bool, True, "", "first-order photoreceptor low-pass"),
    Param("tau_ref_us", float, 40.0, "us", "low-pass time constant at the reference irradiance", ">0"),
    Param("tau_ref_irradiance", float, 100.0, "DN", "reference irradiance of tau_ref_us", ">0"),
    Param("tau_min_us", float, 5.0, "us", "lower clip of the time constant", ">0"),
    Param("tau_max_us", float, 10000.0, "us", "upper clip of the time constant", ">0"),
    Param("refractory", bool, True, "", "refractory period after each event"),
    Param("refractory_us", float, 100.0, "us", "refractory period", ">=0"),
    Param("noise", bool, True, "", "Poisson background events"),
    Param("noise_rate_hz", float, 0.1, "Hz", "background rate per pixel and polarity", ">=0"),
    Param("hot_pixel_fraction", float, 0.0, "", "share of hot pixels", "0..1"),
    Param("hot_pixel_rate_hz", float, 100.0, "Hz", "event rate of a hot pixel per polarity", ">=0"),
)

_SETTLED = 1e-6  # |y - L| below this (log units) counts as settled
# A level reached exactly (a signal returning to where it started) must count as crossed, whatever
# the last bit of the float sums: levels are compared with this slack, in log units.
_LEVEL_SLACK = 1e-9


@dataclass(frozen=True)
class SensorConfig:
    """The sensor parameters the pixel model needs (see `stella_bench.generators.params`)."""

    width: int
    height: int
    dark_level: float
    threshold_on: float
    threshold_off: float
    threshold_sigma: float
    mismatch: bool
    lowpass: bool
    tau_ref_us: float
    tau_ref_irradiance: float
    tau_min_us: float
    tau_max_us: float
    refractory: bool
    refractory_us: float
    noise: bool
    noise_rate_hz: float
    hot_pixel_fraction: float
    hot_pixel_rate_hz: float

    @classmethod
    def from_params(cls, params: dict, width: int, height: int) -> SensorConfig:
        names = [f for f in cls.__dataclass_fields__ if f not in ("width", "height")]
        return cls(width=width, height=height, **{n: params[n] for n in names})

    def start(self, irradiance0: np.ndarray, rng: np.random.Generator) -> PixelArray:
        """The pixels, settled at ``irradiance0`` (DN, row-major): what a route feeds."""
        return PixelArray(self, irradiance0, rng)


class PixelArray:
    """State of every pixel of the sensor, advanced by `feed` one interval at a time.

    Parameters
    ----------
    config : SensorConfig
    irradiance0 : (height * width,) ndarray
        Irradiance (DN) at the start, pixels in row-major order (index = y * width + x); every
        pixel starts settled with its reference at its own level.
    rng : numpy.random.Generator
        Draws the per-pixel thresholds.
    """

    def __init__(self, config: SensorConfig, irradiance0: np.ndarray, rng: np.random.Generator) -> None:
        self.config = config
        n = config.width * config.height
        self.log = np.log(np.asarray(irradiance0, np.float64) + config.dark_level)  # current input L
        self.y = self.log.copy()  # filtered signal
        self.base = self.y.copy()
        self.ref = self.base.copy()  # always base + n_on theta_on - n_off theta_off, recomputed per event
        self.n_on = np.zeros(n, np.int64)
        self.n_off = np.zeros(n, np.int64)
        self.t_ready = np.full(n, -np.inf)  # us: end of the refractory period
        # Pixels to process in the next interval even if their input stays: filter still moving, or a
        # crossing waiting for the end of a refractory period.
        self.pending = np.zeros(n, bool)
        if config.mismatch and config.threshold_sigma > 0:
            floor_on, floor_off = 0.1 * config.threshold_on, 0.1 * config.threshold_off
            self.theta_on = np.maximum(rng.normal(config.threshold_on, config.threshold_sigma, n), floor_on)
            self.theta_off = np.maximum(
                rng.normal(config.threshold_off, config.threshold_sigma, n), floor_off
            )
        else:
            self.theta_on = np.full(n, config.threshold_on)
            self.theta_off = np.full(n, config.threshold_off)
        self._events: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def feed(self, t0_us: float, t1_us: float, idx: np.ndarray, irradiance1: np.ndarray) -> None:
        """Advance pixels ``idx`` over [t0_us, t1_us], their irradiance going linearly in log from its
        current value to ``irradiance1`` (DN). Pixels not named keep their input constant and must
        be settled (see ``pending``)."""
        cfg = self.config
        idx = np.asarray(idx, np.int64)
        h = t1_us - t0_us
        l0 = self.log[idx]
        l1 = np.log(np.asarray(irradiance1, np.float64) + cfg.dark_level)
        y0 = self.y[idx]
        if cfg.lowpass:
            mean_irradiance = np.exp(0.5 * (l0 + l1)) - cfg.dark_level
            tau = cfg.tau_ref_us * cfg.tau_ref_irradiance / np.maximum(mean_irradiance, 1e-12)
            tau = np.clip(tau, cfg.tau_min_us, cfg.tau_max_us)
            slope = (l1 - l0) / h
            # Exact solution of the first-order filter for a linear input over the interval.
            y1 = l1 - slope * tau + (y0 - l0 + slope * tau) * np.exp(-h / tau)
        else:
            y1 = l1
        refractory = cfg.refractory_us if cfg.refractory else 0.0
        fired = _fire(
            float(t0_us),
            float(t1_us),
            idx,
            y0,
            y1,
            l1,
            self.ref,
            self.base,
            self.theta_on,
            self.theta_off,
            self.n_on,
            self.n_off,
            self.t_ready,
            self.pending,
            float(refractory),
        )
        if len(fired[0]):
            self._events.append(fired)
        self.y[idx] = y1
        self.log[idx] = l1

    def events(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All events so far: pixel index, time in us (float), polarity (1 ON, 0 OFF)."""
        if not self._events:
            return np.empty(0, np.int64), np.empty(0), np.empty(0, np.int8)
        return tuple(np.concatenate(parts) for parts in zip(*self._events, strict=True))

    def finish(self, duration_us: float, rng: np.random.Generator) -> EventStream:
        """The sequence's events over [0, duration_us): `finish_events` as a stream."""
        x, y, t, p = finish_events(self, duration_us, rng)
        return EventStream(x, y, t, p, self.config.width, self.config.height, validate=False)


@njit(cache=True)
def _fire(
    t0, t1, idx, y0, y1, l1, ref, base, theta_on, theta_off, n_on, n_off, t_ready, pending, refractory
):  # pragma: no cover - numba
    """Every crossing of pixels ``idx`` (unique) over [t0, t1] us, y going linearly from y0 to y1:
    events (pixel, time us, polarity), the counts, reference levels, refractory ends and the
    pending flags updated in place.

    Pixel by pixel with scalar IEEE arithmetic in the same order as a vectorised form would take,
    so the events do not depend on how the pixels are batched. Numba because a pixel may cross
    several levels in one interval (a loop per pixel) and this runs once per sub-step."""
    capacity = max(16, 2 * len(idx))
    out_pix = np.empty(capacity, np.int64)
    out_t = np.empty(capacity)
    out_p = np.empty(capacity, np.int8)
    n = 0
    for j in range(len(idx)):
        p, a, b = idx[j], y0[j], y1[j]
        while True:
            up_level = ref[p] + theta_on[p]
            down_level = ref[p] - theta_off[p]
            up = b >= up_level - _LEVEL_SLACK
            if not (up or b <= down_level + _LEVEL_SLACK):
                break
            level = up_level if up else down_level
            span = b - a
            frac = (level - a) / span if span != 0 else 0.0
            frac = min(max(frac, 0.0), 1.0)
            t_event = max(t0 + frac * (t1 - t0), t_ready[p])
            if not t_event <= t1:  # waits for the next interval (refractory)
                break
            if n == capacity:
                capacity *= 2
                out_pix = np.concatenate((out_pix, np.empty(capacity - n, np.int64)))
                out_t = np.concatenate((out_t, np.empty(capacity - n)))
                out_p = np.concatenate((out_p, np.empty(capacity - n, np.int8)))
            out_pix[n], out_t[n], out_p[n] = p, t_event, 1 if up else 0
            n += 1
            if up:
                n_on[p] += 1
            else:
                n_off[p] += 1
            # From the integer counts, never by adding thresholds up: no drift over many events.
            ref[p] = base[p] + n_on[p] * theta_on[p] - n_off[p] * theta_off[p]
            t_ready[p] = t_event + refractory
        waiting = (b >= ref[p] + theta_on[p] - _LEVEL_SLACK) or (b <= ref[p] - theta_off[p] + _LEVEL_SLACK)
        pending[p] = waiting or abs(b - l1[j]) > _SETTLED
    return out_pix[:n].copy(), out_t[:n].copy(), out_p[:n].copy()


def _noise(config: SensorConfig, duration_us: float, rng: np.random.Generator):
    """Poisson background events (every pixel, each polarity) and hot pixels."""
    n_pix = config.width * config.height
    pix, t, p = [], [], []
    if config.noise and config.noise_rate_hz > 0:
        for polarity in (0, 1):
            count = rng.poisson(config.noise_rate_hz * n_pix * duration_us * 1e-6)
            pix.append(rng.integers(0, n_pix, count))
            t.append(rng.uniform(0, duration_us, count))
            p.append(np.full(count, polarity, np.int8))
    if config.hot_pixel_fraction > 0 and config.hot_pixel_rate_hz > 0:
        hot = rng.choice(n_pix, size=round(config.hot_pixel_fraction * n_pix), replace=False)
        for polarity in (0, 1):
            counts = rng.poisson(config.hot_pixel_rate_hz * duration_us * 1e-6, len(hot))
            pix.append(np.repeat(hot, counts))
            t.append(rng.uniform(0, duration_us, counts.sum()))
            p.append(np.full(counts.sum(), polarity, np.int8))
    if not pix:
        return np.empty(0, np.int64), np.empty(0), np.empty(0, np.int8)
    return np.concatenate(pix).astype(np.int64), np.concatenate(t), np.concatenate(p)


def _respect_refractory(pix, t_us, is_noise, refractory_us):
    """Drop noise events closer than the refractory period to another event of the same pixel.

    Signal events already keep the period among themselves; a noise event that would break it is
    the one dropped (the pixel was busy), repeated until no pair breaks it."""
    keep = np.ones(len(pix), bool)
    involved = np.isin(pix, pix[is_noise])  # only pixels with a noise event can break the rule
    while True:
        idx = np.flatnonzero(keep & involved)
        order = idx[np.lexsort((t_us[idx], pix[idx]))]
        same = pix[order[1:]] == pix[order[:-1]]
        close = same & (t_us[order[1:]] - t_us[order[:-1]] < refractory_us)
        if not close.any():
            return keep
        later, earlier = order[1:][close], order[:-1][close]
        drop = np.where(is_noise[later], later, earlier)  # the noise one of each close pair
        drop = drop[is_noise[drop]]
        if not len(drop):
            return keep
        keep[drop] = False


class DvsSensor(SensorStage):
    """The DVS pixel model of this module."""

    name = "dvs"
    description = "event camera pixels (ESIM/v2e-style: log, low-pass, thresholds, refractory, noise)"
    params = DVS_PARAMS
    aliases: ClassVar[dict[str, dict]] = {
        "ideal": {
            "mismatch": False,
            "lowpass": False,
            "refractory": False,
            "noise": False,
            "hot_pixel_fraction": 0.0,
        }
    }

    def build(self, params: dict) -> SensorConfig:
        return SensorConfig.from_params(params, params["width_px"], params["height_px"])

    def can_fire(self, params: dict):
        """A spot can fire where its brightest pixel crosses the nominal ON threshold from the
        background: ln((B + d + E) / (B + d)) >= threshold_on."""
        level, threshold = params["background"] + params["dark_level"], params["threshold_on"]
        return lambda irradiance: np.log1p(irradiance / level) >= threshold

    def check(self, params: dict) -> None:
        if params["tau_max_us"] < params["tau_min_us"]:
            raise ValueError(
                f"tau_max_us must be >= tau_min_us; got {params['tau_max_us']} < {params['tau_min_us']}"
            )


def finish_events(pixels: PixelArray, duration_us: float, rng: np.random.Generator):
    """Signal plus noise events, quantised to 1 us (floor), inside [0, duration_us), sorted by
    (t, y, x, p). Returns x, y (uint16), t (int64 us), p (int8)."""
    cfg = pixels.config
    pix_s, t_s, p_s = pixels.events()
    pix_n, t_n, p_n = _noise(cfg, duration_us, rng)
    pix = np.concatenate([pix_s, pix_n])
    t = np.concatenate([t_s, t_n])
    p = np.concatenate([p_s, p_n])
    is_noise = np.arange(len(pix)) >= len(pix_s)
    t_us = np.floor(t).astype(np.int64)
    if cfg.refractory and cfg.refractory_us > 0 and len(pix_n):
        keep = _respect_refractory(pix, t_us, is_noise, cfg.refractory_us)
        pix, t_us, p = pix[keep], t_us[keep], p[keep]
    inside = (t_us >= 0) & (t_us < duration_us)
    pix, t_us, p = pix[inside], t_us[inside], p[inside]
    # One sort key: time, then pixel (row-major: y, then x), then polarity.
    order = np.argsort(t_us * (2 * cfg.width * cfg.height) + pix * 2 + p, kind="stable")
    pix, t_us, p = pix[order], t_us[order], p[order]
    return (pix % cfg.width).astype(np.uint16), (pix // cfg.width).astype(np.uint16), t_us, p
