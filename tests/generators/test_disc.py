"""The rotating disc: eq. 4 ground truth, speeds r omega, eccentric radii, the pattern, events on the
particles' paths, and the sweeping preset."""

from __future__ import annotations

import numpy as np
import pytest
from scenes import can_fire
from stella_bench.generators.disc import DISC_PATTERNS, MarkerLine, simulate_disc
from stella_bench.generators.optics import spot_profile
from stella_bench.generators.params import resolve_params
from stella_bench.generators.presets import PRESETS
from stella_bench.generators.render import SparseCanvas
from stella_bench.generators.sequence_gen import generate_sequence


def disc_params(**extra):
    # The disc presets' 20 DN background (abc's calibrated 5 DN is a light sheet's).
    return resolve_params(
        {"scene": "disc", "route": "analytic", "duration_s": 0.01, "background": 20.0, **extra}
    )


def test_ground_truth_follows_eq_4_with_speed_r_omega():
    params = disc_params(disc_rate_hz=10.0)
    scene = simulate_disc(params, np.random.default_rng(0))
    gt = scene.ground_truth(params, can_fire(params))
    omega = 2 * np.pi * 10.0
    assert scene.omega == pytest.approx(omega)
    row = gt[gt["track_id"] == 7]
    angle = scene.theta[7] + omega * row["t"].to_numpy()
    assert np.allclose(row["x"], 639.5 + scene.r_px[7] * np.cos(angle), atol=1e-9)  # pivot: the centre
    assert np.allclose(row["y"], 359.5 + scene.r_px[7] * np.sin(angle), atol=1e-9)
    speed = np.hypot(gt["u"], gt["v"]).to_numpy()
    assert np.allclose(speed, scene.r_px[gt["track_id"].to_numpy()] * omega, rtol=1e-12)
    # The velocity is the derivative of the position: a finite difference over the 0.1 ms samples.
    dx = np.diff(row["x"].to_numpy()) * params["gt_rate_hz"]
    assert np.allclose(dx, 0.5 * (row["u"].to_numpy()[1:] + row["u"].to_numpy()[:-1]), rtol=1e-3, atol=1e-3)


def test_the_outer_ring_at_10_hz_moves_16_43_px_per_ms():
    params = disc_params(disc_rate_hz=10.0, disc_eccentricity_px=0.0, disc_marker=False)
    scene = simulate_disc(params, np.random.default_rng(1))
    assert scene.fastest_px_s() == pytest.approx(2 * np.pi * 261.5 * 10.0)
    assert scene.fastest_px_s() / 1000 == pytest.approx(16.43, abs=0.005)
    # The marker line reaches 3 sigma beyond the outer ring, and the sub-steps follow its end.
    marked = simulate_disc({**params, "disc_marker": True}, np.random.default_rng(1))
    assert marked.fastest_px_s() == pytest.approx(2 * np.pi * (261.5 + 4.5) * 10.0)


def test_an_eccentric_mounting_moves_each_particle_off_its_ring_as_the_geometry_says():
    rng = np.random.default_rng(2)
    centred = simulate_disc(disc_params(disc_eccentricity_px=0.0), np.random.default_rng(2))
    assert np.allclose(centred.r_px, centred.nominal_r_px)
    params = disc_params(disc_eccentricity_px=3.0)
    scene = simulate_disc(params, rng)
    e = np.array(scene.draws["eccentricity_px"])
    assert np.hypot(*e) == pytest.approx(3.0)
    # r^2 = rho^2 + |e|^2 + 2 rho (e . u_phi), with u_phi the particle's direction in the pattern:
    # the particle sits at e + rho u_phi about the pivot.
    position = np.column_stack([scene.r_px * np.cos(scene.theta), scene.r_px * np.sin(scene.theta)])
    u_phi = (position - e) / scene.nominal_r_px[:, None]
    assert np.allclose(np.hypot(*u_phi.T), 1.0)
    assert np.allclose(scene.r_px**2, scene.nominal_r_px**2 + 9.0 + 2 * scene.nominal_r_px * (u_phi @ e))
    assert np.all(np.abs(scene.r_px - scene.nominal_r_px) <= 3.0 + 1e-9)
    assert np.any(np.abs(scene.r_px - scene.nominal_r_px) > 1.0)


