"""The generator's compiled kernels against the array expressions they replaced, to the bit.

Each kernel promises the result of a plain numpy formulation: the same IEEE operations in the same
order, or the same permutation for a sort. The references below are those formulations, written
out here; a kernel that reorders a sum, contracts a multiply-add or sorts unstably fails.
"""

import numpy as np
import pytest
from scenes import line_scene
from scipy.special import erf
from stella_bench.generators import PixelArray, SensorConfig, frames_to_events, resolve_params
from stella_bench.generators.dvs import _respect_refractory, finish_events
from stella_bench.generators.flow import AbcFlow
from stella_bench.generators.render import SparseCanvas
from stella_bench.generators.routes import AnalyticRoute, RenderedRoute, rendered_frames
from stella_bench.generators.visibility import _sorted_by_cell

from stella_bench._sort import counting_argsort, stable_argsort_pair
from stella_bench.data.diagnostics import RowTimestampCounter


def test_rk4_step_equals_the_array_expression_to_the_bit():
    flow = AbcFlow(lambda_xy_px=150.0, lambda_z_px=12.0, amplitude_px_s=600.0, a_z=0.2)
    rng = np.random.default_rng(0)
    # Small positions and a long step: the increments reach the last bits of the result, so a
    # reordered sum shows.
    pos = rng.uniform(-1, 1, (3, 1000))
    h = 1e-2
    kxy, kz, amp = 2 * np.pi / flow.lambda_xy_px, 2 * np.pi / flow.lambda_z_px, flow.amplitude_px_s

    def f(p):  # eq. 2 as numpy evaluates it
        return np.stack(
            [
                amp * (np.sin(kz * p[2]) + np.cos(kxy * p[1])),
                amp * (np.sin(kxy * p[0]) + np.cos(kz * p[2])),
                amp * flow.a_z * (np.sin(kxy * p[1]) + np.cos(kxy * p[0])),
            ]
        )

    k1 = f(pos)
    k2 = f(pos + 0.5 * h * k1)
    k3 = f(pos + 0.5 * h * k2)
    k4 = f(pos + h * k3)
    expected = pos + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    assert np.array_equal(flow.rk4_step(pos, h), expected)
    assert np.array_equal(np.stack(flow.velocity(*pos)), k1)
    # The in-place step reports a particle leaving the box [lo, hi).
    inside = np.array(pos)
    assert not flow.step_in_place(inside, h, np.full(3, -1e4), np.full(3, 1e4))
    assert flow.step_in_place(np.array(pos), h, np.full(3, -1e4), np.array([1e4, 1e4, 0.0]))


def test_sparse_canvas_equals_a_dense_sum_of_spots_to_the_bit():
    # Overlapping spots (one at the edge, one half off the sensor), painted twice: the irradiance
    # must be the background plus each spot's pixel-integrated Gaussian, added in spot order.
    width, height, background = 40, 30, 20.0
    x = np.array([10.3, 11.1, 0.2, 39.6, 25.0])
    y = np.array([12.7, 13.2, 5.0, -1.4, 29.9])
    sigma = np.array([1.1, 0.8, 1.5, 1.0, 0.9])
    peak = np.array([200.0, 150.0, 90.0, 300.0, 50.0])
    canvas = SparseCanvas(width, height, background)
    canvas.paint(x + 3.0, y, sigma, peak)
    touched = canvas.paint(x, y, sigma, peak)

    radius = int(np.ceil(4 * sigma.max()))
    expected = np.full(width * height, background)
    for i in range(len(x)):
        for iy in range(int(np.rint(y[i])) - radius, int(np.rint(y[i])) + radius + 1):
            for ix in range(int(np.rint(x[i])) - radius, int(np.rint(x[i])) + radius + 1):
                if 0 <= ix < width and 0 <= iy < height:
                    s = np.sqrt(2.0) * sigma[i]
                    px = 0.5 * (erf((ix - x[i] + 0.5) / s) - erf((ix - x[i] - 0.5) / s))
                    py = 0.5 * (erf((iy - y[i] + 0.5) / s) - erf((iy - y[i] - 0.5) / s))
                    expected[iy * width + ix] += peak[i] * 2 * np.pi * sigma[i] ** 2 * py * px
    assert np.array_equal(canvas.irradiance, expected)
    # Every pixel the spots moved away from or onto is reported.
    moved = np.flatnonzero(canvas.irradiance != background)
    assert set(moved) <= set(touched)


