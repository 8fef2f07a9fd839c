"""Data set presets as data: name -> sequence count, split shares and parameter overrides.

``abc`` is the STELLA paper's synthetic benchmark (142 sequences of 2 s at 1280 x 720 px, splits
70/10/20, |U^| = 600 px/s, rendered 1 kHz frames), calibrated: lambda_z = 12 px, one period of
eq. 2's z term over the 12 px periodic z domain (docs/datasets/calibrating-abc.md), and its illumination
(the common defaults: a 5 DN background, a light sheet of sigma 4 px; docs/datasets/calibration.md).
``abc-literal`` keeps the paper's printed lambda_z = 0.3 +- 56e-6 px, a stress case whose in-plane
velocity swings by +-A at 20-100 Hz; ``abc-scatter`` the illumination before its calibration.
``abc-analytic`` is ``abc`` through the exact sub-stepped route; ``abc-ci`` the same physics at a
size that takes seconds; ``abc-camera`` the calibrated physics (0.5 s sequences) with
the paper's high-speed camera recording the same scene (`generators/camera.py`), for event-based
against frame-based PTV; ``disc`` and ``disc-ci`` the rotating disc (``generators/disc.py``), and
``disc-val`` the disc at other rates, split val, to choose disc settings on; ``disc-val-fast`` the
disc's two fastest rates, split val, to check the sensor and the settings rule where they bind.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from stella_bench.data.schema import SPLITS

__all__ = ["PRESETS", "Preset"]


@dataclass(frozen=True)
class Preset:
    """A named data set recipe."""

    name: str
    description: str
    n_sequences: int
    overrides: dict[str, Any] = field(default_factory=dict)
    split_shares: tuple[float, float, float] = (0.7, 0.1, 0.2)  # train, val, test
    #: Per-sequence overrides on top of ``overrides`` (one per sequence), for presets that sweep.
    sequence_overrides: tuple[dict[str, Any], ...] = ()
    #: Recommended baseline settings for its data sets (`stella_bench.grid.settings`): detector
    #: and tracker parameters, or rules that derive them from each sequence's physics.
    settings: dict[str, Any] = field(default_factory=dict)

    def sequence_params(self, index: int) -> dict[str, Any]:
        """The overrides of sequence ``index`` on top of the preset's own."""
        if not self.sequence_overrides:
            return {}
        return dict(self.sequence_overrides[index % len(self.sequence_overrides)])

    def splits(self, n: int | None = None) -> list[str]:
        """The split of each of the first ``n`` sequences: train first, then val, then test.

        Test gets round(share x n) sequences and at least one whenever its share is not zero (so
        `run`'s default split is never empty); val round(share x n), at least one when n >= 3 and
        its share is not zero; train the rest.
        """
        n = self.n_sequences if n is None else n
        _, val_share, test_share = self.split_shares
        n_test = min(n, max(1 if test_share > 0 else 0, round(test_share * n)))
        n_val = min(n - n_test, max(1 if n >= 3 and val_share > 0 else 0, round(val_share * n)))
        n_train = max(0, n - n_val - n_test)
        labels = [SPLITS[0]] * n_train + [SPLITS[1]] * n_val + [SPLITS[2]] * n_test
        return (labels + [SPLITS[2]] * n)[:n]


#: abc's calibration (benchmarks/calibrate_lambda_z.py): eq. 2's z term with one period over the
#: periodic z domain, drawn without spread so that the field stays continuous where z wraps.
_ABC = {"lambda_z_px": 12.0, "lambda_z_spread_px": 0.0}
#: The paper's printed value, taken literally.
_LITERAL = {"lambda_z_px": 0.3, "lambda_z_spread_px": 56e-6}
#: The illumination before its calibration (benchmarks/calibrate_illumination.py): a 20 DN
#: scattering background and a light sheet of sigma 2 px over the 12 px z domain: on the study's
#: sequences 226 particles in view at a time against 283 under the calibrated light, the others too
#: dim to fire; the stress case of dim particles that fade in and out.
_SCATTER = {**_ABC, "background": 20.0, "sheet_sigma_px": 2.0}
_CI = {
    **_ABC,
    "width_px": 256,
    "height_px": 192,
    "n_particles": 30,
    "n_particles_spread": 5,
    "duration_s": 0.25,
}

