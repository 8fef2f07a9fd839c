"""The learned detectors: training, accuracy on an analytic case, determinism, no detection cap,
the model-file and exported-model contracts."""

import shutil

import numpy as np
import pandas as pd
import pytest
from scenes import circle_scene, ideal_events
from stella_bench.baselines.image import match_hungarian
from stella_bench.baselines.learned.model_file import read_model, shipped_model
from stella_bench.baselines.learned.training import recipe_for, train

from stella_bench.cli import main
from stella_bench.grid.registry import DETECTORS, TRACKERS

LEARNED = ("heatmap", "recurrent")
#: A recipe small enough for a test: a few seconds per training.
QUICK = {"epochs": 3, "steps_per_epoch": 15, "batch": 8, "clips_per_sequence": 20, "val_clips": 16}


def spot_errors(clusters, speed=500.0, x0=10.0, y0=30.0):
    """Distance of each detection (kind 'points') from the spot moving along y = y0, px."""
    pts = clusters[clusters["kind"] == "points"]
    x_true = x0 + speed * pts["t"].to_numpy()
    inside = (x_true > 20) & (x_true < 80)  # away from where the spot enters and leaves
    return np.hypot(pts["x"].to_numpy() - x_true, pts["y"].to_numpy() - y0)[inside]


def test_training_lowers_the_validation_loss(tiny_dataset, tmp_path):
    result = train(
        "heatmap", tiny_dataset, tmp_path / "m.npz", recipe=recipe_for("heatmap", QUICK), progress=False
    )
    val = [h["val_loss"] for h in result.history]
    assert len(val) == 3 and min(val[1:]) < val[0]
    model = read_model(result.path)
    assert model.recipe["best_val_loss"] == min(val)
    assert model.recipe["training"]["steps_per_epoch"] == 15  # the recipe travels with the weights
    assert model.recipe["dataset"]["train"] == ["seq_000"] and model.recipe["dataset"]["val"] == ["seq_001"]


def test_the_recurrent_network_trains_too(tiny_dataset, tmp_path):
    quick = {**QUICK, "clip_windows": 3, "warmup_windows": 1, "batch": 2}
    result = train(
        "recurrent", tiny_dataset, tmp_path / "r.npz", recipe=recipe_for("recurrent", quick), progress=False
    )
    val = [h["val_loss"] for h in result.history]
    assert min(val[1:]) < val[0]


def test_training_is_deterministic_and_resumes_to_the_same_weights(tiny_dataset, tmp_path):
    recipe = recipe_for("heatmap", {**QUICK, "patience": 0})
    a = train("heatmap", tiny_dataset, tmp_path / "a.npz", recipe=recipe, progress=False)
    b = train("heatmap", tiny_dataset, tmp_path / "b.npz", recipe=recipe, progress=False)
    assert a.path.read_bytes() == b.path.read_bytes()
    # Stop after one epoch, as an interrupted run would, and resume.
    from stella_bench.baselines.learned import training

    calls = {"n": 0}
    original = training._save_checkpoint

    def save_then_stop(*args, **kwargs):
        original(*args, **kwargs)
        calls["n"] += 1
        if calls["n"] == 1:
            raise KeyboardInterrupt

    training._save_checkpoint = save_then_stop
    try:
        with pytest.raises(KeyboardInterrupt):
            train("heatmap", tiny_dataset, tmp_path / "c.npz", recipe=recipe, progress=False)
    finally:
        training._save_checkpoint = original
    assert (tmp_path / "c.npz.checkpoint.npz").is_file() and not (tmp_path / "c.npz").exists()
    c = train("heatmap", tiny_dataset, tmp_path / "c.npz", recipe=recipe, progress=False)
    assert c.resumed_from == 1
    assert c.path.read_bytes() == a.path.read_bytes()
    assert not (tmp_path / "c.npz.checkpoint.npz").exists()


def test_a_checkpoint_of_another_recipe_is_refused(tiny_dataset, tmp_path):
    from stella_bench.baselines.learned import training

    original = training._save_checkpoint

    def stop(*args, **kwargs):
        original(*args, **kwargs)
        raise KeyboardInterrupt

    training._save_checkpoint = stop
    try:
        with pytest.raises(KeyboardInterrupt):
            train(
                "heatmap",
                tiny_dataset,
                tmp_path / "m.npz",
                recipe=recipe_for("heatmap", QUICK),
                progress=False,
            )
    finally:
        training._save_checkpoint = original
    with pytest.raises(ValueError, match="checkpoint of another training"):
        train(
            "heatmap", tiny_dataset, tmp_path / "m.npz", recipe=recipe_for("heatmap", {**QUICK, "lr": 1e-3})
        )