def _dense_feed(state, t0, t1, idx, irradiance1, cfg):
    """PixelArray.feed's filter as numpy array expressions (the reference of the kernel)."""
    h = t1 - t0
    l0 = state["log"][idx]
    l1 = np.log(irradiance1 + cfg.dark_level)
    y0 = state["y"][idx]
    mean_irradiance = np.exp(0.5 * (l0 + l1)) - cfg.dark_level
    tau = cfg.tau_ref_us * cfg.tau_ref_irradiance / np.maximum(mean_irradiance, 1e-12)
    tau = np.clip(tau, cfg.tau_min_us, cfg.tau_max_us)
    slope = (l1 - l0) / h
    return l1 - slope * tau + (y0 - l0 + slope * tau) * np.exp(-h / tau), l1


def test_the_pixel_kernel_filters_as_the_array_expression_does():
    cfg = SensorConfig.from_params(resolve_params({}), 50, 40)
    rng = np.random.default_rng(1)
    pixels = PixelArray(cfg, rng.uniform(5, 200, 2000), rng)
    for k in range(20):
        idx = rng.choice(2000, 700, replace=False)
        irradiance = rng.uniform(5, 200, 700)
        state = {"log": pixels.log.copy(), "y": pixels.y.copy()}
        y1, l1 = _dense_feed(state, 50.0 * k, 50.0 * (k + 1), idx, irradiance, cfg)
        pixels.feed(50.0 * k, 50.0 * (k + 1), idx, irradiance)
        # The same formula to within an ulp or two: numpy's SIMD exp and log (AVX-512 where the
        # CPU has it) and the compiled kernel's libm differ in the last bit on some CPUs.
        np.testing.assert_allclose(pixels.y[idx], y1, rtol=1e-15, atol=0)
        np.testing.assert_allclose(pixels.log[idx], l1, rtol=1e-15, atol=0)
    assert len(pixels.events()[0]) > 1000


def test_the_pixel_model_does_not_depend_on_the_order_pixels_are_fed():
    cfg = SensorConfig.from_params(resolve_params({}), 30, 20)
    rng = np.random.default_rng(2)
    a = PixelArray(cfg, np.full(600, 20.0), np.random.default_rng(3))
    b = PixelArray(cfg, np.full(600, 20.0), np.random.default_rng(3))
    for k in range(30):
        idx = rng.choice(600, 300, replace=False)
        irradiance = rng.uniform(5, 200, 300)
        a.feed(100.0 * k, 100.0 * (k + 1), idx, irradiance)
        flip = np.argsort(-idx)
        b.feed(100.0 * k, 100.0 * (k + 1), idx[flip], irradiance[flip])
    assert np.array_equal(a._state, b._state)
    ev_a, ev_b = a.events(), b.events()
    key_a = np.lexsort((ev_a[1], ev_a[0]))
    key_b = np.lexsort((ev_b[1], ev_b[0]))
    for part_a, part_b in zip(ev_a, ev_b, strict=True):
        assert np.array_equal(part_a[key_a], part_b[key_b])


