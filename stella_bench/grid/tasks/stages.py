"""What a worker measures and records of a stage: its wall and CPU time and peak memory
(`Stage`), and a plugin's failure as the cell's error (`error_record`, `plugin_traceback`)."""

from __future__ import annotations

import resource
import time
import traceback
from pathlib import Path
from typing import Any

from stella_bench._machine import machine
from stella_bench._memory import release_free_memory
from stella_bench.errors import InvalidOutputError
from stella_bench.grid.shared import Ledger

__all__ = ["DATA_STAGE", "PIPELINE", "Stage", "error_record", "plugin_traceback", "status_of"]

#: The stage of an error raised while reading the data set (not a plugin's fault): `run` reports
#: such a failure and exits non-zero, naming the file.
DATA_STAGE = "data"
#: The stage name of a pipeline's work in a cell's timing and error records.
PIPELINE = "pipeline"


def _peak_rss_reset() -> bool:
    """Reset the kernel's peak-RSS mark for this process (Linux), so each stage reports its own."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def _status_mb(field: str) -> float | None:
    """A memory figure of this process from /proc/self/status (Linux), in MiB; None elsewhere."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return None


def _peak_rss_mb() -> float:
    peak = _status_mb("VmHWM")
    if peak is not None:
        return peak
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # since the process started


class Stage:
    """Wall and CPU seconds and peak RSS of one stage, which starts by handing the heap's free
    pages back (`release_free_memory`)."""

    def __enter__(self) -> Stage:
        release_free_memory()
        self.rss_is_stage = _peak_rss_reset()
        self.start_rss_mb = _status_mb("VmRSS")  # what the worker held as the stage began
        self.wall0, self.cpu0 = time.perf_counter(), time.process_time()
        self.shared: dict[str, float] = {}
        return self

    def __exit__(self, *exc) -> None:
        self.wall_s = time.perf_counter() - self.wall0
        self.cpu_s = time.process_time() - self.cpu0
        self.peak_rss_mb = _peak_rss_mb()

    def charge(self, ledger: Ledger) -> None:
        """Make the stage's times what it costs alone: the shared tables it read count with the
        time their computation took, not the time spent waiting for and reading them."""
        if ledger.n_read or ledger.n_computed:
            self.shared = {"measured_wall_s": self.wall_s, "shared_wall_s": ledger.read_wall_s}
            self.wall_s += ledger.wall_adjust_s
            self.cpu_s += ledger.cpu_adjust_s

    def summary(self, n_in: int, what: str = "events") -> dict[str, Any]:
        """Timings, with the stage's input counted in ``what`` (``events``, ``track_rows``)."""
        return {
            **self.shared,  # a stage that read shared tables: what it took, and what it was charged
            "wall_s": self.wall_s,
            "cpu_s": self.cpu_s,
            f"{what}_in": int(n_in),
            f"{what}_per_s": n_in / self.wall_s if self.wall_s > 0 else None,
            "peak_rss_mb": self.peak_rss_mb,
            "peak_rss_scope": "stage" if self.rss_is_stage else "process",
            "start_rss_mb": self.start_rss_mb,
            "machine": machine(),  # the timings, and a learned detector's last bits, depend on it
        }


#: The grid's own folder: a failed cell's frames in it are the harness's (executors, tasks, the
#: plugin bases' validation), those after the last of them the plugin's.
_GRID = Path(__file__).resolve().parents[1]


def plugin_traceback(exc: BaseException) -> str:
    """The traceback of ``exc`` from the first frame after the grid's own (the plugin's code and
    what it called), ending with the exception's line; only that line where the grid raised it
    (an invalid output, a fault of the data)."""
    frames = traceback.extract_tb(exc.__traceback__)
    in_grid = [i for i, f in enumerate(frames) if Path(f.filename).resolve().is_relative_to(_GRID)]
    own = frames[in_grid[-1] + 1 :] if in_grid else frames
    head = ["Traceback (the plugin's frames, most recent call last):\n"] if own else []
    lines = [*head, *traceback.format_list(own), *traceback.format_exception_only(type(exc), exc)]
    text = "".join(lines)
    return text if len(text) <= 4000 else "...\n" + text[-4000:]  # the end is where it failed


def error_record(exc: BaseException, stage: str) -> dict[str, str]:
    lines = traceback.format_exception(type(exc), exc, exc.__traceback__)
    return {
        "stage": stage,
        "type": type(exc).__name__,
        "message": str(exc)[:2000],
        "traceback": "".join(lines[-12:])[-4000:],  # the end is where the plugin failed
        "plugin_traceback": plugin_traceback(exc),
    }


def status_of(exc: BaseException) -> str:
    return "invalid" if isinstance(exc, InvalidOutputError) else "failed"
