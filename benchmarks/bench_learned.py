"""Learned detectors' inference speed beside the image detector, on the same stretch of one
sequence, one core each: windows/s and ON events/s, for each inference engine (the default,
``sparse``, beside ``recurrent``'s approximate ``near-events``, the dense onnxruntime pass and
eager torch in the same run; ``--runs`` picks some).

Run on demand: ``python benchmarks/bench_learned.py [--sequence FILE.h5] [--duration-s S]
[--repeat N]``. Without ``--sequence`` it generates one full-scale ``abc`` sequence (1280 x 720 px)
of ``--duration-s`` first. Each detector runs once to warm up, then ``--repeat`` times: the median
is reported, with the ratio to the image detector's time in the same run.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import resource  # noqa: E402

from _timing import print_machine, timed  # noqa: E402
from stella_bench.generators import resolve_params  # noqa: E402
from stella_bench.generators.dataset_gen import sequence_seed  # noqa: E402
from stella_bench.generators.sequence_gen import generate_sequence  # noqa: E402

from stella_bench import open_sequence  # noqa: E402
from stella_bench.grid.registry import DETECTORS  # noqa: E402

#: (label, detector, parameters): the image detector is the reference of the ratios.
RUNS = (
    ("image", "image", {}),
    ("heatmap", "heatmap", {}),
    ("heatmap/onnxruntime", "heatmap", {"engine": "onnxruntime"}),
    ("heatmap/torch", "heatmap", {"engine": "torch"}),
    ("recurrent", "recurrent", {}),
    ("recurrent/near-events", "recurrent", {"engine": "near-events"}),
    ("recurrent/onnxruntime", "recurrent", {"engine": "onnxruntime"}),
    ("recurrent/torch", "recurrent", {"engine": "torch"}),
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sequence", help="an existing sequence file (default: generate one abc sequence)")
    parser.add_argument("--duration-s", type=float, default=0.5, help="the stretch timed, s")
    parser.add_argument("--repeat", type=int, default=3, help="runs per detector (the median is reported)")
    parser.add_argument(
        "--runs",
        default=",".join(label for label, _, _ in RUNS),
        help="the labels timed, comma-separated (the first is the reference of the ratios)",
    )
    args = parser.parse_args()
    print_machine()
    t1_us = round(args.duration_s * 1e6)
    if args.sequence:
        with open_sequence(args.sequence) as seq:
            events = seq.events(0, t1_us)
    else:
        events, _, _, _, _ = generate_sequence(
            resolve_params({"duration_s": args.duration_s}), sequence_seed(0, 0)
        )
    on = events.on()
    n_windows = round(args.duration_s / 2e-3)
    print(
        f"{events.width} x {events.height} px, {args.duration_s} s: {len(on):,} ON events, "
        f"{n_windows} windows of 2 ms"
    )
    reference = None
    chosen = args.runs.split(",")
    unknown = sorted(set(chosen) - {label for label, _, _ in RUNS})
    if unknown:
        parser.error(f"--runs: unknown label(s) {unknown}; valid: {', '.join(label for label, _, _ in RUNS)}")
    for label, name, params in sorted((r for r in RUNS if r[0] in chosen), key=lambda r: chosen.index(r[0])):
        detector = DETECTORS.get(name)(**params)
        detector.run(events.window(0, 20_000))  # warm-up: numba kernels, torch's first pass
        wall, clusters = timed(lambda d=detector: d.run(events), args.repeat)
        reference = reference or wall
        n = clusters["cluster_id"].nunique()
        assert n > 0, label
        print(
            f"detector {label:<22} {wall:7.2f} s  {n_windows / wall:8.1f} windows/s  "
            f"{len(on) / wall / 1e6:6.3f} M events/s  {n:5d} clusters  ({wall / reference:.1f} x image; "
            f"median of {args.repeat})"
        )
    print(f"peak RSS: {resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")


if __name__ == "__main__":
    main()
