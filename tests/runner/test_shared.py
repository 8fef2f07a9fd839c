"""Tables a detection's trackers share in a grid run: computed once, read back bit for bit, each
cell charged the computation's time, nothing left behind."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pandas as pd
import pytest

from stella_bench.data.dataset import open_dataset
from stella_bench.grid.plugin_spec import resolve_plugin
from stella_bench.grid.results import read_json, read_table_npz
from stella_bench.grid.runner import _sharing_order, plan_grid, resolve_names, run_grid
from stella_bench.grid.shared import shared_table, sharing, table_checksum


def source_table(n=50):
    rng = np.random.default_rng(3)
    return pd.DataFrame(
        {"cluster_id": np.repeat(np.arange(5), n // 5), "t": rng.random(n), "x": rng.random(n)}
    )


class Counting:
    """A compute that counts its calls and returns a table of the source's sums."""

    def __init__(self, source, delay_s=0.0):
        self.source, self.delay_s, self.calls = source, delay_s, 0

    def __call__(self):
        self.calls += 1
        time.sleep(self.delay_s)
        g = self.source.groupby("cluster_id")
        return pd.DataFrame({"track_id": g.size().index.to_numpy(), "x": g["x"].sum().to_numpy() / 3})


def test_outside_a_grid_cell_it_computes_every_time_and_stores_nothing(tmp_path):
    compute = Counting(source_table())
    first = shared_table("sums", {"k": 1}, compute.source, compute)
    second = shared_table("sums", {"k": 1}, compute.source, compute)
    with sharing(None):
        shared_table("sums", {"k": 1}, compute.source, compute)
    assert compute.calls == 3
    pd.testing.assert_frame_equal(first, second)
    assert list(tmp_path.iterdir()) == []


def test_the_second_cell_reads_the_first_cells_table_bit_for_bit_and_is_charged_its_time(tmp_path):
    compute = Counting(source_table(), delay_s=0.2)
    with sharing(tmp_path) as first_cell:
        made = shared_table("sums", {"k": 1}, compute.source, compute)
    with sharing(tmp_path) as second_cell:
        read = shared_table("sums", {"k": 1}, compute.source, compute)
    assert compute.calls == 1
    pd.testing.assert_frame_equal(read, made, check_exact=True)
    assert read["x"].to_numpy().tobytes() == made["x"].to_numpy().tobytes()
    assert (first_cell.n_computed, first_cell.n_read) == (1, 0)
    assert (second_cell.n_computed, second_cell.n_read) == (0, 1)
    # Both are charged the 0.2 s the computation took; the reader spent far less of it.
    cost = json.loads(next(tmp_path.glob("sums-*.json")).read_text())
    assert cost["wall_s"] >= 0.2
    assert first_cell.charged_wall_s == second_cell.charged_wall_s == cost["wall_s"]
    assert second_cell.read_wall_s == cost["wall_s"] and first_cell.read_wall_s == 0.0
    assert second_cell.spent_wall_s < 0.2 <= second_cell.wall_adjust_s + second_cell.spent_wall_s


def test_other_parameters_or_another_source_compute_their_own(tmp_path):
    source = source_table()
    changed = source.copy()
    changed.loc[7, "x"] = np.nextafter(changed.loc[7, "x"], 2.0)  # one value, one ulp
    compute = Counting(source)
    with sharing(tmp_path):
        shared_table("sums", {"k": 1}, source, compute)
        shared_table("sums", {"k": 2}, source, compute)
        shared_table("other", {"k": 1}, source, compute)
        shared_table("sums", {"k": 1}, changed, compute)
        shared_table("sums", {"k": 1}, source.copy(), compute)  # an equal table: read
    assert compute.calls == 4


def test_a_table_whose_cost_was_never_written_is_computed_again(tmp_path):
    compute = Counting(source_table())
    with sharing(tmp_path):
        shared_table("sums", {"k": 1}, compute.source, compute)
    next(tmp_path.glob("sums-*.json")).unlink()  # a writer killed between the table and its cost
    with sharing(tmp_path) as ledger:
        shared_table("sums", {"k": 1}, compute.source, compute)
    assert compute.calls == 2 and ledger.n_computed == 1


