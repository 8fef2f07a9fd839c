"""Baseline speed: events/s of every detector and cluster rows/s of every tracker, one core.

Run on demand: ``python benchmarks/bench_baselines.py [--sequence FILE.h5 | --save FILE.h5]
[--duration-s S] [--detectors-only]``.
Without ``--sequence`` it generates one full-scale ``abc`` sequence (1280 x 720 px, 2 s) first.
Detectors are timed on the ON events they use; trackers on the DBSCAN clusters, after one
warm-up call each (numba loads its compiled kernels once per process, about 0.7 s). Each result is
checked (clusters found, tracks valid); one run per stage (each takes seconds), peak RSS at the end.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import resource  # noqa: E402
import time  # noqa: E402

from _timing import print_machine, timed  # noqa: E402
from stella_bench.generators import resolve_params  # noqa: E402
from stella_bench.generators.dataset_gen import sequence_seed  # noqa: E402
from stella_bench.generators.sequence_gen import generate_sequence  # noqa: E402

from stella_bench import open_sequence  # noqa: E402
from stella_bench.grid.registry import DETECTORS, TRACKERS  # noqa: E402

LEARNED = ("heatmap", "recurrent")  # timed by bench_learned.py, on a shorter stretch


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sequence", help="an existing sequence file (default: generate one abc sequence)")
    parser.add_argument("--duration-s", type=float, default=2.0, help="length of the generated sequence")
    parser.add_argument("--trackers-on", default="dbscan", help="detector whose clusters the trackers get")
    parser.add_argument("--save", help="write the generated sequence here (reuse it with --sequence)")
    parser.add_argument("--detectors-only", action="store_true", help="time the detectors, not the trackers")
    parser.add_argument("--repeat", type=int, default=3, help="runs per detector (the median is reported)")
    args = parser.parse_args()
    print_machine()
    if args.sequence:
        with open_sequence(args.sequence) as seq:
            events, duration = seq.events(), seq.duration_s
    else:
        events, _, _, _, _ = generate_sequence(
            resolve_params({"duration_s": args.duration_s}), sequence_seed(0, 0)
        )
        duration = args.duration_s
        if args.save:
            from stella_bench import write_sequence

            write_sequence(args.save, events, None, {"duration_s": duration})
    on = events.on()
    print(
        f"sequence: {len(events):,} events ({len(on):,} ON) in {duration} s: "
        f"{len(on) / duration / 1e6:.2f} M ON events/s is real time"
    )
    # The reference in the same run: selecting the ON events, which every detector does first.
    reference, _ = timed(events.on, args.repeat)
    print(f"reference: events.on() {reference:.3f} s (median of {args.repeat})")
    clusters = {}
    for name in (n for n in DETECTORS.names() if n not in LEARNED):
        DETECTORS.get(name)().run(events.window(0, 20_000))  # loads numba's compiled kernels
        wall, clusters[name] = timed(lambda name=name: DETECTORS.get(name)().run(events), args.repeat)
        n = clusters[name]["cluster_id"].nunique()
        assert n > 0, name
        print(
            f"detector {name:<10} {wall:7.2f} s  {len(on) / wall / 1e6:6.2f} M events/s  {n:5d} clusters  "
            f"({wall / reference:.0f} x the reference; median of {args.repeat})"
        )
    if args.detectors_only:
        print(f"peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
        return
    source = clusters[args.trackers_on]
    warm = source[source["cluster_id"] < 3]
    for name in TRACKERS.names():
        TRACKERS.get(name)().run(warm, events)  # loads numba's compiled kernels: a one-off per process
    for name in TRACKERS.names():
        start = time.perf_counter()
        tracks = TRACKERS.get(name)().run(source, events)
        wall = time.perf_counter() - start
        assert len(tracks) > 0, name
        print(f"tracker  {name:<20} {wall:7.2f} s  {len(source) / wall / 1e6:6.2f} M cluster rows/s")
    print(f"peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
