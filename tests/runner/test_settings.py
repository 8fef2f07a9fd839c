"""A data set's recommended settings: rules derived by hand from a sequence's physics, applied under
tuned values and --set, recorded in the cell and absent from the label."""

from __future__ import annotations

import json
import math

import pytest

from stella_bench.grid import settings as settings_mod
from stella_bench.grid.plugin_spec import resolve_plugin
from stella_bench.grid.registry import PRESETS
from stella_bench.grid.results import read_json
from stella_bench.grid.runner import plan_grid, resolve_names, run_grid
from stella_bench.grid.settings import (
    check_settings,
    describe_settings,
    sequence_values,
    settings_text,
    with_settings,
)
from stella_bench.reports.leaderboard import write_leaderboard

DISC_10HZ = {"peak_velocity_px_s": 16430.0}
TABLE = {
    "detector": {"*": {"dt_s": {"rule": "displacement", "px": 4.0}}, "dbscan": {"eps_px": 6.0}},
    "tracker": {"*": {"q_acceleration": {"rule": "circular_jerk", "c": 0.5, "rate_param": "disc_rate_hz"}}},
}


def test_the_window_is_the_time_the_peak_speed_takes_to_cross_px():
    values = sequence_values(TABLE, "detector", "kdtree", DISC_10HZ, {})
    assert values == {"dt_s": pytest.approx(4.0 / 16430.0)}  # 0.243 ms


def test_the_process_noise_follows_the_jerk_of_circular_motion():
    # w = 2 pi 10 Hz; q = c w^3 |U^|^2 = 0.5 x 248050.2 x 2.699e8 = 3.35e13 px^2/s^5
    q = sequence_values(TABLE, "tracker", "kalman", DISC_10HZ, {"disc_rate_hz": 10.0})["q_acceleration"]
    assert q == pytest.approx(0.5 * (2 * math.pi * 10.0) ** 3 * 16430.0**2)
    assert q == pytest.approx(3.35e13, rel=1e-3)
    # Twice the rate at twice the speed: 2^3 x 2^2 = 32 times the noise.
    fast = sequence_values(
        TABLE, "tracker", "kalman", {"peak_velocity_px_s": 32860.0}, {"disc_rate_hz": 20.0}
    )
    assert fast["q_acceleration"] == pytest.approx(32 * q)


def test_a_named_plugin_adds_to_and_wins_over_the_star():
    assert sequence_values(TABLE, "detector", "dbscan", DISC_10HZ, {})["eps_px"] == 6.0
    assert "eps_px" not in sequence_values(TABLE, "detector", "kdtree", DISC_10HZ, {})
    assert sequence_values(
        {"detector": {"*": {"dt_s": 1e-3}, "dbscan": {"dt_s": 5e-4}}}, "detector", "dbscan", {}, {}
    ) == {"dt_s": 5e-4}


def test_a_rule_without_its_physics_names_what_is_missing():
    with pytest.raises(ValueError, match=r"tracker\.kalman\.q_acceleration .*disc_rate_hz > 0; got None"):
        sequence_values(TABLE, "tracker", "kalman", DISC_10HZ, {})


