"""Leaderboards from a results folder: one row per data set x method (`stella_bench.grid.method`).

Metrics are pooled exactly over the split's sequences (statistics summed, per-pair errors taken
together, `stella_bench.metrics.pool`), and only for a pair whose every sequence is ``ok``: a pair
that failed, timed out or returned invalid output on some sequence shows its status counts and no
scores, since scores over the sequences it survived would not compare with the others. Beside the
pooled value, MedAE_xy, MedAE_u/``|U^|`` and t_covered get a 95 % bootstrap interval over sequences.

Written from the stored results alone (no data set needed): ``leaderboard.csv`` (every column),
``leaderboard.json`` (rows plus column units and descriptions), ``leaderboard.md`` (the main
columns) and, by `stella_bench.reports.html`, ``leaderboard.html`` and the two figures.
"""

from __future__ import annotations

from .build import build_leaderboard, sort_key
from .check import (
    CROSS_CPU_COUNT_SLACK,
    compare_deterministic,
    cross_cpu_tolerances,
    leaderboard_machines,
    machines_note,
)
from .files import best_of_each, read_board, write_leaderboard
from .markdown import markdown_table

__all__ = [
    "CROSS_CPU_COUNT_SLACK",
    "best_of_each",
    "build_leaderboard",
    "compare_deterministic",
    "cross_cpu_tolerances",
    "leaderboard_machines",
    "machines_note",
    "markdown_table",
    "read_board",
    "sort_key",
    "write_leaderboard",
]
