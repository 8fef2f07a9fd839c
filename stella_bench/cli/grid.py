"""The grid commands of the command line: ``run``, ``leaderboard``, ``score`` and ``demo``."""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path
from typing import Any

from stella_bench.cli.help_format import DefaultsHelpFormatter
from stella_bench.cli.options import add_execution_options, add_track_format_options, execution_options
from stella_bench.data.track_files import TrackExtentWarning
from stella_bench.errors import DataFileError
from stella_bench.grid.plugin_spec import parse_plugin_sets
from stella_bench.grid.runner import (
    KEEP_CHOICES,
    SPLIT_CHOICES,
    check_run_options,
    data_faults,
    failure_reports,
    left_out,
    plan_grid,
    resolve_names,
    run_grid,
)
from stella_bench.reports.columns import DEFAULT_SORT, format_metric
from stella_bench.reports.leaderboard import (
    compare_deterministic,
    cross_cpu_tolerances,
    leaderboard_machines,
    machines_note,
    markdown_table,
    write_leaderboard,
)

__all__ = ["add_grid_commands"]

DEMO_SEED = 0


def _tuned_pairs(files: list[str], sets) -> list:
    """The (detector, tracker, filters) specs of each ``--params`` file, with ``--set`` on top."""
    from stella_bench.tuning.params_file import tuned_pairs

    return tuned_pairs(files, sets)


def _note_tuned_on(pairs, dataset: str, split: str) -> None:
    """Say so when a tuned pair is scored on the very split (of the same data set) it was tuned on."""
    from stella_bench.data.dataset import sha256_file

    sha = (
        sha256_file(Path(dataset) / "manifest.json") if (Path(dataset) / "manifest.json").is_file() else None
    )
    for det, trk, filters in pairs:
        tuning = det.tuning or trk.tuning or next((f.tuning for f in filters if f.tuning), None) or {}
        if sha and tuning.get("dataset_sha256") == sha and split in (tuning.get("split"), "all"):
            print(
                f"stella-bench: note: {tuning.get('file')} was tuned on split {tuning.get('split')!r} of "
                "this data set: its scores there are optimistic",
                file=sys.stderr,
            )


def _count(n: int, noun: str) -> str:
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _print_statuses(statuses, out: Path) -> None:
    counts = ", ".join(f"{n} {status}" for status, n in sorted(statuses.items()))
    print(f"cells: {counts}; results in {out}")


def _cmd_run(args: argparse.Namespace) -> int:
    check_run_options(**execution_options(args))
    sets = parse_plugin_sets(args.set)
    detectors = resolve_names("detector", args.detectors, sets)
    trackers = resolve_names("tracker", args.trackers, sets)
    pipelines = resolve_names("pipeline", args.pipelines, sets)
    filters = resolve_names("filter", args.filters, sets)
    pairs = _tuned_pairs(args.params, {})
    _note_tuned_on(pairs, args.dataset, args.split)
    plan = plan_grid(
        args.dataset,
        args.out,
        detectors,
        trackers,
        pipelines=pipelines,
        pairs=pairs,
        filter_chains=[(), tuple(filters)] if filters else [()],
        require_inputs=args.pipelines not in ("all", "none"),  # named: the user expects them to run
        split=args.split,
        n_sequences=args.sequences,
        force=args.force,
        keep_failed=args.keep_failed,
        verify=args.verify,
        progress=True,
        keep=args.keep,
    )
    ran = [f"{_count(len(detectors), 'detector')} x {_count(len(trackers), 'tracker')}"]
    if filters:
        ran[0] += f" x (unfiltered, {'+'.join(f.label for f in filters)})"
    if pipelines:
        ran.append(_count(len(pipelines), "pipeline"))
    if pairs:
        ran.append(_count(len(pairs), "tuned pair"))
    print(
        f"{len(plan.cell_paths)} cells ({_count(len(plan.sequences), 'sequence')} x "
        f"({' + '.join(ran)})): {plan.n_cached_cells} stored, {len(plan.cells)} to run, "
        f"{len(plan.detections)} detections to run",
        file=sys.stderr,
    )
    chosen = {"detector": args.detectors, "tracker": args.trackers, "pipeline": args.pipelines}
    _print_left_out([kind for kind, names in chosen.items() if names == "all"])  # once the plan stands
    _print_unfed(plan.unfed)
    statuses = run_grid(plan, progress=True, **execution_options(args))
    _print_statuses(statuses, Path(args.out))
    _print_failures(plan)  # a plugin's: the other cells' numbers stand
    faults = data_faults(plan)
    for fault in faults:  # the data, not a plugin: the run's numbers would not mean anything
        print(f"stella-bench: error: {fault}", file=sys.stderr)
    if faults:
        return 2
    print(f"next: stella-bench leaderboard {args.out} --out DIR --split {args.split}")
    return 0


