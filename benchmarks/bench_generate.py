"""Generator speed and memory: one full-scale ``abc`` sequence (1280 x 720 px, ~350 particles, 2 s),
parameters to a verified file on disk, optionally beside another revision of the generator.

Run on demand (BLAS/OpenMP pinned to one thread; every run in a fresh process, after one warm-up run
that fills numba's cache):

    python benchmarks/bench_generate.py [--preset abc] [--route rendered|analytic]
        [--duration-s S] [--set key=value ...] [--sequence-index N] [--repeat 3] [--against-rev REV]
        [--frames]

``--against-rev REV`` (a commit, e.g. the one before a speed-up) checks REV out into a temporary git
worktree, installs it into a throw-away virtual environment that shares this one's packages, and
times it on the same sequence in the same run, alternating runs; it reports each side's medians,
the ratio, and whether the two wrote the same events and ground truth (sha256 of every array).
The disc figure of the issue: ``--preset disc-ci --set disc_pattern=PI4 --set disc_rate_hz=49.5``.
``--frames`` times `generate --frames`'s own path instead (`generate_dataset` of one sequence with
its rendered frames stored): the whole of it, its peak RSS, and a digest of the frames too.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import contextlib  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
from pathlib import Path  # noqa: E402

from _revision import own_numba_cache, revision_python  # noqa: E402
from _timing import print_machine  # noqa: E402


def measure(preset: str, overrides: dict, seed: int, index: int = 0) -> dict:
    """One sequence from parameters to a verified file, in this process, as `generate` makes it:
    times (s), peak RSS (MB, taken before anything is read back), sizes and a digest of every
    stored array, read back from the file. Uses only API that older revisions have too; where
    the data set generator makes the ground truth in parts while writing (``truth_rows_per_part``),
    so does this, and that time counts as writing."""
    import inspect
    import resource
    import time

    from stella_bench.generators import dataset_gen, resolve_params
    from stella_bench.generators.presets import PRESETS
    from stella_bench.generators.sequence_gen import generate_sequence

    from stella_bench import open_sequence, write_sequence

    params = resolve_params(PRESETS[preset].overrides, overrides)
    in_parts = "truth_rows_per_part" in inspect.signature(generate_sequence).parameters
    kwargs = {"truth_rows_per_part": dataset_gen.TRUTH_ROWS_PER_PART} if in_parts else {}
    start = time.perf_counter()
    events, gt, attrs, _, _ = generate_sequence(params, dataset_gen.sequence_seed(seed, index), **kwargs)
    simulate_s = time.perf_counter() - start
    n_events, n_particles = len(events), attrs["params"]["draws"]["n_particles"]
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "seq.h5"
        write_start = time.perf_counter()
        write_sequence(path, events, gt, {**attrs, "seed": seed, "split": "test"})
        with open_sequence(path) as seq:  # the file reads back what was generated
            assert seq.n_events == len(events) and seq.events(0, 10_000).equals(events.window(0, 10_000))
        write_s = time.perf_counter() - write_start
        peak_rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        del events, gt
        size_mb = path.stat().st_size / 1e6
        digest = hashlib.sha256()
        with open_sequence(path) as seq:
            gt_rows = _hash_stored(digest, seq)
    return {
        "simulate_s": simulate_s,
        "write_s": write_s,
        "total_s": simulate_s + write_s,
        "peak_rss_mb": peak_rss_mb,
        "size_mb": size_mb,
        "n_events": n_events,
        "n_particles": n_particles,
        "gt_rows": gt_rows,
        "truth_in_parts": in_parts,
        "sha256": digest.hexdigest(),
        "label": f"{preset} sequence {index}, route {params['route']}, {params['width_px']} x "
        f"{params['height_px']} px, {params['duration_s']} s",
    }


def _hash_stored(digest, seq) -> int:
    """Feed every stored event column and ground-truth column (with its name, one at a time) into
    ``digest``; returns the ground truth's row count."""
    import numpy as np

    events = seq.events()
    for name in "xytp":
        digest.update(np.ascontiguousarray(getattr(events, name)).tobytes())
    del events
    rows = 0
    columns = getattr(seq, "ground_truth_columns", None)
    whole = seq.ground_truth() if columns is None else None  # a revision that reads it only whole
    for column in whole.columns if columns is None else columns:
        values = (whole if columns is None else seq.ground_truth([column]))[column].to_numpy()
        digest.update(column.encode() + np.ascontiguousarray(values).tobytes())
        rows = len(values)
    return rows


def measure_with_frames(preset: str, overrides: dict, seed: int) -> dict:
    """`generate --frames` for one sequence (`generate_dataset`, which older revisions have too):
    its time, its peak RSS (taken before anything is read back), and digests of what it stored."""
    import resource
    import time

    from stella_bench.generators.dataset_gen import generate_dataset

    from stella_bench import open_sequence

    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        out = Path(tmp) / "ds"
        generate_dataset(
            preset, out, seed=seed, n_sequences=1, overrides=overrides, frames=True, progress=False
        )
        total_s = time.perf_counter() - start
        peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        path = out / "seq_000.h5"
        digest = hashlib.sha256()
        with open_sequence(path) as seq:
            n_events, n_frames = seq.n_events, seq.n_frames
            for k in range(n_frames):  # one at a time, as they were written
                digest.update(seq.frames(k, k + 1).tobytes())
            params, drawn = seq.params, seq.attrs["params"]["draws"]["n_particles"]
            gt_rows = _hash_stored(digest, seq)
        size_mb = path.stat().st_size / 1e6
    return {
        "simulate_s": total_s,
        "write_s": 0.0,
        "total_s": total_s,
        "peak_rss_mb": peak_mb,
        "size_mb": size_mb,
        "n_events": n_events,
        "n_particles": drawn,
        "gt_rows": gt_rows,
        "sha256": digest.hexdigest(),
        "label": f"{preset} with --frames: {n_frames} frames of {params['width_px']} x {params['height_px']}",
    }


