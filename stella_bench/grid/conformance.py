"""The conformance kit: what every detector, tracker, filter and pipeline must do, as checks a
plugin's own tests call.

``check_detector(MyDetector)`` and ``check_tracker(MyTracker, MyDetector())`` raise
``AssertionError`` with a message naming what failed. The streams are exact: spots moving at
constant velocity through the generator's ideal sensor (no noise, no mismatch, no low-pass) on
the analytic route, so the expectations follow from the motion alone.

- a detector declares itself (``name``, ``description``, a ``Params`` dataclass whose every
  field has a unit and a description, and whose tuning ranges hold the defaults and accept their
  ends), finds nothing in an empty stream, one cluster for one
  spot (it links across windows), two for two spots, and at most one in 3000 scattered events;
- a tracker declares itself, returns no rows for no clusters, and follows one spot at 500 px/s:
  the median position error along the path and the median velocity error within tolerances; in a
  grid cell, where the tables trackers share are computed once and read back, its tracks are the
  same bit for bit;
- a filter declares itself, returns no rows for no tracks, keeps every sample of a field of
  particles in uniform motion (a grid of 50 at 200 px/s, sampled every ms), and returns rows of its
  input only, unchanged;
- a pipeline declares itself and its inputs, finds at most one track where no particle is, follows
  one spot at 500 px/s in one track within the same tolerances, and keeps two spots apart. It is
  given what it declares: the spot's ideal events and what the generator's high-speed camera
  records of it (the paper's 700 Hz setting with its noise, seed 0).
"""

from __future__ import annotations

import dataclasses
import tempfile
from typing import Any

import numpy as np
import pandas as pd

from stella_bench.data.events import EventStream
from stella_bench.data.schema import CLUSTER_COLUMNS, TRACK_COLUMNS, empty_table
from stella_bench.grid.plugins import INPUTS, Detector, Filter, Pipeline, SequenceInput, Tracker
from stella_bench.grid.search_space import declared_space
from stella_bench.grid.shared import sharing

__all__ = [
    "check_detector",
    "check_filter",
    "check_pipeline",
    "check_sharing",
    "check_tracker",
    "ideal_events",
    "line_scene",
    "noise_events",
    "spot_events",
    "spot_sequence",
    "uniform_tracks",
]

WIDTH_PX, HEIGHT_PX = 128, 64
#: The abc preset's image size for a 35 um particle.
SIGMA_PX = 0.92


def line_scene(
    speed_px_s, duration_s: float, *, x0=5.0, y0=16.0, vy_px_s=0.0, sigma: float = 1.2, n_samples: int = 2001
):
    """Particles moving in straight lines at constant velocity (a `Scene` for the generator's
    routes): one per entry of ``speed_px_s`` (x velocity, px/s), ``x0``, ``y0`` (px), ``vy_px_s``
    (scalars broadcast), sampled ``n_samples`` times over ``duration_s``."""
    from stella_bench.generators.scene import Scene

    u, x0, y0, v = np.broadcast_arrays(
        *(np.atleast_1d(np.asarray(a, float)) for a in (speed_px_s, x0, y0, vy_px_s))
    )
    t = np.linspace(0.0, duration_s, n_samples)
    pos = np.zeros((n_samples, len(u), 3))
    pos[:, :, 0] = x0 + u * t[:, None]
    pos[:, :, 1] = y0 + v * t[:, None]
    track = np.broadcast_to(np.arange(len(u)), (n_samples, len(u))).copy()
    return Scene(t, pos, track, np.full(len(u), sigma), np.full(len(u), 35.0), None, {})


#: The kit's scenes keep the 20 DN background their tolerances were set on: a plugin's
#: conformance does not move when a data set's illumination is calibrated (generator 0.4.0's
#: default is 5 DN).
SCENE_BACKGROUND_DN = 20.0


