"""Ground truth for a disc recording (disc-gt), recovered from synthetic discs whose truth is known:
the pivot, the rate, every image's radius and phase, the rings, the eccentricity and the marker line;
and the clear refusals for recordings that are not a usable disc."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scenes import SMALL_DISC, can_fire
from scipy.optimize import linear_sum_assignment
from stella_bench.generators.disc import simulate_disc
from stella_bench.generators.disc_fit import fit_rotation
from stella_bench.generators.disc_gt import DiscNotFoundError, estimate_disc
from stella_bench.generators.params import resolve_params
from stella_bench.generators.sequence_gen import generate_sequence

from stella_bench.cli import main
from stella_bench.data.dataset import open_dataset
from stella_bench.data.events import EventStream
from stella_bench.data.sequence import write_sequence
from stella_bench.grid.results import iter_cells
from stella_bench.grid.runner import plan_grid, resolve_names, run_grid

SMALL = SMALL_DISC


def small_disc(rate_hz: float, eccentricity_px: float, rotations: float = 1.02, seed: int = 1, **extra):
    params = resolve_params(
        {
            **SMALL,
            "disc_rate_hz": rate_hz,
            "disc_eccentricity_px": eccentricity_px,
            "duration_s": rotations / rate_hz,
            "readout": True,
            **extra,
        }
    )
    events, _, attrs, _, _ = generate_sequence(params, np.random.SeedSequence(seed))
    return events, attrs, simulate_disc(params, np.random.default_rng(np.random.SeedSequence(seed)))


_CACHE: dict = {}


def cached_disc(*args, **extra):
    key = (args, tuple(sorted(extra.items())))
    if key not in _CACHE:
        _CACHE[key] = small_disc(*args, **extra)
    return _CACHE[key]


def matched(disc, scene):
    """Each fitted image paired with its true particle (by position at t = 0)."""
    fx = disc.fit.pivot_px[0] + disc.r_px * np.cos(disc.theta)
    fy = disc.fit.pivot_px[1] + disc.r_px * np.sin(disc.theta)
    tx, ty = scene.positions(0.0)
    cost = np.hypot(fx[:, None] - tx[None], fy[:, None] - ty[None])
    return linear_sum_assignment(cost)


# (rate Hz, eccentricity px, extra generator parameters, bound on the median position error px).
# The readout stays within the paper's saturation rule (row timestamp ratio over 0.2): a faster
# arbiter where the small disc is dense. At 40 Hz the bound is 1 px, not 0.5: the latency depends
# on an image's brightness (a brighter pixel answers faster), by +-30 us over the falloff around
# the disc, which at 25 px/ms is 0.7 px that no single latency removes.
CASES = [
    (10.0, 3.0, {}, 0.5),
    (25.0, 0.0, {"readout_rate_eps": 100e6}, 0.5),
    (40.0, 1.5, {"readout_rate_eps": 100e6}, 1.0),
]


@pytest.mark.slow
@pytest.mark.parametrize(("rate_hz", "eccentricity_px", "extra", "bound_px"), CASES)
def test_the_pivot_rate_rings_and_images_are_recovered(rate_hz, eccentricity_px, extra, bound_px):
    events, attrs, scene = cached_disc(rate_hz, eccentricity_px, **extra)
    assert attrs["row_timestamp_ratio"] > 0.2
    disc = estimate_disc(events)
    assert np.hypot(*(np.array(disc.fit.pivot_px) - scene.centre)) < 0.5  # px
    assert disc.fit.omega > 0 and abs(disc.fit.rate_hz / rate_hz - 1) < 1e-3
    # Every image the data set shows is found: an image that trails the marker line closely
    # enough to lie in its mask (fast discs) has no events and is never visible.
    p = resolve_params({**SMALL, "readout": "arbiter", **extra, "duration_s": 0.01})
    truth = scene.ground_truth(p, can_fire(p))
    shown = truth.groupby("track_id")["visible"].any().to_numpy()
    assert disc.summary()["ring_counts"] == np.bincount(scene.ring[shown], minlength=4)[1:].tolist()
    assert shown.sum() >= len(shown) - 3
    assert np.allclose(disc.ring_radii_px, [100 / 3, 200 / 3, 100], atol=0.5)
    assert np.hypot(*(disc.eccentricity_px - scene.draws["eccentricity_px"])) < 0.5
    fitted, true = matched(disc, scene)
    assert len(fitted) == shown.sum() and shown[true].all()
    assert np.median(np.abs(disc.r_px[fitted] - scene.r_px[true])) < 0.5
    # Phases: the events trail every image by one delay, the sensor's latency (its low-pass,
    # refractory period and readout), which the events alone cannot tell. Given it, the ground
    # truth is within 0.5 px.
    delay_s = -np.angle(np.exp(1j * (disc.theta[fitted] - scene.theta[true]))) / scene.omega
    latency_us = float(np.median(delay_s) * 1e6)
    assert 0 < latency_us < 1000
    gt = disc.ground_truth(0.02, 1000.0, 320, 240, latency_us=latency_us)
    p = resolve_params({**SMALL, "duration_s": 0.02, "gt_rate_hz": 1000.0})
    truth = scene.ground_truth(p, can_fire(p))
    by_track = gt.set_index(["track_id", "t"])
    pairs = dict(zip(fitted.tolist(), true.tolist(), strict=True))
    mine = by_track.loc[[(f, t) for f, t in zip(gt["track_id"], gt["t"], strict=True)]]
    truth = truth.set_index(["track_id", "t"]).loc[
        [(pairs[f], t) for f, t in zip(gt["track_id"], gt["t"], strict=True)]
    ]
    error = np.hypot(
        mine["x"].to_numpy() - truth["x"].to_numpy(), mine["y"].to_numpy() - truth["y"].to_numpy()
    )
    assert np.median(error) < bound_px
    speed = np.hypot(gt["u"], gt["v"]).to_numpy()
    assert np.allclose(speed, disc.r_px[gt["track_id"].to_numpy()] * disc.fit.omega)  # r omega exactly


@pytest.mark.slow
def test_a_disc_turning_the_other_way_has_a_negative_omega():
    events, _, scene = cached_disc(10.0, 3.0)
    mirrored = EventStream(events.x, 239 - events.y.astype(np.int64), events.t, events.p, 320, 240)
    disc = estimate_disc(mirrored)  # y -> -y turns counter-clockwise into clockwise
    assert disc.fit.omega < 0 and abs(disc.fit.rate_hz / 10.0 - 1) < 1e-3
    assert (
        np.hypot(disc.fit.pivot_px[0] - scene.centre[0], disc.fit.pivot_px[1] - (239 - scene.centre[1])) < 0.5
    )
    assert len(disc.r_px) == len(scene.r_px)


@pytest.mark.slow
def test_events_lost_unevenly_across_the_disc_do_not_move_the_pivot():
    # Point events of a full-size disc (6 rings to 261.5 px, 10 Hz, one rotation) scattered by
    # 1 px about their images; a saturated readout loses events unevenly by row, which moves their
    # centroid far off the pivot: keep only every tenth event of the upper half.
    rng = np.random.default_rng(4)
    radii = np.repeat(261.5 * np.arange(1, 7) / 6, 8 * np.arange(1, 7))
    phase = rng.uniform(0, 2 * np.pi, len(radii))
    t = np.sort(rng.uniform(0, 0.1, 300_000))
    k = rng.integers(0, len(radii), len(t))
    angle = phase[k] + 2 * np.pi * 10.0 * t
    x = 639.5 + radii[k] * np.cos(angle) + rng.normal(0, 1, len(t))
    y = 359.5 + radii[k] * np.sin(angle) + rng.normal(0, 1, len(t))
    keep = (y > 359.5) | (np.arange(len(t)) % 10 == 0)
    # And 3 % background events anywhere on the sensor.
    n_noise = int(0.03 * keep.sum())
    x = np.concatenate([x[keep], rng.uniform(0, 1280, n_noise)])
    y = np.concatenate([y[keep], rng.uniform(0, 720, n_noise)])
    t = np.concatenate([t[keep], rng.uniform(0, 0.1, n_noise)])
    order = np.argsort(t)
    assert abs(y.mean() - 359.5) > 50  # px: the centroid is no guide
    fit = fit_rotation(x[order], y[order], t[order])
    assert np.hypot(fit.pivot_px[0] - 639.5, fit.pivot_px[1] - 359.5) < 0.5
    assert abs(fit.rate_hz / 10.0 - 1) < 1e-3


@pytest.mark.slow
def test_without_latency_in_the_pixels_the_ground_truth_needs_no_correction():
    events, _, scene = small_disc(10.0, 2.0, lowpass=False, refractory=False, readout=False)
    disc = estimate_disc(events)
    fitted, true = matched(disc, scene)
    fx = disc.fit.pivot_px[0] + disc.r_px[fitted] * np.cos(disc.theta[fitted])
    fy = disc.fit.pivot_px[1] + disc.r_px[fitted] * np.sin(disc.theta[fitted])
    tx, ty = scene.positions(0.0)
    assert np.median(np.hypot(fx - tx[true], fy - ty[true])) < 0.5


@pytest.mark.slow
def test_the_marker_line_is_found_and_masked_when_the_recording_keeps_it():
    events, _, scene = small_disc(10.0, 3.0, disc_keep_marker=True)
    disc = estimate_disc(events)
    truth = scene.marker
    assert disc.marker is not None and len(disc.r_px) == len(scene.r_px)
    # The fitted line runs along the true one (its events trail it slightly).
    assert abs(np.angle(np.exp(1j * (disc.marker.angle_rad - truth.angle_rad)))) < 0.05
    masked = disc.marker.mask(events.x, events.y, events.t)
    on_line = truth.mask(events.x, events.y, events.t)
    assert np.count_nonzero(masked & on_line) > 0.9 * np.count_nonzero(on_line)


def test_a_recording_that_does_not_rotate_is_refused_with_the_best_estimate():
    rng = np.random.default_rng(0)
    n = 50_000
    noise = EventStream(
        rng.integers(0, 320, n),
        rng.integers(0, 240, n),
        np.sort(rng.integers(0, 100_000, n)),
        rng.integers(0, 2, n),
        320,
        240,
    )
    with pytest.raises(DiscNotFoundError, match=r"no rotating disc found: .*best estimate: .* Hz about \("):
        estimate_disc(noise)


@pytest.mark.slow
def test_less_than_a_rotation_and_inseparable_rings_are_refused():
    events, _, _ = cached_disc(10.0, 3.0)
    with pytest.raises(DiscNotFoundError, match=r"covers 0\.5\d rotations; .* needs one full rotation"):
        estimate_disc(events.window(None, 52_000))
    with pytest.raises(DiscNotFoundError, match="the 5 rings cannot be separated"):
        estimate_disc(events, rings=5)
    assert estimate_disc(events, rings=3).summary()["ring_counts"] == [8, 16, 24]


@pytest.mark.slow
def test_a_rate_hint_far_from_the_truth_warns_and_the_estimate_wins():
    events, _, _ = cached_disc(10.0, 3.0)
    disc = estimate_disc(events, rate_hint_hz=30.0)
    assert abs(disc.fit.rate_hz / 10.0 - 1) < 1e-3
    assert len(disc.warnings) == 1
    # 4 significant digits of an estimate within 1e-3 of 10 Hz: 9.99x, 10.0x or (10.00 itself) 10.
    assert re.match(r"rate hint 30 Hz is far from the estimate (9\.99\d|10(\.0\d?)?) Hz", disc.warnings[0])
    assert not estimate_disc(events, rate_hint_hz=10.2).warnings


@pytest.mark.slow
def test_the_disc_gt_command_writes_a_scorable_data_set(tmp_path, capsys):
    events, attrs, _ = cached_disc(10.0, 3.0)
    recording = write_sequence(tmp_path / "disc.h5", events, None, {"duration_s": attrs["duration_s"]})
    assert main(["disc-gt", str(recording), "--out", str(tmp_path / "gt"), "--latency-us", "200"]) == 0
    assert "48 images on 3 rings" in capsys.readouterr().out
    dataset = open_dataset(tmp_path / "gt")
    assert dataset.manifest.generator == "stella-bench.disc-gt"
    with dataset.open(dataset.sequences()[0]) as seq:
        gt = seq.ground_truth()
        fit = seq.attrs["params"]["disc_gt"]
        peak = seq.attrs["peak_velocity_px_s"]
    assert peak == pytest.approx(np.hypot(gt["u"], gt["v"]).max())  # the fastest image's r omega
    assert peak == pytest.approx(2 * np.pi * 10 * (100 + 3), rel=0.01)  # r_max plus the eccentricity
    assert gt["track_id"].nunique() == 48 and set(gt["ring"]) == {1, 2, 3}
    assert abs(fit["rate_hz"] / 10 - 1) < 1e-3 and fit["marker"] is None
    assert seq.attrs["row_timestamp_ratio"] == pytest.approx(attrs["row_timestamp_ratio"])
    # An output folder in use: one line, exit status 2.
    assert main(["disc-gt", str(recording), "--out", str(tmp_path / "gt")]) == 2
    assert "not an empty folder" in capsys.readouterr().err
    # The data set runs and scores like a generated one, its cells knowing the fitted rate.
    plan = plan_grid(
        tmp_path / "gt",
        tmp_path / "results",
        resolve_names("detector", ["dbscan"], {}),
        resolve_names("tracker", ["kalman"], {}),
    )
    run_grid(plan, workers=1, progress=False)
    (cell,) = list(iter_cells(tmp_path / "results"))
    assert cell["status"] == "ok" and cell["disc_rate_hz"] == pytest.approx(fit["rate_hz"])
    assert cell["metrics"]["n_gt_tracks"] == 48 and cell["metrics"]["t_covered"] > 0


def test_a_recording_that_is_not_a_disc_fails_the_command_in_one_line(tmp_path, capsys):
    rng = np.random.default_rng(1)
    n = 20_000
    t = np.sort(rng.integers(0, 100_000, n))
    noise = EventStream(rng.integers(0, 64, n), rng.integers(0, 48, n), t, rng.integers(0, 2, n), 64, 48)
    recording = write_sequence(tmp_path / "noise.h5", noise, None, {"duration_s": 0.1})
    assert main(["disc-gt", str(recording), "--out", str(tmp_path / "gt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no rotating disc found" in err[0] and "best estimate" in err[0]
    assert not (tmp_path / "gt").exists() or not any((tmp_path / "gt").iterdir())  # nothing half-written


def test_bad_options_are_refused_before_any_fitting(tmp_path, capsys):
    noise = EventStream([1, 2], [1, 2], [0, 10], [1, 0], 8, 8)
    with pytest.raises(ValueError, match=r"rings must be a positive integer or None; got 0"):
        estimate_disc(noise, rings=0)
    with pytest.raises(ValueError, match=r"rate_hint_hz must not be 0"):
        estimate_disc(noise, rate_hint_hz=0.0)
    recording = write_sequence(tmp_path / "tiny.h5", noise, None, {"duration_s": 0.001})
    assert main(["disc-gt", str(recording), "--out", str(tmp_path / "gt"), "--rings", "0"]) == 2
    assert "rings must be a positive integer" in capsys.readouterr().err
    assert main(["disc-gt", str(recording), "--out", str(tmp_path / "gt"), "--gt-rate-hz", "0"]) == 2
    assert "gt_rate_hz must be > 0; got 0.0" in capsys.readouterr().err
