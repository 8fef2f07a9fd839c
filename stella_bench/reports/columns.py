"""The leaderboard's columns as data: which metrics get intervals, which columns are the machine's
timings, what each column means and how a value is printed. The Markdown, CSV, JSON and HTML reports
all read them here (so `leaderboard` and `html` need not import each other)."""

from __future__ import annotations

import math
from typing import Any

from stella_bench.grid.registry import METRICS
from stella_bench.grid.results import STATUSES

__all__ = [
    "DEFAULT_SORT",
    "DISC_MARKDOWN_METRICS",
    "IDENTITY_COLUMNS",
    "INTERVAL_METRICS",
    "MARKDOWN_METRICS",
    "RATE_METRICS",
    "TIMING_COLUMNS",
    "column_docs",
    "format_metric",
    "metric_specs",
    "shows_input",
]

#: Metrics with a bootstrap interval in the leaderboard (columns ``<metric>_lo`` and ``<metric>_hi``).
INTERVAL_METRICS = ("medae_xy", "medae_u_rel", "t_covered")
#: Columns that depend on the machine, left out when leaderboards are compared.
TIMING_COLUMNS = (
    "detect_s_per_mevent",
    "track_s_per_mevent",
    "events_per_s",
    "s_per_recorded_s",
    "peak_rss_mb",
)
#: What keys a row: the data set, the split and the method's label (`stella_bench.grid.method`);
#: the method's kind and stages follow them (`METHOD_COLUMNS`).
IDENTITY_COLUMNS = ("dataset", "split", "method")
#: Columns of the Markdown table, in order.
MARKDOWN_METRICS = ("medae_xy", "medae_u_rel", "t_covered", "n_tracks_over_n_gt", "hota", "idf1", "mota")
#: Added to the Markdown table of a disc data set (ground truth with rings).
DISC_MARKDOWN_METRICS = ("disc_speed_ratio", "disc_speed_spread")
#: The columns of ``disc_rates.csv``: the usual scores of a disc data set, rate by rate.
RATE_METRICS = ("medae_xy", "medae_u_rel", "t_covered", "n_tracks_over_n_gt", "hota", *DISC_MARKDOWN_METRICS)
DEFAULT_SORT = "hota"

_EXTRA_COLUMNS: dict[str, tuple[str, str]] = {
    "n_sequences": ("", "sequences of the split in this row"),
    **{f"n_{s}": ("", f"sequences whose result is {s!r}") for s in STATUSES},
    "status": ("", "'ok' when every sequence is; else the counts"),
    "error": ("", "the first error of a sequence that is not ok"),
    "detect_s_per_mevent": ("s", "detection wall time per million events of the sequences"),
    "track_s_per_mevent": ("s", "tracking wall time per million events of the sequences"),
    "events_per_s": ("1/s", "events of the sequences per second of detection plus tracking"),
    "s_per_recorded_s": (
        "s/s",
        "wall seconds (detection + tracking, or the pipeline) per second of recording: below 1 is "
        "faster than real time",
    ),
    "peak_rss_mb": ("MB", "largest peak memory of one stage"),
}


def metric_specs() -> dict[str, Any]:
    """Every registered metric's spec by name (through the registry: the core does not import
    ``stella_bench.metrics`` at module level)."""
    return {e.name: e.load() for e in METRICS.entries()}


def column_docs() -> dict[str, dict[str, str]]:
    """Unit and one-line description of every leaderboard column."""
    docs = {
        "dataset": {"unit": "", "description": "data set name (from its manifest)"},
        "split": {"unit": "", "description": "the sequences pooled"},
        "method": {
            "unit": "",
            "description": "what made the tracks: a chain's stages joined by '+' (DETECTOR+TRACKER, then "
            "any filters), a pipeline's name, or a submission's name",
        },
        "kind": {
            "unit": "",
            "description": "'chain' (detector, tracker, filters), 'pipeline' (one plugin from sequence to "
            "tracks) or 'submission' (a tracks file per sequence, scored by `stella-bench submit`)",
        },
        "detector": {
            "unit": "",
            "description": "a chain's detector, with any overridden parameters; empty for other kinds",
        },
        "tracker": {
            "unit": "",
            "description": "a chain's tracker, with any overridden parameters; empty for other kinds",
        },
        "filters": {
            "unit": "",
            "description": "a chain's track filters after its tracker, joined by '+'; empty for none",
        },
        "tuning": {
            "unit": "",
            "description": "where a tuned row's parameters came from: 'tuned (SPLIT, N trials)' "
            "(`stella-bench tune`'s params file), '' for the plugins' defaults; only where some row is tuned",
        },
        "input": {
            "unit": "",
            "description": "what the method read: events, or a camera's frames (frame rate, exposure); "
            "'tracks file' for a submission",
        },
    }
    for name, spec in metric_specs().items():
        docs[name] = {"unit": spec.unit, "description": spec.description}
    for m in INTERVAL_METRICS:
        for end, word in (("lo", "lower"), ("hi", "upper")):
            docs[f"{m}_{end}"] = {
                "unit": docs[m]["unit"],
                "description": f"{word} end of the 95 % bootstrap interval of {m}",
            }
    for name, (unit, description) in _EXTRA_COLUMNS.items():
        docs[name] = {"unit": unit, "description": description}
    return docs


def format_metric(value: Any, fmt: str, missing: str = "-") -> str:
    """``value`` by its spec's format; ``missing`` for None or NaN. A count's format ('d') shows
    a non-integer (an interval's end, a difference) with four significant digits."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return missing
    if fmt.endswith("d"):
        return format(int(value), fmt) if float(value).is_integer() else format(value, ".4g")
    return format(value, fmt)


def shows_input(table) -> bool:
    """Whether the Markdown and HTML tables show the ``input`` column: where some row read anything
    but events (a board of event pairs alone reads as it always has)."""
    return "input" in table.columns and bool((table["input"].fillna("events") != "events").any())
