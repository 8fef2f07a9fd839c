"""Leaderboards: exact pooling, intervals, ordering, files, escaping, and comparison with a
committed leaderboard."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest
from stella_bench.metrics import pool

from stella_bench.grid.runner import plan_grid, resolve_names, run_grid
from stella_bench.grid.tasks import load_scores
from stella_bench.reports.html import pareto_front
from stella_bench.reports.leaderboard import (
    build_leaderboard,
    compare_deterministic,
    read_board,
    write_leaderboard,
)


@pytest.fixture(scope="module")
def results(tiny_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("results")
    plan = plan_grid(
        tiny_dataset,
        out,
        resolve_names("detector", ["dbscan", "pixelwise"], {}),
        resolve_names("tracker", ["kalman", "kalman-corr", "grid_plugins:FailingTracker"], {}),
        split="all",
    )
    run_grid(plan, workers=2, progress=False)
    return out


@pytest.mark.slow
def test_rows_pool_the_split_exactly_and_carry_intervals(results):
    table = build_leaderboard(results, split="all", n_boot=200)
    assert len(table) == 6
    row = table[(table["detector"] == "dbscan") & (table["tracker"] == "kalman")].iloc[0]
    cells = sorted(c for c in results.glob("cells/*/*") if c.name.rsplit("-", 1)[0] == "dbscan+kalman")
    assert len(cells) == 3 and row["n_sequences"] == 3 and row["status"] == "ok"
    pooled = pool([load_scores(c) for c in cells])
    for metric in ("medae_xy", "t_covered", "hota", "idf1"):
        assert row[metric] == pytest.approx(pooled[metric], rel=1e-12)
    for metric in ("medae_xy", "medae_u_rel", "t_covered"):
        assert row[f"{metric}_lo"] <= row[metric] <= row[f"{metric}_hi"]
    assert row["detect_s_per_mevent"] > 0 and row["events_per_s"] > 0


def test_a_pair_that_failed_somewhere_has_its_status_and_no_scores(results):
    table = build_leaderboard(results, split="all", n_boot=10)
    failed = table[table["tracker"] == "grid_plugins:FailingTracker"]
    assert len(failed) == 2
    assert (failed["status"] == "3 failed").all() and failed["medae_xy"].isna().all()
    assert failed["error"].str.contains("always fails").all()
    assert list(table.index[table["status"] != "ok"]) == [4, 5]  # scored rows first


def test_rows_are_ordered_by_the_sort_metric_in_its_direction(results):
    by_hota = build_leaderboard(results, split="all", n_boot=10, sort="hota")
    scored = by_hota[by_hota["status"] == "ok"]
    assert list(scored["hota"]) == sorted(scored["hota"], reverse=True)
    by_error = build_leaderboard(results, split="all", n_boot=10, sort="medae_xy")
    scored = by_error[by_error["status"] == "ok"]
    assert list(scored["medae_xy"]) == sorted(scored["medae_xy"])
    by_ratio = build_leaderboard(results, split="all", n_boot=10, sort="n_tracks_over_n_gt")
    scored = by_ratio[by_ratio["status"] == "ok"]
    assert list((scored["n_tracks_over_n_gt"] - 1).abs()) == sorted((scored["n_tracks_over_n_gt"] - 1).abs())
    with pytest.raises(ValueError, match="informational"):
        build_leaderboard(results, sort="skew_xy")
    with pytest.raises(ValueError, match="unknown metric"):
        build_leaderboard(results, sort="speed")


def test_a_split_pools_only_its_sequences(results):
    table = build_leaderboard(results, split="test", n_boot=10)
    assert (table["n_sequences"] == 1).all()


def test_files_are_written_and_the_html_stands_alone(results, tmp_path):
    paths = write_leaderboard(results, tmp_path / "lb", split="all", n_boot=50)
    assert {p.name for p in (tmp_path / "lb").iterdir()} == {
        "leaderboard.csv",
        "leaderboard.json",
        "leaderboard.md",
        "leaderboard.html",
        "fig7a.png",
        "fig7b.png",
    }
    csv = pd.read_csv(paths["csv"])
    assert len(csv) == 6 and {"medae_xy_lo", "detect_s_per_mevent", "n_timeout"} <= set(csv.columns)
    doc = json.loads(paths["json"].read_text())
    assert len(doc["rows"]) == 6 and doc["columns"]["medae_xy"]["unit"] == "px"
    assert doc["rows"][-1]["medae_xy"] is None  # NaN is written as null: strict JSON
    page = paths["html"].read_text()
    assert page.count("<tr") == 7 and page.count('src="data:image/png;base64,') == 2
    assert "http" not in page.replace("http-equiv", "")  # nothing to fetch
    assert paths["md"].read_text().count("\n| ") == 7


def test_names_from_plugins_and_data_sets_are_escaped(results, tmp_path, monkeypatch):
    store = json.loads((results / "store.json").read_text())
    copy = tmp_path / "copy"
    import shutil

    shutil.copytree(results, copy)
    store["dataset"]["name"] = "<script>alert(1)</script>"
    (copy / "store.json").write_text(json.dumps(store))
    paths = write_leaderboard(copy, tmp_path / "lb", split="all", n_boot=10)
    page = paths["html"].read_text()
    # The page's one script is its own (the table's sorting); the data set's name is text.
    assert page.count("<script>") == 1 and "<script>alert" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert "<script>" not in paths["md"].read_text()


def test_comparison_ignores_timings_and_reports_any_metric_change(results):
    table = build_leaderboard(results, split="all", n_boot=20)
    same = table.copy()
    same["detect_s_per_mevent"] *= 3
    assert compare_deterministic(same, table) == []
    moved = table.copy()
    moved.loc[0, "hota"] += 1e-6
    (problem,) = compare_deterministic(moved, table)
    assert problem.startswith(f"abc-ci/all/{table.loc[0, 'method']}: hota")
    fewer = table.iloc[1:]
    assert "only in the committed leaderboard" in compare_deterministic(fewer, table)[0]


def test_a_board_written_before_methods_were_recorded_checks_against_todays(results, tmp_path):
    table = build_leaderboard(results, split="all", n_boot=20)
    path = tmp_path / "committed.csv"
    # The older columns: no method, kind or filters; detector and tracker keyed each row.
    older = table.drop(columns=["method", "kind", "filters"])
    older.to_csv(path, index=False)
    assert compare_deterministic(table, read_board(path)) == []
    moved = older.copy()
    moved.loc[0, "hota"] += 1e-6
    moved.to_csv(path, index=False)
    (problem,) = compare_deterministic(table, read_board(path))
    assert problem.startswith(f"abc-ci/all/{table.loc[0, 'method']}: hota")


def test_a_plugins_cross_cpu_tolerance_widens_only_its_own_rows(results):
    table = build_leaderboard(results, split="all", n_boot=20)
    first = table.loc[0, "detector"]
    other = table.index[table["detector"] != first][0]
    second = table.loc[other, "detector"]
    moved = table.copy()
    moved.loc[[0, other], "hota"] *= 1 + 1e-5  # a relative 1e-5 on both rows
    wide = {("detector", first): 1e-4}
    (problem,) = compare_deterministic(moved, table, plugin_rtol=wide)
    assert problem.startswith(f"abc-ci/all/{second}+")  # the other row is still held to 1e-9
    moved.loc[0, "hota"] = table.loc[0, "hota"] * (1 + 1e-3)  # beyond the row's own tolerance
    assert len(compare_deterministic(moved, table, plugin_rtol=wide)) == 2


def test_the_learned_detectors_declare_a_cross_cpu_tolerance_and_the_baselines_none():
    from stella_bench.reports.leaderboard import cross_cpu_tolerances

    names = pd.DataFrame({"detector": ["heatmap", "recurrent", "dbscan", "gone"], "tracker": ["kalman"] * 4})
    assert cross_cpu_tolerances(names) == {("detector", "heatmap"): 1e-3, ("detector", "recurrent"): 1e-3}


def test_pareto_front_by_hand():
    costs = np.array([[1.0, 5.0], [2.0, 2.0], [3.0, 3.0], [5.0, 1.0], [math.nan, 0.0], [2.0, 2.0]])
    # (3, 3) is beaten by (2, 2); ties are not domination; NaN never on the front.
    assert list(pareto_front(costs)) == [True, True, False, True, False, True]


def test_figures_use_few_marker_shapes_and_say_what_and_when():
    import pandas as pd

    from stella_bench.reports.html import figure_title, tracker_styles

    families = ["kalman", "kalman-rts", "spline", "hybrid-xk-us", "hybrid-xk-uks", "hybrid-xks-uks"]
    styles = tracker_styles([*families, *(f"{f}-corr" for f in families)])
    assert len({marker for marker, _ in styles.values()}) == 6  # twelve trackers, six shapes
    for family in families:  # a -corr variant: its family's shape, hollow
        assert styles[f"{family}-corr"] == (styles[family][0], False) and styles[family][1]
    table = pd.DataFrame({"dataset": ["abc-ci", "abc-ci"], "split": ["all", "all"]})
    assert figure_title(table, "fig7b", "2026-12-17") == "Fig. 7b: abc-ci, split all, 2026-12-17"


def test_a_cross_cpu_rows_count_metrics_may_move_by_two_units_and_nothing_else_may(results):
    from stella_bench.reports.leaderboard import CROSS_CPU_COUNT_SLACK

    assert CROSS_CPU_COUNT_SLACK == 2
    table = build_leaderboard(results, split="all", n_boot=20).iloc[:4].reset_index(drop=True)
    first, other = table.loc[0, "detector"], table.index[table["detector"] != table.loc[0, "detector"]][0]
    wide = {("detector", first): 1e-3}
    moved = table.copy()
    moved.loc[0, "idsw"] += 2  # one row of the wide plugin: 2 switches more, whatever the count
    moved.loc[0, "n_dropped_outliers"] -= 2
    assert compare_deterministic(moved, table, plugin_rtol=wide) == []
    moved.loc[0, "frag"] += 3  # three units are more than the slack (frag is far below 3000)
    assert table.loc[0, "frag"] * 1e-3 < 3
    (problem,) = compare_deterministic(moved, table, plugin_rtol=wide)
    assert ": frag " in problem
    # A row held to the default tolerance gets no slack, and a status count is no metric.
    exact = table.copy()
    exact.loc[other, "idsw"] += 1
    exact.loc[0, "n_failed"] += 1
    problems = compare_deterministic(exact, table, plugin_rtol=wide)
    assert len(problems) == 2 and {p.split(": ")[1].split()[0] for p in problems} == {"idsw", "n_failed"}


def test_the_board_names_the_machines_its_timings_came_from(results, tmp_path):
    from stella_bench._machine import describe, machine
    from stella_bench.reports.leaderboard import leaderboard_machines, machines_note

    table = build_leaderboard(results, split="all", n_boot=10)
    # Every stage of this run was timed here: one machine, every cell of the table.
    (only,) = table.attrs["machines"]
    assert only["machine"] == machine() and only["cells"] == 6 * 3
    paths = write_leaderboard(results, tmp_path / "lb", split="all", n_boot=10)
    assert f"Timings measured on: {describe(machine())} (18 cells)." in paths["md"].read_text()
    assert f"Timings measured on <b>{describe(machine())}</b> (18 cells)." in paths["html"].read_text()
    here = leaderboard_machines(paths["json"])
    assert here == [describe(machine())]
    assert machines_note(here, here) == "" and machines_note(None, here) == ""
    other = ["AMD EPYC (family 26, model 2), avx512, 2 cores"]
    note = machines_note(other, here)
    assert note.startswith(f"the committed leaderboard's timings were measured on {other[0]}, these on")
    assert leaderboard_machines(tmp_path / "missing.json") is None
    unrecorded = tmp_path / "old.json"  # a board of results stored before stages named a machine
    unrecorded.write_text(json.dumps({"machines": [{"machine": None, "cells": 5}]}))
    assert leaderboard_machines(unrecorded) == [] and machines_note([], here) == ""
