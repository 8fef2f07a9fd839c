"""The leaderboard table of a results folder: one row per method, metrics pooled exactly over
the split's sequences, intervals by bootstrap over sequences (`build_leaderboard`)."""

from __future__ import annotations

import json
import math
import os
from collections import defaultdict
from typing import Any

import numpy as np
import pandas as pd

from stella_bench._validation import check_choice
from stella_bench.grid.method import METHOD_COLUMNS, Method
from stella_bench.grid.plugin_spec import tuning_text
from stella_bench.grid.results import STATUSES, ResultsStore, iter_cells
from stella_bench.reports.columns import (
    DEFAULT_SORT,
    IDENTITY_COLUMNS,
    INTERVAL_METRICS,
    RATE_METRICS,
    TIMING_COLUMNS,
    metric_specs,
)

__all__ = ["build_leaderboard", "sort_key"]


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
