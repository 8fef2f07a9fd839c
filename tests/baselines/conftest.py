"""Streams for the baselines: moving spots through the ideal sensor's exact route (fixed seeds)."""

import pytest
from scenes import ideal_events, line_scene

WIDTH, HEIGHT = 128, 64
SIGMA = 0.92  # the abc preset's image size for a 35 um particle


def spot_events(scene, duration_s, **sensor):
    return ideal_events(scene, WIDTH, HEIGHT, duration_s, **sensor)


@pytest.fixture(scope="session")
def one_spot():
    """One spot along y = 30 from x = 10 at 500 px/s for 160 ms (0.5 px/ms, as in the ABC flow)."""
    speed, duration = 500.0, 0.16
    return spot_events(line_scene(speed, duration, x0=10.0, y0=30.0, sigma=SIGMA), duration), speed


@pytest.fixture(scope="session")
def two_spots():
    """Two spots 30 px apart moving in opposite directions."""
    duration = 0.12
    scene = line_scene([500.0, -400.0], duration, x0=[10.0, 110.0], y0=[15.0, 45.0], sigma=SIGMA)
    return spot_events(scene, duration)


@pytest.fixture(scope="session")
def crossing_spots():
    """Two spots whose paths cross at right angles at the same time (t = 60 ms, at (64, 32))."""
    duration = 0.12
    scene = line_scene(
        [500.0, 0.0], duration, x0=[34.0, 64.0], y0=[32.0, 2.0], vy_px_s=[0.0, 500.0], sigma=SIGMA
    )
    return spot_events(scene, duration)
