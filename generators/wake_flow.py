"""A cylinder wake with an exactly known Strouhal number: potential flow past the cylinder plus a
prescribed von Karman street of Lamb-Oseen vortices, each with its Milne-Thomson images.

The field is kinematic and two-dimensional: the vortices' paths and strengths are prescribed, not
the solution of the Navier-Stokes equations, so the Reynolds number enters only through the cores'
growth (``nu_px2_s``, off by default). In exchange it is exactly T-periodic, symmetric under a
half-period shift with a reflection about the wake's axis, divergence free, and tangent to the
cylinder, so the Strouhal number, the Eulerian field and its phase averages are known exactly.

Positions in px, velocities in px/s, time in s; z = x + i y, cylinder centre z_c, radius R = D/2.

- **Shedding.** f = St U_inf / D, T = 1 / f. Vortex k (every integer, so there is no start-up) is
  born at t_k = k T / 2 with sign s_k = -1 for even k, +1 for odd k, at x_c + x_b, and convected
  at U_c: x_k(t) = x_c + x_b + U_c (t - t_k), y_k = y_c - s_k h / 2, with the spacing l = U_c T
  and von Karman's stable ratio h = 0.2806 l.
- **Strength.** Gamma_0 = 2 l (U_inf - U_c) / tanh(pi h / l), at which the street's self-induced
  speed is U_inf - U_c. Gamma_k(t) = s_k Gamma_0 S((t - t_k) / tau) [1 - S((x_k - x_out) / L_out)],
  S the C2 smoothstep 6 s^5 - 15 s^4 + 10 s^3 on [0, 1] (0 below, 1 above): grown over tau after
  birth, tapered out over L_out past x_out.
- **Cores.** sigma_k^2 = sigma_0^2 + 4 nu (t - t_k).
- **Velocity.** u - i v = U_inf (1 - R^2 / (z - z_c)^2) (the potential flow) plus, for each
  vortex, u = -G (y - y_k), v = G (x - x_k) with G = Gamma_k (1 - exp(-rho^2 / sigma_k^2)) /
  (2 pi rho^2), and its images: point vortices of -Gamma_k at z_c + R^2 / conj(z_k - z_c) and of
  +Gamma_k at z_c (the circle theorem; both inside the cylinder).
- **Acceleration.** a = du/dt + (u . grad) u, with every derivative taken analytically
  (`WakeFlow.acceleration`), so the ground truth's acceleration is exact too.

A Lamb-Oseen core is not a point vortex, so its images make the cylinder's wall tangent only up to
its Gaussian tail, exp(-rho^2 / sigma^2) at the wall: a vortex is born at strength 0 and has grown
only once it is well downstream, which keeps the wall's normal velocity at 1e-8 U_inf at the
defaults (tested to stay below 1e-6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["KARMAN_RATIO", "WakeFlow", "smoothstep", "smoothstep_slope"]

#: Von Karman's stable street: the rows' gap over the vortices' spacing, h / l.
KARMAN_RATIO = 0.2806
#: Below this rho^2 / sigma^2 a core's g and g' are taken from their series (the closed forms
#: cancel to a relative error of about eps / a^2 there).
_SERIES_BELOW = 1e-4


def smoothstep(s: np.ndarray) -> np.ndarray:
    """S(s) = 6 s^5 - 15 s^4 + 10 s^3 on [0, 1], 0 below and 1 above (twice continuously
    differentiable)."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (s * (6.0 * s - 15.0) + 10.0)


def smoothstep_slope(s: np.ndarray) -> np.ndarray:
    """dS/ds = 30 s^2 (s - 1)^2 on [0, 1], 0 outside."""
    s = np.asarray(s, np.float64)
    inside = (s > 0.0) & (s < 1.0)
    return np.where(inside, 30.0 * s * s * (s - 1.0) ** 2, 0.0)


@dataclass(frozen=True)
class _Vortices:
    """Every vortex's (and image's) state at one instant, (K,) arrays: position (px), its
    velocity (px/s), circulation (px^2/s) and its rate (px^2/s^2), core sigma^2 (px^2; 0 for a
    point vortex) and its rate (px^2/s)."""

    x: np.ndarray
    y: np.ndarray
    dx_dt: np.ndarray
    dy_dt: np.ndarray
    gamma: np.ndarray
    dgamma_dt: np.ndarray
    core2: np.ndarray
    dcore2_dt: np.ndarray


