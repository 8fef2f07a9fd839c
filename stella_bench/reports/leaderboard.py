"""Leaderboards from a results folder: one row per data set x method (`stella_bench.grid.method`).

Metrics are pooled exactly over the split's sequences (statistics summed, per-pair errors taken
together, `stella_bench.metrics.pool`), and only for a pair whose every sequence is ``ok``: a pair
that failed, timed out or returned invalid output on some sequence shows its status counts and no
scores, since scores over the sequences it survived would not compare with the others. Beside the
pooled value, MedAE_xy, MedAE_u/``|U^|`` and t_covered get a 95 % bootstrap interval over sequences.

Written from the stored results alone (no data set needed): ``leaderboard.csv`` (every column),
``leaderboard.json`` (rows plus column units and descriptions), ``leaderboard.md`` (the main
columns) and, by `stella_bench.reports.html`, ``leaderboard.html`` and the two figures.
"""

from __future__ import annotations

import json
import math
import os
from collections import defaultdict
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from stella_bench._machine import describe
from stella_bench._validation import check_choice
from stella_bench.data._atomic import atomic_path, atomic_write_text
from stella_bench.grid.method import METHOD_COLUMNS, Method, upgrade_board
from stella_bench.grid.plugin_spec import base_name, tuning_text
from stella_bench.grid.registry import DETECTORS, TRACKERS
from stella_bench.grid.results import STATUSES, ResultsStore, iter_cells
from stella_bench.reports.columns import (
    DEFAULT_SORT,
    DISC_MARKDOWN_METRICS,
    IDENTITY_COLUMNS,
    INTERVAL_METRICS,
    MARKDOWN_METRICS,
    RATE_METRICS,
    TIMING_COLUMNS,
    column_docs,
    format_metric,
    metric_specs,
    shows_input,
)
from stella_bench.reports.html import write_figures, write_html

__all__ = [
    "CROSS_CPU_COUNT_SLACK",
    "best_of_each",
    "build_leaderboard",
    "compare_deterministic",
    "cross_cpu_tolerances",
    "leaderboard_machines",
    "machines_note",
    "read_board",
    "sort_key",
    "write_leaderboard",
]


def sort_key(metric: str) -> tuple[str, float | None]:
    """How ``metric`` orders rows: ('desc' | 'asc' | 'target', target)."""
    specs = metric_specs()
    if metric not in specs:
        raise ValueError(f"unknown metric {metric!r} to sort by; valid: {', '.join(specs)}")
    spec = specs[metric]
    if spec.higher_is_better is True:
        return "desc", None
    if spec.higher_is_better is False:
        return "asc", None
    if spec.target is not None:
        return "target", spec.target
    raise ValueError(
        f"metric {metric!r} is informational (neither higher nor lower is better); sort by another"
    )


def _sorted(table: pd.DataFrame, metric: str) -> pd.DataFrame:
    how, target = sort_key(metric)
    value = table[metric].astype(float)
    key = {"desc": -value, "asc": value, "target": (value - (target or 0.0)).abs()}[how]
    order = np.lexsort((table["method"].to_numpy(), key.fillna(np.inf).to_numpy()))
    return table.iloc[order].reset_index(drop=True)


def _status_text(counts: dict[str, int]) -> str:
    if counts.get("ok", 0) and all(counts.get(s, 0) == 0 for s in STATUSES if s != "ok"):
        return "ok"
    return ", ".join(f"{counts[s]} {s}" for s in STATUSES if counts.get(s, 0))


