"""Tuned configurations as data: a params file round-trips into tuned plugin specs, labelled
NAME[tuned], their own results (identity), with --set on top; a bad file is one line."""

from __future__ import annotations

import json
import re

import pytest

from stella_bench.cli import main
from stella_bench.errors import DataFileError
from stella_bench.grid.plugin_spec import resolve_plugin
from stella_bench.tuning.params_file import (
    TunedPair,
    read_params_file,
    tuned_pairs,
    tuned_specs,
    write_params_file,
)


def _pair(tuning=None, **tracker_params) -> TunedPair:
    return TunedPair(
        "dbscan",
        "kalman",
        {"eps_px": 3.25, "min_samples": 5},
        {"q_velocity": 2500.0, **tracker_params},
        {"study": "s", "trial": 7, "n_trials": 20, "split": "val", **(tuning or {})},
        {"name": "abc", "manifest_sha256": "ab" * 32},
        {"hota": 0.7},
    )


def test_a_params_file_round_trips_into_tuned_specs(tmp_path):
    path = write_params_file(tmp_path / "params.json", _pair())
    det, trk, _ = tuned_specs(read_params_file(path))
    assert (det.label, trk.label) == ("dbscan[tuned]", "kalman[tuned]")
    assert det.params["eps_px"] == 3.25 and det.params["min_samples"] == 5
    assert det.params["dt_s"] == 2e-3  # untuned fields keep their defaults
    assert trk.params["q_velocity"] == 2500.0
    assert det.tuning["n_trials"] == 20 and det.tuning["split"] == "val"
    assert read_params_file(path).origin == "tuned (val, 20 trials)"


def test_a_tuned_spec_is_its_own_result_even_where_a_set_gives_the_same_values(tmp_path):
    det, _, _ = tuned_specs(read_params_file(write_params_file(tmp_path / "p.json", _pair())))
    same = resolve_plugin("detector", "dbscan", {"eps_px": 3.25, "min_samples": 5})
    assert same.params == det.params
    assert same.identity() != det.identity()  # so its cell.json (label, origin) is never reused


def test_a_set_on_top_of_a_tuned_file_shows_in_the_label(tmp_path):
    pair = read_params_file(write_params_file(tmp_path / "p.json", _pair()))
    det, _, _ = tuned_specs(pair, {("detector", "dbscan"): {"match_px": 9.0}})
    assert det.label == "dbscan[tuned,match_px=9.0]" and det.params["match_px"] == 9.0


def test_a_value_the_plugin_refuses_names_the_file(tmp_path):
    pair = read_params_file(write_params_file(tmp_path / "p.json", _pair(q_speed=1.0)))
    with pytest.raises(
        ValueError, match=r"--params p\.json: tracker 'kalman' has no parameter\(s\) \['q_speed'\]"
    ):
        tuned_specs(pair)


