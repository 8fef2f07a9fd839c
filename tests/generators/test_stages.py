"""The generator's stages: components chosen by name, each with its own parameters; a new scene from
a package of its own, through its entry point; the stored layout and the old one read back."""

from __future__ import annotations

import importlib
import warnings

import numpy as np
import pytest
from builders import install_package
from stella_bench.generators import stage
from stella_bench.generators.params import catalogue, nested_params, resolve_params
from stella_bench.generators.stages import SCENES

from stella_bench.cli import main
from stella_bench.data.sequence import flat_params, open_sequence
from stella_bench.grid.tasks.cache import rotation_rate_hz as _rotation_rate_hz

# A scene in a package of its own: one spot crossing the sensor along x at a constant speed (its own
# parameter), plus a preset that uses it and a sensor whose parameter collides with a route's.
THROWAWAY = """
import numpy as np
import pandas as pd

from stella_bench.generators import SceneStage, SensorStage
from stella_bench.generators.optics import centred_peak_pixel
from stella_bench.generators.params import Param
from stella_bench.generators.presets import Preset

X0_PX, SIGMA_PX = 10.0, 1.5


class Line:
    def __init__(self, params):
        self.y0 = (params["height_px"] - 1) / 2
        self.u = params["line_speed_px_s"]
        self.draws = {"x0_px": X0_PX}

    def spots_at(self, t_s, params):
        one = np.ones(1)
        return X0_PX + self.u * t_s * one, self.y0 * one, SIGMA_PX * one, params["peak_irradiance"] * one

    def fastest_px_s(self):
        return abs(self.u)

    def ground_truth(self, params, can_fire):
        t = np.arange(int(round(params["duration_s"] * params["gt_rate_hz"])) + 1) / params["gt_rate_hz"]
        n = len(t)
        peak = np.full(n, params["peak_irradiance"])
        return pd.DataFrame({
            "track_id": np.zeros(n, np.int64), "t": t, "x": X0_PX + self.u * t,
            "y": np.full(n, self.y0), "u": np.full(n, self.u), "v": np.zeros(n), "z": np.zeros(n),
            "w": np.zeros(n), "sigma_px": np.full(n, SIGMA_PX), "peak": peak,
            "visible": can_fire(centred_peak_pixel(peak, np.full(n, SIGMA_PX))),
        })


class LineScene(SceneStage):
    name = "line"
    description = "one spot crossing the sensor along x"
    generator = "throwaway.line"
    params = (Param("line_speed_px_s", float, 2000.0, "px/s", "speed of the spot", ">0"),)
    routes = ("analytic",)

    def simulate(self, params, rng):
        return Line(params)

    def peak_velocity_px_s(self, scene, params):
        return params["line_speed_px_s"]


class Clash(SensorStage):
    name = "clash"
    params = (Param("frame_rate_hz", float, 1.0, "Hz", "collides with the rendered route's"),)

    def build(self, params):
        raise AssertionError("never built: its parameter is refused first")

    def can_fire(self, params):
        raise AssertionError("never built: its parameter is refused first")


PRESETS = {
    "line-tiny": Preset(
        "line-tiny",
        "one spot on a line",
        1,
        {"scene": "line", "route": "analytic", "sensor": "ideal", "width_px": 64, "height_px": 32,
         "duration_s": 0.02},
        split_shares=(0.0, 0.0, 1.0),
    )
}
"""


@pytest.fixture
def throwaway_scene(tmp_path, monkeypatch):
    """Install the package above (module and entry points) and rescan the scene and preset
    registries; both are restored afterwards."""
    from stella_bench.grid.registry import PRESETS

    entry_points = (
        "[stella_bench.scenes]\nline = throwaway_scene:LineScene\n\n"
        "[stella_bench.presets]\nthrowaway = throwaway_scene:PRESETS\n"
    )
    install_package(
        tmp_path, monkeypatch, "throwaway_scene", THROWAWAY, entry_points, rescan=(SCENES, PRESETS)
    )
    return tmp_path