def _child(python: str, args: argparse.Namespace, env: dict) -> dict:
    command = [
        python,
        str(Path(__file__).resolve()),
        "--child",
        "--preset",
        args.preset,
        "--seed",
        str(args.seed),
        "--sequence-index",
        str(args.sequence_index),
    ]
    for item in _override_items(args):
        command += ["--set", item]
    if args.frames:
        command.append("--frames")
    out = subprocess.run(
        command, check=True, capture_output=True, text=True, cwd=tempfile.gettempdir(), env=env
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _override_items(args: argparse.Namespace) -> list[str]:
    items = list(args.set)
    if args.route:
        items.append(f"route={args.route}")
    if args.duration_s is not None:
        items.append(f"duration_s={args.duration_s}")
    return items


def _report(label: str, runs: list[dict]) -> dict:
    med = {
        k: statistics.median(r[k] for r in runs) for k in ("simulate_s", "write_s", "total_s", "peak_rss_mb")
    }
    first = runs[0]
    totals = ", ".join(f"{r['total_s']:.1f}" for r in runs)
    writing = "make the ground truth, write and verify" if first.get("truth_in_parts") else "write and verify"
    stages = (
        f"simulate {med['simulate_s']:6.2f} s + {writing} {med['write_s']:5.2f} s = "
        if med["write_s"]
        else "generate_dataset, the file written and hashed: "
    )
    print(
        f"{label:9s} {stages}{med['total_s']:6.2f} s, peak RSS {med['peak_rss_mb']:5.0f} MB, "
        f"file {first['size_mb']:.0f} MB (median of {len(runs)}; totals {totals} s)"
    )
    return med


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="abc")
    parser.add_argument(
        "--route", choices=("rendered", "analytic"), default=None, help="default: the preset's"
    )
    parser.add_argument("--duration-s", type=float, default=None, help="default: the preset's (2 s for abc)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--sequence-index",
        type=int,
        default=0,
        help="which sequence of the data set (abc seed 0: 13 is the largest of the first 16)",
    )
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="more overrides")
    parser.add_argument("--repeat", type=int, default=3, help="measured runs per side (median)")
    parser.add_argument("--against-rev", default=None, metavar="REV", help="also time this git revision")
    parser.add_argument("--frames", action="store_true", help="time `generate --frames` (frames stored)")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:  # no machine line: the child may run an older revision, without `_machine`
        from stella_bench.generators.params import parse_set

        overrides = dict(parse_set(s) for s in args.set)
        if args.frames:
            result = measure_with_frames(args.preset, overrides, args.seed)
        else:
            result = measure(args.preset, overrides, args.seed, args.sequence_index)
        print(json.dumps(result))
        return

    print_machine()
    with tempfile.TemporaryDirectory() as tmp, contextlib.ExitStack() as stack:
        sides = {"this": sys.executable}
        if args.against_rev:
            reference = stack.enter_context(revision_python(args.against_rev, Path(tmp)))
            sides = {args.against_rev[:9]: reference, **sides}
        envs = {name: own_numba_cache(Path(tmp), name) for name in sides}
        for name, python in sides.items():  # warm-up: numba compiles into the side's own cache
            _child(python, argparse.Namespace(**{**vars(args), "duration_s": 0.01}), envs[name])
        runs: dict[str, list[dict]] = {name: [] for name in sides}
        for _ in range(args.repeat):  # alternate, so that drift in the machine hits both
            for name, python in sides.items():
                runs[name].append(_child(python, args, envs[name]))
    first = runs["this"][0]
    print(
        f"{first['label']}: {first['n_particles']} particles, {first['n_events']:,} events, "
        f"{first['gt_rows']:,} ground-truth rows"
    )
    medians = {name: _report(name, r) for name, r in runs.items()}
    if args.against_rev:
        ref = next(name for name in sides if name != "this")
        same = {r["sha256"] for r in runs["this"] + runs[ref]}
        ratios = ", ".join(
            f"{label} {medians['this'][key] / medians[ref][key]:.2f}"
            for label, key in (("total", "total_s"), ("simulate", "simulate_s"), ("write", "write_s"))
            if medians[ref][key]
        )
        rss = medians["this"]["peak_rss_mb"] / medians[ref]["peak_rss_mb"]
        print(f"ratio this / {ref}: {ratios}, peak RSS {rss:.2f}")
        stored = "events, ground truth and frames" if args.frames else "events and ground truth"
        print(f"{stored}: " + ("identical" if len(same) == 1 else "DIFFERENT"))


if __name__ == "__main__":
    main()
