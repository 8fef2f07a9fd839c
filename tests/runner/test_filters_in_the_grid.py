"""Filters in the grid: `run --filters` adds each pair's filtered chain beside the unfiltered one,
as a method of its own (its label, its `filters` column, its cell), and leaves the unfiltered
cells as they were."""

from __future__ import annotations

import pandas as pd
import pytest

from stella_bench.cli import main
from stella_bench.grid.method import Method
from stella_bench.grid.results import iter_cells, read_json
from stella_bench.grid.runner import plan_grid, resolve_names, run_grid
from stella_bench.grid.tasks import TRACKS_FILE
from stella_bench.reports.leaderboard import build_leaderboard


@pytest.mark.slow
def test_a_filtered_chain_is_a_method_of_its_own_beside_the_unfiltered_one(tiny_dataset, tmp_path):
    det, trk = resolve_names("detector", "dbscan", {}), resolve_names("tracker", "kalman", {})
    plain = plan_grid(tiny_dataset, tmp_path / "r", det, trk, split="all")
    run_grid(plain, workers=1, progress=False)
    before = {p: p.stat().st_mtime_ns for p in plain.cell_paths}
    filters = resolve_names("filter", "track-quality,uod", {("filter", "track-quality"): {"min_samples": 30}})
    plan = plan_grid(tiny_dataset, tmp_path / "r", det, trk, filter_chains=[(), tuple(filters)], split="all")
    # The unfiltered cells are reused; each sequence gets one filtered cell and no new detection.
    assert plan.n_cached_cells == 3 and len(plan.cells) == 3 and not plan.detections
    assert run_grid(plan, workers=1, progress=False) == {"ok": 6}  # every cell of the plan, stored ones too
    assert {p: p.stat().st_mtime_ns for p in plain.cell_paths} == before
    label = "dbscan+kalman+track-quality[min_samples=30]+uod"
    methods = {c["method"]["method"] for c in iter_cells(tmp_path / "r")}
    assert methods == {"dbscan+kalman", label}
    (cell,) = [
        c for c in iter_cells(tmp_path / "r") if c["method"]["method"] == label and c["sequence"] == "seq_000"
    ]
    assert (
        cell["method"] == Method.chain("dbscan", "kalman", ["track-quality[min_samples=30]", "uod"]).record()
    )
    assert [f["name"] for f in cell["filters"]] == ["track-quality", "uod"]
    assert cell["timing"]["filtering"]["track_rows_in"] >= cell["n_track_rows"]
    # The filtered tracks are rows of the unfiltered ones: a filter removes, it never moves a sample.
    (plain_cell,) = [
        c
        for c in iter_cells(tmp_path / "r")
        if c["method"]["method"] == "dbscan+kalman" and c["sequence"] == "seq_000"
    ]
    from stella_bench.grid.results import read_table_npz

    full = read_table_npz(f"{plain_cell['path']}/{TRACKS_FILE}")
    kept = read_table_npz(f"{cell['path']}/{TRACKS_FILE}")
    assert 0 < len(kept) < len(full)
    merged = kept.merge(full, on=["track_id", "t"], suffixes=("", "_full"), how="left", validate="1:1")
    for c in ("x", "y", "u", "v"):
        assert (merged[c] == merged[f"{c}_full"]).all()
    table = build_leaderboard(tmp_path / "r", split="all", n_boot=10).set_index("method")
    assert table.at[label, "filters"] == "track-quality[min_samples=30]+uod"
    assert table.at[label, "detector"] == "dbscan" and table.at[label, "tracker"] == "kalman"
    assert table.at["dbscan+kalman", "filters"] == ""
    assert table.at[label, "n_tracks_over_n_gt"] < table.at["dbscan+kalman", "n_tracks_over_n_gt"]