def test_a_model_trained_on_abc_ci_finds_a_moving_spot_within_half_a_pixel(abc_ci_heatmap, one_spot_events):
    clusters = DETECTORS.get("heatmap")(model=str(abc_ci_heatmap.path)).run(one_spot_events)
    error = spot_errors(clusters)
    assert len(error) > 20
    assert np.median(error) < 0.5


@pytest.mark.parametrize("name", LEARNED)
def test_the_shipped_weights_find_the_spot_within_half_a_pixel(name, one_spot_events):
    error = spot_errors(DETECTORS.get(name)().run(one_spot_events))
    assert len(error) > 20 and np.median(error) < 0.5


#: A spot on a circle of 50 px at 600 px/s (the curvature and speed of the ABC flow's cells), 0.2 s.
CIRCLE = {"speed_px_s": 600.0, "radius_px": 50.0, "duration_s": 0.2, "centre": (64.0, 64.0)}


def circle_errors(table):
    """Distance of each row (t s, x, y px) from the `CIRCLE` spot at its time, after 20 ms."""
    t = table["t"].to_numpy()
    angle = CIRCLE["speed_px_s"] / CIRCLE["radius_px"] * t
    x = CIRCLE["centre"][0] + CIRCLE["radius_px"] * np.cos(angle)
    y = CIRCLE["centre"][1] + CIRCLE["radius_px"] * np.sin(angle)
    return np.hypot(table["x"].to_numpy() - x, table["y"].to_numpy() - y)[t > 0.02]


@pytest.fixture(scope="module")
def learned_circle():
    events = ideal_events(circle_scene(**CIRCLE), 128, 128, CIRCLE["duration_s"])
    return events, {name: DETECTORS.get(name)().run(events) for name in LEARNED}


@pytest.mark.parametrize("name", LEARNED)
def test_every_tracker_keeps_the_detections_accuracy_on_the_moving_spot(name, one_spot_events):
    clusters = DETECTORS.get(name)().run(one_spot_events)
    detected = np.median(spot_errors(clusters))
    for tracker in TRACKERS.names():
        tracks = TRACKERS.get(tracker)().run(clusters, one_spot_events)
        x_true = 10.0 + 500.0 * tracks["t"].to_numpy()
        inside = (x_true > 20) & (x_true < 80)
        error = np.hypot(tracks["x"].to_numpy() - x_true, tracks["y"].to_numpy() - 30.0)[inside]
        assert inside.sum() > 20 and np.median(error) <= detected + 0.1, (tracker, np.median(error), detected)


@pytest.mark.parametrize("tracker", TRACKERS.names())
@pytest.mark.parametrize("name", LEARNED)
def test_every_tracker_keeps_the_detections_accuracy_on_a_curved_path(name, tracker, learned_circle):
    # The detections sit on the spot (trained on the truth); a tracker may smooth them but must not
    # blur them: its median error stays within 0.1 px of the detections' own. (STELLA's settings,
    # noise added per update with 1 px^2 per point and a spline stopped at 3 px RMSE, gave
    # 0.27-0.35 px on this path against recurrent's 0.11 px.)
    events, clusters = learned_circle
    detected = np.median(circle_errors(clusters[name][clusters[name]["kind"] == "points"]))
    tracks = TRACKERS.get(tracker)().run(clusters[name], events)
    error = circle_errors(tracks)
    assert len(error) > 50
    assert np.median(error) <= detected + 0.1, (np.median(error), detected)
    # Nothing to correct: the -corr twin gives the same tracks.
    if tracker.endswith("-corr"):
        plain = TRACKERS.get(tracker.removesuffix("-corr"))().run(clusters[name], events)
        pd.testing.assert_frame_equal(tracks, plain)


@pytest.mark.parametrize("name", LEARNED)
def test_inference_is_deterministic(name, one_spot_events):
    a = DETECTORS.get(name)().run(one_spot_events)
    b = DETECTORS.get(name)().run(one_spot_events)
    assert a.equals(b)


