"""Where a pair splits a true track: the gaps between its predicted tracks, and the particle's
brightness and speed there.

For each true track, the predicted tracks paired with it (the metrics' own per-instant pairing,
after the outlier rule) in time order; a *switch* is where the paired prediction changes. The
script reports predicted tracks per paired true track (what N_tracks/N_GT counts), the gap at each
switch (instants without a pair), and the true peak irradiance and speed at the switch against
all visible instants.

    python benchmarks/fragmentation.py DATASET RESULTS --pair dbscan+kalman-rts [--split test] [--sequences N]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from _stored import peak_on_grid, scored_pairs, stored_tracks

from stella_bench import open_dataset
from stella_bench.grid.runner import DEFAULT_SCORING


def switches(gt: pd.DataFrame, pred: pd.DataFrame) -> tuple[pd.DataFrame, pd.DataFrame, int, np.ndarray]:
    """Per-instant pairs (true track, k, predicted track, peak, speed), the switches among them, the
    number of true tracks with a visible instant, and the speed (px/s) at every visible instant."""
    paired = scored_pairs(pred, gt)
    p, g, gi = paired.pred, paired.gt, paired.ig
    peak = peak_on_grid(gt, DEFAULT_SCORING["eval_dt_s"])
    pairs = pd.DataFrame(
        {
            "gt": g.track[gi],
            "k": g.k[gi],
            "pred": p.track[paired.ip],
            "peak": peak.reindex(pd.MultiIndex.from_arrays([g.track_ids[g.track[gi]], g.k[gi]])).to_numpy(),
            "speed": np.hypot(g.u[gi], g.v[gi]),
        }
    ).sort_values(["gt", "k"], kind="stable")
    same_gt = pairs["gt"].eq(pairs["gt"].shift())
    changed = same_gt & pairs["pred"].ne(pairs["pred"].shift())
    sw = pairs[changed].assign(gap_ms=(pairs["k"] - pairs["k"].shift())[changed] - 1)
    return pairs, sw, int(np.count_nonzero(g.samples_per_track())), np.hypot(g.u, g.v)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("results", type=Path)
    parser.add_argument("--pair", default="dbscan+kalman-rts")
    parser.add_argument("--split", default="test")
    parser.add_argument("--sequences", type=int, default=None, help="the split's first N only")
    args = parser.parse_args()
    ds = open_dataset(args.dataset)
    all_pairs, all_sw, speeds, n_gt, n_pred = [], [], [], 0, 0
    for entry in ds.sequences(args.split)[: args.sequences]:
        with ds.open(entry) as seq:
            gt = seq.ground_truth()
        pred = stored_tracks(args.results, entry.name, args.pair)
        pairs, sw, n_visible, speed = switches(gt, pred)
        # True-track indices are per sequence: keep them apart when pooling.
        all_pairs.append(pairs.assign(sequence=entry.name))
        all_sw.append(sw)
        speeds.append(speed)
        n_gt += n_visible
        n_pred += pred["track_id"].nunique()
    pairs, sw, speed = pd.concat(all_pairs), pd.concat(all_sw), np.concatenate(speeds)
    per_gt = pairs.groupby(["sequence", "gt"])["pred"].nunique()
    print(f"{args.pair} on {args.dataset} ({args.split}): {n_pred} predicted tracks, {n_gt} true tracks")
    print(f"predicted tracks per paired true track: mean {per_gt.mean():.2f}; switches {len(sw)}")
    print(f"gap at a switch: median {sw['gap_ms'].median():.0f} ms; none {np.mean(sw['gap_ms'] <= 0):.1%}")
    bright = sw["peak"] > 60
    print(
        f"at a switch: peak median {sw['peak'].median():.0f} DN ({np.mean(sw['peak'] < 20):.0%} below 20 DN, "
        f"{bright.mean():.0%} above 60 DN); speed median {sw['speed'].median():.0f} px/s, "
        f"{np.mean(sw['speed'] < 200):.0%} below 200 px/s"
    )
    print(f"switches of bright particles (> 60 DN): speed median {sw.loc[bright, 'speed'].median():.0f} px/s")
    slow = np.mean(speed < 200)
    print(f"all visible instants: speed median {np.median(speed):.0f} px/s, {slow:.0%} below 200")


if __name__ == "__main__":
    main()