def build_leaderboard(
    results_dir: str | os.PathLike,
    *,
    split: str = "test",
    sort: str = DEFAULT_SORT,
    n_boot: int = 1000,
    seed: int = 0,
) -> pd.DataFrame:
    """The leaderboard table of a results folder (see the module docstring).

    Parameters
    ----------
    split : str
        'train', 'val', 'test' or 'all': the sequences pooled.
    sort : str
        Metric ordering the rows (best first; rows without scores last).
    n_boot, seed : int
        Bootstrap resamples and their seed (fixed, so the table is reproducible).
    """
    from stella_bench.grid.tasks import load_scores
    from stella_bench.metrics import pool
    from stella_bench.metrics.disc import disc_ring_table
    from stella_bench.metrics.evaluate import pool_stats
    from stella_bench.metrics.intervals import bootstrap_intervals

    check_choice("split", split, ("train", "val", "test", "all"))
    sort_key(sort)
    info = ResultsStore.open_existing(results_dir)
    groups: dict[Method, list[dict]] = defaultdict(list)
    for cell in iter_cells(results_dir):
        if split == "all" or cell["split"] == split:
            groups[Method.from_record(cell)].append(cell)
    specs = metric_specs()
    metric_names = list(specs)
    rows, ring_tables, rate_rows = [], [], []
    for method, cells in sorted(groups.items(), key=lambda item: item[0].label):
        cells = sorted(cells, key=lambda c: c["sequence"])
        counts = {s: sum(c["status"] == s for c in cells) for s in STATUSES}
        row: dict[str, Any] = {
            "dataset": info["dataset"]["name"],
            "split": split,
            **method.columns(),
            "input": _input_text(cells),
            "n_sequences": len(cells),
            **{f"n_{s}": counts[s] for s in STATUSES},
            "status": _status_text(counts),
            "error": next((_error_line(c) for c in cells if c["status"] != "ok"), ""),
            "tuning": _tuning_text(cells),
        }
        row.update({m: math.nan for m in metric_names})
        row.update({f"{m}_{end}": math.nan for m in INTERVAL_METRICS for end in ("lo", "hi")})
        if counts["ok"] == len(cells):
            scores = [load_scores(c["path"]) for c in cells]
            row.update(pool(scores))
            rings = disc_ring_table(pool_stats(scores))
            if len(rings):
                ring_tables.append(rings.assign(**method.columns()))
            rate_rows += _rate_rows(method, cells, scores)
            for m, (lo, hi) in bootstrap_intervals(
                scores, metrics=INTERVAL_METRICS, n_boot=n_boot, seed=seed
            ).items():
                row[f"{m}_lo"], row[f"{m}_hi"] = lo, hi
        row.update(_timing_columns(cells))
        rows.append(row)
    columns = [
        *IDENTITY_COLUMNS,
        *(c for c in METHOD_COLUMNS if c not in IDENTITY_COLUMNS),
        "tuning",
        "input",
        "n_sequences",
        *(f"n_{s}" for s in STATUSES),
        "status",
        *metric_names,
        *(f"{m}_{end}" for m in INTERVAL_METRICS for end in ("lo", "hi")),
        *TIMING_COLUMNS,
        "error",
    ]
    table = pd.DataFrame(rows, columns=columns)
    if not table["tuning"].astype(bool).any():  # a board without tuned rows reads as it always has
        table = table.drop(columns=["tuning"])
    # Scores that need ground truth of a kind (the disc's rings) appear only where some row has them.
    hidden = [
        m for m in metric_names if getattr(specs[m], "only_where_defined", False) and table[m].isna().all()
    ]
    table = table.drop(columns=hidden)
    table = _sorted(table, sort) if len(table) else table
    made_by = " ".join(
        str(info["dataset"][k]) for k in ("generator", "generator_version") if k in info["dataset"]
    )
    if made_by:
        table.attrs["generator"] = made_by
    note = _settings_note(groups.values())
    if note:
        table.attrs["settings"] = note
    table.attrs["machines"] = _machines(cell for cells in groups.values() for cell in cells)
    if rate_rows:
        table.attrs["disc_rates"] = pd.DataFrame(rate_rows)
    if ring_tables:
        per_ring = pd.concat(ring_tables, ignore_index=True)
        table.attrs["disc_rings"] = per_ring[
            [*METHOD_COLUMNS, "ring", "n_pairs", "speed_ratio", "speed_spread"]
        ]
    return table