@pytest.mark.parametrize("name", LEARNED)
def test_a_thousand_particles_in_view_give_a_thousand_detections(name, thousand_spots):
    events, (x0, y0, u, v) = thousand_spots
    clusters = DETECTORS.get(name)(min_windows=1).run(events)
    pts = clusters[clusters["kind"] == "points"]
    checked = 0
    for t, rows in pts.groupby("t"):
        if not 4e-3 < t < 10e-3:  # once the pixels have seen the spots move, before the scene ends
            continue
        truth = np.column_stack([x0 + u * t, y0 + v * t])
        i_pred, i_true = match_hungarian(rows[["x", "y"]].to_numpy(), truth, 3.0)
        # No cap on the count: all but a few of the thousand are found (the networks' recall on
        # this scene is 99.2-100 %, depending on the weights), and each detection is a different
        # particle (3 px, under a fifth of the 16 px spacing; heatmap's worst percent sits at
        # 1.6-2.5 px on this out-of-distribution ideal-sensor scene), most within half a pixel.
        assert len(rows) >= 990, (t, len(rows))
        assert len(i_true) == len(rows)
        error = np.hypot(*(rows[["x", "y"]].to_numpy()[i_pred] - truth[i_true]).T)
        assert np.median(error) < 0.5
        checked += 1
    assert checked == 3


@pytest.mark.parametrize(
    ("name", "engine"),
    [
        ("heatmap", "sparse"),
        ("heatmap", "onnxruntime"),
        ("recurrent", "sparse"),
        ("recurrent", "onnxruntime"),
    ],
)
def test_every_engine_gives_torchs_detections(name, engine, thousand_spots):
    """Each engine (the default, sparse, and the network exported to onnxruntime) against the
    torch module itself, window after window (the recurrent state goes through each
    engine): their outputs differ in the last bits only (about 2e-6), so every detection is the
    same particle to 1e-4 px."""
    events, _ = thousand_spots
    fast = DETECTORS.get(name)(min_windows=1, engine=engine).run(events)
    exact = DETECTORS.get(name)(min_windows=1, engine="torch").run(events)
    assert len(fast) == len(exact) > 5_000  # about 1000 per window of 2 ms
    pd.testing.assert_frame_equal(fast.drop(columns=["x", "y"]), exact.drop(columns=["x", "y"]))
    assert np.abs(fast[["x", "y"]].to_numpy() - exact[["x", "y"]].to_numpy()).max() < 1e-4


def test_the_recurrent_state_near_the_events_keeps_the_detections(one_spot_events, thousand_spots):
    """The approximation (`near_state`) on the spot and on a thousand particles: the same spot
    within half a pixel, and window by window the dense state's detections, each within 0.05 px
    (the thousand spots keep nearly every cell active; the spot leaves most of the sensor idle)."""
    near = DETECTORS.get("recurrent")(engine="near-events")
    error = spot_errors(near.run(one_spot_events))
    assert len(error) > 20 and np.median(error) < 0.5
    events, _ = thousand_spots
    got = near.__class__(min_windows=1, engine="near-events").run(events)
    dense = DETECTORS.get("recurrent")(min_windows=1).run(events)
    assert len(got) == len(dense) > 5_000
    pd.testing.assert_frame_equal(got.drop(columns=["x", "y"]), dense.drop(columns=["x", "y"]))
    assert np.abs(got[["x", "y"]].to_numpy() - dense[["x", "y"]].to_numpy()).max() < 0.05


@pytest.mark.parametrize("name", LEARNED)
def test_the_engines_are_checked(name):
    assert DETECTORS.get(name).Params().engine == "sparse"
    with pytest.raises(
        ValueError,
        match=r"engine must be one of \('sparse', 'near-events', 'onnxruntime', 'torch'\); got 'tf'",
    ):
        DETECTORS.get(name)(engine="tf")


def test_the_reach_is_checked():
    with pytest.raises(ValueError, match="reach_cells must be >= 0; got -1"):
        DETECTORS.get("heatmap")(reach_cells=-1)


def test_the_threshold_and_model_are_checked(tmp_path):
    with pytest.raises(ValueError, match=r"threshold must lie in \(0, 1\); got 1.5"):
        DETECTORS.get("heatmap")(threshold=1.5)
    with pytest.raises(FileNotFoundError, match=r"nope\.npz does not exist"):
        DETECTORS.get("heatmap")(model=str(tmp_path / "nope.npz"))
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a stella-bench model file"):
        DETECTORS.get("heatmap")(model=str(tmp_path / "bad.npz"))
    with pytest.raises(ValueError, match="holds a 'recurrent' network"):
        DETECTORS.get("heatmap")(model=str(shipped_model("recurrent")))
    with pytest.raises(ValueError, match=r"the model works on dt_s=0.002; got dt_s=0.001"):
        DETECTORS.get("heatmap")(dt_s=1e-3)