@pytest.mark.parametrize(
    ("content", "says"),
    [
        ("{oops", "is not JSON"),
        (json.dumps({"format": "something else"}), "is not a tuned params file"),
        (
            json.dumps({"format": "stella-bench tuned parameters", "format_version": 99}),
            "format_version 99",
        ),
        (
            json.dumps({"format": "stella-bench tuned parameters", "format_version": 1, "detector": {}}),
            "detector needs a name",
        ),
    ],
)
def test_a_bad_params_file_is_one_line_naming_it(tmp_path, content, says):
    path = tmp_path / "params.json"
    path.write_text(content)
    with pytest.raises(DataFileError, match=says) as info:
        read_params_file(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


def test_a_missing_params_file_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        read_params_file(tmp_path / "nope.json")


def test_a_plugin_left_at_its_defaults_is_the_default_plugin(tmp_path):
    pair = _pair()
    untouched = TunedPair("dbscan", "kalman", {}, pair.tracker_params, pair.tuning, pair.dataset)
    det, trk, _ = tuned_specs(read_params_file(write_params_file(tmp_path / "p.json", untouched)))
    assert det.label == "dbscan" and det.identity() == resolve_plugin("detector", "dbscan").identity()
    assert trk.label == "kalman[tuned]"


def _two_objectives(trial: int) -> dict:
    return {"trial": trial, "objectives": [{"metric": "hota"}, {"metric": "medae_u_rel"}]}


def test_each_member_of_a_pareto_front_is_its_own_row(tmp_path):
    # Rows are keyed by label: two front members of one pair labelled alike would be one row.
    files = [write_params_file(tmp_path / f"params-{t}.json", _pair(_two_objectives(t))) for t in (3, 11)]
    (det3, trk3, _), (det11, _, _) = tuned_pairs(files)
    assert (det3.label, trk3.label, det11.label) == ("dbscan[tuned#3]", "kalman[tuned#3]", "dbscan[tuned#11]")


def test_two_files_whose_rows_would_share_a_label_are_refused(tmp_path):
    a = write_params_file(tmp_path / "a.json", _pair())
    b = write_params_file(tmp_path / "b.json", _pair(q_position=1e-3))
    with pytest.raises(
        ValueError, match=r"--params .*b\.json: its row dbscan\[tuned\]\+kalman\[tuned\] is that of .*a\.json"
    ) as info:
        tuned_pairs([a, b])
    assert "\n" not in str(info.value)
    assert len(tuned_pairs([a, a])) == 1  # the same file twice is one pair


@pytest.mark.parametrize("value", [float("inf"), float("-inf"), float("nan")])
def test_a_value_that_is_not_finite_is_refused_when_the_file_is_read(tiny_dataset, tmp_path, capsys, value):
    # JSON's Infinity and NaN parse as floats; a Kalman noise of inf made every cell fail while
    # `run` went on. The file is refused like `--set`, in one line naming it, before any work.
    path = write_params_file(tmp_path / "p.json", _pair(q_velocity=value))
    assert ("Infinity" if value == value else "NaN") in path.read_text()
    with pytest.raises(ValueError, match=r"--params p\.json: .*'q_velocity' must be a finite number"):
        tuned_specs(read_params_file(path))
    out = tmp_path / "r"
    assert main(["run", str(tiny_dataset), "--out", str(out), "--params", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "must be a finite number" in err and not out.exists()


def test_a_set_of_inf_says_finite_not_a_number(tiny_dataset, tmp_path, capsys):
    argv = ["run", str(tiny_dataset), "--out", str(tmp_path / "r"), "--detectors", "dbscan"]
    assert main([*argv, "--trackers", "kalman", "--set", "tracker.kalman.q_velocity=inf"]) == 2
    assert "'q_velocity' must be a finite number; got 'inf'" in capsys.readouterr().err


def test_a_chain_with_filters_round_trips_and_says_it_needs_version_2(tmp_path):
    pair = _pair()
    chain = TunedPair(
        *[
            getattr(pair, f)
            for f in (
                "detector",
                "tracker",
                "detector_params",
                "tracker_params",
                "tuning",
                "dataset",
                "scores",
            )
        ],
        filters=(("track-quality", {"min_samples": 5}), ("uod", {})),
    )
    path = write_params_file(tmp_path / "chain.json", chain)
    data = json.loads(path.read_text())
    assert data["format_version"] == 2  # a reader of version 1 would drop the filters: it refuses
    assert data["filters"] == [
        {"name": "track-quality", "params": {"min_samples": 5}},
        {"name": "uod", "params": {}},
    ]
    det, trk, filters = tuned_specs(read_params_file(path))
    assert (det.label, trk.label) == ("dbscan[tuned]", "kalman[tuned]")
    assert [f.label for f in filters] == ["track-quality[tuned]", "uod"]  # uod left at its defaults
    assert filters[0].params["min_samples"] == 5 and filters[0].params["min_duration_s"] == 0.005
    # A pair's file is what it always was: version 1, no filters key.
    plain = json.loads(write_params_file(tmp_path / "pair.json", pair).read_text())
    assert plain["format_version"] == 1 and "filters" not in plain


@pytest.mark.parametrize(
    ("filters", "says"),
    [({"name": "uod"}, "filters must be a list"), ([{"params": {}}], "filters[0] needs a name")],
)
def test_a_bad_filters_entry_is_one_line_naming_the_file(tmp_path, filters, says):
    data = json.loads(write_params_file(tmp_path / "p.json", _pair()).read_text())
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({**data, "format_version": 2, "filters": filters}))
    with pytest.raises(DataFileError, match=re.escape(says)) as info:
        read_params_file(path)
    assert "bad.json" in str(info.value) and "\n" not in str(info.value)
