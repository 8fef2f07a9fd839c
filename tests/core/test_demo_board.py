"""What the demo prints of its board: each detector's best row, in the board's order."""

import csv
import shutil
from pathlib import Path

from stella_bench.cli.grid import best_rows_markdown

BOARD = Path(__file__).resolve().parents[2] / "leaderboards" / "ci" / "leaderboard.csv"


def test_the_demo_prints_the_best_row_of_each_detector(tmp_path):
    shutil.copy(BOARD, tmp_path / "leaderboard.csv")
    with BOARD.open() as f:
        board = list(csv.DictReader(f))  # sorted best first
    first: dict[str, str] = {}  # each detector's best method, and each pipeline's own row
    for row in board:
        first.setdefault(row["detector"] or row["method"], row["method"])
    text = best_rows_markdown(tmp_path / "leaderboard.csv")
    rows = [[c.strip() for c in line.strip("|").split("|")] for line in text.splitlines()[2:]]
    assert [r[1] for r in rows] == list(first.values())  # once each, in the board's order
    assert len(first) >= 5 and "trackpy" in first
