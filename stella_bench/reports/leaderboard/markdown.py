"""A leaderboard table as Markdown: the main columns, intervals in brackets, and a disc data
set's scores rate by rate."""

from __future__ import annotations

import math
from typing import Any

import pandas as pd

from stella_bench._machine import describe
from stella_bench.reports.columns import (
    DEFAULT_SORT,
    DISC_MARKDOWN_METRICS,
    INTERVAL_METRICS,
    MARKDOWN_METRICS,
    RATE_METRICS,
    format_metric,
    metric_specs,
    shows_input,
)

__all__ = ["machines_line", "markdown_table", "md_text", "rates_markdown"]


def machines_line(machines: list[dict[str, Any]]) -> str:
    if not machines:
        return ""
    listed = "; ".join(f"{describe(m['machine'])} ({m['cells']} cells)" for m in machines)
    return f"Timings measured on: {md_text(listed)}.\n\n"


def markdown_table(table: pd.DataFrame, sort: str = DEFAULT_SORT) -> str:
    """The main columns as a Markdown table, intervals in brackets."""
    specs = metric_specs()
    shown = [*MARKDOWN_METRICS, *(m for m in DISC_MARKDOWN_METRICS if m in table.columns)]
    with_input = shows_input(table)
    with_tuning = "tuning" in table.columns
    with_kind = _shows_kind(table)
    head = [
        "#",
        "method",
        *(["kind"] if with_kind else []),
        *(["tuning"] if with_tuning else []),
        *(["input"] if with_input else []),
    ]
    head += ["status", *shown]
    head += ["det s/M ev", "trk s/M ev", "s/s recorded"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for i, row in enumerate(table.to_dict("records"), 1):
        cells = [str(i), md_text(row["method"])]
        cells += [md_text(row["kind"])] if with_kind else []
        cells += [md_text(row["tuning"] or "default")] if with_tuning else []
        cells += [md_text(row["input"])] if with_input else []
        cells.append(md_text(row["status"]))
        for m in shown:
            text = format_metric(row[m], specs[m].format)
            if m in INTERVAL_METRICS and text != "-" and not math.isnan(row[f"{m}_lo"]):
                lo, hi = (format_metric(row[f"{m}_{end}"], specs[m].format) for end in ("lo", "hi"))
                text += f" [{lo}, {hi}]"
            cells.append(text)
        cells += [
            format_metric(row["detect_s_per_mevent"], ".3g"),
            format_metric(row["track_s_per_mevent"], ".3g"),
            format_metric(row.get("s_per_recorded_s", math.nan), ".3g"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _shows_kind(table: pd.DataFrame) -> bool:
    """Whether the Markdown table shows the ``kind`` column: where some row is not a chain."""
    return "kind" in table.columns and bool((table["kind"] != "chain").any())


def rates_markdown(table: pd.DataFrame) -> str:
    """A disc data set's scores at each rotation rate, as a second Markdown table."""
    rates = table.attrs.get("disc_rates")
    if rates is None or rates.empty:
        return ""
    specs = metric_specs()
    head = ["method", "rate/Hz", "sequences", *RATE_METRICS]
    lines = ["", "## By rotation rate", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rates.to_dict("records"):
        cells = [md_text(row["method"]), f"{row['rate_hz']:g}", str(row["n_sequences"])]
        cells += [format_metric(row[m], specs[m].format) for m in RATE_METRICS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def md_text(text: str) -> str:
    """Plugin-given text in a Markdown cell: no pipes, no markup, no line breaks."""
    return (
        str(text)
        .replace("\\", "\\\\")
        .replace("|", "\\|")
        .replace("\n", " ")
        .replace("<", "&lt;")
        .replace(">", "&gt;")
    )
