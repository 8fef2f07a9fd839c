"""The ``stella-bench`` command line: subcommands over the same registries and files as the API.

Bad input (a missing or damaged file, an invalid parameter) gives one line on stderr and exit
status 2, never a traceback; set ``STELLA_BENCH_DEBUG=1`` to see the traceback anyway.

The CLI is where the parts meet: commands import ``stella_bench.metrics`` (and later the
generators and baselines) inside their handlers, so the core never depends on them at import time.
"""

from __future__ import annotations

import argparse
import errno
import json
import math
import os
import sys
import warnings
from collections.abc import Sequence
from typing import Any

from stella_bench._version import __version__
from stella_bench.cli.formats import add_format_commands, print_event_file
from stella_bench.cli.grid import add_grid_commands
from stella_bench.cli.help_format import DefaultsHelpFormatter
from stella_bench.cli.info import describe_path
from stella_bench.cli.options import add_track_format_options
from stella_bench.cli.show import add_show_command
from stella_bench.cli.train import add_train_command
from stella_bench.cli.tune import add_tune_command
from stella_bench.data.dataset import verify_dataset
from stella_bench.data.track_files import TrackExtentWarning
from stella_bench.errors import INTERRUPTED, USER_INPUT_ERRORS, os_error_line
from stella_bench.grid.executors import EXECUTORS
from stella_bench.grid.registry import METRICS, REGISTRIES
from stella_bench.grid.results import json_safe
from stella_bench.reports.columns import format_metric

__all__ = ["build_parser", "main"]


def _direction(spec: Any) -> str:
    if spec.higher_is_better is None:
        return "informational" if spec.target is None else f"best at {spec.target:g}"
    return "higher is better" if spec.higher_is_better else "lower is better"


def _list_row(entry) -> dict[str, Any]:
    try:
        obj, description = entry.load(), entry.description
    except ValueError as exc:  # a broken plugin is reported, the listing goes on
        return {"name": entry.name, "description": f"(cannot be loaded: {exc})"}
    row: dict[str, Any] = {"name": entry.name, "description": description}
    why = getattr(obj, "unavailable_reason", None)
    reason = why() if callable(why) else None
    if reason:
        row["unavailable"] = reason
        row["description"] = f"{description} (unavailable: {reason})"
    if hasattr(obj, "describe"):  # a detector or tracker: its parameters, defaults, units, ranges
        row["parameters"] = [
            {k: p.get(k) for k in ("name", "default", "unit", "description", "range")} for p in obj.describe()
        ]
    if getattr(obj, "kind", None) == "pipeline":  # what it reads
        row["inputs"] = list(obj.inputs)
        row["details"] = f"[reads: {', '.join(obj.inputs)}]"
    if hasattr(obj, "higher_is_better"):  # a metric spec: its unit and direction are part of it
        row.update(unit=obj.unit, higher_is_better=obj.higher_is_better, target=obj.target)
        row["details"] = f"[{obj.unit or '-'}; {_direction(obj)}]"
    return row


def registered() -> dict[str, list[dict[str, Any]]]:
    """Every registered component by plural (presets, detectors, ...), each a row with its name,
    description and parameters, and ``generator_parameters``: what ``list --json`` prints and the
    documentation's reference lists."""
    listing = {plural: [_list_row(e) for e in registry.entries()] for plural, registry in REGISTRIES.items()}
    from stella_bench.generators.params import catalogue

    listing["generator_parameters"] = [
        {
            "name": p.name,
            "group": owner,
            "default": p.default,
            "unit": p.unit,
            "description": p.description,
        }
        for owner, _, params in catalogue()
        for p in params
    ]
    return listing


def _cmd_list(args: argparse.Namespace) -> int:
    listing = registered()
    if args.json:
        print(json.dumps(listing, indent=2))
        return 0
    from stella_bench.generators.params import catalogue

    owners = catalogue()
    parameters = listing.pop("generator_parameters")
    for plural, rows in listing.items():
        print(f"{plural} ({len(rows)})")
        if not rows:
            print("  (none registered yet)")
        width = max((len(r["name"]) for r in rows), default=0)
        for row in rows:
            details = f"  {row['details']}" if "details" in row else ""
            print(f"  {row['name']:<{width}}  {row['description']}{details}")
            for p in row.get("parameters", []):
                default = f"{p['default']} {p['unit']}".strip()
                tuned = f" [tune: {p['range']}]" if p.get("range") else ""
                print(f"      {p['name']} = {default}: {p['description']}{tuned}")
    print(
        f"generator parameters ({len(parameters)}), by component; choose components with "
        "--set scene=|route=|sensor=|readout=NAME, set parameters with --set key=value"
    )
    width = max(len(p["name"]) for p in parameters)
    for owner, description, params in owners:
        print(f"  {owner}: {description}")
        for p in params:
            default = f"{p.default} {p.unit}".strip()
            print(f"    {p.name:<{width}}  {default:<16} {p.description}")
    return 0


