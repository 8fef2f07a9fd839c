"""The "Reproducing the paper" table (docs/results/paper.md) from a leaderboard: one row per
detector family and tracker family, each score as the range over the family's pairs (the
``-corr`` variants included), beside the paper's Fig. 7 envelope.

    python benchmarks/paper_table.py leaderboards/abc/leaderboard.csv

Prints a Markdown table.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

DETECTOR_FAMILIES = {
    "direct (dbscan, kdtree, pixelwise)": ("dbscan", "kdtree", "pixelwise"),
    "pseudo-frame (image)": ("image",),
    "learned (heatmap, recurrent)": ("heatmap", "recurrent"),
}
TRACKER_FAMILIES = {
    "Kalman (kalman, kalman-rts)": ("kalman", "kalman-rts"),
    "spline": ("spline",),
    "hybrid (xk-us, xk-uks, xks-uks)": ("hybrid-xk-us", "hybrid-xk-uks", "hybrid-xks-uks"),
}
#: The paper's Fig. 7 on its synthetic data, as an envelope over its pipelines.
PAPER = (
    "sub-pixel",
    "< 0.10 for every pair, best about 0.012",
    "1.03-1.8",
    "> 0.83 for every pair, best 0.96-0.97",
    "",
)
HEADER = (
    "detectors",
    "trackers",
    "best MedAE_xy (px)",
    "MedAE_u/\\|U^\\|",
    "N_tracks/N_GT",
    "t_covered",
    "HOTA",
)


def span(values: pd.Series, fmt: str) -> str:
    lo, hi = values.min(), values.max()
    return format(lo, fmt) if format(lo, fmt) == format(hi, fmt) else f"{lo:{fmt}}-{hi:{fmt}}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("leaderboard", type=Path)
    args = parser.parse_args()
    board = pd.read_csv(args.leaderboard)
    board = board[board["status"] == "ok"]
    base = board["tracker"].str.removesuffix("-corr")
    print("| " + " | ".join(HEADER) + " |")
    print("|" + "---|" * len(HEADER))
    print("| " + " | ".join(("the paper (Fig. 7)", "all", *PAPER)) + " |")
    for det_name, detectors in DETECTOR_FAMILIES.items():
        for trk_name, trackers in TRACKER_FAMILIES.items():
            rows = board[board["detector"].isin(detectors) & base.isin(trackers)]
            if rows.empty:
                continue
            print(
                f"| {det_name} | {trk_name} | {rows['medae_xy'].min():.2f} | "
                f"{span(rows['medae_u_rel'], '.3f')} | {span(rows['n_tracks_over_n_gt'], '.2f')} | "
                f"{span(rows['t_covered'], '.2f')} | {span(rows['hota'], '.2f')} |"
            )


if __name__ == "__main__":
    main()
