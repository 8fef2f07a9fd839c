"""``stella-bench show``: a sequence's events, ground truth and tracks as a PNG or an MP4."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import pandas as pd

from stella_bench.cli.help_format import DefaultsHelpFormatter
from stella_bench.cli.options import add_track_format_options
from stella_bench.data.sequence import open_sequence

__all__ = ["add_show_command", "stored_tracks"]

_SUFFIXES = (".png", ".mp4")


def stored_tracks(results: str, sequence: str, method: str) -> pd.DataFrame:
    """The tracks a results folder holds for ``sequence`` and ``method`` (its label:
    ``DETECTOR+TRACKER``, a pipeline's or a submission's name).

    Raises
    ------
    ValueError
        Naming the methods the folder holds for that sequence when ``method`` is not among them.
    """
    from stella_bench.grid.results import iter_cells, read_table_npz
    from stella_bench.grid.tasks import TRACKS_FILE
    from stella_bench.reports.compare import parse_method

    label = parse_method(method, "--method").label
    cells = [c for c in iter_cells(results) if c["sequence"] == sequence]
    for cell in cells:
        if cell["method"]["method"] == label:
            if cell["status"] != "ok":
                raise ValueError(f"{results}: {label} on {sequence} is {cell['status']}, it has no tracks")
            path = Path(cell["path"]) / TRACKS_FILE
            if not path.is_file():
                raise ValueError(
                    f"{results}: {label} on {sequence} was run with --keep scores, so its tracks were not "
                    "kept; run it again with --keep all"
                )
            return read_table_npz(path)
    held = sorted({c["method"]["method"] for c in cells})
    raise ValueError(
        f"{results} holds no {label} for sequence {sequence!r}; it holds "
        f"{', '.join(held[:12]) + (' ...' if len(held) > 12 else '') if held else 'nothing for it'}"
    )


def _cmd_show(args: argparse.Namespace) -> int:
    from stella_bench.data.track_files import read_tracks
    from stella_bench.reports.pictures import draw_span, write_movie, write_picture

    out = Path(args.out)
    if out.suffix.lower() not in _SUFFIXES:
        raise ValueError(f"--out must end in .png or .mp4; got {args.out!r}")
    if args.tracks and args.results:
        raise ValueError("give --tracks FILE or --results DIR --method METHOD, not both")
    if args.frame_us < 1:
        raise ValueError(f"--frame-us must be >= 1 us; got {args.frame_us}")
    if bool(args.results) != bool(args.method):
        raise ValueError("--results and --method go together: --results DIR --method DETECTOR+TRACKER")
    with open_sequence(args.sequence) as seq:
        end_us = round(seq.duration_s * 1e6)
        t0 = args.t0
        t1 = min(end_us, t0 + 50_000) if args.t1 is None else args.t1
        if not 0 <= t0 < t1 <= end_us:
            raise ValueError(f"--t0 and --t1 must satisfy 0 <= t0 < t1 <= {end_us} us; got {t0} and {t1}")
        events = seq.events(t0, t1)
        truth = seq.ground_truth() if seq.has_ground_truth else None
        name = Path(args.sequence).stem
    tracks, label = None, "predicted"
    if args.tracks:
        tracks, label = read_tracks(args.tracks, args.format, fps=args.fps).tracks, Path(args.tracks).name
    elif args.results:
        tracks, label = stored_tracks(args.results, name, args.method), args.method
    t0_s, t1_s = t0 * 1e-6, t1 * 1e-6
    if out.suffix.lower() == ".png":

        def count(table) -> str:
            return "none" if table is None else f"{table['track_id'].nunique()} tracks"

        title = (
            f"{name}  {t0_s:.4f}-{t1_s:.4f} s  {len(events):,} events  "
            f"ground truth {count(truth)}  {label}: {count(tracks)}"
        )
        figure = draw_span(events, truth, tracks, t0_s=t0_s, t1_s=t1_s, title=title, tracks_label=label)
        write_picture(out, figure)
        print(f"wrote {out}")
    else:
        n = write_movie(out, events, truth, tracks, t0_s=t0_s, t1_s=t1_s, frame_s=args.frame_us * 1e-6)
        print(f"wrote {out} ({n} frames of {args.frame_us:g} us)")
    return 0


def add_show_command(sub: Any) -> None:
    """Add ``show`` to the CLI's subparsers."""
    p = sub.add_parser(
        "show",
        help="draw a sequence's events, ground truth and tracks over a time span (PNG or MP4)",
        formatter_class=DefaultsHelpFormatter,
    )
    p.add_argument("sequence", help="sequence file (.h5)")
    p.add_argument("--out", required=True, help="picture to write: FILE.png, or FILE.mp4 for a movie")
    p.add_argument("--tracks", help="a tracks file to draw (any format score-tracks reads)")
    add_track_format_options(p, what="--tracks")
    p.add_argument("--results", help="a results folder of `run`: draw the tracks of --method")
    p.add_argument(
        "--method",
        "--pair",  # its name before methods had kinds
        dest="method",
        metavar="METHOD",
        help="the method whose stored tracks are drawn: DETECTOR+TRACKER, a pipeline or a submission",
    )
    p.add_argument("--t0", type=int, default=0, help="start of the span, us")
    p.add_argument("--t1", type=int, help="end of the span (exclusive), us (default: t0 + 50 ms)")
    p.add_argument("--frame-us", type=int, default=2000, help="events per movie frame, us (mp4 only)")
    p.set_defaults(func=_cmd_show)