def test_run_filters_names_an_unknown_filter_in_one_line(tiny_dataset, tmp_path, capsys):
    args = [
        "run",
        str(tiny_dataset),
        "--out",
        str(tmp_path / "r"),
        "--detectors",
        "dbscan",
        "--trackers",
        "kalman",
    ]
    assert main([*args, "--filters", "no-such"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown filter 'no-such'; valid: track-quality, uod" in err[0]
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_run_and_score_take_filters(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "r"
    args = ["run", str(tiny_dataset), "--out", str(out), "--split", "all", "--workers", "1"]
    assert main([*args, "--detectors", "dbscan", "--trackers", "kalman", "--filters", "track-quality"]) == 0
    assert "cells: 6 ok" in capsys.readouterr().out
    board = tmp_path / "board"
    assert main(["leaderboard", str(out), "--out", str(board), "--split", "all", "--n-boot", "10"]) == 0
    table = pd.read_csv(board / "leaderboard.csv", keep_default_na=False)
    assert sorted(table["method"]) == ["dbscan+kalman", "dbscan+kalman+track-quality"]
    score = [
        "score",
        str(tiny_dataset),
        "--out",
        str(out),
        "--split",
        "all",
        "--workers",
        "1",
        "--n-boot",
        "10",
    ]
    score += ["--detector", "dbscan", "--tracker", "kalman", "--filters", "track-quality"]
    assert main([*score, "--baseline", "dbscan+kalman"]) == 0
    assert "new: dbscan+kalman+track-quality; baseline: dbscan+kalman (given)" in capsys.readouterr().out
    assert (
        read_json(next(out.glob("cells/seq_000/dbscan+kalman+track-quality-*/cell.json")))["status"] == "ok"
    )


THROWAWAY = """
from dataclasses import dataclass

from stella_bench.plugins import Filter, Range, param


@dataclass(frozen=True)
class EveryOtherParams:
    keep_every: int = param(2, "", "keep one sample of this many", search=Range(1, 4))


class EveryOther(Filter):
    name = "every-other"
    description = "keeps every n-th sample of each track"
    Params = EveryOtherParams

    def _filter(self, tracks, clusters):
        order = tracks.groupby("track_id").cumcount()
        return tracks[(order % self.params.keep_every == 0).to_numpy()]
"""


@pytest.fixture
def throwaway_filter(tmp_path, monkeypatch):
    """A filter in a package of its own, registered by its entry point (the registry rescanned,
    and restored afterwards)."""
    from builders import install_package

    from stella_bench.grid.registry import FILTERS

    entry_points = "[stella_bench.filters]\nevery-other = throwaway_filter:EveryOther\n"
    install_package(tmp_path, monkeypatch, "throwaway_filter", THROWAWAY, entry_points, rescan=(FILTERS,))
    return tmp_path


def test_a_filter_from_its_own_package_is_listed_passes_the_kit_and_runs(
    throwaway_filter, tiny_dataset, tmp_path, capsys
):
    from stella_bench.grid.registry import FILTERS
    from stella_bench.testing import check_filter

    assert main(["list"]) == 0
    listing = capsys.readouterr().out
    assert "every-other" in listing and "keep_every" in listing
    assert "track-quality" in listing and "min_duration_s" in listing and "uod" in listing
    with pytest.raises(AssertionError, match="samples of uniform motion removed"):
        check_filter(FILTERS.get("every-other"))  # it removes good samples: the kit says so
    check_filter(FILTERS.get("every-other"), keep_every=1)
    out = tmp_path / "r"
    run = ["run", str(tiny_dataset), "--out", str(out), "--split", "all", "--workers", "1"]
    assert main([*run, "--detectors", "dbscan", "--trackers", "kalman", "--filters", "every-other"]) == 0
    cells = {c["method"]["method"]: c for c in iter_cells(out) if c["sequence"] == "seq_000"}
    assert set(cells) == {"dbscan+kalman", "dbscan+kalman+every-other"}
    full, half = (cells[m]["n_track_rows"] for m in ("dbscan+kalman", "dbscan+kalman+every-other"))
    assert half < full and half >= full // 2


def test_a_tuned_chain_runs_its_own_filters_and_a_tuned_pair_the_runs(tiny_dataset, tmp_path):
    det, trk, other = (
        resolve_names("detector", "dbscan", {})[0],
        *resolve_names("tracker", "kalman,kalman-rts", {}),
    )
    quality, uod = resolve_names("filter", "track-quality,uod", {})
    chains = [(), (quality,)]
    pairs = [(det, trk, ()), (det, other, (uod,))]
    plan = plan_grid(tiny_dataset, tmp_path / "r", [], [], pairs=pairs, filter_chains=chains, split="val")
    names = sorted(path.name.rsplit("-", 1)[0] for path in plan.cell_paths)
    # The pair without filters runs unfiltered and with --filters' chain; the tuned chain alone.
    assert names == ["dbscan+kalman", "dbscan+kalman+track-quality", "dbscan+kalman-rts+uod"]