def ideal_events(scene, width: int, height: int, duration_s: float, **sensor) -> EventStream:
    """A scene's events through the ideal sensor's exact route (seed 0), ``width`` x ``height`` px,
    over a `SCENE_BACKGROUND_DN` background; ``sensor`` overrides the DVS's parameters (and the
    background)."""
    from stella_bench.generators.dvs import SensorConfig
    from stella_bench.generators.params import resolve_params
    from stella_bench.generators.routes import analytic_events

    params = resolve_params(
        {
            "width_px": width,
            "height_px": height,
            "duration_s": duration_s,
            "route": "analytic",
            "sensor": "ideal",
            "background": SCENE_BACKGROUND_DN,
            **sensor,
        }
    )
    config = SensorConfig.from_params(params, width, height)
    return analytic_events(scene, params, config, np.random.default_rng(0))


def spot_events(
    x0_px, y0_px, u_px_s, duration_s: float, *, v_px_s=0.0, sigma_px: float = SIGMA_PX
) -> EventStream:
    """Events of spots moving in straight lines at constant velocity, one per entry of the
    (broadcast) arguments, through the ideal sensor's exact route on a 128 x 64 px sensor (seed 0)."""
    scene = line_scene(u_px_s, duration_s, x0=x0_px, y0=y0_px, vy_px_s=v_px_s, sigma=sigma_px)
    return ideal_events(scene, WIDTH_PX, HEIGHT_PX, duration_s)


def spot_sequence(
    x0_px,
    y0_px,
    u_px_s,
    duration_s: float,
    *,
    v_px_s=0.0,
    sigma_px: float = SIGMA_PX,
    inputs=("events", "camera"),
    camera: str = "paper-700",
) -> SequenceInput:
    """What a pipeline sees of spots moving at constant velocity (the arguments of `spot_events`) on
    the 128 x 64 px sensor: their ideal events and/or the frames of the generator's high-speed
    camera (``camera``: a camera alias, noise on, seed 0), as ``inputs`` asks."""
    from stella_bench.generators.camera import HighSpeedCamera
    from stella_bench.generators.params import resolve_params

    scene = line_scene(u_px_s, duration_s, x0=x0_px, y0=y0_px, vy_px_s=v_px_s, sigma=sigma_px)
    given = {}
    if "events" in inputs:
        given["events"] = ideal_events(scene, WIDTH_PX, HEIGHT_PX, duration_s)
    if "camera" in inputs:
        params = resolve_params(
            {"width_px": WIDTH_PX, "height_px": HEIGHT_PX, "duration_s": duration_s, "camera": camera}
        )
        recording = HighSpeedCamera().record(scene, params, np.random.default_rng(0))
        given.update(camera_frames=recording.frames, camera_t_us=recording.t_us, camera_attrs=recording.attrs)
    return SequenceInput("spots", WIDTH_PX, HEIGHT_PX, duration_s, **given)


def noise_events(n: int = 3000, duration_us: int = 100_000, seed: int = 1) -> EventStream:
    """``n`` events scattered uniformly over the 128 x 64 px sensor and ``duration_us``: no
    particle anywhere."""
    rng = np.random.default_rng(seed)
    return EventStream(
        rng.integers(0, WIDTH_PX, n),
        rng.integers(0, HEIGHT_PX, n),
        np.sort(rng.integers(0, duration_us, n)),
        rng.integers(0, 2, n),
        WIDTH_PX,
        HEIGHT_PX,
    )


def _check_declaration(cls: type, base: type, kind: str) -> None:
    assert isinstance(cls, type) and issubclass(cls, base), f"{cls!r} is not a {base.__name__} subclass"
    assert isinstance(cls.name, str) and cls.name, f"{kind} {cls.__name__} has no name"
    assert cls.description, f"{kind} {cls.name!r} has no one-line description"
    assert dataclasses.is_dataclass(cls.Params), f"{kind} {cls.name!r}: Params is not a dataclass"
    for field in cls.describe():
        assert field["description"], f"{kind} {cls.name!r}: parameter {field['name']!r} has no description"
        assert "unit" in field, f"{kind} {cls.name!r}: parameter {field['name']!r} has no unit"
    _check_search_space(cls, kind)


