"""Sequence-file I/O speed: write, full read, windowed reads (ms_to_idx), sha256, peak memory.

Run on demand (``make bench`` or ``python benchmarks/bench_sequence_io.py --events 10_000_000``);
never part of the test suite. Reports medians over ``--repeat`` runs and the ratio of a windowed read
to a full read measured in the same run, so the figure means the same on a noisy shared machine.
Every timed read is checked against the stream it came from.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
from pathlib import Path

import numpy as np
from _timing import print_machine, timed

from stella_bench import EventStream, open_sequence, write_sequence
from stella_bench.data.dataset import sha256_file


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--events", type=int, default=10_000_000, help="number of events")
    parser.add_argument("--duration-s", type=float, default=2.0, help="sequence length in s")
    parser.add_argument("--repeat", type=int, default=5, help="runs per measurement (median reported)")
    args = parser.parse_args()
    print_machine()

    rng = np.random.default_rng(0)
    n, duration_us = args.events, int(args.duration_s * 1e6)
    ev = EventStream(
        rng.integers(0, 1280, n),
        rng.integers(0, 720, n),
        np.sort(rng.integers(0, duration_us, n)),
        rng.integers(0, 2, n),
        1280,
        720,
    )
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.h5"
        t_write, _ = timed(lambda: write_sequence(path, ev, None, {"duration_s": args.duration_s}), 1)
        size = path.stat().st_size
        with open_sequence(path) as seq:
            t_full, full = timed(seq.events, args.repeat)
            assert full.equals(ev)
            mid = duration_us // 2
            windows = {"1 ms": 1000, "10 ms": 10_000, "100 ms": 100_000}
            t_win = {}
            for label, width in windows.items():
                t_win[label], win = timed(lambda w=width: seq.events(mid, mid + w), args.repeat)
                assert win.equals(ev.window(mid, mid + width))
        t_hash, _ = timed(lambda: sha256_file(path), 1)
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    print(
        f"events: {n:,} over {args.duration_s} s, 1280 x 720 px; file {size / 1e6:.1f} MB "
        f"({size / n:.2f} B/event)"
    )
    print(f"write:      {t_write:8.3f} s   {n / t_write / 1e6:6.1f} M events/s")
    print(f"full read:  {t_full:8.3f} s   {n / t_full / 1e6:6.1f} M events/s (median of {args.repeat})")
    for label, t in t_win.items():
        print(f"window {label:>6}: {t * 1e3:8.2f} ms  ratio to full read {t / t_full:.4f}")
    print(f"sha256:     {t_hash:8.3f} s   {size / t_hash / 1e6:6.0f} MB/s")
    print(f"peak RSS:   {peak_mb:8.0f} MB")


if __name__ == "__main__":
    main()
