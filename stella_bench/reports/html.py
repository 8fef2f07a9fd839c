"""The leaderboard's figures (the paper's Fig. 7 a/b) and its self-contained HTML page.

Fig. 7a: MedAE_u/|U^| against MedAE_xy, both lower is better. Fig. 7b: t_covered against
N_tracks/N_GT, t_covered higher is better and N_tracks/N_GT best at 1, taken as |log(N_tracks/N_GT)|
(too many tracks and too few count alike: 2 and 0.5 are equally far from 1). Colour = detector,
marker = tracker family (filled, or hollow for its ``-corr`` variant); the Pareto front (the pairs
no other pair beats in both) is circled and joined. Each figure's title names the data set, the
split and the date it was drawn.

The page opens on the table (a click on a column's header sorts by it, ``#sort=COLUMN`` or
``#sort=-COLUMN`` in the address too; the header stays on screen, wide tables scroll sideways), the
figures below; a ``-corr`` row whose status, metrics and intervals all equal its plain twin's is
folded into it (its timings, which never repeat, are not compared).
It embeds the figures as base64 PNG and needs no server or network; every name that comes from a
plugin or a data set is HTML-escaped.
"""

from __future__ import annotations

import base64
import datetime
import html
import io
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from stella_bench._machine import describe
from stella_bench.data._atomic import atomic_path, atomic_write_text
from stella_bench.reports.columns import (
    DISC_MARKDOWN_METRICS,
    INTERVAL_METRICS,
    format_metric,
    metric_specs,
    shows_input,
)

__all__ = [
    "SORT_SCRIPT",
    "figure_title",
    "fold_corr_twins",
    "pareto_front",
    "tracker_styles",
    "write_figures",
    "write_html",
]

#: Few and distinct: one per tracker family; a family beyond these reuses them in order.
_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")
#: A tracker name ending in this is its family's ON-event-lead corrected variant (drawn hollow).
_CORRECTED = "-corr"


def tracker_styles(trackers: list[str]) -> dict[str, tuple[str, bool]]:
    """Each tracker's (marker, filled): one marker per family (the name without ``-corr``, in
    sorted order), filled for the plain tracker and hollow for its ``-corr`` variant, so twelve
    trackers need six shapes."""
    families = sorted({t.removesuffix(_CORRECTED) for t in trackers})
    return {
        t: (_MARKERS[families.index(t.removesuffix(_CORRECTED)) % len(_MARKERS)], not t.endswith(_CORRECTED))
        for t in trackers
    }


def figure_title(table: pd.DataFrame, figure: str, date: str) -> str:
    """'Fig. 7a: abc-ci, split all, 2026-12-17': what the figure shows, of which data, when."""
    datasets = ", ".join(sorted(map(str, table["dataset"].unique()))) if "dataset" in table else "?"
    splits = ", ".join(sorted(map(str, table["split"].unique()))) if "split" in table else "?"
    return f"Fig. {figure.removeprefix('fig')}: {datasets}, split {splits}, {date}"


FIGURES = {
    "fig7a": ("medae_xy", "medae_u_rel", "MedAE_xy (px)", "MedAE_u / |U^|"),
    "fig7b": ("n_tracks_over_n_gt", "t_covered", "N_tracks / N_GT", "t_covered"),
}


def pareto_front(costs: np.ndarray) -> np.ndarray:
    """Mask of the rows of ``costs`` (N, k), lower is better in every column, that no other row
    dominates (at least as good in all, better in one). Rows with a NaN are never on the front."""
    costs = np.asarray(costs, float)
    finite = np.all(np.isfinite(costs), axis=1)
    front = finite.copy()
    for i in np.flatnonzero(finite):
        others = costs[finite]
        dominated = np.all(others <= costs[i], axis=1) & np.any(others < costs[i], axis=1)
        front[i] = not dominated.any()
    return front


