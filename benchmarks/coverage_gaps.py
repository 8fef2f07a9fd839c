"""Where a pair misses the visible ground truth (t_covered) and where its extra tracks come from
(N_tracks/N_GT), from the metrics' own per-instant pairing of stored cells.

Each visible true instant on the 1 ms grid is paired or missed. A missed instant is placed by how
far it lies from the start and the end of its visible run (a particle entering or leaving the
light sheet), by the run's length, and by the particle's true peak irradiance there. Predicted
tracks are split into those never paired (no particle) and those paired, and the paired ones
counted per true track (fragments).

    python benchmarks/coverage_gaps.py DATASET RESULTS --pair 'pixelwise[tuned]+kalman-rts[tuned]' \
        [--sequences N]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from _stored import peak_on_grid, scored_pairs, stored_tracks

from stella_bench import open_dataset
from stella_bench.grid.runner import DEFAULT_SCORING


def visible_instants(gt: pd.DataFrame, pred: pd.DataFrame) -> tuple[pd.DataFrame, dict[str, int]]:
    """One row per visible true instant (track, k, paired, ms from its run's start and to its end,
    the run's length, peak); and the predicted tracks' counts (kept, paired, per paired true track)."""
    pairs = scored_pairs(pred, gt)
    g = pairs.gt
    paired = np.zeros(len(g), bool)
    paired[pairs.ig] = True
    dt_ms = DEFAULT_SCORING["eval_dt_s"] * 1e3
    # A run: consecutive grid instants of one true track (samples are sorted by track, k).
    new_run = np.ones(len(g), bool)
    new_run[1:] = (g.track[1:] != g.track[:-1]) | (g.k[1:] != g.k[:-1] + 1)
    run = np.cumsum(new_run) - 1
    start = np.flatnonzero(new_run)
    length = np.diff(np.append(start, len(g)))
    pos = np.arange(len(g)) - start[run]
    peak = peak_on_grid(gt, DEFAULT_SCORING["eval_dt_s"])
    rows = pd.DataFrame(
        {
            "track": g.track,
            "k": g.k,
            "paired": paired,
            "from_start_ms": pos * dt_ms,
            "to_end_ms": (length[run] - 1 - pos) * dt_ms,
            "run_ms": length[run] * dt_ms,
            "peak": peak.reindex(pd.MultiIndex.from_arrays([g.track_ids[g.track], g.k])).to_numpy(),
        }
    )
    pred_of_pair = pairs.pred.track[pairs.ip]
    per_gt = pd.Series(pred_of_pair).groupby(g.track[pairs.ig]).nunique()
    counts = {
        "pred_kept": len(pairs.pred.track_ids),
        "pred_paired": len(np.unique(pred_of_pair)),
        "gt_visible": int(np.count_nonzero(g.samples_per_track())),
        "gt_paired": len(per_gt),
        "fragments": int(per_gt.sum()),
    }
    return rows, counts


def _share(mask: np.ndarray) -> str:
    return f"{np.mean(mask):.1%}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("results", type=Path)
    parser.add_argument("--pair", required=True, help="DETECTOR_LABEL+TRACKER_LABEL as stored")
    parser.add_argument("--split", default="test")
    parser.add_argument("--sequences", type=int, default=None, help="the split's first N only")
    parser.add_argument(
        "--edge-ms", type=float, default=10.0, help="a run's first and last ms counted as its edge"
    )
    args = parser.parse_args()
    ds = open_dataset(args.dataset)
    tables, totals = [], {}
    for entry in ds.sequences(args.split)[: args.sequences]:
        with ds.open(entry) as seq:
            gt = seq.ground_truth()
        rows, counts = visible_instants(gt, stored_tracks(args.results, entry.name, args.pair))
        tables.append(rows)
        totals = {k: totals.get(k, 0) + v for k, v in counts.items()}
    rows = pd.concat(tables, ignore_index=True)
    missed = rows[~rows["paired"]]
    edge = (rows["from_start_ms"] < args.edge_ms) | (rows["to_end_ms"] < args.edge_ms)
    print(f"{args.pair} on {args.dataset} ({args.split}, {len(tables)} sequences)")
    print(f"t_covered {rows['paired'].mean():.4f} over {len(rows)} visible instants; {len(missed)} missed")
    print(
        f"missed within {args.edge_ms:g} ms of a visible run's start or end: {_share(edge[~rows['paired']])} "
        f"(those edges hold {_share(edge)} of all visible instants); t_covered away from the edges "
        f"{rows.loc[~edge, 'paired'].mean():.4f}, at them {rows.loc[edge, 'paired'].mean():.4f}"
    )
    for lo, hi in ((0, 10), (10, 50), (50, np.inf)):
        inside = (rows["run_ms"] >= lo) & (rows["run_ms"] < hi)
        print(
            f"  runs {lo:g}-{hi:g} ms: {_share(inside)} of visible instants, t_covered "
            f"{rows.loc[inside, 'paired'].mean():.4f}"
        )
    for lo, hi in ((0, 20), (20, 60), (60, np.inf)):
        inside = (rows["peak"] >= lo) & (rows["peak"] < hi)
        print(
            f"  peak {lo:g}-{hi:g} DN: {_share(inside)} of visible instants, t_covered "
            f"{rows.loc[inside, 'paired'].mean():.4f}"
        )
    t = totals
    print(
        f"tracks: {t['pred_kept']} predicted ({t['pred_kept'] / t['gt_visible']:.3f} x the {t['gt_visible']} "
        f"visible true tracks); {t['pred_kept'] - t['pred_paired']} never paired; "
        f"{t['fragments'] / max(t['gt_paired'], 1):.3f} predicted tracks per paired true track; "
        f"{t['gt_visible'] - t['gt_paired']} true tracks never paired"
    )


if __name__ == "__main__":
    main()