@pytest.mark.parametrize("pattern", sorted(DISC_PATTERNS))
def test_the_patterns_hold_their_counts_on_rings_spaced_to_r_max(pattern):
    params = disc_params(disc_pattern=pattern)
    scene = simulate_disc(params, np.random.default_rng(3))
    assert len(scene.r_px) == DISC_PATTERNS[pattern]
    radii = np.unique(scene.nominal_r_px)
    assert np.allclose(radii, 261.5 * np.arange(1, 7) / 6)
    counts = np.bincount(scene.ring)[1:]
    assert np.all(np.diff(counts) >= 0)  # outer rings hold more, in proportion to their radius
    # Peak intensity falls from full to a quarter around the circumference.
    assert (
        scene.peak.max() <= params["peak_irradiance"] and scene.peak.min() >= 0.25 * params["peak_irradiance"]
    )
    assert scene.peak.min() < 0.3 * params["peak_irradiance"]


def test_events_fall_on_the_particles_circles_on_events_ahead_and_off_events_behind():
    # The ideal sensor (no low-pass lag): ON events come from a spot's brightening front, OFF
    # events from its dimming back, each within the spot's width (sigma 1.5 px) of its circle.
    params = disc_params(disc_rate_hz=20.0, duration_s=0.004, readout=False, sensor="ideal")
    events, _, attrs, _, _ = generate_sequence(params, np.random.SeedSequence(4))
    assert attrs["peak_velocity_px_s"] == pytest.approx(2 * np.pi * 261.5 * 20.0)
    assert attrs["generator"] == "stella-bench.disc" and len(events) > 1000
    scene = simulate_disc(params, np.random.default_rng(np.random.SeedSequence(4)))  # the same draws
    for polarity, sign in ((1, 1), (0, -1)):
        chosen = events.on() if polarity else events.off()
        sample = np.random.default_rng(0).choice(len(chosen), 500, replace=False)
        t = chosen.t[sample] * 1e-6
        x, y = scene.positions(t)  # (500, N)
        nearest = np.argmin(np.hypot(x - chosen.x[sample, None], y - chosen.y[sample, None]), axis=1)
        ex, ey = chosen.x[sample] - scene.centre[0], chosen.y[sample] - scene.centre[1]
        assert np.median(np.abs(np.hypot(ex, ey) - scene.r_px[nearest])) < 1.5  # radially: on the circle
        ahead = np.angle(np.exp(1j * (np.arctan2(ey, ex) - (scene.theta[nearest] + scene.omega * t))))
        assert sign * np.median(ahead * scene.r_px[nearest]) > 1.0  # along the circle, px


def test_the_disc_needs_the_exact_route_and_rings_it_can_fill():
    with pytest.raises(ValueError, match="scene=disc needs route=analytic; got route=rendered"):
        resolve_params({"scene": "disc"})  # refused before anything is simulated
    with pytest.raises(ValueError, match=r"disc_rings=100 is too many for pattern PI1 \(48 images\)"):
        simulate_disc(disc_params(disc_rings=100), np.random.default_rng(0))


def test_the_disc_preset_sweeps_patterns_and_rates_over_a_rotation_each():
    disc = PRESETS["disc"]
    sweep = [disc.sequence_params(i) for i in range(disc.n_sequences)]
    assert {s["disc_pattern"] for s in sweep} == set(DISC_PATTERNS)
    assert {s["disc_rate_hz"] for s in sweep} == {2.5, 5.0, 10.0, 20.0, 30.0, 49.5}
    assert all(s["duration_s"] * s["disc_rate_hz"] >= 1.0 - 1e-12 for s in sweep)
    assert disc.splits() == ["test"] * disc.n_sequences
    assert PRESETS["disc-ci"].overrides["readout"] == "arbiter"


