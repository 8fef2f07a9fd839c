"""What the demo prints of its board: each detector's best row, in the board's order."""

import shutil
from pathlib import Path

from stella_bench.cli.grid import best_rows_markdown

BOARD = Path(__file__).resolve().parents[2] / "leaderboards" / "ci" / "leaderboard.csv"


def test_the_demo_prints_the_best_row_of_each_detector(tmp_path):
    shutil.copy(BOARD, tmp_path / "leaderboard.csv")
    text = best_rows_markdown(tmp_path / "leaderboard.csv")
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines()[2:]]
    detectors = [r[1] for r in rows]
    assert detectors == ["recurrent", "heatmap", "trackpy", "pixelwise", "kdtree", "dbscan", "image"]
    assert rows[0][2] == "kalman-rts"  # the board's first row: its best by hota
    assert rows[3][2] == "kalman-rts-corr"