#: Under the disc's bright LED light the photoreceptor is as fast as an EVK4 is reported under
#: bright light (10-20 kHz): tau 10 us at 100 DN, a 16 kHz cutoff (docs/datasets/calibration.md).
DISC_TAU_REF_US = 10.0
# The rotating disc: EVK4 geometry, exact route, readout on, that photoreceptor, and the 20 DN
# background its Fig. 9 reproduction was built on (abc's calibrated illumination is abc's: a
# printed disc under an LED is not a light sheet in water). Each sequence covers at least one
# rotation (and at least 0.1 s).
_DISC = {
    "scene": "disc",
    "route": "analytic",
    "readout": "arbiter",
    "background": 20.0,
    "tau_ref_us": DISC_TAU_REF_US,
}
_DISC_RATES_HZ = (2.5, 5.0, 10.0, 20.0, 30.0, 49.5)


def _disc_sweep(rates_hz: tuple[float, ...]) -> tuple[dict[str, Any], ...]:
    return tuple(
        {"disc_pattern": pattern, "disc_rate_hz": rate, "duration_s": max(0.1, 1.0 / rate)}
        for pattern in ("PI1", "PI2", "PI3", "PI4")
        for rate in rates_hz
    )


_DISC_SWEEP = _disc_sweep(_DISC_RATES_HZ)

#: The disc's recommended baseline settings (`stella_bench.grid.settings`), chosen on disc-val by
#: `benchmarks/choose_disc_settings.py` (docs/guide/run-and-score.md, "Settings per data set"): a
#: window in which a particle at |U^| moves DISC_WINDOW_PX, the Kalman noise of circular motion, the direct
#: detectors' continuation at the disc's speeds (kdtree's ball must reach as far as a particle
#: moves in a window; pixelwise joins the corner-touching trail a spot faster than the refractory
#: period leaves), and the ON-event correction's beta at the disc's speeds. Every disc preset
#: shares them; abc's presets carry none.
DISC_WINDOW_PX = 4.0
DISC_JERK_C = 0.25
DISC_BALL_EXTRA_PX = 8.0
DISC_PIXELWISE_CONNECTIVITY = 8
DISC_BETA = 1.2
_CORR_TRACKERS = (
    "kalman-corr",
    "kalman-rts-corr",
    "hybrid-xk-us-corr",
    "hybrid-xk-uks-corr",
    "hybrid-xks-uks-corr",
    "spline-corr",
)


def disc_settings(window_px: float, jerk_c: float, plugins: dict | None = None) -> dict[str, Any]:
    """A disc settings table: every detector's and tracker's window of ``window_px`` px at |U^|
    (``displacement``), every tracker's Kalman noise by the ``circular_jerk`` rule with
    ``jerk_c``, and named plugins' own values, ``{(kind, plugin): {param: value}}``. The presets
    carry one; `benchmarks/choose_disc_settings.py` builds its candidates with it."""
    window = {"rule": "displacement", "px": window_px}
    noise = {"rule": "circular_jerk", "c": jerk_c, "rate_param": "disc_rate_hz"}
    table: dict[str, Any] = {
        "detector": {"*": {"dt_s": window}},
        "tracker": {"*": {"dt_s": window, "q_acceleration": noise}},
    }
    for (kind, plugin), values in (plugins or {}).items():
        table[kind].setdefault(plugin, {}).update(values)
    return table