def _settings_note(groups) -> str:
    """'preset disc: detector (every one): dt_s = 4 px / |U^|; ...' where cells ran with a data
    set's recommended settings (`stella_bench.grid.settings`), else ''."""
    from stella_bench.grid.settings import describe_settings, preset_settings

    origins = sorted(
        {
            (cell.get(kind) or {}).get("settings", {}).get("origin", "")
            for cells in groups
            for cell in cells
            for kind in ("detector", "tracker")
            if (cell.get(kind) or {}).get("settings")
        }
    )
    notes = []
    for origin in origins:
        table = preset_settings(origin.removeprefix("preset ")) if origin.startswith("preset ") else {}
        notes.append(f"{origin}: {describe_settings(table)}" if table else origin)
    return "; ".join(notes)


def _tuning_text(cells: list[dict]) -> str:
    """'tuned (val, 40 trials)' for a row whose parameters came from a tuned params file, else ''."""
    for cell in cells:
        for kind in ("detector", "tracker"):
            text = tuning_text((cell.get(kind) or {}).get("tuning"))
            if text:
                return text
    return ""


def _input_text(cells: list[dict]) -> str:
    """What a row's method read (`stella_bench.grid.tasks.input_label`): 'events' for a detector +
    tracker pair, the camera's settings for a frame-based pipeline, 'tracks file' for a submission;
    the distinct values joined where its sequences differ."""
    seen = []
    for cell in cells:
        text = cell.get("input") or ("tracks file" if cell.get("kind") == "external" else "events")
        if text not in seen:
            seen.append(text)
    return "; ".join(seen)


def _rate_rows(method: Method, cells: list[dict], scores: list) -> list[dict[str, Any]]:
    """One row per rotation rate of a disc data set's sequences, scores pooled over that rate."""
    from stella_bench.metrics import pool

    by_rate: dict[float, list] = defaultdict(list)
    for cell, score in zip(cells, scores, strict=True):
        if cell.get("disc_rate_hz") is not None:
            by_rate[round(float(cell["disc_rate_hz"]), 6)].append(score)
    rows = []
    for rate in sorted(by_rate):
        pooled = pool(by_rate[rate])
        rows.append(
            {
                **method.columns(),
                "rate_hz": rate,
                "n_sequences": len(by_rate[rate]),
                **{m: pooled[m] for m in RATE_METRICS},
            }
        )
    return rows


def _error_line(cell: dict) -> str:
    error = cell.get("error") or {}
    text = f"{cell['sequence']}: {cell['status']} in {error.get('stage', '?')}"
    if error.get("type") and error.get("type") != cell["status"]:
        text += f" ({error['type']}: {error.get('message', '')})"
    elif error.get("message"):
        text += f" ({error['message']})"
    return text.replace("\n", " ")[:300]


def _machines(cells) -> list[dict[str, Any]]:
    """The machines the cells' timings were measured on (each stage records its own; a cell whose
    stages ran on two counts for both), with how many cells each timed, most first. ``machine``
    is None for stages stored before the records named one."""
    counts: dict[str, list] = {}
    for cell in cells:
        seen = {}
        for stage in (cell.get("timing") or {}).values():
            if isinstance(stage, dict):
                record = stage.get("machine")
                seen[json.dumps(record, sort_keys=True)] = record
        for key, record in seen.items():
            counts.setdefault(key, [record, 0])[1] += 1
    ranked = sorted(counts.items(), key=lambda item: (-item[1][1], item[0]))
    return [{"machine": record, "cells": n} for _, (record, n) in ranked]


def _machines_line(machines: list[dict[str, Any]]) -> str:
    if not machines:
        return ""
    listed = "; ".join(f"{describe(m['machine'])} ({m['cells']} cells)" for m in machines)
    return f"Timings measured on: {_md(listed)}.\n\n"


