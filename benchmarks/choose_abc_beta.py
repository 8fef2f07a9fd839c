"""abc's position correction, chosen on abc's val split (never its test split): the direct detectors
with ``kalman-rts-corr`` at several betas (the paper's eq. 1, x* = x - beta sigma_perp u/|u|), pooled
over the split's first sequences. The rule, as for the disc's beta: the beta at which the direct
detectors' MedAE_xy is least.

    python benchmarks/choose_abc_beta.py abc-output/abc --out abc-output/beta-val [--sequences 4]
        [--betas 0.8,1.0,1.2,1.4,1.6] [--workers 2]

Writes ``benchmarks/results/abc_beta_val.csv`` and prints it (about 4 min on 2 cores for 4 full
sequences; only the scores are kept).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from stella_bench.grid.plugin_spec import resolve_plugin
from stella_bench.grid.runner import plan_grid, resolve_names, run_grid
from stella_bench.reports.leaderboard import build_leaderboard

HERE = Path(__file__).resolve().parent
COLUMNS = [
    "detector",
    "tracker",
    "medae_xy",
    "medae_u_rel",
    "t_covered",
    "n_tracks_over_n_gt",
    "hota",
    "n_gt_tracks",
]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path, help="an abc data set with a val split")
    parser.add_argument("--out", type=Path, required=True, help="results folder")
    parser.add_argument("--sequences", type=int, default=4, help="the val split's first N sequences")
    parser.add_argument("--betas", default="0.8,1.0,1.2,1.4,1.6", help="comma-separated betas")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    betas = [float(b) for b in args.betas.split(",")]
    detectors = resolve_names("detector", "dbscan,kdtree,pixelwise", {})
    trackers = [resolve_plugin("tracker", "kalman-rts-corr", {"beta": b}) for b in betas]
    plan = plan_grid(
        args.dataset, args.out, detectors, trackers, split="val", n_sequences=args.sequences, keep="scores"
    )
    run_grid(plan, workers=args.workers, progress=True)
    table = build_leaderboard(args.out, split="val", n_boot=10)[COLUMNS]
    table.to_csv(HERE / "results" / "abc_beta_val.csv", index=False)
    print(table.to_string(index=False))
    best = table.groupby("tracker")["medae_xy"].median().idxmin()
    print(f"least median MedAE_xy of the direct detectors: {best}")


if __name__ == "__main__":
    main()
