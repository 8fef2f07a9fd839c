"""The file commands of the command line: ``convert``, ``import`` and ``disc-gt`` (``info`` reads any
event file)."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from stella_bench.cli.help_format import DefaultsHelpFormatter
from stella_bench.formats import READ_FORMATS, WRITE_FORMATS

__all__ = ["add_format_commands", "print_event_file"]


def print_event_file(s: dict[str, Any]) -> None:
    """What `info` prints for an event file that is not a sequence of ours."""
    rows = [
        ("file", s["path"]),
        ("format", s["format"] + (f" (EVT {s['evt']})" if s.get("evt") else "")),
        ("sensor", f"{s['width_px']} x {s['height_px']} px"),
        ("events", f"{s['n_events']:,} (ON {s['n_on']:,}, OFF {s['n_off']:,})"),
        ("time span", "-" if s["t_first_us"] is None else f"{s['t_first_us']} .. {s['t_last_us']} us"),
        ("event rate", "-" if s["event_rate_hz"] is None else f"{s['event_rate_hz']:,.0f} events/s"),
    ]
    if "n_triggers" in s:
        rows.append(("triggers", f"{s['n_triggers']:,}"))
    if s.get("row_timestamp_ratio") is not None:
        rows.append(("readout ratio", f"{s['row_timestamp_ratio']:.3f} unique timestamps per event and row"))
    for label, value in rows:
        print(f"{label:<18}{value}")


def _cmd_convert(args: argparse.Namespace) -> int:
    from stella_bench.formats.convert import convert_file

    result = convert_file(
        args.source,
        args.target,
        from_format=args.from_format,
        to_format=args.to_format,
        t0_us=args.t0,
        t1_us=args.t1,
        force=args.force,
        progress=True,
    )
    print(f"wrote {result['n_events']:,} events to {result['target']}")
    return 0


def _cmd_import(args: argparse.Namespace) -> int:
    from stella_bench.formats.convert import import_recording

    manifest = import_recording(args.recording, args.out, from_format=args.from_format, name=args.name)
    print(f"wrote {manifest}")
    return 0


def _cmd_disc_gt(args: argparse.Namespace) -> int:
    import warnings

    from stella_bench.generators.disc_gt import write_disc_dataset

    with warnings.catch_warnings():  # each warning shown, in the CLI's one line (cli.app)
        warnings.simplefilter("always", UserWarning)
        manifest, disc = write_disc_dataset(
            args.recording,
            args.out,
            rings=args.rings,
            rate_hint_hz=args.rate_hint,
            latency_us=args.latency_us,
            keep_marker=args.keep_marker,
            gt_rate_hz=args.gt_rate_hz,
            from_format=args.from_format,
            name=args.name,
            progress=True,
        )
    s = disc.summary()
    print(
        f"disc: {s['rate_hz']:.5g} Hz about ({s['pivot_px'][0]:.2f}, {s['pivot_px'][1]:.2f}) px, "
        f"{s['n_images']} images on {len(s['ring_radii_px'])} rings "
        f"(radii {', '.join(f'{r:.1f}' for r in s['ring_radii_px'])} px), eccentricity "
        f"{float(np.hypot(*s['eccentricity_px'])):.2f} px, marker {'found' if s['marker'] else 'not found'}"
    )
    print(f"wrote {manifest}")
    return 0


def add_format_commands(sub) -> None:
    """Add ``convert``, ``import`` and ``disc-gt`` to the CLI's subparsers."""
    fmt = DefaultsHelpFormatter
    p = sub.add_parser("convert", help="convert an event file to another format", formatter_class=fmt)
    p.add_argument("source", help="input event file")
    p.add_argument("target", help="output file (format from its suffix unless --to)")
    p.add_argument("--from", dest="from_format", default="auto", choices=READ_FORMATS, help="input format")
    p.add_argument("--to", dest="to_format", default="auto", choices=WRITE_FORMATS, help="output format")
    p.add_argument("--t0", type=int, help="first time kept, us")
    p.add_argument("--t1", type=int, help="end of the time kept (exclusive), us")
    p.add_argument("--force", action="store_true", help="replace the output file if it exists")
    p.set_defaults(func=_cmd_convert)

    p = sub.add_parser(
        "import", help="make a data set (no ground truth) from a recording", formatter_class=fmt
    )
    p.add_argument("recording", help="event file (RAW, DAT, HDF5, CSV, NPZ)")
    p.add_argument("--out", required=True, help="data set folder to create")
    p.add_argument("--from", dest="from_format", default="auto", choices=READ_FORMATS, help="input format")
    p.add_argument("--name", help="sequence and data set name (default: the file's stem)")
    p.set_defaults(func=_cmd_import)

    p = sub.add_parser(
        "disc-gt",
        help="make a data set with eq. 4 ground truth from a recording of a rotating disc",
        formatter_class=fmt,
    )
    p.add_argument("recording", help="event file of the disc (RAW, DAT, HDF5, CSV, NPZ, AEDAT4)")
    p.add_argument("--out", required=True, help="data set folder to create")
    p.add_argument("--rings", type=int, help="number of rings (default: found from the radii)")
    p.add_argument("--rate-hint", type=float, help="expected rotation rate, Hz (where to look first)")
    p.add_argument(
        "--latency-us",
        type=float,
        default=0.0,
        help="sensor latency, us: advances every phase by omega x latency (the events cannot tell it)",
    )
    p.add_argument("--keep-marker", action="store_true", help="keep the marker line's events")
    p.add_argument("--gt-rate-hz", type=float, default=10_000.0, help="ground-truth sample rate, Hz")
    p.add_argument("--from", dest="from_format", default="auto", choices=READ_FORMATS, help="input format")
    p.add_argument("--name", help="sequence and data set name (default: the file's stem)")
    p.set_defaults(func=_cmd_disc_gt)
