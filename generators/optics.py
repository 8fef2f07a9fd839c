"""Particle images: size (paper eq. 3), light-sheet intensity and pixel-integrated Gaussian spots.

A spot of peak irradiance I_p (DN) and standard deviation sigma (px) centred at (x, y) gives pixel
(i, j) the irradiance integrated over the pixel's unit area (pixel centres at integers):

    E_ij = I_p 2 pi sigma^2 P(i - x) P(j - y),   P(d) = (erf((d + 1/2) / (sqrt 2 sigma))
                                                      - erf((d - 1/2) / (sqrt 2 sigma))) / 2
"""

from __future__ import annotations

import numpy as np
from scipy.special import erf

__all__ = ["centred_peak_pixel", "light_sheet", "particle_sigma_px", "spot_profile"]


def particle_sigma_px(
    diameter_um: np.ndarray,
    p_r: np.ndarray,
    *,
    magnification: float,
    pixel_pitch_um: float,
    f_number: float,
    wavelength_um: float,
) -> np.ndarray:
    """Gaussian standard deviation in px of a particle image (paper eq. 3).

    sigma_px = sqrt(M^2 d_p^2 + d_opt^2) / A_S * p_r with d_opt = 2.44 (1 + M) f# lambda_L.
    """
    d_opt = 2.44 * (1 + magnification) * f_number * wavelength_um
    return np.sqrt((magnification * diameter_um) ** 2 + d_opt**2) / pixel_pitch_um * p_r


def light_sheet(z_px: np.ndarray, sheet_sigma_px: float) -> np.ndarray:
    """Relative peak intensity of a particle at height z (px) in a Gaussian light sheet."""
    return np.exp(-0.5 * (z_px / sheet_sigma_px) ** 2)


def spot_profile(d: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """P(d): share of a unit 1-D Gaussian of std ``sigma`` px falling on the pixel at offset d px."""
    s = np.sqrt(2.0) * sigma
    return 0.5 * (erf((d + 0.5) / s) - erf((d - 0.5) / s))


def centred_peak_pixel(peak: np.ndarray, sigma: np.ndarray, profile0: np.ndarray | None = None) -> np.ndarray:
    """Irradiance of the brightest pixel of a spot centred on a pixel (DN).

    ``profile0``: ``spot_profile(0, sigma)`` when the caller has it (the same values)."""
    if profile0 is None:
        profile0 = spot_profile(np.zeros_like(sigma), sigma)
    return peak * 2 * np.pi * sigma**2 * profile0**2