def _si(value: float, unit: str) -> str:
    for factor, prefix in ((1e9, "G"), (1e6, "M"), (1e3, "k")):
        if abs(value) >= factor:
            return f"{value / factor:.3g} {prefix}{unit}"
    return f"{value:.3g} {unit}"


def _readout_text(s: dict[str, Any]) -> str:
    """N_unique/N_total per row, with the paper's verdict (and losses where the model ran)."""
    from stella_bench.data.diagnostics import READOUT_RATIO_MIN, readout_ok

    ratio = s["row_timestamp_ratio"]
    if ratio is None or (isinstance(ratio, float) and math.isnan(ratio)):
        return "-"
    verdict = "usable" if readout_ok(ratio) else f"NOT usable (<= {READOUT_RATIO_MIN})"
    lost = f", {s['readout_lost_events']:,} events lost in readout" if s.get("readout_lost_events") else ""
    return f"{ratio:.3f} unique timestamps per event and row: {verdict}{lost}"


def _camera_text(s: dict[str, Any]) -> str:
    camera = s.get("camera")
    if not s.get("n_camera_frames") or not camera:
        return "none"
    settings = f"{camera.get('rate_hz', 0):g} Hz, {camera.get('exposure_us', 0):g} us exposure"
    return f"{s['n_camera_frames']:,} ({settings}, {camera.get('bits', '?')} bit)"


def _print_sequence(s: dict[str, Any], indent: str = "") -> None:
    gt = "none"
    if s["n_gt_tracks"] is not None:
        gt = f"{s['n_gt_tracks']:,} tracks, {s['n_gt_samples']:,} samples"
        gt += f" ({s['n_gt_visible_samples']:,} visible)"
    rows = [
        ("file", s["path"]),
        ("sensor", f"{s['width_px']} x {s['height_px']} px"),
        ("duration", f"{s['duration_s']:.6g} s"),
        ("events", f"{s['n_events']:,} (ON {s['n_on']:,}, OFF {s['n_off']:,})"),
        ("event rate", f"{s['event_rate_hz']:,.0f} events/s"),
        ("ground truth", gt),
        ("frames", f"{s['n_frames']:,}" if s["n_frames"] else "none"),
        ("camera frames", _camera_text(s)),
        ("file size", _si(s["file_size_bytes"], "B")),
    ]
    rows += [
        (k.replace("_", " "), str(s[k]))
        for k in ("split", "generator", "generator_version", "seed")
        if k in s
    ]
    if "components" in s:
        rows.append(("made by", ", ".join(f"{kind} {name}" for kind, name in s["components"].items())))
    if "row_timestamp_ratio" in s:
        rows.append(("readout ratio", _readout_text(s)))
    for label, value in rows:
        print(f"{indent}{label:<18}{value}")


def _print_dataset(d: dict[str, Any]) -> None:
    splits = ", ".join(f"{k} {v}" for k, v in d["splits"].items())
    rows = [
        ("data set", d["name"]),
        ("folder", d["path"]),
        ("preset", d["preset"] or "-"),
        ("generator", f"{d['generator']} {d['generator_version']}"),
        ("seed", "-" if d["seed"] is None else str(d["seed"])),
        (
            "sequences",
            f"{d['n_sequences']} ({splits})" + (f", {d['n_missing']} MISSING" if d["n_missing"] else ""),
        ),
        ("events", f"{d['n_events']:,}"),
        ("duration", f"{d['duration_s']:.6g} s"),
        ("ground truth", f"{d['n_gt_tracks']:,} tracks"),
        ("size", _si(d["file_size_bytes"], "B")),
    ]
    if d.get("settings"):
        rows.append(("settings", f"{d['settings']} (run, score, tune and the leaderboard use them)"))
    # Reading every event of a large data set takes minutes; `verify` does, with the hashes.
    rows.append(("checked", f"not here: `stella-bench verify {d['path']}` checks every file and event"))
    for label, value in rows:
        print(f"{label:<18}{value}")
    print()
    print(f"{'sequence':<24}{'split':<7}{'events':>14}{'duration/s':>12}{'gt tracks':>11}")
    for s in d["sequences"]:
        if s.get("missing"):
            print(f"{s['name']:<24}{s['split']:<7}{'MISSING':>14}")
            continue
        tracks = "-" if s["n_gt_tracks"] is None else f"{s['n_gt_tracks']:,}"
        print(f"{s['name']:<24}{s['split']:<7}{s['n_events']:>14,}{s['duration_s']:>12.6g}{tracks:>11}")


