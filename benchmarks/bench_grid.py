"""The grid's cost on one sequence: `stella-bench run` of some detectors with every tracker, its wall
time, the sums of its stages and their peak RSS, optionally beside another revision.

Run on demand, on a generated full-size data set (its first test sequence by default):

    python benchmarks/bench_grid.py DATASET [--detectors pixelwise] [--trackers all] [--workers 1]
        [--repeat 1] [--against-rev REV]

Each run is a fresh ``python -m stella_bench run`` into its own empty results folder (nothing
cached), so the time is the one a user's first run takes. ``--against-rev REV`` checks REV out into a
temporary worktree (`_revision`) and alternates its runs with this tree's on the same sequence; it
reports both sides' medians, the ratios, and whether every cell's metrics are identical; then
each detector's detection time and each pair's detect + track time (medians). Each side first
runs the same grid once, unmeasured, on a one-sequence `abc-ci` data set, so that neither side's
figures include compiling its numba loops. This tree's side
imports the working tree afresh in every run: leave it unchanged until the benchmark ends.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from _revision import own_numba_cache, revision_python  # noqa: E402
from _timing import print_machine  # noqa: E402

STAGES = ("detection", "tracking", "scoring")


def _stages(cell: dict) -> tuple[str, str]:
    """A cell record's (method label, detector label), of this revision's form or an older one's
    (this process does not import stella-bench: the revisions' records are read as JSON)."""
    method = cell.get("method")
    if isinstance(method, dict):
        return method["method"], method["detector"]
    return f"{cell['detector_label']}+{cell['tracker_label']}", cell["detector_label"]


def warm_up_data(out: Path) -> Path:
    """A small data set (one `abc-ci` sequence) to run each side's grid on once before timing.

    A revision's worktree starts with an empty numba cache, so its first run compiles every
    compiled loop it reaches: about 5 s a detector (dbscan 9.9 s against 4.2 s warm on a 13 M-event
    sequence, in a median of two runs), which a run without this warm-up counted as its time."""
    command = [
        sys.executable,
        "-m",
        "stella_bench",
        "generate",
        "abc-ci",
        "--out",
        str(out),
        "--sequences",
        "1",
    ]
    subprocess.run(command, check=True, capture_output=True, text=True, cwd=tempfile.gettempdir())
    return out


def run_once(
    python: str,
    args: argparse.Namespace,
    out: Path,
    dataset: Path | None = None,
    split: str | None = None,
    env: dict | None = None,
) -> dict:
    """One grid run in a fresh process: wall time (s), per-stage sums (s) and peak RSS (MB), and
    each cell's metrics by its folder name (on ``dataset`` and ``split``, default the arguments')."""
    dataset = Path(args.dataset) if dataset is None else dataset
    command = [python, "-m", "stella_bench", "run", str(dataset.resolve()), "--out", str(out)]
    command += [
        "--split",
        split or args.split,
        "--sequences",
        "1",
        "--detectors",
        args.detectors,
        "--trackers",
        args.trackers,
    ]
    command += ["--workers", str(args.workers), "--pipelines", "none"]
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, text=True, cwd=tempfile.gettempdir(), env=env)
    wall = time.perf_counter() - start
    cells = [json.loads(p.read_text()) for p in sorted(out.glob("cells/*/*/cell.json"))]
    label = {id(c): _stages(c)[0] for c in cells}
    detections = {json.dumps(c["detector"], sort_keys=True): c["timing"]["detection"] for c in cells}
    sums = {"detection": sum(d["wall_s"] for d in detections.values())}
    rss = {"detection": max(d["peak_rss_mb"] for d in detections.values())}
    for stage in STAGES[1:]:
        sums[stage] = sum(c["timing"][stage]["wall_s"] for c in cells)
        rss[stage] = max(c["timing"][stage]["peak_rss_mb"] for c in cells)
    metrics = {label[id(c)]: c["metrics"] for c in cells}
    # Per pair, detect + track (s): what one pipeline costs a user on this sequence.
    pipeline = {
        label[id(c)]: c["timing"]["detection"]["wall_s"] + c["timing"]["tracking"]["wall_s"] for c in cells
    }
    by_detector = {_stages(c)[1]: c["timing"]["detection"]["wall_s"] for c in cells}
    return {
        "wall_s": wall,
        "detection_s": by_detector,
        "stage_s": sums,
        "rss_mb": rss,
        "metrics": metrics,
        "pipeline_s": pipeline,
        "n_cells": len(cells),
    }