_DISC_SETTINGS = disc_settings(
    DISC_WINDOW_PX,
    DISC_JERK_C,
    {
        ("detector", "kdtree"): {"ball_extra_px": DISC_BALL_EXTRA_PX},
        ("detector", "pixelwise"): {"connectivity": DISC_PIXELWISE_CONNECTIVITY},
        **{("tracker", name): {"beta": DISC_BETA} for name in _CORR_TRACKERS},
    },
)
#: disc-val: rates between disc's, to choose settings on without touching disc (all test).
_DISC_VAL_SWEEP = _disc_sweep((7.5, 15.0, 25.0))
#: disc-val-fast: disc's two fastest rates, where a spot crosses a pixel faster than the sensor
#: recovers; generated with another seed than disc, to check the sensor and the settings rule there.
_DISC_VAL_FAST_SWEEP = _disc_sweep((30.0, 49.5))

PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset(
            "abc",
            "the STELLA paper's synthetic benchmark: ABC-like vortex flow (lambda_z calibrated to 12 px), "
            "rendered 1 kHz frames",
            142,
            _ABC,
        ),
        Preset(
            "abc-literal",
            "abc with the paper's printed lambda_z = 0.3 px: in-plane velocity swinging at 20-100 Hz "
            "(stress case)",
            142,
            _LITERAL,
        ),
        Preset(
            "abc-scatter",
            "abc under its illumination before the calibration: 20 DN scattering background, light sheet "
            "sigma 2 px over the 12 px z domain (stress case: dim particles fade in and out)",
            142,
            _SCATTER,
        ),
        Preset(
            "abc-analytic",
            "abc through the exact sub-stepped irradiance route",
            142,
            {**_ABC, "route": "analytic"},
        ),
        Preset("abc-ci", "abc physics at 256 x 192 px, ~30 particles, 0.25 s: seconds to make", 3, _CI),
        Preset(
            "abc-camera",
            "abc (calibrated) with the paper's high-speed camera beside the event sensor (700 Hz, 79.6 us; "
            "--set camera=paper-129 for 129 Hz, 325 us), 0.5 s: event pipelines against frame-based PTV",
            6,
            {**_ABC, "duration_s": 0.5, "camera": "paper-700"},
            split_shares=(
                0.0,
                1 / 3,
                2 / 3,
            ),  # a comparison benchmark: val to choose settings, test to compare
        ),
        Preset(
            "disc",
            "the rotating disc: patterns PI1..PI4 x rates 2.5..49.5 Hz, each over one rotation or more",
            len(_DISC_SWEEP),
            _DISC,
            split_shares=(0.0, 0.0, 1.0),  # an evaluation benchmark: every sequence is test
            sequence_overrides=_DISC_SWEEP,
            settings=_DISC_SETTINGS,
        ),
        Preset(
            "disc-val",
            "the disc's validation set: patterns PI1..PI4 at 7.5, 15 and 25 Hz (rates disc does not hold), "
            "all val; generate it with another --seed than disc's",
            len(_DISC_VAL_SWEEP),
            _DISC,
            split_shares=(0.0, 1.0, 0.0),
            sequence_overrides=_DISC_VAL_SWEEP,
            settings=_DISC_SETTINGS,
        ),
        Preset(
            "disc-val-fast",
            "the disc at its two fastest rates (PI1..PI4 at 30 and 49.5 Hz), all val: the refractory-"
            "limited regime, to check the sensor and the settings rule on; generate it with another --seed "
            "than disc's",
            len(_DISC_VAL_FAST_SWEEP),
            _DISC,
            split_shares=(0.0, 1.0, 0.0),
            sequence_overrides=_DISC_VAL_FAST_SWEEP,
            settings=_DISC_SETTINGS,
        ),
        Preset(
            "disc-ci",
            "one rotation of PI1 at 10 Hz (0.1 s): about ten seconds to make",
            1,
            {**_DISC, "disc_pattern": "PI1", "disc_rate_hz": 10.0, "duration_s": 0.1},
            split_shares=(0.0, 0.0, 1.0),
            settings=_DISC_SETTINGS,
        ),
    )
}
