"""Results that several trackers of one detection compute alike, computed once per grid run.

Four of the registered trackers fit the same smoothing splines to a detection's clusters
(``spline``, ``spline-corr``, ``hybrid-xk-us``, ``hybrid-xk-us-corr``: the correction is applied
after the fit) and four fit the same spline to the same Kalman positions (``hybrid-xk-uks``,
``hybrid-xks-uks`` and their ``-corr``). FITPACK's fits are most of those trackers' time; on the
full abc board the eight took 42.6 of the 131.3 min of stage time. A tracker asks for such a
result with `shared_table`, naming it, the parameters it depends on and the table it is computed
from; inside a grid cell (`sharing`, entered by the cell's task) the first cell that asks computes
it and stores it beside the run's detection, and the detection's other cells that ask with equal
parameters and an equal input read it. The input is known by a checksum of its columns' bytes
(CRC-32, 3.6 GB/s here: 0.06 s for a 6.5 M-row cluster table), so a plugin that hands another
table, or the same tracker on Kalman tracks of other parameters, computes its own.

What is read is the same table, bit for bit, as computing it again would give (it is stored as
``.npz``, every column's bytes kept), so no metric depends on which cell came first, on the
executor or on the number of workers. Two workers that ask at once do not both compute it: the
second waits on the first's file lock (released by the kernel if the first is killed), then
reads; if the first failed, it computes the table itself.

**Timings stay each pair's own.** A leaderboard's tracking time is what the pair costs run alone,
so a cell that reads a shared table is charged the wall and CPU time its computation took (as
every cell of a sequence is charged its detection's time) instead of the time it spent waiting
for and reading it: `Ledger` holds both, and the cell's tracking record says how much of its time
was computed by another cell (``shared_wall_s``). The run's own wall time is what it saves.

Outside a grid cell (a tracker called from Python, the tests), and in a cell whose detection has
no other cell to run that declares one of its tables (`Tracker.shared_tables`; a tuning trial
runs one tracker), nothing is stored: `shared_table` computes.

The tables live under the results folder's ``.shared/`` for the run only: `run_grid` clears it
when it starts (a killed run's) and when it ends, and under ``--keep scores`` a detection's with
the detection itself.
"""

from __future__ import annotations

import contextlib
import contextvars
import fcntl
import json
import os
import time
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from stella_bench.data._atomic import atomic_path
from stella_bench.data._npz import read_table_npz, write_table_npz
from stella_bench.grid.results import digest

__all__ = ["Ledger", "shared_table", "sharing", "table_checksum"]


@dataclass
class Ledger:
    """What one cell's shared tables cost: ``charged_*`` the time their computation took (in this
    cell or in the one that stored them), ``spent_*`` the time this cell spent inside
    `shared_table` (waiting, reading, or computing)."""

    charged_wall_s: float = 0.0
    charged_cpu_s: float = 0.0
    spent_wall_s: float = 0.0
    spent_cpu_s: float = 0.0
    #: Of ``charged_wall_s``, the part another cell computed (this cell read it).
    read_wall_s: float = 0.0
    n_read: int = 0
    n_computed: int = 0

    @property
    def wall_adjust_s(self) -> float:
        """Seconds to add to the cell's measured wall time to make it the pair's cost run alone."""
        return self.charged_wall_s - self.spent_wall_s

    @property
    def cpu_adjust_s(self) -> float:
        return self.charged_cpu_s - self.spent_cpu_s


@dataclass(frozen=True)
class _Scope:
    folder: Path | None
    ledger: Ledger


_scope: contextvars.ContextVar[_Scope | None] = contextvars.ContextVar("stella_bench_shared", default=None)


@contextlib.contextmanager
def sharing(folder: str | os.PathLike | None) -> Iterator[Ledger]:
    """Within the block, `shared_table` stores its tables in ``folder`` (None: computes, stores
    nothing) and accounts for them in the yielded `Ledger`."""
    ledger = Ledger()
    token = _scope.set(_Scope(None if folder is None else Path(folder), ledger))
    try:
        yield ledger
    finally:
        _scope.reset(token)


def shared_table(
    name: str, params: dict[str, Any], source: pd.DataFrame, compute: Callable[[], pd.DataFrame]
) -> pd.DataFrame:
    """``compute()``, or the table that another cell of this run's detection computed under the
    same ``name`` from equal ``params`` and an equal ``source``.

    Parameters
    ----------
    name : str
        What the table is (a file-name-safe word: 'spline-clusters').
    params : dict
        Every parameter the table depends on besides ``source`` (JSON-serialisable).
    source : DataFrame
        The table it is computed from (numeric, bool or categorical columns), checksummed.
    compute : callable
        Makes the table from ``source`` and ``params`` (numeric or bool columns, as
        `write_table_npz` stores).
    """
    scope = _scope.get()
    if scope is None or scope.folder is None:
        return compute()
    ledger = scope.ledger
    wall0, cpu0 = time.perf_counter(), time.process_time()
    identity = {"name": name, "params": params, "source": table_checksum(source)}
    stem = scope.folder / f"{name}-{digest(identity)}"
    table_path, cost_path = stem.with_suffix(".npz"), stem.with_suffix(".json")
    scope.folder.mkdir(parents=True, exist_ok=True)
    with open(stem.with_suffix(".lock"), "a+") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX)  # a second asker waits for the first's table
        except OSError:  # a file system without locks (some network mounts): every cell computes
            return compute()
        try:
            cost = _stored_cost(cost_path)
            if cost is not None and table_path.is_file():
                table = read_table_npz(table_path)
                ledger.read_wall_s += cost["wall_s"]
                ledger.n_read += 1
            else:
                c_wall0, c_cpu0 = time.perf_counter(), time.process_time()
                table = compute()
                cost = {"wall_s": time.perf_counter() - c_wall0, "cpu_s": time.process_time() - c_cpu0}
                _store(table, table_path, cost, cost_path)
                ledger.n_computed += 1
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    ledger.charged_wall_s += cost["wall_s"]
    ledger.charged_cpu_s += cost["cpu_s"]
    ledger.spent_wall_s += time.perf_counter() - wall0
    ledger.spent_cpu_s += time.process_time() - cpu0
    return table


def table_checksum(table: pd.DataFrame) -> list:
    """[length, (column, dtype, CRC-32 of its bytes) ...] of a table: equal for equal tables; a
    guard against reading a result of another input, not a cryptographic hash."""
    columns = []
    for column in table.columns:
        values = table[column]
        if isinstance(values.dtype, pd.CategoricalDtype):
            categories = zlib.crc32(repr(list(values.cat.categories)).encode())
            values = values.cat.codes
        else:
            categories = None
        array = np.ascontiguousarray(values.to_numpy())
        if array.dtype.hasobject:
            raise TypeError(f"shared_table: column {column!r} holds Python objects; it cannot be checksummed")
        columns.append([str(column), array.dtype.str, zlib.crc32(memoryview(array).cast("B")), categories])
    return [len(table), columns]


def _stored_cost(path: Path) -> dict[str, float] | None:
    """The stored table's computation time, or None where there is none (the cost is written
    last, so a table without one is incomplete)."""
    try:
        cost = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return cost if isinstance(cost, dict) and {"wall_s", "cpu_s"} <= cost.keys() else None


def _store(table: pd.DataFrame, table_path: Path, cost: dict[str, float], cost_path: Path) -> None:
    with atomic_path(table_path) as tmp:
        write_table_npz(tmp, table)
    with atomic_path(cost_path) as tmp:
        tmp.write_text(json.dumps(cost))
