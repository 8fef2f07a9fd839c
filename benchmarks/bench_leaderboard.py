"""Building a leaderboard from a results folder: wall time and peak RSS of `build_leaderboard`
(pooling, bootstrap intervals over sequences, timing columns), in fresh processes.

With ``--against-rev REV`` the same is timed for another git revision, the two sides alternating,
and the tables are compared: every value, the intervals included, written with 17 significant
digits, must be the same.

    python benchmarks/bench_leaderboard.py abc-output/results --split test --against-rev f744f0d
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from _revision import revision_python
from _timing import print_machine

# Run in the child: the table built once, written at full precision, and its cost reported.
CHILD = """
import json, resource, sys, time
from stella_bench.reports.leaderboard import build_leaderboard
start = time.perf_counter()
table = build_leaderboard(sys.argv[1], split=sys.argv[2])
wall = time.perf_counter() - start
table.to_csv(sys.argv[3], index=False, float_format="%.17g")
print(json.dumps({"wall_s": wall, "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "rows": len(table)}))
"""


def run_side(python: str, results: str, split: str, csv: Path) -> dict:
    done = subprocess.run(
        [python, "-c", CHILD, results, split, str(csv)], check=True, capture_output=True, text=True
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", help="a results folder (`stella-bench run --out`)")
    parser.add_argument("--split", default="test")
    parser.add_argument("--repeat", type=int, default=1, help="fresh processes per side (median)")
    parser.add_argument("--against-rev", metavar="REV", help="also time this git revision")
    args = parser.parse_args()
    print_machine()
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        work = Path(tmp)
        sides = {"this": sys.executable}
        if args.against_rev:  # as bench_generate.py and bench_grid.py set up their reference
            sides[args.against_rev] = stack.enter_context(revision_python(args.against_rev, work / "rev"))
        runs: dict[str, list[dict]] = {side: [] for side in sides}
        for i in range(args.repeat):
            for side, python in sides.items():  # alternating, so that a drift hits both
                runs[side].append(run_side(python, args.results, args.split, work / f"{side}-{i}.csv"))
                print(f"{side:10s} run {i + 1}: {runs[side][-1]['wall_s']:.1f} s", flush=True)
        medians = {side: statistics.median(r["wall_s"] for r in rs) for side, rs in runs.items()}
        for side, rs in runs.items():
            rss = max(r["rss_mb"] for r in rs)
            print(
                f"{side:10s} {medians[side]:7.1f} s (median of {len(rs)}), "
                f"peak RSS {rss:.0f} MB, {rs[0]['rows']} rows"
            )
        if args.against_rev:
            ratio = medians["this"] / medians[args.against_rev]
            same = all(
                (work / f"this-{i}.csv").read_bytes() == (work / f"{args.against_rev}-{i}.csv").read_bytes()
                for i in range(args.repeat)
            )
            print(f"ratio this / {args.against_rev}: {ratio:.2f}; tables identical: {same}")


if __name__ == "__main__":
    main()