def test_disc_val_holds_the_same_patterns_at_rates_disc_does_not_all_of_them_val():
    disc, val = PRESETS["disc"], PRESETS["disc-val"]
    sweep = [val.sequence_params(i) for i in range(val.n_sequences)]
    test_rates = {disc.sequence_params(i)["disc_rate_hz"] for i in range(disc.n_sequences)}
    assert {s["disc_pattern"] for s in sweep} == set(DISC_PATTERNS)
    assert {s["disc_rate_hz"] for s in sweep} == {7.5, 15.0, 25.0}
    assert not {s["disc_rate_hz"] for s in sweep} & test_rates
    assert all(s["duration_s"] * s["disc_rate_hz"] >= 1.0 - 1e-12 for s in sweep)
    assert val.splits() == ["val"] * val.n_sequences
    assert val.overrides == disc.overrides  # the same physics and readout


def test_disc_val_fast_holds_every_pattern_at_the_two_fastest_rates_all_val():
    disc, fast = PRESETS["disc"], PRESETS["disc-val-fast"]
    sweep = [fast.sequence_params(i) for i in range(fast.n_sequences)]
    assert {s["disc_pattern"] for s in sweep} == set(DISC_PATTERNS)
    assert {s["disc_rate_hz"] for s in sweep} == {30.0, 49.5}
    assert [s["disc_pattern"] for s in sweep[:4]] == ["PI1", "PI1", "PI2", "PI2"]  # the study's first 4
    assert all(s["duration_s"] * s["disc_rate_hz"] >= 1.0 - 1e-12 for s in sweep)
    assert fast.splits() == ["val"] * fast.n_sequences
    assert fast.overrides == disc.overrides and fast.settings == disc.settings


def test_a_sweeping_preset_gives_each_sequence_its_parameters_and_resumes(tmp_path):
    from stella_bench.generators.dataset_gen import generate_dataset

    from stella_bench import open_dataset

    out = tmp_path / "disc"
    small = {"duration_s": 0.002, "width_px": 1280, "height_px": 720, "noise": False}
    generate_dataset("disc", out, n_sequences=2, overrides=small, progress=False)
    dataset = open_dataset(out)
    rates = []
    for entry in dataset:
        with dataset.open(entry) as seq:
            rates.append(seq.params["disc_rate_hz"])
            assert seq.params["duration_s"] == 0.002  # the user's --set wins over the sweep
            assert entry.split == "test"
    assert rates == [2.5, 5.0]
    assert dataset.manifest.params["sequence_overrides"][1]["disc_rate_hz"] == 5.0
    stamps = [p.stat().st_mtime_ns for p in sorted(out.glob("seq_*.h5"))]
    generate_dataset("disc", out, n_sequences=2, overrides=small, progress=False)  # nothing to redo
    assert [p.stat().st_mtime_ns for p in sorted(out.glob("seq_*.h5"))] == stamps


def test_the_marker_line_is_a_line_of_gaussian_cross_profile_and_its_peak():
    # A horizontal line through pixel centres: a pixel at distance d from it receives
    # peak sqrt(2 pi) sigma P(d), P the pixel share of a unit 1-D Gaussian (optics.spot_profile).
    line = MarkerLine((50.0, 50.0), 3.0, (0.0, 0.0), 0.0, 10.0, 40.0, 0.7, 30.0, 3.0, 500.0)
    canvas = SparseCanvas(100, 100, 0.0)
    canvas.paint(*line.spots_at(0.0))
    image = canvas.irradiance.reshape(100, 100)
    for d in (0, 1, 2):
        expected = 30.0 * np.sqrt(2 * np.pi) * 0.7 * spot_profile(np.array(float(d)), 0.7)
        assert image[50 + d, 75] == pytest.approx(expected, rel=1e-4)
    assert image[50, 55] == 0.0 and image[50, 95] == 0.0  # beyond its ends (r 10 .. 40)