def test_a_scene_from_its_own_package_is_listed_and_generates(throwaway_scene, tmp_path, capsys):
    assert main(["list"]) == 0
    listing = capsys.readouterr().out
    assert "scene line: one spot crossing the sensor along x" in listing and "line_speed_px_s" in listing
    out = tmp_path / "data"
    assert main(["generate", "line-tiny", "--out", str(out)]) == 0
    with open_sequence(out / "seq_000.h5") as seq:
        assert seq.attrs["generator"] == "throwaway.line" and seq.attrs["peak_velocity_px_s"] == 2000.0
        # Only the components used are recorded: the line's own parameter, no abc or disc keys.
        assert seq.attrs["params"]["scene"] == {"name": "line", "params": {"line_speed_px_s": 2000.0}}
        assert not any(k.startswith(("lambda", "disc_", "n_particles")) for k in seq.params)
        gt, events = seq.ground_truth(), seq.events()
    # Ground truth: x = 10 px + 2000 px/s t exactly, on the sensor's middle row.
    assert np.array_equal(gt["x"].to_numpy(), 10.0 + 2000.0 * gt["t"].to_numpy())
    assert gt["visible"].all() and len(events) > 100
    # Every event of the ideal sensor lies in the rendered spot's box at its time: ceil(4 sigma) px
    # about the pixel nearest the centre (generators/render.py), give or take a 0.5 px sub-step.
    ahead = events.x - (10.0 + 2000.0 * events.t * 1e-6)
    box = np.ceil(4 * 1.5) + 0.5 + 0.5
    assert np.abs(ahead).max() <= box and np.abs(events.y - 15.5).max() <= box
    # ON events lead the spot (its front brightens pixels), OFF events trail it.
    on = events.p == 1
    assert ahead[on].mean() > 0.5 and ahead[~on].mean() < -0.5


def test_a_broken_component_fails_only_where_it_is_chosen(throwaway_scene, capsys, monkeypatch):
    entry_points = throwaway_scene / "throwaway_scene-0.1.dist-info" / "entry_points.txt"
    entry_points.write_text(
        entry_points.read_text().replace("\n\n", "\nbroken = throwaway_scene:Missing\n\n", 1)
    )
    importlib.invalidate_caches()
    monkeypatch.setattr(SCENES, "_entries", {})
    monkeypatch.setattr(SCENES, "_scanned", False)
    with (
        pytest.warns(UserWarning, match="scene: cannot load 'broken'"),
        pytest.raises(ValueError, match="scene must be one of abc, disc, line; got 'nope'"),
    ):
        resolve_params({"scene": "nope"})  # the names offered leave it out
    assert resolve_params({"scene": "line", "route": "analytic"})["scene"] == "line"
    with pytest.raises(ValueError, match=r"cannot load 'broken' \(entry point throwaway_scene:Missing\)"):
        resolve_params({"scene": "broken"})
    capsys.readouterr()
    with warnings.catch_warnings():
        warnings.simplefilter("default")  # as a user's session shows it (the suite raises warnings)
        assert main(["list"]) == 0  # listed without it, and one warning line names it
    out, err = capsys.readouterr()
    assert "scene line" in out and "broken" not in out
    assert err.count("\n") == 1 and "warning: scene: cannot load 'broken'" in err


def test_parameters_are_one_namespace_among_the_components_chosen(throwaway_scene):
    with pytest.raises(ValueError, match="also declared by route rendered; parameter names must be unique"):
        resolve_params({"sensor": "throwaway_scene:Clash"})
    with pytest.raises(ValueError, match="scene=line needs route=analytic"):
        resolve_params({"scene": "line"})


def test_only_the_chosen_components_parameters_exist():
    abc = resolve_params({})
    assert (abc["scene"], abc["route"], abc["sensor"], abc["readout"]) == ("abc", "rendered", "dvs", "none")
    assert "disc_rate_hz" not in abc and "max_substep_px" not in abc and "readout_rate_eps" not in abc
    with pytest.raises(
        ValueError, match=r"readout_rate_eps is a parameter of readout arbiter, .*readout=none"
    ):
        resolve_params({"readout_rate_eps": 1e7})
    with pytest.raises(ValueError, match="unknown parameter 'speed'"):
        resolve_params({"speed": 1})
    disc = resolve_params({"scene": "disc", "route": "analytic", "readout": True})  # a bool: on
    assert disc["readout"] == "arbiter" and disc["readout_rate_eps"] == 400e6 and "lambda_z_px" not in disc
    assert resolve_params({"readout": "off"})["readout"] == "none"


