"""Every generator parameter, declared once with its type, default, unit and rule.

Presets are overrides of these defaults; ``--set key=value`` parses a value by the declared type
and checks the declared rule; ``stella-bench list`` prints the table. Ranges ("mean +- spread")
are drawn uniformly per sequence.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

__all__ = ["PARAMS", "SENSOR_PRESETS", "Param", "parse_set", "resolve_params"]


#: Integer parameters (sizes, counts) must lie strictly within this bound, so numpy's int32/int64
#: arithmetic downstream never overflows.
_INT_LIMIT = 2**31


@dataclass(frozen=True)
class Param:
    """A generator parameter: name, Python type, default, unit, group, description and rule.

    ``rule`` is one of '' (any), '>0', '>=0', '0..1' or a tuple of allowed values.
    """

    name: str
    type: type
    default: Any
    unit: str
    group: str
    description: str
    rule: Any = ""

    def check(self, value: Any) -> Any:
        """Return ``value`` converted to the declared type; raise ``ValueError`` naming the rule."""
        if self.type is bool:
            if not isinstance(value, bool):
                raise ValueError(f"{self.name} must be true or false; got {value!r}")
        elif self.type is int:
            if isinstance(value, bool) or (
                not isinstance(value, int) and not (isinstance(value, float) and value.is_integer())
            ):
                raise ValueError(f"{self.name} must be an integer; got {value!r}")
            value = int(value)
            if not -_INT_LIMIT < value < _INT_LIMIT:  # a size or count beyond int32 is a typo
                raise ValueError(f"{self.name} must lie within +-{_INT_LIMIT:,}; got {value!r}")
        elif self.type is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{self.name} must be a number; got {value!r}")
            value = float(value)
            if not math.isfinite(value):  # inf or nan would overflow a sample count downstream
                raise ValueError(f"{self.name} must be finite; got {value!r}")
        elif not isinstance(value, self.type):
            raise ValueError(f"{self.name} must be a {self.type.__name__}; got {value!r}")
        rule = self.rule
        if isinstance(rule, tuple) and value not in rule:
            raise ValueError(f"{self.name} must be one of {', '.join(map(str, rule))}; got {value!r}")
        if rule == ">0" and not value > 0:
            raise ValueError(f"{self.name} must be > 0 {self.unit}; got {value!r}")
        if rule == ">=0" and not value >= 0:
            raise ValueError(f"{self.name} must be >= 0 {self.unit}; got {value!r}")
        if rule == "0..1" and not 0 <= value <= 1:
            raise ValueError(f"{self.name} must lie in 0 .. 1; got {value!r}")
        return value


def _p(name, type_, default, unit, group, description, rule=""):
    return Param(name, type_, default, unit, group, description, rule)


_TABLE = (
    # Scene: domain, flow (paper eq. 2), particles.
    _p("width_px", int, 1280, "px", "scene", "sensor width", ">0"),
    _p("height_px", int, 720, "px", "scene", "sensor height", ">0"),
    _p("duration_s", float, 2.0, "s", "scene", "sequence length", ">0"),
    _p("n_particles", int, 300, "particles", "scene", "mean number of particles in the domain", ">0"),
    _p(
        "n_particles_spread",
        int,
        100,
        "particles",
        "scene",
        "half-width of the uniform draw of the count",
        ">=0",
    ),
    _p("lambda_xy_px", float, 333.3, "px", "scene", "in-plane wavelength of the ABC-like field", ">0"),
    _p("lambda_xy_spread_px", float, 56.0, "px", "scene", "half-width of its uniform draw", ">=0"),
    _p(
        "lambda_z_px",
        float,
        12.0,
        "px",
        "scene",
        "out-of-plane wavelength (calibrated; the paper prints 0.3: preset abc-literal)",
        ">0",
    ),
    _p("lambda_z_spread_px", float, 0.0, "px", "scene", "half-width of its uniform draw", ">=0"),
    _p("amplitude_px_s", float, 500.0, "px/s", "scene", "flow amplitude A", ">0"),
    _p("amplitude_spread_px_s", float, 100.0, "px/s", "scene", "half-width of its uniform draw", ">=0"),
    _p("a_z", float, 0.03, "", "scene", "out-of-plane factor a of eq. 2", ">=0"),
    _p(
        "z_range_px",
        float,
        12.0,
        "px",
        "scene",
        "thickness of the periodic domain in z (centred on the sheet)",
        ">0",
    ),
    _p(
        "sheet_sigma_px",
        float,
        2.0,
        "px",
        "scene",
        "Gaussian standard deviation of the light sheet in z",
        ">0",
    ),
    _p("integrator_step_s", float, 1e-4, "s", "scene", "RK4 step (at most 0.1 ms)", ">0"),
    _p("gt_rate_hz", float, 10000.0, "Hz", "scene", "ground-truth sample rate", ">0"),
    _p(
        "peak_velocity_px_s", float, 600.0, "px/s", "scene", "the data set's peak velocity |U^| (paper)", ">0"
    ),
    # Ground truth: which instants count (generators/visibility.py).
    _p(
        "visible_min_events",
        int,
        1,
        "events",
        "truth",
        "events an instant needs near the particle to be visible (0: every instant that can fire)",
        ">=0",
    ),
    _p(
        "visible_radius_sigma",
        float,
        2.0,
        "sigma",
        "truth",
        "search radius: this x the image's sigma ...",
        ">=0",
    ),
    _p("visible_radius_px", float, 1.0, "px", "truth", "... plus this", ">=0"),
    _p("visible_window_us", float, 1000.0, "us", "truth", "search window: events within +- this of t", ">=0"),
    _p(
        "visible_polarity",
        str,
        "both",
        "",
        "truth",
        "which events count as evidence: both polarities, or ON only (what the paper's pipelines see)",
        ("both", "on"),
    ),
    # The rotating disc (scene=disc; generators/disc.py).
    _p(
        "scene",
        str,
        "abc",
        "",
        "scene",
        "what moves: the ABC vortex flow or the rotating disc",
        ("abc", "disc"),
    ),
    _p(
        "disc_pattern",
        str,
        "PI1",
        "",
        "disc",
        "printed pattern: PI1 48 .. PI4 384 images",
        ("PI1", "PI2", "PI3", "PI4"),
    ),
    _p("disc_rate_hz", float, 10.0, "Hz", "disc", "rotation rate", ">0"),
    _p("disc_r_max_px", float, 261.5, "px", "disc", "radius of the outer ring", ">0"),
    _p("disc_rings", int, 6, "rings", "disc", "concentric rings, at r_max k / K", ">0"),
    _p("disc_eccentricity_px", float, 2.0, "px", "disc", "pattern centre's distance from the pivot", ">=0"),
    _p(
        "disc_intensity_min",
        float,
        0.25,
        "",
        "disc",
        "peak at the end of the circumference, relative",
        "0..1",
    ),
    _p("disc_sigma_px", float, 1.5, "px", "disc", "Gaussian std of a printed image", ">0"),
    _p("disc_marker", bool, True, "", "disc", "draw the thin radial marker line"),
    _p("disc_marker_sigma_px", float, 0.7, "px", "disc", "Gaussian std of the line's cross profile", ">0"),
    _p("disc_marker_peak_rel", float, 0.25, "", "disc", "line peak over peak_irradiance", ">0"),
    _p("disc_marker_r_in_rel", float, 0.5, "", "disc", "line's inner end over disc_r_max_px", "0..1"),
    _p(
        "disc_keep_marker",
        bool,
        False,
        "",
        "disc",
        "keep the line's events (by default they are removed before detection, as the paper masks them)",
    ),
    _p("disc_marker_mask_px", float, 3.0, "px", "disc", "mask half-width about the line, ahead of it", ">=0"),
    _p(
        "disc_marker_mask_us",
        float,
        1000.0,
        "us",
        "disc",
        "mask trail behind the line: how long after it passed its events are removed (pixel lag)",
        ">=0",
    ),
    # Optics (paper eq. 3) and illumination.
    _p("diameter_um", float, 35.0, "um", "optics", "mean particle diameter", ">0"),
    _p(
        "diameter_spread_um", float, 10.5, "um", "optics", "half-width of the uniform draw of the mean", ">=0"
    ),
    _p(
        "diameter_rel_sigma",
        float,
        0.2,
        "",
        "optics",
        "per-particle Gaussian spread, relative to the mean",
        ">=0",
    ),
    _p("magnification", float, 0.05, "", "optics", "optical magnification M", ">0"),
    _p("pixel_pitch_um", float, 4.86, "um", "optics", "pixel size A_S", ">0"),
    _p("f_number", float, 3.0, "", "optics", "aperture f#", ">0"),
    _p("wavelength_um", float, 0.532, "um", "optics", "laser wavelength lambda_L", ">0"),
    _p("p_r_min", float, 0.7, "", "optics", "lower bound of the uniform image-size scale p_r", ">0"),
    _p("p_r_max", float, 1.3, "", "optics", "upper bound of p_r", ">0"),
    _p("peak_irradiance", float, 120.0, "DN", "optics", "spot peak irradiance at the sheet centre", ">0"),
    _p("background", float, 20.0, "DN", "optics", "uniform background irradiance", ">=0"),
    # Sensor (DVS pixel model) and its irradiance source.
    _p(
        "route",
        str,
        "rendered",
        "",
        "sensor",
        "irradiance source: 8-bit frames or exact sub-steps",
        ("rendered", "analytic"),
    ),
    _p("frame_rate_hz", float, 1000.0, "Hz", "sensor", "frame rate of the rendered route", ">0"),
    _p("max_substep_px", float, 0.5, "px", "sensor", "largest spot motion between analytic samples", ">0"),
    _p("dark_level", float, 1.0, "DN", "sensor", "dark level added before the log", ">0"),
    _p("threshold_on", float, 0.2, "log", "sensor", "ON contrast threshold (natural log)", ">0"),
    _p("threshold_off", float, 0.2, "log", "sensor", "OFF contrast threshold", ">0"),
    _p("threshold_sigma", float, 0.03, "log", "sensor", "per-pixel Gaussian threshold mismatch", ">=0"),
    _p("mismatch", bool, True, "", "sensor", "draw per-pixel thresholds (off: every pixel nominal)"),
    _p("lowpass", bool, True, "", "sensor", "first-order photoreceptor low-pass"),
    _p("tau_ref_us", float, 40.0, "us", "sensor", "low-pass time constant at the reference irradiance", ">0"),
    _p("tau_ref_irradiance", float, 100.0, "DN", "sensor", "reference irradiance of tau_ref_us", ">0"),
    _p("tau_min_us", float, 5.0, "us", "sensor", "lower clip of the time constant", ">0"),
    _p("tau_max_us", float, 10000.0, "us", "sensor", "upper clip of the time constant", ">0"),
    _p("refractory", bool, True, "", "sensor", "refractory period after each event"),
    _p("refractory_us", float, 100.0, "us", "sensor", "refractory period", ">=0"),
    _p("noise", bool, True, "", "sensor", "Poisson background events"),
    _p("noise_rate_hz", float, 0.1, "Hz", "sensor", "background rate per pixel and polarity", ">=0"),
    _p("hot_pixel_fraction", float, 0.0, "", "sensor", "share of hot pixels", "0..1"),
    _p("hot_pixel_rate_hz", float, 100.0, "Hz", "sensor", "event rate of a hot pixel per polarity", ">=0"),
    # Readout (generators/readout.py): off unless a preset or --set turns it on.
    _p("readout", bool, False, "", "readout", "arbiter readout of limited throughput after the pixels"),
    _p("readout_rate_eps", float, 20e6, "events/s", "readout", "arbiter throughput", ">0"),
    _p("readout_queue_events", int, 4096, "events", "readout", "events that can wait; more are lost", ">0"),
)

#: name -> Param, in declaration order.
PARAMS: dict[str, Param] = {p.name: p for p in _TABLE}

#: Sensor presets, selected with ``sensor=NAME``: ``ideal`` switches every non-ideality off.
SENSOR_PRESETS: dict[str, dict[str, Any]] = {
    "default": {},
    "ideal": {
        "mismatch": False,
        "lowpass": False,
        "refractory": False,
        "noise": False,
        "hot_pixel_fraction": 0.0,
    },
}


def parse_set(item: str) -> tuple[str, Any]:
    """Parse one ``key=value`` of ``--set`` by the declared type of ``key`` (or ``sensor=NAME``)."""
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep:
        raise ValueError(f"--set expects key=value; got {item!r}")
    if key == "sensor":
        return key, text.strip()
    if key not in PARAMS:
        raise ValueError(f"unknown parameter {key!r}; valid: sensor, {', '.join(PARAMS)}")
    kind, text = PARAMS[key].type, text.strip()
    if kind is bool:
        lowered = text.lower()
        if lowered not in ("true", "false", "1", "0", "yes", "no", "on", "off"):
            raise ValueError(f"{key} must be true or false; got {text!r}")
        return key, lowered in ("true", "1", "yes", "on")
    if kind is str:
        return key, text
    try:
        return key, float(text) if kind is float else int(text)
    except ValueError:
        raise ValueError(
            f"{key} must be {'a number' if kind is float else 'an integer'}; got {text!r}"
        ) from None


def resolve_params(*overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Defaults, then each mapping of overrides in turn (``sensor=NAME`` expands in place); every
    value checked. Returns the full parameter dict, in declaration order."""
    values = {name: p.default for name, p in PARAMS.items()}
    for mapping in overrides:
        for key, value in mapping.items():
            if key == "sensor":
                if value not in SENSOR_PRESETS:
                    raise ValueError(f"sensor must be one of {', '.join(SENSOR_PRESETS)}; got {value!r}")
                values.update(SENSOR_PRESETS[value])
            elif key not in PARAMS:
                raise ValueError(f"unknown parameter {key!r}; valid: sensor, {', '.join(PARAMS)}")
            else:
                values[key] = value
    checked = {name: PARAMS[name].check(value) for name, value in values.items()}
    _check_consistency(checked)
    return checked


def _check_consistency(p: dict[str, Any]) -> None:
    if p["integrator_step_s"] > 1e-4:
        raise ValueError(f"integrator_step_s must be at most 1e-4 s (0.1 ms); got {p['integrator_step_s']}")
    if p["max_substep_px"] >= 1:
        raise ValueError(
            f"max_substep_px must be < 1 px (a spot must not skip pixels); got {p['max_substep_px']}"
        )
    if p["n_particles"] - p["n_particles_spread"] < 1:
        raise ValueError(
            f"n_particles - n_particles_spread must be >= 1 so that every sequence has particles; "
            f"got {p['n_particles']} - {p['n_particles_spread']}"
        )
    if p["p_r_max"] < p["p_r_min"]:
        raise ValueError(f"p_r_max must be >= p_r_min; got {p['p_r_max']} < {p['p_r_min']}")
    if p["tau_max_us"] < p["tau_min_us"]:
        raise ValueError(f"tau_max_us must be >= tau_min_us; got {p['tau_max_us']} < {p['tau_min_us']}")
    for name in ("lambda_xy", "lambda_z"):
        if p[f"{name}_spread_px"] >= p[f"{name}_px"]:
            raise ValueError(f"{name}_spread_px must be smaller than {name}_px")