def _costs(table: pd.DataFrame, figure: str) -> np.ndarray:
    if figure == "fig7a":
        return table[["medae_xy", "medae_u_rel"]].to_numpy(float)
    ratio = table["n_tracks_over_n_gt"].to_numpy(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        spread = np.abs(np.log(ratio))
    return np.column_stack([spread, -table["t_covered"].to_numpy(float)])


def _figure_png(table: pd.DataFrame, figure: str, date: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    x_col, y_col, x_label, y_label = FIGURES[figure]
    # A chain's colour is its detector's and its marker its tracker's; a pipeline or submission
    # gets a colour of its own name and the marker of its kind.
    colour_of = [str(d or m) for d, m in zip(table["detector"], table["method"], strict=True)]
    marker_of = [str(t or k) for t, k in zip(table["tracker"], table["kind"], strict=True)]
    detectors = sorted(set(colour_of))
    trackers = sorted(set(marker_of))
    styles = tracker_styles(trackers)
    colours = plt.get_cmap("tab10")
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=110)
    x, y = table[x_col].to_numpy(float), table[y_col].to_numpy(float)
    for i in range(len(table)):
        if not (math.isfinite(x[i]) and math.isfinite(y[i])):
            continue
        colour = colours(detectors.index(colour_of[i]) % 10)
        marker, filled = styles[marker_of[i]]
        ax.scatter(
            x[i],
            y[i],
            marker=marker,
            facecolors=colour if filled else "none",
            edgecolors=colour,
            linewidths=1.3,
            s=46,
            zorder=3,
        )
    front = pareto_front(_costs(table, figure))
    if front.any():
        order = np.argsort(x[front])
        ax.plot(x[front][order], y[front][order], color="0.3", lw=1, ls="--", zorder=2, label="Pareto front")
        ax.scatter(x[front], y[front], s=150, facecolors="none", edgecolors="black", lw=1.2, zorder=4)
    if figure == "fig7b":
        ax.axvline(1.0, color="0.7", lw=0.8, zorder=1)
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.grid(True, color="0.9", zorder=0)
    families = {t.removesuffix(_CORRECTED): styles[t][0] for t in trackers}
    handles = [
        plt.Line2D([], [], color=colours(i % 10), marker="o", ls="", label=str(d))
        for i, d in enumerate(detectors)
    ] + [plt.Line2D([], [], color="0.4", marker=m, ls="", label=str(f)) for f, m in families.items()]
    if any(t.endswith(_CORRECTED) for t in trackers):
        handles.append(
            plt.Line2D([], [], color="0.4", marker="o", mfc="none", ls="", label="hollow: -corr variant")
        )
    ax.legend(handles=handles, fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5), frameon=False)
    ax.set_title(figure_title(table, figure, date), fontsize=9)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    return buffer.getvalue()


def write_figures(table: pd.DataFrame, out: Path, date: str | None = None) -> dict[str, Path]:
    """``fig7a.png`` and ``fig7b.png`` in ``out``, titled with the data set, split and ``date``
    (default: today, UTC); returns their paths."""
    date = date or datetime.datetime.now(datetime.UTC).date().isoformat()
    paths = {}
    for figure in FIGURES:
        path = Path(out) / f"{figure}.png"
        data = _figure_png(table, figure, date)
        with atomic_path(path) as tmp:
            tmp.write_bytes(data)
        paths[figure] = path
    return paths


_STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em; color: #222; }
div.board { overflow: auto; max-height: 85vh; max-width: 100%; border: 1px solid #ccc; }
table { border-collapse: collapse; font-size: 13px; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: right; white-space: nowrap; }
th { background: #f3f3f3; position: sticky; top: 0; cursor: pointer; } td.name { text-align: left; }
th[aria-sort="ascending"]::after { content: " \\25B2"; }
th[aria-sort="descending"]::after { content: " \\25BC"; }
tr.notok td { color: #a33; }
figure { display: inline-block; margin: 1em 1em 0 0; }
figcaption { font-size: 13px; max-width: 42em; }
"""
#: Sorts every table inside a ``div.board`` (this page's, and the documentation's board pages,
#: which load it as ``sortable.js``) by a clicked header, or by ``#sort=COLUMN`` / ``#sort=-COLUMN``
#: on load (a header's ``data-column``, else its text): numbers as numbers (a value's interval
#: ignored), words after them.
SORT_SCRIPT = """(function () {
  function value(cell) {
    const text = cell.textContent.trim().split("[")[0].trim();
    const number = Number.parseFloat(text);
    return Number.isNaN(number) ? text : number;
  }
  function sortBy(table, column, ascending) {
    const body = table.tBodies[0];
    const rows = Array.from(body.rows);
    rows.sort((a, b) => {
      const x = value(a.cells[column]), y = value(b.cells[column]);
      if (typeof x !== typeof y) return typeof x === "number" ? -1 : 1;
      const order = x < y ? -1 : x > y ? 1 : 0;
      return ascending ? order : -order;
    });
    rows.forEach((row) => body.appendChild(row));
    const heads = Array.from(table.tHead.rows[0].cells);
    heads.forEach((h) => h.removeAttribute("aria-sort"));
    heads[column].setAttribute("aria-sort", ascending ? "ascending" : "descending");
  }
  function init() {
    const wanted = decodeURIComponent(location.hash).match(/^#sort=(-?)(.+)$/);
    for (const table of document.querySelectorAll("div.board table")) {
      const heads = Array.from(table.tHead.rows[0].cells);
      heads.forEach((th, column) => th.addEventListener("click", () =>
        sortBy(table, column, th.getAttribute("aria-sort") !== "ascending")));
      const named = (h) => (h.dataset.column || h.textContent.trim()) === (wanted && wanted[2]);
      const column = wanted ? heads.findIndex(named) : -1;
      if (column >= 0) sortBy(table, column, wanted[1] !== "-");
    }
  }
  if (document.readyState === "loading") document.addEventListener("DOMContentLoaded", init);
  else init();
})();
"""
_COLUMNS = (
    "medae_xy",
    "medae_u_rel",
    "t_covered",
    "n_tracks_over_n_gt",
    "hota",
    "deta",
    "assa",
    "mota",
    "idf1",
    "isbi_jsc",
)


def fold_corr_twins(table: pd.DataFrame, columns: list[str]) -> pd.DataFrame:
    """``table`` without each chain with tracker ``X-corr`` whose ``columns`` all equal (NaN equal
    to NaN) those of the chain with tracker ``X`` and the same other stages (a point detector's
    correction changes nothing); the kept row's ``method`` reads ``D+X (= X-corr)``. Rows keep
    their order."""
    key = ["detector", "filters", *(c for c in ("tuning", "input") if c in table.columns)]
    records = table.to_dict("records")
    index = {(*(r[k] for k in key), r["tracker"]): i for i, r in zip(table.index, records, strict=True)}
    drop, rename = [], {}
    for i, row in zip(table.index, records, strict=True):
        tracker = str(row["tracker"])
        if row["kind"] != "chain" or not tracker.endswith(_CORRECTED):
            continue
        twin = index.get((*(row[k] for k in key), tracker.removesuffix(_CORRECTED)))
        if twin is None:
            continue
        same = all(
            row[c] == table.at[twin, c] or (_isnan(row[c]) and _isnan(table.at[twin, c])) for c in columns
        )
        if same:
            drop.append(i)
            rename[twin] = f"{table.at[twin, 'method']} (= {tracker})"
    folded = table.drop(index=drop)
    if rename:
        folded = folded.assign(
            method=[rename.get(i, m) for i, m in zip(folded.index, folded["method"], strict=True)]
        )
    return folded


def _isnan(value: Any) -> bool:
    return isinstance(value, float) and math.isnan(value)


def _cell(value: Any, fmt: str) -> str:

    return html.escape(format_metric(value, fmt))


def write_html(
    table: pd.DataFrame, path: Path, meta: dict[str, Any], figures: dict[str, Path], docs: dict[str, dict]
) -> None:
    """The self-contained leaderboard page."""

    specs = metric_specs()
    esc = html.escape
    shown = [*_COLUMNS, *(m for m in DISC_MARKDOWN_METRICS if m in table.columns)]
    with_input = shows_input(table)
    with_tuning = "tuning" in table.columns
    with_kind = bool((table["kind"] != "chain").any())
    names = (
        "method",
        *(["kind"] if with_kind else []),
        *(["tuning"] if with_tuning else []),
        *(["input"] if with_input else []),
        "status",
        *shown,
    )
    timing = ("detect_s_per_mevent", "track_s_per_mevent", "s_per_recorded_s")
    head = "".join(
        f'<th data-column="{esc(c)}" title="{esc(docs[c]["description"])}">{esc(c)}</th>'
        for c in (*names, *timing)
    )
    head = '<th data-column="rank">#</th>' + head
    intervals = [f"{c}_{end}" for c in INTERVAL_METRICS if f"{c}_lo" in table.columns for end in ("lo", "hi")]
    table = fold_corr_twins(table, [*shown, *intervals, "status"])
    rows = []
    for i, row in enumerate(table.to_dict("records"), 1):
        cells = [
            f"<td>{i}</td>",
            f'<td class="name">{esc(str(row["method"]))}</td>',
            *([f'<td class="name">{esc(str(row["kind"]))}</td>'] if with_kind else []),
            *([f'<td class="name">{esc(str(row["tuning"] or "default"))}</td>'] if with_tuning else []),
            *([f'<td class="name">{esc(str(row["input"]))}</td>'] if with_input else []),
            f'<td class="name" title="{esc(str(row["error"]))}">{esc(str(row["status"]))}</td>',
        ]
        for c in shown:
            text = _cell(row[c], specs[c].format)
            if c in INTERVAL_METRICS and text != "-" and not math.isnan(row[f"{c}_lo"]):
                lo, hi = (_cell(row[f"{c}_{end}"], specs[c].format) for end in ("lo", "hi"))
                text += f"<br><small>[{lo}, {hi}]</small>"
            cells.append(f"<td>{text}</td>")
        cells += [
            f"<td>{_cell(row['detect_s_per_mevent'], '.3g')}</td>",
            f"<td>{_cell(row['track_s_per_mevent'], '.3g')}</td>",
            f"<td>{_cell(row.get('s_per_recorded_s', math.nan), '.3g')}</td>",
        ]
        css = "" if row["status"] == "ok" else ' class="notok"'
        rows.append(f'<tr{css} data-rank="{i}">' + "".join(cells) + "</tr>")
    images = []
    for name, figure_path in figures.items():
        data = base64.b64encode(Path(figure_path).read_bytes()).decode("ascii")
        x_col, y_col = FIGURES[name][:2]
        caption = (
            f"{name}: {esc(y_col)} against {esc(x_col)}; colour = detector, "
            "marker = tracker family (hollow: its -corr variant), circled = Pareto front."
        )
        images.append(
            f'<figure><img id="{name}" alt="{name}" src="data:image/png;base64,{data}">'
            f"<figcaption>{caption}</figcaption></figure>"
        )
    title = f"stella-bench leaderboard: {esc(str(meta['dataset']))}"
    generator = meta.get("generator")
    made_by = f"Data made by <b>{esc(str(generator))}</b>. " if generator else ""
    if meta.get("settings"):
        made_by += (
            "Settings: the data set's recommended baseline settings, under any --set or tuned value "
            f"(<b>{esc(str(meta['settings']))}</b>). "
        )
    machines = "; ".join(
        f"<b>{esc(describe(m.get('machine')))}</b> ({int(m.get('cells', 0))} cells)"
        for m in meta.get("machines") or []
    )
    timed_on = f" Timings measured on {machines}." if machines else ""
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title><style>{_STYLE}</style></head>
<body>
<h1>{title}</h1>
<p>{made_by}Split <b>{esc(str(meta["split"]))}</b>, sorted by <b>{esc(str(meta["sort"]))}</b>.
Metrics pooled over the split's sequences (exact pooled medians); brackets: 95 % bootstrap interval
over sequences ({int(meta["n_boot"])} resamples, seed {int(meta["seed"])}). Hover a column name for its
definition, click it to sort.{timed_on}</p>
<div class="board"><table id="leaderboard"><thead><tr>{head}</tr></thead><tbody>
{chr(10).join(rows)}
</tbody></table></div>
{"".join(images)}
<script>{SORT_SCRIPT}</script>
</body></html>
"""
    atomic_write_text(path, page)