def _print_cell(c: dict[str, Any]) -> None:
    method = f"{c['method']} ({c['method_kind']})" if c["method"] else "unknown"
    rows = [("cell", c["path"]), ("sequence", f"{c['sequence']} ({c['split']})"), ("method", method)]
    rows += [("status", c["status"]), ("version", c["version"])]
    if c["error"]:
        rows += [("failed in", c["stage"]), ("error", c["error"])]
    for label, value in rows:
        print(f"{label:<18}{value}")
    if c["plugin_traceback"]:
        print()
        print(c["plugin_traceback"].rstrip())


def _cmd_info(args: argparse.Namespace) -> int:
    summary = describe_path(args.path)
    if args.json:
        print(json.dumps(summary, indent=2))
    elif summary["kind"] == "dataset":
        _print_dataset(summary)
    elif summary["kind"] == "events":
        print_event_file(summary)
    elif summary["kind"] == "cell":
        _print_cell(summary)
    else:
        _print_sequence(summary)
    return 0


def _cmd_verify(args: argparse.Namespace) -> int:
    problems = verify_dataset(args.dataset, progress=True)
    for problem in problems:
        print(problem)
    if problems:
        print(f"{len(problems)} problem(s) in {args.dataset}", file=sys.stderr)
        return 1
    print(f"ok: every file in {args.dataset} matches its manifest sha256 and its events are valid")
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    from stella_bench.generators.dataset_gen import generate_dataset
    from stella_bench.generators.params import parse_set

    overrides = dict(parse_set(item) for item in args.set)
    manifest = generate_dataset(
        args.preset,
        args.out,
        seed=args.seed,
        n_sequences=args.sequences,
        workers=args.workers,
        executor=args.executor,
        scheduler=args.scheduler,
        overrides=overrides,
        frames=args.frames,
        force=args.force,
        progress=True,
    )
    print(f"wrote {manifest}")
    return 0


