"""Which instants should count: coverage against peak irradiance and speed, for the event-evidence rule.

The ground truth's ``visible`` counts an instant where the particle left at least k events (of the
data set's ``visible_polarity``, both by default) within 2 sigma + 1 px and +-1 ms
(generators/visibility.py); ``can_fire`` is the older rule (its brightest
pixel could cross the ON threshold). For the given pairs of a results folder this script scores
every ``can_fire`` instant of the evaluation grid as it was scored before (visibility = can_fire),
and reports, for k in 1..8:

- the share of can_fire instants the rule keeps (and so removes);
- the share of the instants each pair matched before that stay visible (the rule must not remove
  what detectors find: at least 99 %);
- each pair's coverage under the rule;

and plots coverage against peak and speed with the share kept.

    python benchmarks/visibility_rule.py DATASET RESULTS [--pairs DET+TRK,...] [--split all]
        [--sequences N] [--polarity on|both] [--window-us US]

Writes ``benchmarks/results/visibility_rule.csv`` and ``benchmarks/figures/visibility_rule.png``.
"""

from __future__ import annotations

import argparse
from itertools import pairwise
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from _stored import peak_on_grid, scored_pairs, stored_tracks
from stella_bench.generators.visibility import event_evidence
from stella_bench.metrics.sampling import resample

from stella_bench import open_dataset
from stella_bench.grid.runner import DEFAULT_SCORING

HERE = Path(__file__).resolve().parent
GRID_S = DEFAULT_SCORING["eval_dt_s"]  # the metrics' evaluation grid, s
KS = (1, 2, 3, 4, 5, 8)
PEAK_BINS = (0, 10, 20, 40, 80, 130)
SPEED_BINS = (0, 100, 200, 400, 800, 1800)


def instants(
    dataset: Path,
    results: Path,
    pairs: list[str],
    split: str,
    polarity: str | None,
    window_us: float | None,
    n_sequences: int | None,
) -> pd.DataFrame:
    ds = open_dataset(dataset)
    parts = []
    for entry in ds.sequences(split)[:n_sequences]:
        with ds.open(entry) as seq:
            gt, events = seq.ground_truth(), seq.events()
            params = seq.params
        counted = events.on() if (polarity or params["visible_polarity"]) == "on" else events
        before = gt.assign(visible=gt["can_fire"])  # the instants that counted before
        g = resample(before, GRID_S, visible_only=True)
        sigma = gt.groupby("track_id")["sigma_px"].first().reindex(g.track_ids).to_numpy()[g.track]
        key = pd.MultiIndex.from_arrays([g.track_ids[g.track], g.k])
        peak = peak_on_grid(gt, GRID_S).reindex(key)
        radius = params["visible_radius_sigma"] * sigma + params["visible_radius_px"]
        frame = {"peak": peak.to_numpy(), "speed": np.hypot(g.u, g.v)}
        for k in KS:
            frame[f"k{k}"] = event_evidence(
                counted,
                g.k * GRID_S,
                g.x,
                g.y,
                radius,
                window_us=window_us or params["visible_window_us"],
                min_events=k,
            )
        for pair in pairs:
            # The same visible instants as g (before), so the pair indices index g.
            paired = scored_pairs(stored_tracks(results, entry.name, pair), before)
            matched = np.zeros(len(g), bool)
            matched[paired.ig] = True
            frame[pair] = matched
        parts.append(pd.DataFrame(frame))
    return pd.concat(parts, ignore_index=True)


def summary(df: pd.DataFrame, pairs: list[str]) -> pd.DataFrame:
    rows = []
    for k in KS:
        vis = df[f"k{k}"].to_numpy()
        row = {"min_events": k, "kept_share": vis.mean()}
        for pair in pairs:
            m = df[pair].to_numpy()
            row[f"{pair} matched kept"] = vis[m].mean()
            row[f"{pair} coverage before"] = m.mean()
            row[f"{pair} coverage"] = m[vis].mean()
        rows.append(row)
    return pd.DataFrame(rows)


def plot(df: pd.DataFrame, pairs: list[str], path: Path) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharey="row")
    for col, (quantity, bins, unit) in enumerate((("peak", PEAK_BINS, "DN"), ("speed", SPEED_BINS, "px/s"))):
        binned = pd.cut(df[quantity], bins)
        labels = [f"{a:g}-{b:g}" for a, b in pairwise(bins)]
        x = np.arange(len(labels))
        ax = axes[0, col]
        for k in KS:
            ax.plot(x, df.groupby(binned, observed=False)[f"k{k}"].mean(), "o-", label=f"k = {k}")
        ax.set_title(f"share of can_fire instants kept visible, by {quantity}")
        ax = axes[1, col]
        for pair in pairs:
            ax.plot(x, df.groupby(binned, observed=False)[pair].mean(), "k--", lw=1, label=f"{pair}, before")
            for k in (1, 3, 5):
                sub = df[df[f"k{k}"]]
                ax.plot(
                    x,
                    sub.groupby(pd.cut(sub[quantity], bins), observed=False)[pair].mean(),
                    "o-",
                    label=f"{pair}, k = {k}",
                )
        ax.set_title(f"coverage by {quantity}")
        for ax in axes[:, col]:
            ax.set_xticks(x, labels)
            ax.set_xlabel(f"{quantity} ({unit})")
            ax.set_ylim(0, 1.02)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[1, 0].legend(fontsize=7)
    fig.suptitle("event-evidence visibility: k events within 2 sigma + 1 px and +-1 ms", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("results", type=Path)
    parser.add_argument("--pairs", default="pixelwise+kalman-rts-corr")
    parser.add_argument("--split", default="all")
    parser.add_argument(
        "--polarity", choices=("on", "both"), default=None, help="events counted (default: the data set's)"
    )
    parser.add_argument("--sequences", type=int, default=None, help="the split's first N only")
    parser.add_argument("--window-us", type=float, default=None, help="default: the data set's")
    args = parser.parse_args()
    pairs = args.pairs.split(",")
    df = instants(
        args.dataset, args.results, pairs, args.split, args.polarity, args.window_us, args.sequences
    )
    table = summary(df, pairs)
    out = HERE / "results" / "visibility_rule.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(out, index=False, float_format="%.4f")
    plot(df, pairs, HERE / "figures" / "visibility_rule.png")
    print(f"{len(df):,} can_fire instants on the 1 ms grid")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4f}"))


if __name__ == "__main__":
    main()
