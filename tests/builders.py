"""Hand-built test data: tiny event streams and ground-truth tables with known content (fixed seeds)."""

from __future__ import annotations

import importlib
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd

from stella_bench import EventStream

WIDTH, HEIGHT = 64, 48
DURATION_S = 0.05


def make_events(
    n: int = 2000,
    seed: int = 0,
    width: int = WIDTH,
    height: int = HEIGHT,
    duration_us: int = int(DURATION_S * 1e6),
) -> EventStream:
    """Uniformly random events, sorted by t, with repeated timestamps (as real streams have)."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, duration_us, n))
    return EventStream(
        x=rng.integers(0, width, n),
        y=rng.integers(0, height, n),
        t=t,
        p=rng.integers(0, 2, n),
        width=width,
        height=height,
    )


def make_ground_truth(n_tracks: int = 3, n_samples: int = 20, rate_hz: float = 1000.0) -> pd.DataFrame:
    """Particles at constant velocity: x = x0 + u t, y = y0 + v t, sampled at ``rate_hz``."""
    t = np.arange(n_samples) / rate_hz
    rows = []
    for k in range(n_tracks):
        u, v = 100.0 * (k + 1), -50.0 * k
        rows.append(
            pd.DataFrame(
                {
                    "track_id": np.full(n_samples, k, np.int64),
                    "t": t,
                    "x": 10.0 + 5 * k + u * t,
                    "y": 20.0 + v * t,
                    "u": np.full(n_samples, u),
                    "v": np.full(n_samples, v),
                    "z": np.full(n_samples, 0.01 * k),
                    "w": np.zeros(n_samples),
                    "sigma_px": np.full(n_samples, 1.5),
                    "peak": np.full(n_samples, 200.0),
                    "visible": (np.arange(n_samples) % 5) != 0,
                }
            )
        )
    return pd.concat(rows, ignore_index=True)


ATTRS = {
    "duration_s": DURATION_S,
    "peak_velocity_px_s": 600.0,
    "gt_rate_hz": 1000.0,
    "generator": "hand-built",
    "generator_version": "0",
    "params": {"n_particles": 3, "nested": {"a": [1, 2]}},
    "seed": 7,
    "split": "test",
}


def linear_track(
    track_id: int,
    n: int,
    *,
    x0: float = 10.0,
    y0: float = 10.0,
    u: float = 0.0,
    v: float = 0.0,
    k0: int = 0,
    dt: float = 1e-3,
) -> pd.DataFrame:
    """A track at constant velocity (u, v) px/s sampled at t = k dt for k = k0 .. k0 + n - 1."""
    t = (k0 + np.arange(n)) * dt
    return pd.DataFrame(
        {
            "track_id": np.full(n, track_id, np.int64),
            "t": t,
            "x": x0 + u * (t - k0 * dt),
            "y": y0 + v * (t - k0 * dt),
            "u": np.full(n, float(u)),
            "v": np.full(n, float(v)),
        }
    )


def as_truth(tracks: pd.DataFrame, visible=True) -> pd.DataFrame:
    """Ground truth from a track table: z = w = 0, sigma 1.5 px, peak 100, ``visible`` as given."""
    n = len(tracks)
    return tracks.assign(
        z=np.zeros(n),
        w=np.zeros(n),
        sigma_px=np.full(n, 1.5),
        peak=np.full(n, 100.0),
        visible=np.broadcast_to(np.asarray(visible, bool), (n,)).copy(),
    )


def tracks(*parts: pd.DataFrame) -> pd.DataFrame:
    """Concatenate track tables."""
    return pd.concat(parts, ignore_index=True)


def install_package(
    folder: Path, monkeypatch, module: str, source: str, entry_points: str, *, rescan=()
) -> Path:
    """Install ``source`` as the module ``module`` of a distribution in ``folder`` whose entry points
    are ``entry_points`` (the text of its entry_points.txt), as pip would, on ``sys.path`` for this
    test; each registry of ``rescan`` forgets what it scanned. Both are restored after the test.
    Returns the distribution's dist-info folder."""
    (folder / f"{module}.py").write_text(textwrap.dedent(source))
    dist = folder / f"{module}-0.1.dist-info"
    dist.mkdir()
    name = module.replace("_", "-")
    (dist / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(entry_points)
    monkeypatch.syspath_prepend(str(folder))
    importlib.invalidate_caches()
    for registry in rescan:
        monkeypatch.setattr(registry, "_entries", {})
        monkeypatch.setattr(registry, "_scanned", False)
    return dist