@pytest.mark.parametrize("frame_us", [1000.0, 1e6 / 3000.0])
def test_8_bit_inputs_from_tables_give_the_float_feeds_events_and_state(frame_us):
    # The tabulated path (log, tau and decay per pair of levels and interval length) must be the
    # formula's to the bit. 1e6 / 3000 us frames: interval lengths that differ in their last bits
    # (several tables). Some pixels start with a log input an ulp off their level's (as numpy's
    # log may give on some CPUs): they must take the formula, not their level's table entry. A
    # start off the 8-bit grid, or a float input, leaves the tables for good.
    cfg = SensorConfig.from_params(resolve_params({}), 40, 30)
    rng = np.random.default_rng(4)
    start = rng.integers(0, 256, 1200).astype(np.float64)
    tabulated, computed = (PixelArray(cfg, start, np.random.default_rng(5)) for _ in range(2))
    assert tabulated._levels is not None
    for pixels in (tabulated, computed):
        pixels.log[:100] = np.nextafter(pixels.log[:100], np.inf)
    for k in range(40):
        idx = rng.choice(1200, 500, replace=False)
        idx = np.union1d(idx, np.flatnonzero(tabulated.pending))
        levels = rng.integers(0, 256, len(idx)).astype(np.uint8)
        levels[::7] = 255 - levels[::7]  # large steps too: several events in one interval
        tabulated.feed_levels(k * frame_us, (k + 1) * frame_us, idx, levels)
        computed.feed(k * frame_us, (k + 1) * frame_us, idx, levels.astype(np.float64))
    assert np.array_equal(tabulated._state, computed._state)
    assert np.array_equal(tabulated.pending, computed.pending)
    for a, b in zip(tabulated.events(), computed.events(), strict=True):
        assert np.array_equal(a, b)
    assert len(tabulated.events()[0]) > 5000
    assert len(tabulated._tables) >= (1 if frame_us == 1000.0 else 2)
    # Not every level so far: the float path, then the same state as feeding floats throughout.
    assert PixelArray(cfg, np.full(1200, 0.5), np.random.default_rng(5))._levels is None
    tabulated.feed(40 * frame_us, 41 * frame_us, np.array([3]), np.array([17.25]))
    computed.feed(40 * frame_us, 41 * frame_us, np.array([3]), np.array([17.25]))
    tabulated.feed_levels(41 * frame_us, 42 * frame_us, np.arange(1200), np.full(1200, 9, np.uint8))
    computed.feed(41 * frame_us, 42 * frame_us, np.arange(1200), np.full(1200, 9.0))
    assert tabulated._levels is None and np.array_equal(tabulated._state, computed._state)


def _refractory_reference(pix, t_us, is_noise, refractory_us):
    """The rounds of `_respect_refractory` over all events at once (the numpy version it replaced)."""
    keep = np.ones(len(pix), bool)
    involved = np.isin(pix, pix[is_noise])
    while True:
        idx = np.flatnonzero(keep & involved)
        order = idx[np.lexsort((t_us[idx], pix[idx]))]
        same = pix[order[1:]] == pix[order[:-1]]
        close = same & (t_us[order[1:]] - t_us[order[:-1]] < refractory_us)
        if not close.any():
            return keep
        later, earlier = order[1:][close], order[:-1][close]
        drop = np.where(is_noise[later], later, earlier)
        drop = drop[is_noise[drop]]
        if not len(drop):
            return keep
        keep[drop] = False


@pytest.mark.parametrize("seed", range(4))
def test_refractory_noise_rounds_equal_the_reference(seed):
    # Few pixels and a dense time range: chains of close noise events, ties in time, signal events
    # spaced by the period.
    rng = np.random.default_rng(seed)
    n_pix, refractory = 12, 100.0
    sig_pix = np.repeat(np.arange(n_pix), 20)
    sig_t = np.concatenate([np.sort(rng.choice(40, 20, replace=False)) * 100 for _ in range(n_pix)])
    noise_pix = rng.integers(0, n_pix, 400)
    noise_t = rng.integers(0, 4000, 400)
    pix = np.concatenate([sig_pix, noise_pix])
    t_us = np.concatenate([sig_t, noise_t]).astype(np.int64)
    is_noise = np.arange(len(pix)) >= len(sig_pix)
    got = _respect_refractory(pix, t_us, is_noise, refractory, n_pix)
    expected = _refractory_reference(pix, t_us, is_noise, refractory)
    assert np.array_equal(got, expected)
    assert 0 < (~got).sum() < is_noise.sum()