def _cmd_score_tracks(args: argparse.Namespace) -> int:
    from stella_bench.metrics.score_file import score_tracks_file

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TrackExtentWarning)  # printed below, in the CLI's own words
        result = score_tracks_file(
            args.dataset,
            args.tracks,
            sequence=args.sequence,
            format=args.format,
            fps=args.fps,
            peak_velocity_px_s=args.peak_velocity_px_s,
            gate_px=args.gate_px,
            eval_dt_s=args.eval_dt_s,
            outlier_factor=None if args.outlier_factor == 0 else args.outlier_factor,
        )
    for problem in result["warnings"]:
        print(f"stella-bench: warning: {problem}", file=sys.stderr)
    if args.json:
        print(json.dumps(json_safe(result), indent=2, allow_nan=False))
        return 0
    print(f"sequence {result['sequence']}  tracks {result['tracks_file']} ({result['format']})")
    nan_rows, outliers = result["n_dropped_nan_rows"], result["n_dropped_outliers"]
    print(f"dropped: {nan_rows} rows with NaN, {outliers} outlier tracks")
    width = max(len(name) for name in METRICS.names())
    for entry in METRICS.entries():
        spec = entry.load()
        if spec.name in result:
            value = format_metric(result[spec.name], spec.format, "n/a")
            print(f"  {spec.name:<{width}}  {value:>12}  {spec.unit}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand (exposed for docs and tests)."""
    parser = argparse.ArgumentParser(
        prog="stella-bench",
        description="Benchmark data sets, baselines and metrics for event-based particle tracking.",
        formatter_class=DefaultsHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"stella-bench {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("list", help="registered presets, detectors, trackers and metrics")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=_cmd_list)

    p = sub.add_parser(
        "info",
        help="sizes, duration, event count and rate, tracks and splits of a file or data set; what a "
        "results cell ran and, if it failed, its plugin's traceback",
    )
    p.add_argument(
        "path", help="a sequence file (.h5), a data set folder, an event file or a results cell folder"
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=_cmd_info)

    p = sub.add_parser(
        "verify",
        help="recompute every sha256 of a data set and check every event; exit 1 naming each bad file",
    )
    p.add_argument("dataset", help="data set folder (holds manifest.json)")
    p.set_defaults(func=_cmd_verify)

    p = sub.add_parser(
        "generate",
        help="generate a data set from a preset (resumable; same seed, same bytes)",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("preset", help="preset name (see `stella-bench list`)")
    p.add_argument("--out", required=True, help="data set folder")
    p.add_argument("--seed", type=int, default=0, help="data set seed")
    p.add_argument(
        "--sequences", type=int, help="make only the first N sequences (default: the preset's count)"
    )
    p.add_argument("--workers", type=int, default=1, help="processes making sequences in parallel")
    p.add_argument("--executor", default="local", choices=EXECUTORS, help="where sequences are made")
    p.add_argument("--scheduler", help="Dask scheduler address (executor dask; default: a LocalCluster)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a generator parameter, or a component: scene=, route=, sensor=, readout=NAME (repeatable; "
        "`list` shows them; sensor=ideal switches the DVS's non-idealities off)",
    )
    p.add_argument(
        "--frames",
        action="store_true",
        help=(
            "store the rendered frames in the sequence files (spooled to a temporary file as they "
            "are rendered, not held in memory)"
        ),
    )
    p.add_argument(
        "--force", action="store_true", help="remake every sequence, even in a folder made otherwise"
    )
    p.set_defaults(func=_cmd_generate)

    p = sub.add_parser(
        "score-tracks",
        help="score a tracks file from any tracker against a sequence's ground truth",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("--dataset", required=True, help="data set folder")
    p.add_argument("--tracks", required=True, help="tracks file (csv, parquet, h5, STELLA npz, trackpy csv)")
    p.add_argument(
        "--sequence", help="sequence name (default: the only one, or the one the file name starts with)"
    )
    add_track_format_options(p)
    p.add_argument("--gate-px", type=float, default=5.0, help="pairing gate in px")
    p.add_argument("--eval-dt-s", type=float, default=1e-3, help="evaluation grid step in s")
    p.add_argument(
        "--outlier-factor", type=float, default=2.5, help="outlier speed factor; 0 disables the rule"
    )
    p.add_argument("--peak-velocity-px-s", type=float, help="peak velocity |U^| (default: the sequence's)")
    p.add_argument("--json", action="store_true", help="print one JSON object keyed by metric name")
    p.set_defaults(func=_cmd_score_tracks)
    add_grid_commands(sub)
    add_format_commands(sub)
    add_train_command(sub)
    add_tune_command(sub)
    add_show_command(sub)
    return parser


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """A warning in one line, in the CLI's words (not Python's two lines with a source excerpt)."""
    print(f"stella-bench: warning: {message}", file=sys.stderr if file is None else file)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (0 ok, 1 check failed, 2 bad input)."""
    args = build_parser().parse_args(argv)
    shown = warnings.showwarning
    warnings.showwarning = _show_warning
    try:
        return _run(args)
    finally:
        warnings.showwarning = shown


def _run(args: argparse.Namespace) -> int:
    try:
        return args.func(args)
    except BrokenPipeError:
        # The reader of stdout went away (`stella-bench list | head`): end quietly, as git does.
        # Point stdout at /dev/null so the interpreter's final flush does not fail again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except USER_INPUT_ERRORS as exc:
        if os.environ.get("STELLA_BENCH_DEBUG"):
            raise
        print(f"stella-bench: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # a folder we may not write, a full disk: the path and the reason
        if os.environ.get("STELLA_BENCH_DEBUG"):
            raise
        line = os_error_line(exc)
        if exc.filename is None and exc.errno in _STREAM_ERRNOS and _stdout_failed():  # `list > /dev/full`
            line = f"cannot write to standard output: {line}"
        print(f"stella-bench: error: {line}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(INTERRUPTED, file=sys.stderr)
        return 130
    except SystemError as exc:
        # A Ctrl-C that lands while compiled code (numba's) calls back into Python surfaces as
        # "SystemError: ... returned a result with an exception set", the KeyboardInterrupt its cause.
        if not _caused_by_interrupt(exc):
            raise
        print(INTERRUPTED, file=sys.stderr)
        return 130


#: The errors of a write that names no file: standard output's (a full disk, a broken device).
_STREAM_ERRNOS = frozenset({errno.ENOSPC, errno.EIO, errno.EFBIG, errno.EDQUOT})


def _stdout_failed() -> bool:
    """Whether standard output is what failed: it cannot take one more line (the probe costs a
    blank line where it can, after a failure elsewhere). If so it is pointed at /dev/null, so that
    the interpreter's last flush does not fail again."""
    try:
        sys.stdout.write("\n")
        sys.stdout.flush()
        return False
    except OSError:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return True


def _caused_by_interrupt(exc: BaseException) -> bool:
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False
