"""A disc data set's leaderboard: the disc scores appear (and only there), with the per-ring table
of STELLA Fig. 8 b/c."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scenes import SMALL_DISC
from stella_bench.generators.dataset_gen import generate_dataset

from stella_bench.grid.results import iter_cells
from stella_bench.grid.runner import plan_grid, resolve_names, run_grid
from stella_bench.reports.leaderboard import write_leaderboard


@pytest.fixture(scope="module")
def disc_results(tmp_path_factory):
    root = tmp_path_factory.mktemp("disc")
    # The disc preset's first two sequences: PI1 at 2.5 Hz (the paper's slowest, where the
    # baselines' defaults, tuned for 600 px/s, follow every ring) and at 5 Hz.
    small = {**SMALL_DISC, "duration_s": 0.03, "readout": False}
    generate_dataset("disc", root / "disc", n_sequences=2, overrides=small, progress=False)
    plan = plan_grid(
        root / "disc",
        root / "results",
        resolve_names("detector", ["dbscan"], {}),
        resolve_names("tracker", ["kalman", "spline"], {}),
        split="all",
    )
    run_grid(plan, workers=1, progress=False)
    return root / "results"


@pytest.mark.slow
def test_the_disc_scores_and_the_ring_table_are_written(disc_results, tmp_path):
    paths = write_leaderboard(disc_results, tmp_path / "lb", split="all", n_boot=20)
    table = pd.read_csv(paths["csv"])
    rings = pd.read_csv(paths["disc_rings"])
    assert {"disc_speed_ratio", "disc_speed_spread", "disc_ring_bias_max"} <= set(table.columns)
    assert sorted(set(rings["ring"])) == [1, 2, 3] and len(rings) == 6  # 3 rings x 2 trackers
    for row in table.itertuples():
        mine = rings[(rings["detector"] == row.detector) & (rings["tracker"] == row.tracker)]
        # The pooled ratio is the pair-weighted mean of the rings'; the largest bias is a ring's.
        assert row.disc_speed_ratio == pytest.approx(np.average(mine["speed_ratio"], weights=mine["n_pairs"]))
        assert row.disc_ring_bias_max == pytest.approx(np.max(np.abs(mine["speed_ratio"] - 1)))
        assert 0.5 < row.disc_speed_ratio < 1.5 and 0 <= row.disc_speed_spread < 1
    assert "disc_speed_ratio" in paths["md"].read_text() and "disc_speed_spread" in paths["html"].read_text()
    # The usual scores rate by rate: each rate's row pools its own sequence only.
    rates = pd.read_csv(paths["disc_rates"])
    assert rates["rate_hz"].tolist() == [2.5, 5.0, 2.5, 5.0] and set(rates["n_sequences"]) == {1}
    for cell in iter_cells(disc_results):
        row = rates[
            (rates["method"] == cell["method"]["method"]) & (rates["rate_hz"] == cell["disc_rate_hz"])
        ]
        assert row["medae_xy"].item() == pytest.approx(cell["metrics"]["medae_xy"], rel=1e-6)
    assert "## By rotation rate" in paths["md"].read_text()