def _timing_columns(cells: list[dict]) -> dict[str, float]:
    detect_s, track_s, pipeline_s, events, recorded_s, rss = 0.0, 0.0, 0.0, 0, 0.0, 0.0
    for cell in cells:
        timing = cell.get("timing") or {}
        detection, tracking = timing.get("detection") or {}, timing.get("tracking") or {}
        pipeline = timing.get("pipeline") or {}
        detect_s += detection.get("wall_s") or 0.0  # every cell of a sequence shares one detection
        track_s += tracking.get("wall_s") or 0.0
        pipeline_s += pipeline.get("wall_s") or 0.0
        events += cell.get("events_in") or 0
        recorded_s += cell.get("duration_s") or math.nan  # a cell stored before durations were: NaN
        rss = max(
            rss,
            detection.get("peak_rss_mb") or 0.0,
            tracking.get("peak_rss_mb") or 0.0,
            pipeline.get("peak_rss_mb") or 0.0,
        )
    wall_s = detect_s + track_s + pipeline_s
    per_mevent = events > 0 and not pipeline_s  # a pipeline's time is not split into the two stages
    return {
        "detect_s_per_mevent": detect_s / events * 1e6 if per_mevent else math.nan,
        "track_s_per_mevent": track_s / events * 1e6 if per_mevent else math.nan,
        "events_per_s": events / wall_s if events > 0 and wall_s > 0 else math.nan,
        "s_per_recorded_s": wall_s / recorded_s if recorded_s > 0 and wall_s > 0 else math.nan,
        "peak_rss_mb": rss or math.nan,
    }


def read_board(path: str | os.PathLike) -> pd.DataFrame:
    """A written ``leaderboard.csv`` as its table: a board written before methods were recorded in
    today's columns (`upgrade_board`), and the stage columns a method lacks as '' (not NaN)."""
    table = upgrade_board(pd.read_csv(path))
    present = [c for c in METHOD_COLUMNS if c in table.columns]
    return table.astype({c: object for c in present}).fillna({c: "" for c in present})


def best_of_each(table: pd.DataFrame) -> pd.DataFrame:
    """The first (best, in a sorted board) row of each detector, and of each pipeline and submission."""
    own = table["detector"].where(table["kind"] == "chain", table["method"])
    return table[~own.duplicated()]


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
        cells = [str(i), _md(row["method"])]
        cells += [_md(row["kind"])] if with_kind else []
        cells += [_md(row["tuning"] or "default")] if with_tuning else []
        cells += [_md(row["input"])] if with_input else []
        cells.append(_md(row["status"]))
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