def _print_failures(plan) -> None:
    """One warning per kind of failed cell, then the plugin's own traceback in the first such cell
    (indented; `stella-bench info CELL` prints it again later)."""
    for line, plugin_traceback in failure_reports(plan):
        print(f"stella-bench: warning: {line}", file=sys.stderr)
        for text in plugin_traceback.rstrip().splitlines():
            print(f"    {text}", file=sys.stderr)


def _print_left_out(kinds: list[str]) -> None:
    """One line per registered plugin that 'all' leaves out here, with the reason and its fix."""
    for kind in kinds:
        for name, reason in left_out(kind):
            print(f"{kind} {name} left out: {reason}", file=sys.stderr)


def _print_unfed(unfed: list[tuple[str, str, list[str]]]) -> None:
    """One line per pipeline left out of some sequences, saying what those sequences lack."""
    from stella_bench.grid.plugins import INPUTS

    by_pipeline: dict[tuple[str, tuple[str, ...]], int] = {}
    for _, label, missing in unfed:
        by_pipeline[(label, tuple(missing))] = by_pipeline.get((label, tuple(missing)), 0) + 1
    for (label, missing), n in by_pipeline.items():
        needs = "; ".join(INPUTS[m] for m in missing)
        print(f"pipeline {label} left out of {_count(n, 'sequence')}: it needs {needs}", file=sys.stderr)


def _cmd_leaderboard(args: argparse.Namespace) -> int:
    import pandas as pd

    from stella_bench.reports.leaderboard import read_board

    reference = None
    if args.check:  # read first: the check file may be the one about to be rewritten
        if not Path(args.check).is_file():
            raise FileNotFoundError(f"{args.check}: no such file to check against")
        try:
            reference = read_board(args.check)  # one written before methods were recorded: as today's
        except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
            raise DataFileError(args.check, f"is not a leaderboard CSV ({exc})") from None
        missing = [c for c in ("dataset", "split", "method") if c not in reference.columns]
        if missing:
            raise DataFileError(args.check, f"is not a leaderboard CSV (no column {missing[0]!r})")
        committed_machines = leaderboard_machines(Path(args.check).with_suffix(".json"))
    paths = write_leaderboard(args.results, args.out, split=args.split, sort=args.sort, n_boot=args.n_boot)
    print(Path(paths["md"]).read_text(), end="")
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    if reference is not None:
        tolerances = cross_cpu_tolerances(reference)
        problems = compare_deterministic(read_board(paths["csv"]), reference, plugin_rtol=tolerances)
        note = machines_note(committed_machines, leaderboard_machines(paths["json"]))
        if note:
            print(note, file=sys.stderr)
        if problems:
            print(f"the leaderboard differs from {args.check} in {len(problems)} value(s):", file=sys.stderr)
            for problem in problems[:50]:
                print(f"  {problem}", file=sys.stderr)
            print(
                "if the change is intended, commit the new leaderboard.csv with it",
                file=sys.stderr,
            )
            return 1
        wider = sorted({f"{name} ({rtol:g})" for (_, name), rtol in tolerances.items()})
        within = f" (the rows of {', '.join(wider)} within that relative tolerance)" if wider else ""
        print(f"every metric equals {args.check}{within}")
    return 0


