"""Timing helper shared by the benchmark scripts (run them from the repository root)."""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def timed(fn: Callable[[], T], repeat: int) -> tuple[float, T]:
    """Median wall time in s of ``repeat`` calls of ``fn``, and the last call's result."""
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def print_machine() -> None:
    """Print the machine's line (`stella_bench._machine`): a figure compares only with those
    measured on the same CPU, and this project's sessions ran on several."""
    from stella_bench._machine import describe, machine

    print(f"machine: {describe(machine())}", flush=True)
