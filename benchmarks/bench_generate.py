"""Generator speed and memory: one full-scale ``abc`` sequence (1280 x 720 px, ~300 particles, 2 s).

Run on demand: ``python benchmarks/bench_generate.py [--preset abc|disc-ci] [--route rendered|analytic]
[--duration-s S] [--set key=value ...]`` (the issue's disc figure: ``--preset disc-ci --set
disc_pattern=PI4 --set disc_rate_hz=49.5``)
(BLAS/OpenMP pinned to one thread). Reports wall and CPU time per stage (scene, events, file),
events written, events/s, and peak RSS. One run per call: the run itself takes tens of seconds;
repeat the call for a median. Results are checked while timing (the file reads back the events).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import resource  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
from stella_bench.generators import resolve_params  # noqa: E402
from stella_bench.generators.dataset_gen import sequence_seed  # noqa: E402
from stella_bench.generators.params import parse_set  # noqa: E402
from stella_bench.generators.presets import PRESETS  # noqa: E402
from stella_bench.generators.sequence_gen import generate_sequence  # noqa: E402

from stella_bench import open_sequence, write_sequence  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="abc")
    parser.add_argument(
        "--route", choices=("rendered", "analytic"), default=None, help="default: the preset's"
    )
    parser.add_argument("--duration-s", type=float, default=None, help="default: the preset's (2 s for abc)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="more overrides (e.g. disc_rate_hz=49.5)",
    )
    args = parser.parse_args()
    overrides = {k: v for k, v in (("route", args.route), ("duration_s", args.duration_s)) if v is not None}
    overrides.update(dict(parse_set(item) for item in args.set))
    params = resolve_params(PRESETS[args.preset].overrides, overrides)

    wall, cpu = time.perf_counter(), time.process_time()
    events, gt, attrs, _, _ = generate_sequence(params, sequence_seed(args.seed, 0))
    wall_gen, cpu_gen = time.perf_counter() - wall, time.process_time() - cpu
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "seq.h5"
        start = time.perf_counter()
        write_sequence(path, events, gt, {**attrs, "seed": args.seed, "split": "test"})
        wall_write = time.perf_counter() - start
        size = path.stat().st_size
        with open_sequence(path) as seq:
            assert seq.n_events == len(events) and seq.events(0, 10_000).equals(events.window(0, 10_000))
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    d = gt.groupby("track_id")["t"].agg(lambda s: s.max() - s.min())
    print(
        f"{args.preset}, route {params['route']}: {params['width_px']} x {params['height_px']} px, "
        f"{attrs['params']['draws']['n_particles']} particles, {params['duration_s']} s"
    )
    print(f"simulate (scene + events): {wall_gen:7.2f} s wall, {cpu_gen:7.2f} s CPU")
    print(f"write sequence file:       {wall_write:7.2f} s wall ({size / 1e6:.0f} MB)")
    print(
        f"events: {len(events):,} ({events.n_on / len(events):.1%} ON), "
        f"{len(events) / (wall_gen + wall_write) / 1e6:.2f} M events/s generated and written"
    )
    print(
        f"ground truth: {len(gt):,} samples, {gt['track_id'].nunique()} tracks, "
        f"median track {d.median():.3f} s, visible {gt['visible'].mean():.1%}"
    )
    print(f"peak RSS: {peak_mb:.0f} MB")
    assert np.all(np.diff(events.t) >= 0)


if __name__ == "__main__":
    main()