@pytest.mark.parametrize(
    ("n", "top"), [(0, 1), (1, 1), (5, 3), (10_000, 7), (10_000, 5000), (50_000, 1 << 19)]
)
def test_sorts_equal_numpys_stable_argsort(n, top):
    rng = np.random.default_rng(n)
    keys = rng.integers(0, top, n)
    expected = np.argsort(keys, kind="stable")
    order, starts = counting_argsort(keys, top, return_starts=True)
    assert np.array_equal(order, expected)
    assert np.array_equal(starts, np.searchsorted(keys[expected], np.arange(top + 1)))
    primary, secondary = keys % 97, rng.integers(0, 5, n)
    assert np.array_equal(
        stable_argsort_pair(primary, secondary, 97), np.argsort(primary * 5 + secondary, kind="stable")
    )


def test_sorts_refuse_keys_out_of_range():
    with pytest.raises(ValueError, match=r"keys must lie in \[0, 4\)"):
        stable_argsort_pair(np.array([3, -1]), np.zeros(2, np.int64), 4)
    with pytest.raises(ValueError, match=r"keys must lie in \[0, 4\)"):
        counting_argsort(np.array([0, 4]), 4)


def test_the_row_counter_in_time_order_equals_its_sorting_path():
    rng = np.random.default_rng(5)
    y = rng.integers(0, 6, 5000)
    t = np.sort(rng.integers(0, 800, 5000))
    fast, slow = RowTimestampCounter(6), RowTimestampCounter(6)
    for chunk in np.array_split(np.arange(5000), 7):  # runs of one time continue across chunks
        fast.add(y[chunk], t[chunk])
        shuffled = rng.permutation(chunk)  # not in time order: the lexsort path
        slow.add(y[shuffled], t[shuffled])
    assert fast.ratio() == slow.ratio()
    assert np.array_equal(fast.unique, slow.unique) and np.array_equal(fast.total, slow.total)
    # By hand: row 0 sees times 5, 5, 7 -> two distinct times in three events.
    counter = RowTimestampCounter(1)
    counter.add(np.zeros(3, np.int64), np.array([5, 5, 7]))
    assert counter.ratio() == pytest.approx(2 / 3)


def test_the_sparse_rendered_route_gives_the_dense_routes_events():
    # Three spots crossing a small sensor, with the low-pass, refractory period and noise on:
    # feeding only the changed and pending pixels must give frames_to_events' events exactly.
    width, height, duration = 64, 32, 0.02
    scene = line_scene(
        [900.0, -1500.0, 300.0], duration, x0=[5.0, 60.0, 30.0], y0=[8.0, 20.0, 14.0], vy_px_s=[200, 0, -400]
    )
    params = resolve_params({"width_px": width, "height_px": height, "duration_s": duration})
    sensor = SensorConfig.from_params(params, width, height)
    dense = frames_to_events(
        rendered_frames(scene, params), params["frame_rate_hz"], sensor, np.random.default_rng(7)
    )
    sparse, frames = RenderedRoute().events(scene, params, sensor, np.random.default_rng(7), frames=True)
    assert len(dense) > 500
    for name in "xytp":
        assert np.array_equal(getattr(sparse, name), getattr(dense, name))
    assert np.array_equal(frames, np.stack(list(rendered_frames(scene, params))))


