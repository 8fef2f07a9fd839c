"""A leaderboard's files: written into a folder (`write_leaderboard`: CSV, JSON, Markdown, HTML and
figures) and a written CSV read back in today's columns (`read_board`)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pandas as pd

from stella_bench.data._atomic import atomic_path, atomic_write_text
from stella_bench.grid.method import METHOD_COLUMNS, upgrade_board
from stella_bench.reports.columns import (
    DEFAULT_SORT,
    column_docs,
)
from stella_bench.reports.html import write_figures, write_html

from .build import build_leaderboard
from .markdown import machines_line, markdown_table, md_text, rates_markdown

__all__ = ["best_of_each", "read_board", "write_leaderboard"]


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
    made_by = f" ({md_text(meta['generator'])})" if meta["generator"] else ""
    dataset = md_text(meta["dataset"])
    title = f"# stella-bench leaderboard: {dataset}{made_by}, split {split}, sorted by {sort}\n\n"
    if "settings" in table.attrs:
        title += (
            f"Settings: the data set's recommended baseline settings, under any `--set` or tuned value "
            f"({md_text(table.attrs['settings'])}); each cell.json holds its sequence's values.\n\n"
        )
    title += machines_line(meta["machines"])
    atomic_write_text(paths["md"], title + markdown_table(table, sort) + rates_markdown(table))
    figures = write_figures(table, out)
    write_html(table, paths["html"], meta, figures, column_docs())
    return {**paths, **{f"figure {k}": v for k, v in figures.items()}}


def _write_csv(path: Path, table: pd.DataFrame) -> None:
    """A table as CSV, atomically, with every float to the last digit."""
    with atomic_path(path) as tmp:
        table.to_csv(tmp, index=False, float_format="%.17g", lineterminator="\n")