def test_new_weights_make_new_result_paths(tiny_dataset, tmp_path):
    from stella_bench.grid.plugin_spec import resolve_plugin

    a = resolve_plugin("detector", "heatmap")
    assert a.fingerprint == read_model(shipped_model("heatmap")).sha256
    other = train(
        "heatmap", tiny_dataset, tmp_path / "m.npz", recipe=recipe_for("heatmap", {**QUICK, "epochs": 1})
    )
    b = resolve_plugin("detector", "heatmap", {"model": str(other.path)})
    assert b.fingerprint != a.fingerprint and b.identity() != a.identity()


# --- Exported models (the contract in exported.py) ---


def save_script(module, path):
    """``torch.jit.script(module).save(path)``, without torch's deprecation notice for TorchScript."""
    import warnings

    import torch

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.jit.script(module).save(str(path))


def _shipped_network(name):
    from stella_bench.baselines.learned.networks import load_network

    model = read_model(shipped_model(name))
    return load_network(model), model.input


@pytest.mark.parametrize("name", LEARNED)
def test_a_torchscript_export_gives_the_same_detections(name, one_spot_events, tmp_path):
    net, spec = _shipped_network(name)
    path = tmp_path / f"{name}.pt"
    save_script(net, path)
    options = {"representation": spec["representation"], "n_bins": spec["n_bins"]}
    exported = DETECTORS.get(f"torchscript:{path}")(**options).run(one_spot_events)
    assert exported.equals(DETECTORS.get(name)(engine="torch").run(one_spot_events))


def export_onnx(path):
    """The shipped heatmap network as an ONNX file (any sensor size); returns its n_bins."""
    import torch
    from stella_bench.baselines.learned._onnx import export_onnx as to_onnx

    net, spec = _shipped_network("heatmap")
    path.write_bytes(to_onnx(net, [torch.zeros(1, spec["n_bins"], 64, 96)], ["x"], ["out"]))
    return spec["n_bins"]


def test_an_onnx_export_gives_the_same_detections(one_spot_events, tmp_path):
    path = tmp_path / "heatmap.onnx"
    n_bins = export_onnx(path)
    exported = DETECTORS.get(f"onnx:{path}")(n_bins=n_bins).run(one_spot_events)
    shipped = DETECTORS.get("heatmap")().run(one_spot_events)
    assert len(exported) == len(shipped)
    assert np.allclose(exported[["x", "y", "t"]], shipped[["x", "y", "t"]], atol=1e-4)