def test_an_alias_sets_its_parameters_where_it_stands():
    assert resolve_params({"sensor": "ideal"})["noise"] is False
    assert resolve_params({"sensor": "ideal"}, {"noise": True})["noise"] is True  # later wins
    assert resolve_params({"noise": True}, {"sensor": "ideal"})["noise"] is False
    assert resolve_params({"sensor": "ideal"})["sensor"] == "dvs"


def test_stored_layout_reads_back_flat_and_the_old_flat_layout_reads_as_it_is():
    for overrides in ({}, {"scene": "disc", "route": "analytic", "readout": "arbiter"}):
        params = resolve_params(overrides)
        nested = nested_params(params, draws={"n_particles": 3})
        assert set(nested) == {"common", "scene", "route", "sensor", "readout", "camera", "draws"}
        assert flat_params(nested) == {**params, "draws": {"n_particles": 3}}
    # Minor 0 files hold one flat dict of every parameter (readout a bool): read as they are.
    old = {"scene": "disc", "disc_rate_hz": 20.0, "readout": True, "route": "analytic", "draws": {}}
    assert flat_params(old) == old
    assert _rotation_rate_hz({"params": old}) == 20.0
    new = nested_params(resolve_params({"scene": "disc", "route": "analytic", "disc_rate_hz": 7.5}))
    assert _rotation_rate_hz({"params": new}) == 7.5
    assert _rotation_rate_hz({"params": nested_params(resolve_params({}))}) is None


def test_every_built_in_parameter_has_one_owner_and_every_component_loads():
    owners = [(owner, p.name) for owner, _, params in catalogue() for p in params]
    names = [name for _, name in owners]
    assert len(names) == len(set(names))
    assert {owner for owner, _ in owners} >= {
        "sequence",
        "illumination",
        "truth",
        "scene abc",
        "scene disc",
        "route rendered",
        "route analytic",
        "sensor dvs",
        "readout arbiter",
    }
    assert stage("readout", "none").params == ()


def test_a_data_set_in_the_old_flat_layout_is_kept_and_resumed(tmp_path):
    """Files and manifests written before the layout by component hold every component's
    parameters, ``readout`` as a bool and no ``sensor``: the same parameters, so nothing is remade."""
    import json

    import h5py
    from scenes import TINY
    from stella_bench.generators.dataset_gen import generate_dataset

    out = tmp_path / "data"
    generate_dataset("abc-ci", out, seed=3, n_sequences=1, overrides=TINY, progress=False)
    every = {p.name: p.default for _, _, params in catalogue() for p in params}

    def old_layout(flat):
        old = {**every, **{k: v for k, v in flat.items() if k != "sensor"}}
        return {**old, "readout": flat["readout"] == "arbiter"}

    with h5py.File(out / "seq_000.h5", "r+") as f:
        stored = json.loads(f.attrs["params"])
        f.attrs["params"] = json.dumps(old_layout(flat_params(stored)), sort_keys=True)
        del f.attrs["format_minor_version"]
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["params"]["params"] = old_layout(manifest["params"]["params"])
    (out / "manifest.json").write_text(json.dumps(manifest))
    before = (out / "seq_000.h5").stat().st_mtime_ns

    generate_dataset("abc-ci", out, seed=3, n_sequences=2, overrides=TINY, progress=False)  # resumes
    assert (out / "seq_000.h5").stat().st_mtime_ns == before  # kept, not remade
    with open_sequence(out / "seq_000.h5") as old, open_sequence(out / "seq_001.h5") as new:
        assert "disc_rate_hz" in old.params and old.params["readout"] is False
        assert "disc_rate_hz" not in new.params and new.params["readout"] == "none"
        assert old.params["lambda_z_px"] == new.params["lambda_z_px"] == 12.0


def test_a_stage_that_leaves_out_its_method_is_refused_when_built():
    from stella_bench.generators.stages import ReadoutStage

    class Forgetful(ReadoutStage):
        name = "forgetful"

    with pytest.raises(TypeError, match="read"):
        Forgetful()


def test_every_built_in_stage_implements_its_kinds_methods():
    from stella_bench.generators.stages import CAMERAS, READOUTS, ROUTES, SENSORS

    for registry in (SCENES, ROUTES, SENSORS, READOUTS, CAMERAS):
        for name in registry.names():
            assert stage(registry.kind, name).name  # an abstract method left out raises TypeError
