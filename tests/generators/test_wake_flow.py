"""The wake's field against its defining properties, each worked out by hand from the model (not
from the code's output): divergence free, tangent to the cylinder, T-periodic, symmetric under a
half-period shift with a reflection, shedding at St, and its analytic derivatives equal to finite
differences of the field and to the velocity's rate of change along a path."""

from __future__ import annotations

import numpy as np
import pytest
from stella_bench.generators.wake_flow import WakeFlow

D, XC, YC, U = 48.0, 120.0, 360.0, 700.0


def paper_wake(**changes) -> WakeFlow:
    """The 1280 x 720 defaults: St 0.2, U_c = 0.85 U_inf, cores D/4, born 1 D behind the centre,
    grown over T/2, faded from W + 3 l over l."""
    st, ratio = changes.pop("strouhal", 0.2), changes.pop("convection_ratio", 0.85)
    period = D / (st * U)
    spacing = ratio * U * period
    values = dict(
        diameter_px=D,
        center_x_px=XC,
        center_y_px=YC,
        u_inf_px_s=U,
        strouhal=st,
        convection_ratio=ratio,
        core_px=D / 4,
        birth_offset_px=D,
        ramp_s=period / 2,
        taper_start_px=1280 + 3 * spacing,
        taper_length_px=spacing,
    )
    return WakeFlow(**{**values, **changes})


def points_outside(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Points in the view, at least 2 px off the cylinder's wall."""
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, 1280, 4 * n), rng.uniform(0, 720, 4 * n)
    keep = np.hypot(x - XC, y - YC) > D / 2 + 2
    return x[keep][:n], y[keep][:n]


def test_the_street_is_von_karmans_at_the_defaults():
    flow = paper_wake()
    # f = St U / D = 0.2 * 700 / 48 = 2.9167 Hz; l = 0.85 * 700 / f = 204 px; h = 0.2806 l = 57.24 px;
    # Gamma_0 = 2 l (U - U_c) / tanh(pi h / l) = 2 * 204 * 105 / tanh(0.88153) = 60,578 px^2/s.
    assert flow.frequency_hz == pytest.approx(2.916667, rel=1e-6)
    assert flow.spacing_px == pytest.approx(204.0, rel=1e-9)
    assert flow.row_gap_px == pytest.approx(57.2424, rel=1e-6)
    assert flow.circulation_px2_s == pytest.approx(60578, rel=2e-5)
    assert flow.circulation_px2_s / (U * D) == pytest.approx(1.80, abs=0.005)


def test_far_upstream_the_flow_is_the_free_stream():
    # The cylinder's dipole falls off as 1/r^2; the street's net circulation (a vortex half grown
    # is not yet matched by its neighbour) as 1/r, across the line of sight: in v, not in u.
    u, v = paper_wake().velocity(np.array([-1e5]), np.array([YC]), 0.3)
    assert u[0] == pytest.approx(U, rel=1e-5)
    assert abs(v[0]) < paper_wake().circulation_px2_s / (2 * np.pi * 1e5)


@pytest.mark.parametrize("t_s", [0.0, 0.05, 0.2, 1.234])
def test_the_field_is_divergence_free(t_s):
    flow = paper_wake()
    x, y = points_outside(400, seed=1)
    h = 1e-2  # px; 4th-order central differences: error ~ h^4 |u'''''|, far below the check

    def d(axis):
        shift = (lambda s: (x + s, y)) if axis == 0 else (lambda s: (x, y + s))
        comp = 0 if axis == 0 else 1
        f = [flow.velocity(*shift(s * h), t_s)[comp] for s in (-2, -1, 1, 2)]
        return (f[0] - 8 * f[1] + 8 * f[2] - f[3]) / (12 * h)

    div = d(0) + d(1)
    assert np.max(np.abs(div)) < 1e-6 * U / D  # U/D = 14.6 1/s


@pytest.mark.parametrize("nu_px2_s", [0.0, 40.0])  # growing cores: the rate of sigma^2 counts too
def test_the_analytic_gradient_is_the_fields_own(nu_px2_s):
    flow = paper_wake(nu_px2_s=nu_px2_s)
    x, y = points_outside(300, seed=2)
    t, h, ht = 0.41, 1e-2, 1e-5
    ux, uy, vx, vy, ut, vt = flow.gradient(x, y, t)

    def central(f_minus2, f_minus1, f_plus1, f_plus2, step):
        return (f_minus2 - 8 * f_minus1 + 8 * f_plus1 - f_plus2) / (12 * step)

    by_x = [flow.velocity(x + s * h, y, t) for s in (-2, -1, 1, 2)]
    by_y = [flow.velocity(x, y + s * h, t) for s in (-2, -1, 1, 2)]
    by_t = [flow.velocity(x, y, t + s * ht) for s in (-2, -1, 1, 2)]
    scale = U / D
    for analytic, samples, c, step in (
        (ux, by_x, 0, h),
        (vx, by_x, 1, h),
        (uy, by_y, 0, h),
        (vy, by_y, 1, h),
    ):
        numeric = central(*(s[c] for s in samples), step)
        assert np.max(np.abs(analytic - numeric)) < 1e-6 * scale
    for analytic, c in ((ut, 0), (vt, 1)):
        numeric = central(*(s[c] for s in by_t), ht)
        assert np.max(np.abs(analytic - numeric)) < 1e-5 * U * scale


