"""What each track filter removes from the ground truth itself: exact samples, so every one it
removes is a false positive.

For each sequence, the ground truth's visible samples on a 1 ms grid over the first
``--seconds`` are handed to each registered filter at its defaults (and ``uod`` also at the
radii given, with each of its references: the neighbours' median and the plane fitted to them),
and the share of samples removed is reported, with the quantiles of ``uod``'s normalised residual
r_0 (`stella_bench.baselines.filters.uod_residuals`) over the samples it could judge. A filter fit
for a data set removes almost nothing here.

    python benchmarks/filter_truth.py DATASET [DATASET ...] [--sequences N] [--seconds 0.2]
        [--radii 64,128] [--csv benchmarks/results/filter_truth.csv]
"""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

import numpy as np
import pandas as pd
from stella_bench.baselines.filters import UOD_REFERENCES, uod_residuals

from stella_bench import open_dataset
from stella_bench.grid.registry import FILTERS


def truth_samples(seq, seconds: float) -> pd.DataFrame:
    """A sequence's visible ground-truth samples on the 1 ms grid before ``seconds`` (s)."""
    gt = seq.ground_truth()
    if "visible" in gt.columns:
        gt = gt[gt["visible"].to_numpy()]
    t_ms = gt["t"].to_numpy() * 1e3
    on_grid = (np.abs(t_ms - np.round(t_ms)) < 1e-6) & (gt["t"].to_numpy() < seconds)
    return gt.loc[on_grid, ["track_id", "t", "x", "y", "u", "v"]].reset_index(drop=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="+")
    parser.add_argument("--sequences", type=int, default=3)
    parser.add_argument("--seconds", type=float, default=0.2)
    parser.add_argument("--radii", default="64,128", help="uod radii to try, px")
    parser.add_argument("--csv", type=Path)
    args = parser.parse_args()
    rows = []
    for path in args.datasets:
        rows += _rows(open_dataset(path), args)
    table = pd.DataFrame(rows)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    if args.csv:
        table.to_csv(args.csv, index=False, float_format="%.4g")


def _rows(dataset, args) -> list[dict]:
    rows = []
    for entry in dataset.sequences()[: args.sequences]:
        with dataset.open(entry) as seq:
            truth = truth_samples(seq, args.seconds)
        base = {"dataset": dataset.manifest.name, "sequence": entry.name, "samples": len(truth)}
        for name in FILTERS.names():
            kept = FILTERS.get(name)().run(truth)
            rows.append({**base, "filter": name, "removed_share": 1 - len(kept) / len(truth)})
        for radius, reference in itertools.product((float(r) for r in args.radii.split(",")), UOD_REFERENCES):
            defaults = FILTERS.get("uod")().params
            kept = FILTERS.get("uod")(radius_px=radius, reference=reference).run(truth)
            r0, n = uod_residuals(
                truth,
                radius_px=radius,
                window_s=defaults.window_s,
                eps_px_s=defaults.eps_px_s,
                reference=reference,
            )
            judged = (n >= defaults.min_neighbours) & np.isfinite(r0)
            q50, q90, q99 = np.quantile(r0[judged], [0.5, 0.9, 0.99]) if judged.any() else (np.nan,) * 3
            rows.append(
                {
                    **base,
                    "filter": f"uod[radius_px={radius:g},reference={reference}]",
                    "removed_share": 1 - len(kept) / len(truth),
                    "judged_share": judged.mean(),
                    "r0_median": q50,
                    "r0_p90": q90,
                    "r0_p99": q99,
                }
            )
    return rows


if __name__ == "__main__":
    main()