def report(label: str, runs: list[dict]) -> dict:
    med = {"wall_s": statistics.median(r["wall_s"] for r in runs)}
    for stage in STAGES:
        med[stage] = statistics.median(r["stage_s"][stage] for r in runs)
        med[f"{stage}_rss"] = statistics.median(r["rss_mb"][stage] for r in runs)
    stages = ", ".join(f"{s} {med[s]:.1f} s ({med[f'{s}_rss']:.0f} MB)" for s in STAGES)
    print(f"{label:9s} {runs[0]['n_cells']} cells: wall {med['wall_s']:.1f} s; stage sums {stages}")
    return med


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", help="a generated data set (full-size abc, say)")
    parser.add_argument("--detectors", default="pixelwise", help="as for `run` (default: pixelwise)")
    parser.add_argument("--trackers", default="all", help="as for `run` (default: all)")
    parser.add_argument("--split", default="test", help="its first sequence is run (default: test)")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--repeat", type=int, default=1, help="runs per side (median)")
    parser.add_argument("--against-rev", default=None, metavar="REV", help="also time this git revision")
    args = parser.parse_args()
    print_machine()
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        sides = {"this": sys.executable}
        if args.against_rev:
            reference = stack.enter_context(revision_python(args.against_rev, Path(tmp) / "rev"))
            sides = {args.against_rev[:9]: reference, **sides}
        warm = warm_up_data(Path(tmp) / "warm-data")
        envs = {name: own_numba_cache(Path(tmp), name) for name in sides}
        for name, python in sides.items():  # unmeasured: compiles into each side's own numba cache
            run_once(python, args, Path(tmp) / f"{name}-warm", dataset=warm, split="all", env=envs[name])
        runs: dict[str, list[dict]] = {name: [] for name in sides}
        for i in range(args.repeat):  # alternate, so that drift in the machine hits both
            for name, python in sides.items():
                runs[name].append(run_once(python, args, Path(tmp) / f"{name}-{i}", env=envs[name]))
    trackers = "every tracker" if args.trackers == "all" else f"trackers {args.trackers}"
    print(f"{args.dataset}: detectors {args.detectors}, {trackers}, {args.workers} worker(s)")
    medians = {name: report(name, r) for name, r in runs.items()}
    if args.against_rev:
        ref = next(name for name in sides if name != "this")
        ratios = ", ".join(
            f"{k} {medians['this'][k] / medians[ref][k]:.2f}" for k in ("wall_s", *STAGES) if medians[ref][k]
        )
        same = all(r["metrics"] == runs[ref][0]["metrics"] for r in runs["this"])
        print(f"this / {ref}: {ratios}; every cell's metrics identical: {same}")
    print("detection per detector (s, median):")
    for detector in sorted(runs["this"][0]["detection_s"]):
        row = {
            name: statistics.median(r["detection_s"][detector] for r in side) for name, side in runs.items()
        }
        print(f"  {detector:40s} " + "  ".join(f"{name} {v:6.2f}" for name, v in row.items()))
    print("detect + track per pair (s, median):")
    for pair in sorted(runs["this"][0]["pipeline_s"]):
        row = {name: statistics.median(r["pipeline_s"][pair] for r in side) for name, side in runs.items()}
        print(f"  {pair:40s} " + "  ".join(f"{name} {v:6.2f}" for name, v in row.items()))


if __name__ == "__main__":
    main()
