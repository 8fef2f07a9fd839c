"""Time and peak memory of the track filters on a dense field: a grid of particles in uniform
motion (`stella_bench.testing.uniform_tracks`), each filter in a process of its own.

    python benchmarks/bench_filters.py [--nx 40 --ny 25 --spacing-px 8 --samples 232]

The default field has 232,000 samples and 164 neighbours per sample at uod's defaults, like the
densest disc sequence's tracks. Prints wall seconds and peak RSS per filter (median of --repeats).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

from _timing import print_machine

CHILD = """
import json, resource, sys, time
from stella_bench.grid.registry import FILTERS
from stella_bench.testing import uniform_tracks
nx, ny, spacing, samples, name = json.loads(sys.argv[1])
tracks = uniform_tracks(nx, ny, spacing_px=spacing, n_samples=samples)
start = time.perf_counter()
kept = FILTERS.get(name)().run(tracks)
wall = time.perf_counter() - start
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
print(json.dumps({"samples": len(tracks), "kept": len(kept), "wall_s": wall, "peak_rss_mb": peak}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nx", type=int, default=40)
    parser.add_argument("--ny", type=int, default=25)
    parser.add_argument("--spacing-px", type=float, default=8.0)
    parser.add_argument("--samples", type=int, default=232)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    print_machine()
    for name in ("track-quality", "uod"):
        runs = []
        for _ in range(args.repeats):
            config = json.dumps([args.nx, args.ny, args.spacing_px, args.samples, name])
            out = subprocess.run(
                [sys.executable, "-c", CHILD, config], capture_output=True, text=True, check=True
            )
            runs.append(json.loads(out.stdout))
        wall = statistics.median(r["wall_s"] for r in runs)
        peak = statistics.median(r["peak_rss_mb"] for r in runs)
        print(f"{name:>14}: {runs[0]['samples']:,} samples, {wall:.1f} s, peak {peak:.0f} MB")


if __name__ == "__main__":
    main()