def test_no_flow_crosses_the_cylinder_wall():
    flow = paper_wake()
    angle = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    x, y = XC + D / 2 * np.cos(angle), YC + D / 2 * np.sin(angle)
    for t in np.linspace(0, flow.period_s, 17):
        u, v = flow.velocity(x, y, t)
        normal = u * np.cos(angle) + v * np.sin(angle)
        assert np.max(np.abs(normal)) < 1e-6 * U
    # The tangential speed at the wall is that of the potential flow, 2 U sin(theta), plus the
    # street's: not zero (it is no Navier-Stokes wall).
    u, v = flow.velocity(x, y, 0.0)
    assert np.max(np.hypot(u, v)) > 1.5 * U


def test_the_field_repeats_every_period_and_mirrors_every_half_period():
    flow = paper_wake()
    x, y = points_outside(500, seed=3)
    period = flow.period_s
    for t in (0.0, 0.123, 2.5):
        u, v = flow.velocity(x, y, t)
        u1, v1 = flow.velocity(x, y, t + period)
        assert np.max(np.abs(u1 - u)) < 1e-8 * U and np.max(np.abs(v1 - v)) < 1e-8 * U
        # Half a period on, the street is its own reflection about y = y_c with the signs swapped.
        ur, vr = flow.velocity(x, 2 * YC - y, t + period / 2)
        assert np.max(np.abs(ur - u)) < 1e-8 * U and np.max(np.abs(vr + v)) < 1e-8 * U


def test_a_probe_in_the_wake_sheds_at_the_strouhal_number():
    flow = paper_wake()
    f0 = flow.frequency_hz
    n_periods, per_period = 20, 64
    t = np.arange(n_periods * per_period) * (flow.period_s / per_period)
    v = np.array([flow.velocity(np.array([XC + 5 * D]), np.array([YC + D / 2]), ti)[1][0] for ti in t])
    f = dominant_frequency(t, v)
    assert f * D / U == pytest.approx(0.2, rel=0.005)
    assert abs(f - f0) / f0 < 0.005


def dominant_frequency(t: np.ndarray, signal: np.ndarray) -> float:
    """The frequency of a sampled signal's largest periodogram peak, refined on a fine grid of its
    discrete-time Fourier transform around the FFT's peak (no knowledge of the true one)."""
    x = signal - signal.mean()
    dt = t[1] - t[0]
    spectrum = np.abs(np.fft.rfft(x))
    freqs = np.fft.rfftfreq(len(x), dt)
    k = int(np.argmax(spectrum[1:])) + 1
    grid = np.linspace(freqs[k - 1], freqs[k + 1], 2001)
    power = np.abs(np.exp(-2j * np.pi * np.outer(grid, t)) @ x)
    return float(grid[np.argmax(power)])


def test_the_acceleration_is_the_velocitys_rate_along_the_path():
    flow = paper_wake()
    x0, y0 = points_outside(60, seed=4)
    t0, h = 0.7, 2e-4
    # Each particle's path at t0 - 2h .. t0 + 2h by RK4 (error ~ h^5 per step), and the exact
    # velocity there: its 4th-order central difference is the material acceleration.
    xs, ys = {0: x0}, {0: y0}
    for s in (1, 2):
        xs[s], ys[s] = flow.rk4_step(xs[s - 1], ys[s - 1], t0 + (s - 1) * h, h)
        xs[-s], ys[-s] = flow.rk4_step(xs[1 - s], ys[1 - s], t0 - (s - 1) * h, -h)
    vel = {s: flow.velocity(xs[s], ys[s], t0 + s * h) for s in (-2, -1, 1, 2)}
    numeric = [(vel[-2][c] - 8 * vel[-1][c] + 8 * vel[1][c] - vel[2][c]) / (12 * h) for c in (0, 1)]
    ax, ay = flow.acceleration(x0, y0, t0)
    scale = U * U / D  # 10,200 px/s^2
    assert np.max(np.abs(ax - numeric[0])) < 1e-5 * scale
    assert np.max(np.abs(ay - numeric[1])) < 1e-5 * scale
    assert np.max(np.hypot(ax, ay)) > 0.05 * scale  # and it is not trivially zero


def test_bad_parameters_are_refused_naming_them():
    with pytest.raises(ValueError, match=r"wake: convection_ratio must lie in \(0, 1\); got 1.2"):
        paper_wake(convection_ratio=1.2)
    with pytest.raises(ValueError, match="birth_offset_px must put the vortices behind the cylinder"):
        paper_wake(birth_offset_px=10.0)
