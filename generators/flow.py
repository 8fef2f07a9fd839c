"""The STELLA paper's ABC-like vortex field (eq. 2) and its RK4 advection.

    u = A ( sin(2 pi z / lambda_z) + cos(2 pi y / lambda_xy) )
    v = A ( sin(2 pi x / lambda_xy) + cos(2 pi z / lambda_z) )
    w = A a ( sin(2 pi y / lambda_xy) + cos(2 pi x / lambda_xy) )

Positions in px, velocities in px/s. Each component depends only on the other two coordinates, so
the field is divergence free. The scene's z domain is periodic over ``z_range_px``; the field is
continuous where z wraps when that range holds a whole number of lambda_z (the abc presets: 12 px,
one period; the paper's printed 0.3 px, 40).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = ["AbcFlow"]


@dataclass(frozen=True)
class AbcFlow:
    """The field with one sequence's wavelengths (px), amplitude A (px/s) and factor a."""

    lambda_xy_px: float
    lambda_z_px: float
    amplitude_px_s: float
    a_z: float

    def velocity(
        self, x: np.ndarray, y: np.ndarray, z: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u, v, w) in px/s at positions (x, y, z) in px; arrays of any equal shape."""
        kxy, kz, amp = 2 * np.pi / self.lambda_xy_px, 2 * np.pi / self.lambda_z_px, self.amplitude_px_s
        x, y, z = np.broadcast_arrays(*(np.asarray(c, np.float64) for c in (x, y, z)))
        u, v, w = _velocity_array(
            np.ravel(x), np.ravel(y), np.ravel(z), kxy, kz, float(amp), float(amp * self.a_z)
        )
        return u.reshape(x.shape), v.reshape(x.shape), w.reshape(x.shape)

    def rk4_step(self, pos: np.ndarray, h: float) -> np.ndarray:
        """One classical Runge-Kutta step of ``h`` s for positions ``pos`` of shape (3, N) px
        (a new array)."""
        out = np.array(pos, np.float64, order="C", copy=True)
        self.step_in_place(out, h, np.full(3, -np.inf), np.full(3, np.inf))
        return out

    def step_in_place(self, pos: np.ndarray, h: float, lo: np.ndarray, hi: np.ndarray) -> bool:
        """`rk4_step` on ``pos`` (3, N) px, C-contiguous float64, in place; True when some
        particle ended outside the box [lo, hi) px (lo, hi: (3,))."""
        kxy, kz = 2 * np.pi / self.lambda_xy_px, 2 * np.pi / self.lambda_z_px
        return _rk4_in_place(pos, float(h), kxy, kz, float(self.amplitude_px_s), float(self.a_z), lo, hi)


@njit(cache=True)
def _velocity(x, y, z, kxy, kz, amp, amp_w):  # pragma: no cover - numba
    """eq. 2 at one point; ``amp_w`` = A a. The one formula of the field: `AbcFlow.velocity` and
    the integrator both evaluate it, so the ground truth's velocities and the RK4 stages agree to
    the bit."""
    return (
        amp * (np.sin(kz * z) + np.cos(kxy * y)),
        amp * (np.sin(kxy * x) + np.cos(kz * z)),
        amp_w * (np.sin(kxy * y) + np.cos(kxy * x)),
    )


@njit(cache=True)
def _velocity_array(x, y, z, kxy, kz, amp, amp_w):  # pragma: no cover - numba
    n = len(x)
    u, v, w = np.empty(n), np.empty(n), np.empty(n)
    for i in range(n):
        u[i], v[i], w[i] = _velocity(x[i], y[i], z[i], kxy, kz, amp, amp_w)
    return u, v, w


@njit(cache=True)
def _rk4_in_place(pos, h, kxy, kz, amp, a_z, lo, hi):  # pragma: no cover - numba
    """Classical RK4 over ``h`` s for every column of ``pos`` (3, N) px, in place; whether any
    particle ended outside [lo, hi).

    Numba because the scene takes 20 000 steps of a few hundred particles: numpy spent its time
    in the overhead of ~40 small array operations per step. Scalar IEEE arithmetic in numpy's
    order (``pos + (0.5 h) k1``, ``pos + (h / 6)(((k1 + 2 k2) + 2 k3) + k4)``), so the result is
    the array expression's to the bit."""
    half, sixth, amp_w = 0.5 * h, h / 6.0, amp * a_z
    left = False
    for i in range(pos.shape[1]):
        x, y, z = pos[0, i], pos[1, i], pos[2, i]
        u1, v1, w1 = _velocity(x, y, z, kxy, kz, amp, amp_w)
        u2, v2, w2 = _velocity(x + half * u1, y + half * v1, z + half * w1, kxy, kz, amp, amp_w)
        u3, v3, w3 = _velocity(x + half * u2, y + half * v2, z + half * w2, kxy, kz, amp, amp_w)
        u4, v4, w4 = _velocity(x + h * u3, y + h * v3, z + h * w3, kxy, kz, amp, amp_w)
        pos[0, i] = x + sixth * (((u1 + 2.0 * u2) + 2.0 * u3) + u4)
        pos[1, i] = y + sixth * (((v1 + 2.0 * v2) + 2.0 * v3) + v4)
        pos[2, i] = z + sixth * (((w1 + 2.0 * w2) + 2.0 * w3) + w4)
        for c in range(3):
            if pos[c, i] < lo[c] or pos[c, i] >= hi[c]:
                left = True
    return left