def test_the_marker_mask_covers_the_line_ahead_and_its_trail_behind():
    omega = 2 * np.pi * 10.0  # counter-clockwise: at (r, 0) the line moves towards +y
    line = MarkerLine((0.0, 0.0), omega, (0.0, 0.0), 0.0, 10.0, 120.0, 0.7, 30.0, 3.0, 500.0)
    x = np.array([100.0, 100.0, 100.0, 100.0, 100.0, 5.0, 125.0])
    y = np.array([0.5, 2.9, 5.0, -6.0, -7.0, 0.0, 0.0])
    # Trail behind at r = 100: 3 px + omega r 500 us = 3 + 3.14 px.
    assert line.mask(x, y, np.zeros(7)).tolist() == [True, True, False, True, False, False, False]
    # A quarter turn later the line points along +y and moves towards -x.
    quarter_us = 0.25 / 10.0 * 1e6
    assert line.mask(
        np.array([0.5, -2.5, -3.5]), np.array([100.0, 100.0, 100.0]), np.full(3, quarter_us)
    ).tolist() == [
        True,
        True,
        False,
    ]
    backwards = MarkerLine((0.0, 0.0), -omega, (0.0, 0.0), 0.0, 10.0, 120.0, 0.7, 30.0, 3.0, 500.0)
    assert backwards.mask(x[2:4], -y[2:4], np.zeros(2)).tolist() == [False, True]  # mirrored


def test_the_marker_lines_events_are_removed_unless_kept_and_its_geometry_is_stored():
    small = {
        "width_px": 256,
        "height_px": 192,
        "disc_r_max_px": 80.0,
        "disc_rings": 3,
        "disc_rate_hz": 10.0,
        "duration_s": 0.02,
        "readout": False,
    }
    counts = {}
    for name, extra in (
        ("none", {"disc_marker": False}),
        ("masked", {}),
        ("kept", {"disc_keep_marker": True}),
    ):
        events, gt, attrs, _, _ = generate_sequence(disc_params(**small, **extra), np.random.SeedSequence(5))
        counts[name] = len(events)
        if name == "masked":
            marker = MarkerLine.from_dict(attrs["params"]["draws"]["marker"])
            masked = attrs["marker_masked_events"]
            assert not marker.mask(events.x, events.y, events.t).any()
            scene = simulate_disc(disc_params(**small), np.random.default_rng(np.random.SeedSequence(5)))
            assert (
                gt["ring"].to_numpy().tolist()
                == np.repeat(scene.ring, gt["track_id"].value_counts().sort_index()).tolist()
            )
    # A fifth of a turn: the line adds a tenth to the events, and the mask takes them all (the same
    # draws, so without the line the pixels fire almost exactly as with it masked), and a little
    # more: the events of images that pass through the line's trail.
    assert counts["kept"] > 1.08 * counts["none"]
    assert counts["kept"] - counts["masked"] == masked
    assert 0.96 * counts["none"] < counts["masked"] <= counts["none"]


@pytest.mark.slow
def test_a_disc_data_set_is_the_same_bytes_whatever_the_worker_count(tmp_path):
    from scenes import SMALL_DISC
    from stella_bench.generators.dataset_gen import generate_dataset

    from stella_bench import open_dataset

    small = {**SMALL_DISC, "duration_s": 0.01}  # marker, mask, readout and noise all on
    digests = []
    for workers in (1, 2):
        out = tmp_path / f"w{workers}"
        generate_dataset("disc", out, n_sequences=2, seed=7, overrides=small, workers=workers, progress=False)
        digests.append([entry.sha256 for entry in open_dataset(out)])
    assert digests[0] == digests[1] and len(set(digests[0])) == 2