def test_two_cells_asking_at_once_compute_it_once(tmp_path):
    compute = Counting(source_table(), delay_s=0.3)
    results, ledgers = [None, None], [None, None]

    def cell(i):
        with sharing(tmp_path) as ledger:
            results[i] = shared_table("sums", {"k": 1}, compute.source, compute)
        ledgers[i] = ledger

    threads = [threading.Thread(target=cell, args=(i,)) for i in range(2)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert compute.calls == 1
    assert sorted(ledger.n_read for ledger in ledgers) == [0, 1]
    pd.testing.assert_frame_equal(results[0], results[1], check_exact=True)


def test_the_checksum_tells_equal_tables_from_changed_ones():
    a = source_table().assign(kind=pd.Categorical(["events", "points"] * 25))
    assert table_checksum(a) == table_checksum(a.copy())
    assert table_checksum(a) != table_checksum(a.iloc[:-1])
    assert table_checksum(a) != table_checksum(a.assign(t=a["t"].astype(np.float32)))
    assert table_checksum(a) != table_checksum(a.assign(kind=pd.Categorical(["points", "events"] * 25)))
    with pytest.raises(TypeError, match="'label'"):
        table_checksum(a.assign(label=["a"] * len(a)))


def test_each_tables_first_asker_runs_first_then_the_trackers_that_share_nothing():
    names = ["hybrid-xk-uks", "hybrid-xk-uks-corr", "hybrid-xk-us", "kalman", "spline", "spline-corr"]
    ordered = [s.name for s, _ in _sharing_order([(t, [()]) for t in resolve_names("tracker", names, {})])]
    assert ordered == [
        "hybrid-xk-uks",
        "hybrid-xk-us",
        "kalman",
        "hybrid-xk-uks-corr",
        "spline",
        "spline-corr",
    ]


def test_a_detection_shares_only_where_two_of_its_cells_to_run_declare_one_table(tiny_dataset, tmp_path):
    def shared_paths(trackers, out):
        plan = plan_grid(
            tiny_dataset,
            out,
            resolve_names("detector", ["dbscan"], {}),
            resolve_names("tracker", trackers, {}),
        )
        return {task.tracker.name: task.shared_path for task in plan.cells}

    alone = shared_paths(["spline", "hybrid-xk-uks", "kalman"], tmp_path / "a")  # no table asked twice
    assert set(alone.values()) == {None}
    paired = shared_paths(["spline", "hybrid-xk-us", "kalman"], tmp_path / "b")
    assert len(set(paired.values())) == 1 and None not in paired.values()
    assert str(tmp_path / "b" / ".shared") in paired["kalman"]


SHARING = ["spline", "spline-corr", "hybrid-xk-us", "hybrid-xk-uks", "hybrid-xks-uks", "kalman"]


@pytest.mark.slow
@pytest.mark.parametrize("workers", [1, 2])
def test_a_grid_that_shares_tables_stores_the_same_tracks_as_each_tracker_alone(
    tiny_dataset, tmp_path, workers
):
    out = tmp_path / "r"
    plan = plan_grid(
        tiny_dataset,
        out,
        resolve_names("detector", ["dbscan"], {}),
        resolve_names("tracker", SHARING, {}),
        split="test",
    )
    stale = out / ".shared" / "seq_002" / "dbscan-0" / "spline-clusters-0.npz"  # a killed run's
    stale.parent.mkdir(parents=True)
    stale.write_bytes(b"not a table")
    assert run_grid(plan, workers=workers, progress=False) == {"ok": len(SHARING)}
    assert not (out / ".shared").exists()
    clusters = read_table_npz(next(out.glob("detections/*/*/clusters.npz")))
    with open_dataset(tiny_dataset).open(plan.sequences[0]) as seq:
        events = seq.events()
    readers = 0
    for path in out.glob("cells/*/*/cell.json"):
        cell = read_json(path)
        name = cell["method"]["tracker"]
        alone = resolve_plugin("tracker", name).instantiate().run(clusters, events)  # outside a grid
        assert len(alone) > 0, name
        pd.testing.assert_frame_equal(read_table_npz(path.parent / "tracks.npz"), alone, check_exact=True)
        tracking = cell["timing"]["tracking"]
        if name == "kalman":
            assert "shared_wall_s" not in tracking
            continue
        # A reader's tracking time is what the pair costs alone: its own work plus the table's
        # computation, never less than the part another cell computed.
        assert tracking["wall_s"] >= tracking["shared_wall_s"] >= 0.0
        readers += tracking["shared_wall_s"] > 0
    assert readers == 3  # of the three spline-clusters and two spline-kalman askers, one each computed