def _fmt(value: Any, fmt: str) -> str:
    return format_metric(value, fmt, "n/a")


def _cmd_score(args: argparse.Namespace) -> int:
    from stella_bench.reports.columns import metric_specs
    from stella_bench.reports.compare import (
        MIN_SEQUENCES_FOR_INTERVALS,
        better_metrics,
        check_fail_metrics,
        compare_pairs,
        split_size,
        worse_metrics,
    )

    check_run_options(**execution_options(args))
    fail = check_fail_metrics([m.strip() for m in (args.fail_if_worse or "").split(",") if m.strip()])
    out = args.out or str(Path("stella-results") / Path(args.dataset).resolve().name)
    if args.split is None:  # not given: the test split, or every sequence of a data set that small
        args.split = "test"
        n_test = split_size(args.dataset, "test", args.sequences)
        if n_test < MIN_SEQUENCES_FOR_INTERVALS <= split_size(args.dataset, "all", args.sequences):
            args.split = "all"
            print(
                f"stella-bench: note: {args.dataset}'s test split holds {n_test} sequence"
                f"{'s' * (n_test != 1)}, too few for intervals: scoring on --split all",
                file=sys.stderr,
            )
    n = split_size(args.dataset, args.split, args.sequences)
    if 0 < n < MIN_SEQUENCES_FOR_INTERVALS:
        few = (
            f"split {args.split!r} of {args.dataset} holds {n} sequence{'s' * (n > 1)}, and intervals over "
            f"fewer than {MIN_SEQUENCES_FOR_INTERVALS} collapse, so any difference looks significant"
        )
        if fail:
            raise ValueError(
                f"--fail-if-worse cannot judge: {few}; pass --split all or generate more sequences"
            )
        print(f"stella-bench: note: {few}; compare on --split all or more sequences", file=sys.stderr)
    sets = parse_plugin_sets(args.set)
    tuned = None
    if args.params:
        if args.detector or args.tracker:
            raise ValueError("--params names the pair itself; give it without --detector and --tracker")
        tuned = _tuned_pairs([args.params], sets)[0]
        _note_tuned_on([tuned], args.dataset, args.split)
        args.detector, args.tracker = tuned[0].name, tuned[1].name
        if tuned[2] and args.filters != "none":
            raise ValueError(f"--params {args.params} names its filters itself; give it without --filters")
    elif not (args.detector and args.tracker):
        raise ValueError("score needs --detector and --tracker, or --params FILE (a tuned configuration)")
    filters = list(tuned[2]) if tuned and tuned[2] else resolve_names("filter", args.filters, sets)
    comparison = compare_pairs(
        args.dataset,
        out,
        args.detector,
        args.tracker,
        baseline=args.baseline,
        sets=sets,
        tuned=tuned,
        filters=filters,
        split=args.split,
        n_sequences=args.sequences,
        n_boot=args.n_boot,
        run_options=execution_options(args),
        progress=True,
    )
    new_label, base_label = comparison.new_method.label, comparison.baseline_method.label
    specs = metric_specs()
    worse = set(worse_metrics(comparison, list(specs)))
    better = set(better_metrics(comparison, list(specs)))
    failed = [m for m in fail if m in worse]
    if args.json:
        print(json.dumps(_comparison_json(comparison, new_label, args.split, specs, worse, failed), indent=2))
        return 1 if failed else 0
    print(f"new: {new_label}; baseline: {base_label} ({comparison.baseline_reason})")
    print(f"split {args.split}, {comparison.n_sequences} sequences; [95 % bootstrap interval over sequences]")
    print(f"{'metric':<20}{'best':<9}{'new':>28}{'baseline':>28}{'new - baseline':>16}  intervals")
    hidden = 0
    for name, spec in specs.items():
        a, b = comparison.new[name], comparison.baseline[name]
        if not args.verbose and not _shown_by_default(spec, a, b):
            hidden += 1
            continue
        (alo, ahi), (blo, bhi) = comparison.intervals_new[name], comparison.intervals_baseline[name]
        left = f"{_fmt(a, spec.format)} [{_fmt(alo, spec.format)}, {_fmt(ahi, spec.format)}]"
        right = f"{_fmt(b, spec.format)} [{_fmt(blo, spec.format)}, {_fmt(bhi, spec.format)}]"
        diff = a - b if all(isinstance(v, int | float) for v in (a, b)) else math.nan
        overlap = (
            "n/a"
            if math.isnan(alo + ahi + blo + bhi)
            else ("overlap" if alo <= bhi and blo <= ahi else "apart")
        )
        mark = "  WORSE" if name in worse else "  BETTER" if name in better else ""
        best = _direction_word(spec)
        print(f"{name:<20}{best:<9}{left:>28}{right:>28}{_fmt(diff, spec.format):>16}  {overlap}{mark}")
    if hidden:
        print(
            f"({hidden} more: undefined on this data set, or with no better direction; --verbose shows them)"
        )
    if failed:
        print(f"worse than the baseline beyond the intervals: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


def _shown_by_default(spec, new: Any, baseline: Any) -> bool:
    """A metric `score` prints without --verbose: one with a better direction, defined for either
    pair (the disc's ring scores are undefined on abc data)."""
    directed = spec.higher_is_better is not None or spec.target is not None
    defined = any(isinstance(v, int | float) and not math.isnan(v) for v in (new, baseline))
    return directed and defined


def _direction_word(spec) -> str:
    if spec.higher_is_better is None:
        return "-" if spec.target is None else f"near {spec.target:g}"
    return "higher" if spec.higher_is_better else "lower"


def _json_number(value: Any) -> Any:
    """A metric for JSON: NaN (undefined) as null, numpy scalars as Python numbers."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        return None if math.isnan(value) else float(value) if isinstance(value, float) else int(value)
    return value.item() if hasattr(value, "item") else value


def _comparison_json(comparison, new_label: str, split: str, specs, worse, failed) -> dict[str, Any]:
    """`score --json`: both pairs' pooled metrics with their intervals, and the verdicts."""

    def side(values, intervals):
        return {
            name: {
                "value": _json_number(values[name]),
                "interval": [_json_number(v) for v in intervals[name]],
            }
            for name in specs
        }

    return {
        "new": {"method": new_label, "metrics": side(comparison.new, comparison.intervals_new)},
        "baseline": {
            "method": comparison.baseline_method.label,
            "kind": comparison.baseline_method.kind,
            "reason": comparison.baseline_reason,
            "metrics": side(comparison.baseline, comparison.intervals_baseline),
        },
        "split": split,
        "n_sequences": comparison.n_sequences,
        "worse": sorted(worse),
        "failed": failed,
    }


def _cmd_submit(args: argparse.Namespace) -> int:
    from stella_bench.grid.external import submit_tracks
    from stella_bench.grid.method import Method

    out = args.out or str(Path("stella-results") / Path(args.dataset).resolve().name)
    sets = parse_plugin_sets(args.set)
    for kind, _ in sets:
        if kind != "filter":
            raise ValueError(
                f"--set {kind}...: a submission runs only filters (--set filter.NAME.param=value)"
            )
    filters = resolve_names("filter", args.filters, sets)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TrackExtentWarning)  # every file's, after the progress bar
        cells = submit_tracks(
            args.dataset,
            args.tracks,
            args.name,
            out,
            format=args.format,
            fps=args.fps,
            split=args.split,
            progress=True,
            filters=filters,
        )
    for warning in caught:
        if issubclass(warning.category, TrackExtentWarning):
            print(f"stella-bench: warning: {warning.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
    label = Method.submission(args.name, [f.label for f in filters]).label
    print(f"scored {len(cells)} sequences of split {args.split} as the submission {label} into {out}")
    print(f"next: stella-bench leaderboard {out} --out DIR --split {args.split}")
    return 0


def best_rows_markdown(board_csv: str | Path) -> str:
    """The first (best) row of each detector, pipeline and submission of a written board, as its
    Markdown table."""
    from stella_bench.reports.leaderboard import best_of_each, read_board

    return markdown_table(best_of_each(read_board(board_csv)))  # sorted as the board is


def _cmd_demo(args: argparse.Namespace) -> int:
    from stella_bench.generators.dataset_gen import generate_dataset

    out = Path(args.out)
    dataset, results, board = out / "abc-ci", out / "results", out / "leaderboard"
    # The CI leaderboard's data: abc-ci with the paper's 700 Hz camera, so that the frame-based
    # reference (trackpy) stands beside the event pipelines.
    generate_dataset(
        "abc-ci",
        dataset,
        seed=DEMO_SEED,
        workers=args.workers or 1,
        overrides={"camera": "paper-700"},
        progress=True,
    )
    detectors = resolve_names("detector", "all", {})
    trackers = resolve_names("tracker", "all", {})
    pipelines = resolve_names("pipeline", "all", {})
    _print_left_out(["detector", "tracker", "pipeline"])
    plan = plan_grid(dataset, results, detectors, trackers, pipelines=pipelines, split="all")
    _print_unfed(plan.unfed)
    statuses = run_grid(plan, workers=args.workers, timeout_s=600.0, progress=True)
    paths = write_leaderboard(results, board, split="all", sort=DEFAULT_SORT)
    print(f"The best row of each detector (the whole board: {paths['md']}):")
    print(best_rows_markdown(paths["csv"]), end="")
    _print_statuses(statuses, results)
    _print_failures(plan)
    print(f"data set: {dataset}")
    for kind, path in paths.items():
        print(f"{kind}: {path}")
    return 0


def _add_run_options(p: argparse.ArgumentParser, split_default: str | None = "test") -> None:
    help_ = "sequences to run and pool" + (
        "" if split_default else " (default: test, or all where test holds fewer than 3 sequences)"
    )
    p.add_argument("--split", default=split_default, choices=SPLIT_CHOICES, help=help_)
    p.add_argument("--sequences", type=int, help="only the first N sequences of the split")
    add_execution_options(p, timeout_help="seconds a detection or a cell may run (0: no limit)")


def add_grid_commands(sub) -> None:
    """Add ``run``, ``leaderboard``, ``score``, ``submit`` and ``demo`` to the CLI's subparsers."""
    fmt = DefaultsHelpFormatter
    p = sub.add_parser(
        "run",
        help="run detectors x trackers, and pipelines, on a data set into a results folder",
        formatter_class=fmt,
    )
    p.add_argument("dataset", help="data set folder")
    p.add_argument("--out", required=True, help="results folder (created; resumed when it exists)")
    p.add_argument(
        "--detectors", default="all", help="comma-separated names or module:Class, or all, or none"
    )
    p.add_argument("--trackers", default="all", help="comma-separated names or module:Class, or all, or none")
    p.add_argument(
        "--pipelines",
        default="all",
        help="sequence-to-tracks methods (trackpy: frame-based PTV): comma-separated names or "
        "module:Class, or all (those the data can feed), or none",
    )
    p.add_argument(
        "--filters",
        default="none",
        help="track filters (track-quality, uod): comma-separated names or module:Class, applied in "
        "that order after each pair's tracker, as a method beside the unfiltered pair; or none",
    )
    p.add_argument(
        "--force", action="store_true", help="redo stored results; take over another data set's folder"
    )
    p.add_argument(
        "--keep-failed",
        action="store_true",
        help="reuse stored failed, timed-out and invalid cells (by default they run again)",
    )
    p.add_argument(
        "--verify",
        action="store_true",
        help="hash every sequence file and stored result (by default only those whose size or time changed)",
    )
    p.add_argument(
        "--keep",
        default="all",
        choices=KEEP_CHOICES,
        help="what to store: all (each cell's tracks, for `show`, and each detection, for more trackers "
        "later) or scores (only what `leaderboard` reads, each detection deleted once its cells are "
        "stored: a full abc cell takes 4-6 MB instead of 17-19 plus a 263 MB detection)",
    )
    p.add_argument(
        "--params",
        action="append",
        default=[],
        metavar="FILE",
        help="a tuned configuration (`stella-bench tune`'s params.json): its pair runs beside the grid, "
        "labelled NAME[tuned] (repeatable; --detectors none --trackers none --pipelines none: it alone)",
    )
    _add_run_options(p)
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser(
        "leaderboard",
        help="leaderboard files (md, csv, json, html, figures) from a results folder",
        formatter_class=fmt,
    )
    p.add_argument("results", help="results folder written by `stella-bench run`")
    p.add_argument("--out", required=True, help="folder for the leaderboard files")
    p.add_argument("--split", default="test", choices=SPLIT_CHOICES, help="sequences pooled")
    p.add_argument("--sort", default=DEFAULT_SORT, help="metric that orders the rows (best first)")
    p.add_argument("--n-boot", type=int, default=1000, help="bootstrap resamples for the intervals")
    p.add_argument("--check", metavar="CSV", help="exit 1 if any metric differs from this leaderboard.csv")
    p.set_defaults(func=_cmd_leaderboard)

    p = sub.add_parser(
        "score", help="score a new detector x tracker against a registered baseline", formatter_class=fmt
    )
    p.add_argument("dataset", help="data set folder")
    p.add_argument("--detector", help="detector name or module:Class (or --params)")
    p.add_argument("--tracker", help="tracker name or module:Class (or --params)")
    p.add_argument(
        "--params", metavar="FILE", help="score a tuned configuration (`stella-bench tune`'s params.json)"
    )
    p.add_argument(
        "--baseline",
        metavar="METHOD",
        help="DETECTOR+TRACKER, a pipeline or a submission's name (default: the best registered pair stored)",
    )
    p.add_argument(
        "--filters",
        default="none",
        help="track filters run after the new pair's tracker, in order (comma-separated names), or none",
    )
    p.add_argument("--fail-if-worse", metavar="METRIC,...", help="exit 1 if one is worse beyond its interval")
    p.add_argument("--out", help="results folder (default: stella-results/<data set folder name>)")
    p.add_argument("--n-boot", type=int, default=1000, help="bootstrap resamples for the intervals")
    p.add_argument("--json", action="store_true", help="print the comparison as JSON (for CI)")
    p.add_argument(
        "--verbose", action="store_true", help="print every metric, the undefined and directionless too"
    )
    _add_run_options(p, split_default=None)
    p.set_defaults(func=_cmd_score)

    p = sub.add_parser(
        "submit",
        help="score an outside tracker's tracks (one file per sequence) into a results folder",
        formatter_class=fmt,
    )
    p.add_argument("dataset", help="data set folder")
    p.add_argument(
        "--tracks",
        required=True,
        help="folder of tracks files, one per sequence: <sequence>.csv|parquet|h5|npz",
    )
    p.add_argument(
        "--name", required=True, help="the row's method label (kind 'submission'; no '/' or '+' in it)"
    )
    p.add_argument("--out", help="results folder (default: stella-results/<data set folder name>)")
    add_track_format_options(p)
    p.add_argument("--split", default="test", choices=SPLIT_CHOICES, help="sequences submitted")
    p.add_argument(
        "--filters",
        default="none",
        help="track filters run on each file's tracks before scoring, in order (comma-separated names), "
        "or none; the row is NAME+FILTER...",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="filter.NAME.param=value",
        help="a filter's parameter (repeatable)",
    )
    p.set_defaults(func=_cmd_submit)

    p = sub.add_parser(
        "demo",
        help="generate abc-ci (with the 700 Hz camera), run every pair and pipeline, write and print the "
        "leaderboard",
        formatter_class=fmt,
    )
    p.add_argument("--out", default="demo-output", help="folder for the data set, results and leaderboard")
    p.add_argument("--workers", type=int, help="worker processes (default: the CPU count)")
    p.set_defaults(func=_cmd_demo)