def _rates_markdown(table: pd.DataFrame) -> str:
    """A disc data set's scores at each rotation rate, as a second Markdown table."""
    rates = table.attrs.get("disc_rates")
    if rates is None or rates.empty:
        return ""
    specs = metric_specs()
    head = ["method", "rate/Hz", "sequences", *RATE_METRICS]
    lines = ["", "## By rotation rate", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rates.to_dict("records"):
        cells = [_md(row["method"]), f"{row['rate_hz']:g}", str(row["n_sequences"])]
        cells += [format_metric(row[m], specs[m].format) for m in RATE_METRICS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _md(text: str) -> str:
    """Plugin-given text in a Markdown cell: no pipes, no markup, no line breaks."""
    return (
        str(text)
        .replace("\\", "\\\\")
        .replace("|", "\\|")
        .replace("\n", " ")
        .replace("<", "&lt;")
        .replace(">", "&gt;")
    )


def write_leaderboard(
    results_dir: str | os.PathLike,
    out: str | os.PathLike,
    *,
    split: str = "test",
    sort: str = DEFAULT_SORT,
    n_boot: int = 1000,
    seed: int = 0,
) -> dict[str, Path]:
    """Build the leaderboard and write every file of it into ``out``; returns the paths by kind."""

    table = build_leaderboard(results_dir, split=split, sort=sort, n_boot=n_boot, seed=seed)
    if table.empty:
        raise ValueError(f"{results_dir} has no results for split {split!r}; run `stella-bench run` first")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "csv": out / "leaderboard.csv",
        "json": out / "leaderboard.json",
        "md": out / "leaderboard.md",
        "html": out / "leaderboard.html",
    }
    _write_csv(paths["csv"], table)
    # Disc data sets: the usual scores rate by rate (the paper quotes 10 Hz), and per ring the speed
    # ratio and spread (STELLA Fig. 8 b/c).
    for name in ("disc_rates", "disc_rings"):
        if name in table.attrs:
            paths[name] = out / f"{name}.csv"
            _write_csv(paths[name], table.attrs[name])
    meta = {
        "dataset": table["dataset"].iloc[0],
        "generator": table.attrs.get("generator", ""),
        "split": split,
        "sort": sort,
        "n_boot": n_boot,
        "seed": seed,
        **({"settings": table.attrs["settings"]} if "settings" in table.attrs else {}),
        "machines": table.attrs.get("machines", []),
    }
    records = json.loads(table.to_json(orient="records", double_precision=15))
    docs = {name: doc for name, doc in column_docs().items() if name in table.columns}
    atomic_write_text(paths["json"], json.dumps({**meta, "columns": docs, "rows": records}, indent=2) + "\n")
    made_by = f" ({_md(meta['generator'])})" if meta["generator"] else ""
    title = (
        f"# stella-bench leaderboard: {_md(meta['dataset'])}{made_by}, split {split}, sorted by {sort}\n\n"
    )
    if "settings" in table.attrs:
        title += (
            f"Settings: the data set's recommended baseline settings, under any `--set` or tuned value "
            f"({_md(table.attrs['settings'])}); each cell.json holds its sequence's values.\n\n"
        )
    title += _machines_line(meta["machines"])
    atomic_write_text(paths["md"], title + markdown_table(table, sort) + _rates_markdown(table))
    figures = write_figures(table, out)
    write_html(table, paths["html"], meta, figures, column_docs())
    return {**paths, **{f"figure {k}": v for k, v in figures.items()}}


def _write_csv(path: Path, table: pd.DataFrame) -> None:
    """A table as CSV, atomically, with every float to the last digit."""
    with atomic_path(path) as tmp:
        table.to_csv(tmp, index=False, float_format="%.17g", lineterminator="\n")


#: How many units a count metric (``format`` 'd': tracks, pairs, switches) of a row with a cross-CPU
#: tolerance may move beside its relative tolerance. A count moves by whole decisions: one
#: detection that rounds to the other side of a gate moves it by one, and a count of a few
#: hundred (213 outliers dropped) by 1 is 5e-3 relative. Between the abc board made on a Zen 5
#: host with AVX-512 and the same code on a Zen 3 with AVX2, `recurrent`'s rows moved their
#: counts by at most 1 (n_pairs by 111 of 12.5 M, within 1e-3), their other values by 8.3e-5. A real
#: change (a retrained model, another decoder) still moves the row's rates by far more than 1e-3.
CROSS_CPU_COUNT_SLACK = 2


def compare_deterministic(
    current: pd.DataFrame,
    reference: pd.DataFrame,
    *,
    rtol: float = 1e-9,
    plugin_rtol: Mapping[tuple[str, str], float] | None = None,
) -> list[str]:
    """Differences between two leaderboards in every column but the timings: rows present in one
    only, and values that differ (relative tolerance ``rtol``; NaN equals NaN). Empty when equal.

    ``plugin_rtol`` maps ``('detector', name)`` or ``('tracker', name)`` to a wider tolerance for
    that plugin's rows (its ``cross_cpu_rtol``: results that round differently on another CPU);
    their count metrics may also differ by `CROSS_CPU_COUNT_SLACK` units. A ``reference`` written
    before methods were recorded is compared in today's columns (`upgrade_board`); an empty cell
    equals a missing one (a CSV reads both as NaN)."""
    current, reference = (upgrade_board(t).replace({"": np.nan}) for t in (current, reference))
    plugin_rtol = dict(plugin_rtol or {})
    counts = {name for name, spec in metric_specs().items() if spec.format == "d"}
    skip = set(TIMING_COLUMNS)
    problems = []
    columns_a, columns_b = (
        [c for c in current.columns if c not in skip],
        [c for c in reference.columns if c not in skip],
    )
    if columns_a != columns_b:
        problems.append(f"columns differ: {sorted(set(columns_a) ^ set(columns_b))}")
        return problems
    key = list(IDENTITY_COLUMNS)
    a, b = current.set_index(key, drop=False), reference.set_index(key, drop=False)
    for row in sorted(set(a.index) ^ set(b.index)):
        problems.append(
            f"row {'/'.join(map(str, row))} is only in the "
            f"{'new' if row in a.index else 'committed'} leaderboard"
        )
    for row in sorted(set(a.index) & set(b.index)):
        widened = [
            plugin_rtol.get((kind, base_name(str(a.at[row, kind]))), 0.0)
            for kind in ("detector", "tracker")
            if kind in a.columns and not pd.isna(a.at[row, kind])
        ]
        row_rtol = max([rtol, *widened])
        for column in columns_a:
            if column in key:
                continue
            x, y = a.at[row, column], b.at[row, column]
            slack = CROSS_CPU_COUNT_SLACK if row_rtol > rtol and column in counts else 0
            if _differs(x, y, row_rtol, slack):
                problems.append(f"{'/'.join(map(str, row))}: {column} {y!r} -> {x!r}")
    return problems


def leaderboard_machines(path: str | os.PathLike) -> list[str] | None:
    """The machines a ``leaderboard.json`` says its timings came from, one line each (stages stored
    before the results named one are left out); None where the file is missing, unreadable or
    older than the field."""
    try:
        machines = json.loads(Path(path).read_text(encoding="utf-8")).get("machines")
    except (OSError, ValueError, AttributeError):
        return None
    if not isinstance(machines, list):
        return None
    return [describe(m["machine"]) for m in machines if isinstance(m, dict) and m.get("machine")]


def machines_note(before: list[str] | None, now: list[str] | None) -> str:
    """A line saying that a committed leaderboard's timings (``before``, `leaderboard_machines`)
    and a new one's (``now``) come from different machines, '' when they name the same or either
    is unknown: the timing columns then do not compare, and a learned row's last bits may differ
    (`cross_cpu_tolerances`)."""
    if not before or not now or set(before) == set(now):
        return ""
    return (
        f"the committed leaderboard's timings were measured on {'; '.join(before)}, these on "
        f"{'; '.join(now)}: timings do not compare, and learned rows may round differently"
    )


def cross_cpu_tolerances(table: pd.DataFrame) -> dict[tuple[str, str], float]:
    """``(kind, name) -> cross_cpu_rtol`` for the leaderboard's detectors and trackers that declare
    one (a name no longer registered, or that fails to load, is compared exactly)."""
    out = {}
    for kind, registry in (("detector", DETECTORS), ("tracker", TRACKERS)):
        for name in {base_name(n) for n in table[kind].dropna().unique()}:
            try:
                rtol = float(getattr(registry.get(str(name)), "cross_cpu_rtol", 0.0))
            except (ValueError, ImportError):
                continue
            if rtol > 0:
                out[(kind, str(name))] = rtol
    return out


def _differs(x: Any, y: Any, rtol: float, atol: float = 0.0) -> bool:
    x_missing, y_missing = pd.isna(x), pd.isna(y)
    if x_missing or y_missing:
        return bool(x_missing) != bool(y_missing)
    if isinstance(x, int | float | np.number) and isinstance(y, int | float | np.number):
        return not math.isclose(float(x), float(y), rel_tol=rtol, abs_tol=max(atol, 1e-300))
    return str(x) != str(y)
