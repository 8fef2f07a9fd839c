"""`leaderboard --check`: a new board against a committed one, metric by metric (timings left out;
a plugin's rows within its declared cross-CPU tolerance)."""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from stella_bench._machine import describe
from stella_bench.grid.method import upgrade_board
from stella_bench.grid.plugin_spec import base_name
from stella_bench.grid.registry import DETECTORS, TRACKERS
from stella_bench.reports.columns import (
    IDENTITY_COLUMNS,
    TIMING_COLUMNS,
    metric_specs,
)

__all__ = [
    "CROSS_CPU_COUNT_SLACK",
    "compare_deterministic",
    "cross_cpu_tolerances",
    "leaderboard_machines",
    "machines_note",
]


#: How many units a count metric (``format`` 'd': tracks, pairs, switches) of a row with a cross-CPU
#: tolerance may move beside its relative tolerance. A count moves by whole decisions: one
#: detection that rounds to the other side of a gate moves it by one, and a count of a few
#: hundred (213 outliers dropped) by 1 is 5e-3 relative. Between the abc board made on a Zen 5
#: host with AVX-512 and the same code on a Zen 3 with AVX2, `recurrent`'s rows moved their
#: counts by at most 1 (n_pairs by 111 of 12.5 M, within 1e-3), their other values by 8.3e-5. A real
#: change (a retrained model, another decoder) still moves the row's rates by far more than 1e-3.
CROSS_CPU_COUNT_SLACK = 2


def compare_deterministic(
    current: pd.DataFrame,
    reference: pd.DataFrame,
    *,
    rtol: float = 1e-9,
    plugin_rtol: Mapping[tuple[str, str], float] | None = None,
) -> list[str]:
    """Differences between two leaderboards in every column but the timings: rows present in one
    only, and values that differ (relative tolerance ``rtol``; NaN equals NaN). Empty when equal.

    ``plugin_rtol`` maps ``('detector', name)`` or ``('tracker', name)`` to a wider tolerance for
    that plugin's rows (its ``cross_cpu_rtol``: results that round differently on another CPU);
    their count metrics may also differ by `CROSS_CPU_COUNT_SLACK` units. A ``reference`` written
    before methods were recorded is compared in today's columns (`upgrade_board`); an empty cell
    equals a missing one (a CSV reads both as NaN)."""
    current, reference = (upgrade_board(t).replace({"": np.nan}) for t in (current, reference))
    plugin_rtol = dict(plugin_rtol or {})
    counts = {name for name, spec in metric_specs().items() if spec.format == "d"}
    skip = set(TIMING_COLUMNS)
    problems = []
    columns_a, columns_b = (
        [c for c in current.columns if c not in skip],
        [c for c in reference.columns if c not in skip],
    )
    if columns_a != columns_b:
        problems.append(f"columns differ: {sorted(set(columns_a) ^ set(columns_b))}")
        return problems
    key = list(IDENTITY_COLUMNS)
    a, b = current.set_index(key, drop=False), reference.set_index(key, drop=False)
    for row in sorted(set(a.index) ^ set(b.index)):
        problems.append(
            f"row {'/'.join(map(str, row))} is only in the "
            f"{'new' if row in a.index else 'committed'} leaderboard"
        )
    for row in sorted(set(a.index) & set(b.index)):
        widened = [
            plugin_rtol.get((kind, base_name(str(a.at[row, kind]))), 0.0)
            for kind in ("detector", "tracker")
            if kind in a.columns and not pd.isna(a.at[row, kind])
        ]
        row_rtol = max([rtol, *widened])
        for column in columns_a:
            if column in key:
                continue
            x, y = a.at[row, column], b.at[row, column]
            slack = CROSS_CPU_COUNT_SLACK if row_rtol > rtol and column in counts else 0
            if _differs(x, y, row_rtol, slack):
                problems.append(f"{'/'.join(map(str, row))}: {column} {y!r} -> {x!r}")
    return problems


def leaderboard_machines(path: str | os.PathLike) -> list[str] | None:
    """The machines a ``leaderboard.json`` says its timings came from, one line each (stages stored
    before the results named one are left out); None where the file is missing, unreadable or
    older than the field."""
    try:
        machines = json.loads(Path(path).read_text(encoding="utf-8")).get("machines")
    except (OSError, ValueError, AttributeError):
        return None
    if not isinstance(machines, list):
        return None
    return [describe(m["machine"]) for m in machines if isinstance(m, dict) and m.get("machine")]


def machines_note(before: list[str] | None, now: list[str] | None) -> str:
    """A line saying that a committed leaderboard's timings (``before``, `leaderboard_machines`)
    and a new one's (``now``) come from different machines, '' when they name the same or either
    is unknown: the timing columns then do not compare, and a learned row's last bits may differ
    (`cross_cpu_tolerances`)."""
    if not before or not now or set(before) == set(now):
        return ""
    return (
        f"the committed leaderboard's timings were measured on {'; '.join(before)}, these on "
        f"{'; '.join(now)}: timings do not compare, and learned rows may round differently"
    )


def cross_cpu_tolerances(table: pd.DataFrame) -> dict[tuple[str, str], float]:
    """``(kind, name) -> cross_cpu_rtol`` for the leaderboard's detectors and trackers that declare
    one (a name no longer registered, or that fails to load, is compared exactly)."""
    out = {}
    for kind, registry in (("detector", DETECTORS), ("tracker", TRACKERS)):
        for name in {base_name(n) for n in table[kind].dropna().unique()}:
            try:
                rtol = float(getattr(registry.get(str(name)), "cross_cpu_rtol", 0.0))
            except (ValueError, ImportError):
                continue
            if rtol > 0:
                out[(kind, str(name))] = rtol
    return out


def _differs(x: Any, y: Any, rtol: float, atol: float = 0.0) -> bool:
    x_missing, y_missing = pd.isna(x), pd.isna(y)
    if x_missing or y_missing:
        return bool(x_missing) != bool(y_missing)
    if isinstance(x, int | float | np.number) and isinstance(y, int | float | np.number):
        return not math.isclose(float(x), float(y), rel_tol=rtol, abs_tol=max(atol, 1e-300))
    return str(x) != str(y)