def _check_search_space(cls: type, kind: str) -> None:
    """Each declared tuning range (`stella_bench.grid.search_space`) can be searched, holds the
    parameter's default, and its ends (or each choice) make valid parameters."""
    try:
        space = declared_space(cls.Params)
    except ValueError as exc:
        raise AssertionError(f"{kind} {cls.name!r}: {exc}") from None
    defaults = {f.name: f.default for f in dataclasses.fields(cls.Params)}
    for name, r in space.items():
        values = list(r.choices) if r.choices is not None else [r.low, r.high]
        if r.choices is not None:
            assert defaults[name] in r.choices, f"{kind} {cls.name!r}: default of {name!r} is not a choice"
        else:
            assert r.low <= defaults[name] <= r.high, (
                f"{kind} {cls.name!r}: default {defaults[name]!r} of {name!r} lies outside its range "
                f"{r.low!r}..{r.high!r}"
            )
        for value in values:
            try:
                cls.Params(**{name: value})
            except (ValueError, TypeError) as exc:
                raise AssertionError(
                    f"{kind} {cls.name!r}: {name}={value!r}, an end of its tuning range, is refused: {exc}"
                ) from None


def check_detector(cls: type[Detector], **params: Any) -> None:
    """Check a detector class (instantiated with ``params``) against the contract."""
    _check_declaration(cls, Detector, "detector")
    detector = cls(**params)
    assert len(detector.run(EventStream.empty(WIDTH_PX, HEIGHT_PX))) == 0, "clusters in an empty stream"
    one = detector.run(spot_events(10.0, 30.0, 500.0, 0.16))["cluster_id"].nunique()
    assert one == 1, (
        f"one spot crossing for 160 ms gave {one} cluster ids; a detector links its windows' clusters "
        "into one id per particle (the contract in stella_bench/grid/plugins.py)"
    )
    two = detector.run(spot_events([10.0, 110.0], [15.0, 45.0], [500.0, -400.0], 0.12))
    assert two["cluster_id"].nunique() == 2, f"two spots gave {two['cluster_id'].nunique()} cluster ids"
    found = detector.run(noise_events())["cluster_id"].nunique()
    assert found <= 1, f"3000 scattered noise events gave {found} clusters"


def _check_following(tracks, speed: float, position_tol_px: float, velocity_tol: float, y_px: float = 30.0):
    """Median position and velocity errors of ``tracks`` along the path x = 10 + speed t, y = y_px,
    away from where the spot enters and leaves; returns the track ids seen along it."""
    x_true = 10.0 + speed * tracks["t"].to_numpy()
    inside = (x_true > 20) & (x_true < 80)
    assert inside.sum() > 20, f"only {int(inside.sum())} track samples along the spot's path"
    error = np.hypot(tracks["x"].to_numpy()[inside] - x_true[inside], tracks["y"].to_numpy()[inside] - y_px)
    assert np.median(error) < position_tol_px, f"median position error {np.median(error):.3f} px"
    du = np.median(np.abs(tracks["u"].to_numpy()[inside] - speed))
    dv = np.median(np.abs(tracks["v"].to_numpy()[inside]))
    assert max(du, dv) < velocity_tol * speed, f"median velocity error {max(du, dv):.1f} px/s at {speed} px/s"
    return set(tracks["track_id"].to_numpy()[inside].tolist())


def check_pipeline(
    cls: type[Pipeline], *, position_tol_px: float = 0.5, velocity_tol: float = 0.05, **params: Any
) -> None:
    """Check a pipeline class (with ``params``) against the contract: no more than one track where
    no particle is; one spot at 500 px/s along y = 30 px followed in one track, median position
    error below ``position_tol_px`` and median velocity error below ``velocity_tol`` of the speed;
    two spots in two tracks. Each sequence holds the inputs the pipeline declares."""
    _check_declaration(cls, Pipeline, "pipeline")
    inputs = tuple(cls.inputs)
    assert inputs and set(inputs) <= set(INPUTS), f"pipeline {cls.name!r} declares inputs {inputs}"
    pipeline = cls(**params)
    nothing = pipeline.run(spot_sequence(-100.0, -100.0, 0.0, 0.05, inputs=inputs))
    assert nothing["track_id"].nunique() <= 1, f"{nothing['track_id'].nunique()} tracks where no particle is"
    speed = 500.0
    tracks = pipeline.run(spot_sequence(10.0, 30.0, speed, 0.16, inputs=inputs))
    ids = _check_following(tracks, speed, position_tol_px, velocity_tol)
    assert len(ids) == 1, f"one spot crossing for 160 ms gave {len(ids)} tracks along its path"
    two = pipeline.run(spot_sequence([10.0, 110.0], [15.0, 45.0], [500.0, -400.0], 0.12, inputs=inputs))
    assert two["track_id"].nunique() == 2, f"two spots gave {two['track_id'].nunique()} tracks"