def test_the_analytic_route_feeds_the_lit_and_pending_pixels_as_a_dense_mask_does():
    # The reference: a dense mask of the lit pixels and the pending ones, every sub-step.
    width, height, duration = 48, 24, 0.004
    scene = line_scene([6000.0, -9000.0], duration, x0=[4.0, 44.0], y0=[8.0, 15.0], vy_px_s=[500, 0])
    params = resolve_params(
        {"width_px": width, "height_px": height, "duration_s": duration, "route": "analytic"}
    )
    sensor = SensorConfig.from_params(params, width, height)
    n_steps = int(np.ceil(scene.fastest_px_s() * duration / params["max_substep_px"]))
    times_us = np.linspace(0.0, duration * 1e6, n_steps + 1)
    canvas = SparseCanvas(width, height, params["background"])
    canvas.paint(*scene.spots_at(0.0, params))
    rng = np.random.default_rng(9)
    pixels = sensor.start(canvas.irradiance, rng)
    for k in range(1, n_steps + 1):
        touched = canvas.paint(*scene.spots_at(times_us[k] * 1e-6, params))
        active = pixels.pending.copy()
        active[touched] = True
        idx = np.flatnonzero(active)
        pixels.feed(times_us[k - 1], times_us[k], idx, canvas.irradiance[idx])
    dense = pixels.finish(duration * 1e6, rng)
    sparse, _ = AnalyticRoute().events(scene, params, sensor, np.random.default_rng(9))
    assert len(dense) > 300
    for name in "xytp":
        assert np.array_equal(getattr(sparse, name), getattr(dense, name))


def _finish_reference(pix, t_us_float, p, duration_us, width, height):
    """The final sort by its definition (the numpy path it replaced): floor to 1 us, keep
    [0, duration_us), a stable argsort by (t, pixel, polarity), then gathers."""
    t_us = np.floor(t_us_float).astype(np.int64)
    keep = (t_us >= 0) & (t_us < duration_us)
    pix, t_us, p = pix[keep], t_us[keep], p[keep]
    order = np.argsort(t_us * (2 * width * height) + pix * 2 + p, kind="stable")
    pix, t_us, p = pix[order], t_us[order], p[order]
    return (pix % width).astype(np.uint16), (pix // width).astype(np.uint16), t_us, p


def test_finishing_sorts_the_events_as_a_stable_argsort_by_time_pixel_polarity():
    # Signal events fed in several parts, times that floor onto the same microsecond (repeated
    # (t, pixel, polarity) keys), some outside [0, duration); no noise, so nothing else is drawn.
    params = resolve_params({"noise": False, "refractory": False, "hot_pixel_fraction": 0.0})
    cfg = SensorConfig.from_params(params, 30, 20)
    pixels = PixelArray(cfg, np.full(600, 20.0), np.random.default_rng(0))
    rng = np.random.default_rng(1)
    parts = []
    for _ in range(3):
        n = 4000
        part = (
            rng.integers(0, 600, n),
            rng.uniform(-5, 1005, n) // 0.5 * 0.5,
            rng.integers(0, 2, n).astype(np.int8),
        )
        parts.append(part)
        for store, column in zip(pixels._events, part, strict=True):
            store.append(column)
    expected = _finish_reference(*(np.concatenate(c) for c in zip(*parts, strict=True)), 1000.0, 30, 20)
    got = finish_events(pixels, 1000.0, np.random.default_rng(2))
    for g, e in zip(got, expected, strict=True):
        assert g.dtype == e.dtype and np.array_equal(g, e)
    assert len(got[2]) < 12_000 and np.any(np.diff(got[2]) == 0)  # the case has cuts and ties
    assert all(len(store) == 0 for store in pixels._events)  # the parts are released


@pytest.mark.parametrize("n", [0, 1, 5000])
def test_events_grouped_by_cell_equal_a_stable_argsort_by_cell(n):
    rng = np.random.default_rng(n)
    x, y = rng.integers(0, 70, n).astype(np.uint16), rng.integers(0, 45, n).astype(np.uint16)
    t = np.sort(rng.integers(0, 10_000, n))
    n_cx, n_cy = 9, 6  # 8 px cells over 70 x 45 px
    cell = (y.astype(np.int64) // 8) * n_cx + x // 8
    order = np.argsort(cell, kind="stable")
    start, xs, ys, ts = _sorted_by_cell(x, y, t, n_cx, n_cy)
    assert np.array_equal(start, np.searchsorted(cell[order], np.arange(n_cx * n_cy + 1)))
    for got, column in zip((xs, ys, ts), (x, y, t), strict=True):
        assert got.dtype == column.dtype and np.array_equal(got, column[order])