def test_settings_sit_under_tuned_values_and_set_and_stay_out_of_the_label():
    values = {"dt_s": 2.5e-4, "eps_px": 6.0, "no_such_param": 1.0}
    plain = with_settings(resolve_plugin("detector", "dbscan"), values, "preset disc")
    assert plain.label == "dbscan"
    assert plain.params["dt_s"] == 2.5e-4 and plain.params["eps_px"] == 6.0
    assert plain.settings == {"origin": "preset disc", "params": {"dt_s": 2.5e-4, "eps_px": 6.0}}
    assert (
        plain.identity() != resolve_plugin("detector", "dbscan", {"dt_s": 2.5e-4, "eps_px": 6.0}).identity()
    )
    assert plain.instantiate().params.dt_s == 2.5e-4  # the worker builds it with them

    user = with_settings(resolve_plugin("detector", "dbscan", {"eps_px": 3.0}), values, "preset disc")
    assert user.label == "dbscan[eps_px=3.0]"  # --set wins and shows; the setting does not
    assert user.params["eps_px"] == 3.0 and user.params["dt_s"] == 2.5e-4

    kalman = resolve_plugin("tracker", "kalman")
    assert with_settings(kalman, {"eps_px": 6.0}, "preset disc") is kalman  # nothing applies
    with pytest.raises(ValueError, match=r"^preset disc's settings \{'q_velocity': -1\.0\}: ") as info:
        with_settings(kalman, {"q_velocity": -1.0}, "preset disc")  # a value the plugin refuses
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("table", "says"),
    [
        ({"detectors": {}}, "settings must be a table of detector and tracker"),
        ({"detector": {"*": {"dt_s": {"rule": "speedy"}}}}, "detector.*.dt_s: unknown rule 'speedy'"),
        ({"detector": {"*": {"dt_s": {"rule": "displacement"}}}}, r"takes \['px'\]; got \[\]"),
        ({"tracker": {"kalman": {"beta": [1, 2]}}}, "a value must be a number"),
    ],
)
def test_a_bad_settings_table_is_one_line(table, says):
    with pytest.raises(ValueError, match=says) as info:
        check_settings(table, "preset x")
    assert "\n" not in str(info.value) and str(info.value).startswith("preset x: ")


def test_every_registered_preset_has_a_valid_settings_table():
    for name in PRESETS.names():
        check_settings(getattr(PRESETS.get(name), "settings", {}) or {}, f"preset {name}")


def test_settings_read_as_text():
    assert settings_text(TABLE, "detector", "dbscan") == "dt_s = 4 px / |U^|, eps_px = 6"
    assert describe_settings(TABLE) == (
        "detector (every one): dt_s = 4 px / |U^|; detector (dbscan): eps_px = 6; "
        "tracker (every one): q_acceleration = 0.5 w^3 |U^|^2, w = 2 pi disc_rate_hz"
    )


@pytest.mark.slow
def test_a_run_uses_the_data_sets_settings_per_sequence_and_the_board_says_so(
    tiny_dataset, tmp_path, monkeypatch
):
    table = {
        "detector": {"*": {"dt_s": {"rule": "displacement", "px": 1.5}}},
        "tracker": {"kalman": {"beta": 0.5}},
    }
    monkeypatch.setattr(settings_mod, "preset_settings", lambda preset: table if preset == "abc-ci" else {})
    det, trk = resolve_names("detector", ["dbscan"], {}), resolve_names("tracker", ["kalman"], {})
    plan = plan_grid(tiny_dataset, tmp_path / "r", det, trk, split="all")
    run_grid(plan, workers=1, progress=False)
    assert len(plan.cell_paths) == 3
    for path in plan.cell_paths:
        cell = read_json(path / "cell.json")
        assert cell["method"]["detector"] == "dbscan" and cell["method"]["tracker"] == "kalman"
        from stella_bench import open_dataset

        with open_dataset(tiny_dataset).open(cell["sequence"]) as seq:
            speed = seq.attrs["peak_velocity_px_s"]
        assert cell["detector"]["params"]["dt_s"] == pytest.approx(1.5 / speed)
        assert cell["detector"]["settings"]["origin"] == "preset abc-ci"
        assert cell["tracker"]["params"]["beta"] == 0.5
    board = write_leaderboard(tmp_path / "r", tmp_path / "board", split="all")
    note = "preset abc-ci: detector (every one): dt_s = 1.5 px / |U^|; tracker (kalman): beta = 0.5"
    assert note.replace("|", "\\|") in board["md"].read_text()  # a table's pipe, escaped
    assert note in board["html"].read_text()
    assert json.loads(board["json"].read_text())["settings"] == note


def test_info_names_a_data_sets_settings(tiny_dataset, monkeypatch, capsys):
    from stella_bench.cli.app import main
    from stella_bench.cli.info import dataset_summary

    assert dataset_summary(tiny_dataset)["settings"] is None  # abc-ci has none
    monkeypatch.setattr(settings_mod, "preset_settings", lambda preset: TABLE)
    assert dataset_summary(tiny_dataset)["settings"] == describe_settings(TABLE)
    assert main(["info", str(tiny_dataset)]) == 0
    assert "settings          detector (every one): dt_s = 4 px / |U^|" in capsys.readouterr().out