@dataclass(frozen=True)
class WakeFlow:
    """The wake of one sequence (see the module docstring for the model).

    Parameters
    ----------
    diameter_px : float
        The cylinder's diameter D, px.
    center_x_px, center_y_px : float
        Its centre, px.
    u_inf_px_s : float
        The free stream's speed, along +x, px/s.
    strouhal : float
        St = f D / U_inf.
    convection_ratio : float
        U_c / U_inf, the vortices' speed over the free stream's (0 < ratio < 1).
    core_px : float
        sigma_0, a vortex's core radius at birth, px.
    birth_offset_px : float
        x_b, where vortices are born behind the cylinder's centre, px.
    ramp_s : float
        tau, the time a vortex takes to grow to full strength, s.
    taper_start_px : float
        x_out, where a vortex starts to fade, px.
    taper_length_px : float
        L_out, the distance over which it fades to nothing, px.
    nu_px2_s : float
        The cores' growth, an eddy viscosity, px^2/s (0: exactly periodic).
    """

    diameter_px: float
    center_x_px: float
    center_y_px: float
    u_inf_px_s: float
    strouhal: float
    convection_ratio: float
    core_px: float
    birth_offset_px: float
    ramp_s: float
    taper_start_px: float
    taper_length_px: float
    nu_px2_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("diameter_px", "u_inf_px_s", "strouhal", "core_px", "ramp_s", "taper_length_px"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"wake: {name} must be a finite number > 0; got {value!r}")
        if not 0.0 < self.convection_ratio < 1.0:
            raise ValueError(f"wake: convection_ratio must lie in (0, 1); got {self.convection_ratio!r}")
        if not self.nu_px2_s >= 0.0:
            raise ValueError(f"wake: nu_px2_s must be >= 0; got {self.nu_px2_s!r}")
        if not self.birth_offset_px > self.diameter_px / 2:
            raise ValueError(
                f"wake: birth_offset_px must put the vortices behind the cylinder (> D/2 = "
                f"{self.diameter_px / 2:g} px); got {self.birth_offset_px!r}"
            )

    # --- the street -------------------------------------------------------------------------------

    @property
    def radius_px(self) -> float:
        return 0.5 * self.diameter_px

    @property
    def frequency_hz(self) -> float:
        """The shedding frequency f = St U_inf / D, Hz."""
        return self.strouhal * self.u_inf_px_s / self.diameter_px

    @property
    def period_s(self) -> float:
        """T = 1 / f, s: the field's period."""
        return 1.0 / self.frequency_hz

    @property
    def convection_px_s(self) -> float:
        """U_c, the vortices' speed, px/s."""
        return self.convection_ratio * self.u_inf_px_s

    @property
    def spacing_px(self) -> float:
        """l = U_c T, the distance between vortices of one row, px."""
        return self.convection_px_s * self.period_s

    @property
    def row_gap_px(self) -> float:
        """h = 0.2806 l, the distance between the two rows, px."""
        return KARMAN_RATIO * self.spacing_px

    @property
    def circulation_px2_s(self) -> float:
        """Gamma_0 = 2 l (U_inf - U_c) / tanh(pi h / l), px^2/s."""
        return (
            2.0
            * self.spacing_px
            * (self.u_inf_px_s - self.convection_px_s)
            / np.tanh(np.pi * self.row_gap_px / self.spacing_px)
        )

    def _street(self, t_s: float) -> _Vortices:
        """The vortices in the field at ``t_s`` (those born and not faded out, and one more at each
        end, whose strength is exactly 0), without their images."""
        half = 0.5 * self.period_s
        uc, xb = self.convection_px_s, self.center_x_px + self.birth_offset_px
        gone = self.taper_start_px + self.taper_length_px  # x beyond which a vortex has faded out
        k_hi = int(np.floor(t_s / half)) + 1
        k_lo = int(np.floor((t_s - (gone - xb) / uc) / half)) - 1
        k = np.arange(k_lo, k_hi + 1)
        t_k = k * half
        sign = np.where(k % 2 == 0, -1.0, 1.0)
        age = t_s - t_k
        x = xb + uc * age
        grow, fade = age / self.ramp_s, (x - self.taper_start_px) / self.taper_length_px
        g0 = sign * self.circulation_px2_s
        gamma = g0 * smoothstep(grow) * (1.0 - smoothstep(fade))
        dgamma = g0 * (
            smoothstep_slope(grow) / self.ramp_s * (1.0 - smoothstep(fade))
            - smoothstep(grow) * smoothstep_slope(fade) * uc / self.taper_length_px
        )
        # Unborn vortices (age < 0) hold no strength; their cores are given sigma_0 (never read
        # with a strength) rather than a negative square.
        core2 = self.core_px**2 + 4.0 * self.nu_px2_s * np.maximum(age, 0.0)
        return _Vortices(
            x=x,
            y=self.center_y_px - sign * 0.5 * self.row_gap_px,
            dx_dt=np.full(len(k), uc),
            dy_dt=np.zeros(len(k)),
            gamma=gamma,
            dgamma_dt=dgamma,
            core2=core2,
            dcore2_dt=np.full(len(k), 4.0 * self.nu_px2_s),
        )

    def vortices(self, t_s: float) -> _Vortices:
        """Every vortex of the field at ``t_s`` and its two images, as one set (K,): the street's
        Lamb-Oseen vortices, then the point images at the inverse points, then those at the
        centre."""
        street = self._street(t_s)
        d = (street.x - self.center_x_px) + 1j * (street.y - self.center_y_px)
        r2 = self.radius_px**2
        inverse = self.center_x_px + 1j * self.center_y_px + r2 / np.conj(d)
        # The inverse point moves as its vortex does: d(R^2 / conj(d))/dt = -R^2 conj(d')/conj(d)^2.
        moving = -r2 * np.conj(street.dx_dt + 1j * street.dy_dt) / np.conj(d) ** 2
        n = len(street.x)
        zeros = np.zeros(n)
        return _Vortices(
            x=np.concatenate([street.x, inverse.real, np.full(n, self.center_x_px)]),
            y=np.concatenate([street.y, inverse.imag, np.full(n, self.center_y_px)]),
            dx_dt=np.concatenate([street.dx_dt, moving.real, zeros]),
            dy_dt=np.concatenate([street.dy_dt, moving.imag, zeros]),
            gamma=np.concatenate([street.gamma, -street.gamma, street.gamma]),
            dgamma_dt=np.concatenate([street.dgamma_dt, -street.dgamma_dt, street.dgamma_dt]),
            core2=np.concatenate([street.core2, zeros, zeros]),
            dcore2_dt=np.concatenate([street.dcore2_dt, zeros, zeros]),
        )

    # --- the field --------------------------------------------------------------------------------

    def velocity(self, x: np.ndarray, y: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(u, v) in px/s at positions (x, y) px (arrays of one shape) at time ``t_s``."""
        return self._field(x, y, t_s, derivatives=False)[:2]

    def acceleration(self, x: np.ndarray, y: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The material acceleration (a_x, a_y) = du/dt + (u . grad) u in px/s^2 at (x, y) px
        at ``t_s``, every derivative analytic."""
        u, v, ux, uy, vx, vy, ut, vt = self._field(x, y, t_s, derivatives=True)
        return ut + u * ux + v * uy, vt + u * vx + v * vy

    def gradient(self, x: np.ndarray, y: np.ndarray, t_s: float) -> tuple[np.ndarray, ...]:
        """(du/dx, du/dy, dv/dx, dv/dy) in 1/s and (du/dt, dv/dt) in px/s^2 at (x, y) px."""
        return self._field(x, y, t_s, derivatives=True)[2:]

    def _field(self, x, y, t_s: float, *, derivatives: bool):
        x, y = np.broadcast_arrays(np.asarray(x, np.float64), np.asarray(y, np.float64))
        shape = x.shape
        x, y = x.reshape(-1, 1), y.reshape(-1, 1)
        # The potential flow: u - i v = U (1 - R^2 / Z^2), Z = z - z_c.
        big_z = (x[:, 0] - self.center_x_px) + 1j * (y[:, 0] - self.center_y_px)
        r2, speed = self.radius_px**2, self.u_inf_px_s
        w = speed * (1.0 - r2 / big_z**2)
        u, v = w.real.copy(), -w.imag
        vort = self.vortices(t_s)
        dx, dy = x - vort.x, y - vort.y  # (N, K)
        q = dx * dx + dy * dy
        g, g_q, g_core2 = _kernels(q, vort.core2)
        gam = vort.gamma
        u += np.sum(-gam * g * dy, axis=1)
        v += np.sum(gam * g * dx, axis=1)
        if not derivatives:
            return u.reshape(shape), v.reshape(shape)
        # Each vortex's u = -Gamma g(q) dy, v = Gamma g(q) dx, q = dx^2 + dy^2.
        cu_x = -gam * g_q * 2.0 * dx * dy
        cu_y = -gam * (g + g_q * 2.0 * dy * dy)
        cv_x = gam * (g + g_q * 2.0 * dx * dx)
        cv_y = -cu_x
        # At a fixed point: the strength's and the core's rates, and the vortex moving (the
        # contribution depends on x - x_k, so moving it by dx_k is moving the point by -dx_k).
        cu_t = (
            -vort.dgamma_dt * g * dy
            - gam * g_core2 * vort.dcore2_dt * dy
            - (vort.dx_dt * cu_x + vort.dy_dt * cu_y)
        )
        cv_t = (
            vort.dgamma_dt * g * dx
            + gam * g_core2 * vort.dcore2_dt * dx
            - (vort.dx_dt * cv_x + vort.dy_dt * cv_y)
        )
        # The potential flow's gradient: d(u - i v)/dz = 2 U R^2 / Z^3 = du/dx - i dv/dx.
        dw = 2.0 * speed * r2 / big_z**3
        ux = dw.real + cu_x.sum(axis=1)
        vx = -dw.imag + cv_x.sum(axis=1)
        uy = -dw.imag + cu_y.sum(axis=1)  # irrotational there: du/dy = dv/dx
        vy = -dw.real + cv_y.sum(axis=1)
        out = (u, v, ux, uy, vx, vy, cu_t.sum(axis=1), cv_t.sum(axis=1))
        return tuple(a.reshape(shape) for a in out)

    def rk4_step(self, x: np.ndarray, y: np.ndarray, t_s: float, h_s: float) -> tuple[np.ndarray, np.ndarray]:
        """One classical Runge-Kutta step of ``h_s`` s from ``t_s`` for positions (x, y) px; new
        arrays."""
        u1, v1 = self.velocity(x, y, t_s)
        u2, v2 = self.velocity(x + 0.5 * h_s * u1, y + 0.5 * h_s * v1, t_s + 0.5 * h_s)
        u3, v3 = self.velocity(x + 0.5 * h_s * u2, y + 0.5 * h_s * v2, t_s + 0.5 * h_s)
        u4, v4 = self.velocity(x + h_s * u3, y + h_s * v3, t_s + h_s)
        sixth = h_s / 6.0
        return x + sixth * (u1 + 2.0 * u2 + 2.0 * u3 + u4), y + sixth * (v1 + 2.0 * v2 + 2.0 * v3 + v4)


def _kernels(q: np.ndarray, core2: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """g(q), dg/dq and dg/d(sigma^2) of each vortex at squared distances ``q`` (N, K) px^2: for a
    Lamb-Oseen core of sigma^2 = ``core2`` (K,) g = (1 - exp(-q / sigma^2)) / (2 pi q), for a
    point vortex (``core2`` 0) g = 1 / (2 pi q)."""
    two_pi = 2.0 * np.pi
    cored = core2 > 0
    s = np.where(cored, core2, 1.0)
    a = q / s
    with np.errstate(divide="ignore", invalid="ignore"):
        decay = -np.expm1(-a)  # 1 - exp(-a)
        g_core = decay / (two_pi * q)
        g_q_core = (a * np.exp(-a) - decay) / (two_pi * q * q)
        g_point = 1.0 / (two_pi * q)
        g_q_point = -1.0 / (two_pi * q * q)
    near = a < _SERIES_BELOW  # the closed forms cancel there: their series
    g_core = np.where(near, (1.0 - 0.5 * a) / (two_pi * s), g_core)
    g_q_core = np.where(near, -(1.0 - 2.0 * a / 3.0) / (4.0 * np.pi * s * s), g_q_core)
    g = np.where(cored, g_core, g_point)
    g_q = np.where(cored, g_q_core, g_q_point)
    g_core2 = np.where(cored, -np.exp(-a) / (two_pi * s * s), 0.0)
    return g, g_q, g_core2