def check_tracker(
    cls: type[Tracker],
    detector: Detector,
    *,
    position_tol_px: float = 1.0,
    velocity_tol: float = 0.05,
    **params: Any,
) -> None:
    """Check a tracker class (with ``params``) on ``detector``'s clusters of one spot moving at
    500 px/s along y = 30 px: median position error below ``position_tol_px`` and median velocity
    error below ``velocity_tol`` of the speed, away from where the spot enters and leaves."""
    _check_declaration(cls, Tracker, "tracker")
    tracker = cls(**params)
    assert len(tracker.run(empty_table(CLUSTER_COLUMNS), None)) == 0, "tracks from no clusters"
    speed = 500.0
    events = spot_events(10.0, 30.0, speed, 0.16)
    clusters = detector.run(events)
    tracks = tracker.run(clusters, events)
    _check_following(tracks, speed, position_tol_px, velocity_tol)
    check_sharing(tracker, clusters, events, tracks)


def check_sharing(tracker: Tracker, clusters, events, tracks) -> None:
    """A tracker's tracks in a grid cell, where the tables it shares (`stella_bench.grid.shared`)
    are computed by the first cell and read by the others, equal ``tracks``, its tracks of
    ``clusters`` outside one, bit for bit."""
    with tempfile.TemporaryDirectory() as folder:
        for cell in ("computes", "reads"):
            with sharing(folder):
                again = tracker.run(clusters, events)
            try:
                pd.testing.assert_frame_equal(again, tracks, check_exact=True)
            except AssertionError as exc:
                message = f"the tracks of a grid cell that {cell} its shared tables differ: {exc}"
                raise AssertionError(message) from None


def uniform_tracks(
    n_x: int = 10,
    n_y: int = 5,
    *,
    spacing_px: float = 20.0,
    u_px_s: float = 200.0,
    v_px_s: float = 50.0,
    n_samples: int = 21,
    dt_s: float = 1e-3,
) -> pd.DataFrame:
    """Tracks (`TRACK_COLUMNS`) of a grid of ``n_x`` x ``n_y`` particles ``spacing_px`` apart, all
    moving at (``u_px_s``, ``v_px_s``), each sampled every ``dt_s`` with exact positions: a field in
    which no sample is an outlier of any kind."""
    t = np.arange(n_samples) * dt_s
    parts = []
    for k, (i, j) in enumerate(np.ndindex(n_x, n_y)):
        x0, y0 = 10.0 + i * spacing_px, 10.0 + j * spacing_px
        parts.append(
            pd.DataFrame(
                {"track_id": k, "t": t, "x": x0 + u_px_s * t, "y": y0 + v_px_s * t, "u": u_px_s, "v": v_px_s}
            )
        )
    table = pd.concat(parts, ignore_index=True)
    return table.astype({c.name: c.dtype for c in TRACK_COLUMNS})


def check_filter(cls: type[Filter], **params: Any) -> None:
    """Check a filter class (with ``params``) against the contract: it declares itself, returns no
    rows for no tracks, keeps every sample of `uniform_tracks`, and returns rows of its input only,
    each unchanged (a filter removes; it never moves a sample or adds one)."""
    _check_declaration(cls, Filter, "filter")
    flt = cls(**params)
    assert len(flt.run(empty_table(TRACK_COLUMNS))) == 0, "tracks from no tracks"
    clean = uniform_tracks()
    kept = flt.run(clean)
    assert len(kept) == len(clean), (
        f"{len(clean) - len(kept)} of {len(clean)} samples of uniform motion removed"
    )
    odd = clean.copy()
    odd.loc[odd.index[len(odd) // 2], "u"] += 1000.0  # one sample far off: whatever it does with it
    out = flt.run(odd)
    assert out.index.isin(odd.index).all(), "rows that are not the input's"
    try:
        pd.testing.assert_frame_equal(out, odd.loc[out.index])
    except AssertionError as exc:
        raise AssertionError(f"a kept sample was changed: {exc}") from None