@pytest.mark.slow
def test_a_given_table_replaces_the_presets_and_says_so(tiny_dataset, tmp_path, monkeypatch):
    # A sweep that chooses settings runs candidate tables on a data set whose preset has its own.
    preset_table = {"detector": {"*": {"dt_s": 0.004}}}
    monkeypatch.setattr(settings_mod, "preset_settings", lambda preset: preset_table)
    given = {"detector": {"*": {"dt_s": {"rule": "displacement", "px": 2.0}}}}
    det, trk = resolve_names("detector", ["dbscan"], {}), resolve_names("tracker", ["kalman"], {})
    plan = plan_grid(tiny_dataset, tmp_path / "r", det, trk, split="all", n_sequences=1, settings=given)
    run_grid(plan, workers=1, progress=False)
    (path,) = plan.cell_paths
    cell = read_json(path / "cell.json")
    from stella_bench import open_dataset

    with open_dataset(tiny_dataset).open(cell["sequence"]) as seq:
        speed = seq.attrs["peak_velocity_px_s"]
    assert cell["detector"]["params"]["dt_s"] == pytest.approx(2.0 / speed)
    assert cell["detector"]["settings"]["origin"] == "given: detector dbscan: dt_s = 2 px / |U^|"
    assert not cell["tracker"].get("settings")  # the table has none for trackers
    board = write_leaderboard(tmp_path / "r", tmp_path / "board", split="all")
    assert json.loads(board["json"].read_text())["settings"] == cell["detector"]["settings"]["origin"]
    # A table that differs only in a tracker's entry leaves the detection's identity alone.
    with_tracker = {**given, "tracker": {"kalman": {"q_acceleration": 1e9}}}
    again = plan_grid(
        tiny_dataset, tmp_path / "r", det, trk, split="all", n_sequences=1, settings=with_tracker
    )
    assert not again.detections and again.n_cached_detections == 1 and len(again.cells) == 1
    # An empty table runs the plugins' defaults, whatever the preset recommends.
    plan = plan_grid(tiny_dataset, tmp_path / "d", det, trk, split="all", n_sequences=1, settings={})
    run_grid(plan, workers=1, progress=False)
    (path,) = plan.cell_paths
    cell = read_json(path / "cell.json")
    assert cell["detector"]["params"]["dt_s"] == 0.002 and not cell["detector"].get("settings")


def test_the_disc_presets_share_their_settings_and_abcs_carry_none():
    # abc's leaderboards run at the plugins' own defaults; every disc data set, val,
    # test and CI alike, at the settings chosen on disc-val.
    tables = {name: PRESETS.get(name).settings for name in PRESETS.names()}
    assert all(not table for name, table in tables.items() if name.startswith("abc"))
    disc = tables["disc"]
    assert (
        disc and tables["disc-val"] == disc and tables["disc-val-fast"] == disc and tables["disc-ci"] == disc
    )
    # On PI1 at 10 Hz (|U^| = r_max w = 261.5 px x 2 pi 10 Hz = 16 430 px/s) every sequence of the
    # disc gets a window of DISC_WINDOW_PX at |U^| and the noise of its own rotation.
    from stella_bench.generators.presets import DISC_JERK_C, DISC_WINDOW_PX

    speed = 261.5 * 2 * math.pi * 10.0
    attrs, params = {"peak_velocity_px_s": speed}, {"disc_rate_hz": 10.0}
    for name in ("dbscan", "kdtree", "image", "pixelwise"):
        assert sequence_values(disc, "detector", name, attrs, params)["dt_s"] == pytest.approx(
            DISC_WINDOW_PX / speed
        )
    kalman = sequence_values(disc, "tracker", "kalman", attrs, params)
    assert kalman["q_acceleration"] == pytest.approx(DISC_JERK_C * (2 * math.pi * 10.0) ** 3 * speed**2)
    assert "beta" not in kalman  # the correction's beta goes to the -corr trackers only
    assert "beta" in sequence_values(disc, "tracker", "kalman-rts-corr", attrs, params)