@pytest.mark.slow
def test_an_onnx_model_runs_where_torch_cannot_be_imported(one_spot_events, tmp_path):
    """onnxruntime alone runs an exported model: the input planes and the decoding are numpy."""
    import subprocess
    import sys

    path = tmp_path / "heatmap.onnx"
    n_bins = export_onnx(path)
    ev = one_spot_events
    np.savez(tmp_path / "ev.npz", x=ev.x, y=ev.y, t=ev.t, p=ev.p)
    expected = DETECTORS.get(f"onnx:{path}")(n_bins=n_bins).run(ev)
    code = f"""
import sys; sys.modules['torch'] = None
import numpy as np
from stella_bench.data.events import EventStream
from stella_bench.grid.registry import DETECTORS, TRACKERS
a = np.load({str(tmp_path / "ev.npz")!r})
ev = EventStream(a["x"], a["y"], a["t"], a["p"], {ev.width}, {ev.height})
DETECTORS.get({f"onnx:{path}"!r})(n_bins={n_bins}).run(ev).to_csv({str(tmp_path / "got.csv")!r}, index=False)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    got = pd.read_csv(tmp_path / "got.csv")
    assert len(got) == len(expected) > 0
    assert np.allclose(got[["x", "y", "t"]], expected[["x", "y", "t"]], atol=1e-9)


def test_a_model_that_returns_points_follows_the_contract(one_spot_events, tmp_path):
    """A TorchScript model returning [N, 3] (x, y, score): here the centroid of the pixels that
    saw events, which the detector takes as it is."""
    import torch

    class Centroid(torch.nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            hit = x[0].sum(0) > 0
            yx = torch.nonzero(hit).float()
            if yx.shape[0] == 0:
                return torch.zeros(0, 3)
            return torch.stack([yx[:, 1].mean(), yx[:, 0].mean(), torch.tensor(1.0)])[None]

    path = tmp_path / "centroid.pt"
    save_script(Centroid(), path)
    clusters = DETECTORS.get(f"torchscript:{path}")().run(one_spot_events)
    pts = clusters[clusters["kind"] == "points"]
    assert clusters["cluster_id"].nunique() == 1
    first = one_spot_events.on().window(40_000, 42_000)
    row = pts[np.isclose(pts["t"], 0.041)]
    assert row["x"].item() == pytest.approx(_centroid(first)[0], abs=1e-4)


def _centroid(window):
    hit = np.zeros((window.height, window.width), bool)
    hit[window.y, window.x] = True
    ys, xs = np.nonzero(hit)
    return xs.mean(), ys.mean()


def test_a_model_with_the_wrong_output_is_named(one_spot_events, tmp_path):
    import torch

    class Wrong(torch.nn.Module):
        def forward(self, x: torch.Tensor) -> torch.Tensor:
            return torch.zeros(2, 2)

    path = tmp_path / "wrong.pt"
    save_script(Wrong(), path)
    with pytest.raises(ValueError, match=r"returned shape \(2, 2\); the contract is"):
        DETECTORS.get(f"torchscript:{path}")().run(one_spot_events)
    with pytest.raises(ValueError, match="give the model file, as torchscript:PATH"):
        DETECTORS.get("torchscript:")


# --- The command line ---


def test_train_on_the_command_line(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "m.npz"
    args = ["train", "heatmap", "--dataset", str(tiny_dataset), "--out", str(out), "--epochs", "1"]
    sets = ["--set", "steps_per_epoch=3", "--set", "clips_per_sequence=5", "--set", "val_clips=4"]
    assert main(args + sets) == 0
    said = capsys.readouterr().out
    assert out.is_file() and "weights of epoch 1 of 1" in said and "its ONNX export" in said
    assert main(args + sets) == 2
    assert "exists; pass --force" in capsys.readouterr().err
    assert main([*args, "--set", "stepz=3"]) == 2
    assert "has no setting(s) ['stepz']" in capsys.readouterr().err
    assert main(["train", "dbscan", "--dataset", str(tiny_dataset)]) == 2
    assert "cannot be trained; trainable: heatmap, recurrent" in capsys.readouterr().err
    assert main(["train", "recurrent", "--help-settings"]) == 0
    assert "clip_windows = 6 windows" in capsys.readouterr().out


@pytest.mark.parametrize("name", LEARNED)
def test_the_shipped_exports_are_the_shipped_weights_and_give_their_detections(
    name, one_spot_events, tmp_path
):
    from stella_bench.baselines.learned._onnx import stored_session

    assert stored_session(read_model(shipped_model(name)), 1) is not None  # names these weights
    alone = tmp_path / f"{name}.npz"  # the same weights with no export beside: exported in memory
    shutil.copyfile(shipped_model(name), alone)
    in_memory = DETECTORS.get(name)(model=str(alone), engine="onnxruntime")
    assert in_memory._session is not None and stored_session(read_model(alone), 1) is None
    stored = DETECTORS.get(name)(engine="onnxruntime")
    assert in_memory.run(one_spot_events).equals(stored.run(one_spot_events))


def test_an_export_of_other_weights_is_not_used(tmp_path):
    from stella_bench.baselines.learned._onnx import stored_session
    from stella_bench.baselines.learned.model_file import export_path

    model = tmp_path / "recurrent.npz"
    shutil.copyfile(shipped_model("recurrent"), model)
    shutil.copyfile(export_path(shipped_model("heatmap")), export_path(model))  # another model's
    assert stored_session(read_model(model), 1) is None
    export_path(model).write_bytes(b"not an onnx file")
    assert stored_session(read_model(model), 1) is None


def test_a_trained_models_export_names_its_weights(tiny_dataset, tmp_path):
    from stella_bench.baselines.learned._onnx import stored_session

    result = train(
        "heatmap", tiny_dataset, tmp_path / "m.npz", recipe=recipe_for("heatmap", QUICK), progress=False
    )
    assert stored_session(read_model(result.path), 1) is not None


@pytest.mark.slow
def test_the_shipped_detectors_run_on_onnxruntime_without_importing_torch(one_spot_events):
    import subprocess
    import sys

    code = """
import sys
from stella_bench.grid.registry import DETECTORS
from stella_bench.data.events import EventStream
import numpy as np
one = np.array([5], np.int16)
ev = EventStream(one, one, np.array([10]), np.array([1], np.int8), 32, 32)
for name in ("heatmap", "recurrent"):
    DETECTORS.get(name)().run(ev)
print("torch" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip().splitlines()[-1] == "False"
