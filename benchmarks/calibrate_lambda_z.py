"""Calibration study of abc's out-of-plane wavelength lambda_z against the paper's Fig. 7 envelope.

For each lambda_z of the sweep, generate full-size ``abc`` sequences (1280 x 720 px; shorter than
the preset's 2 s where ``--duration-s`` says so), run the four conventional detectors with the six
plain trackers at their registered defaults (no tuning), pool each pair over the sequences, and
plot the best and worst MedAE_u/|U^|, the range of N_tracks/N_GT and of t_covered against lambda_z,
with the paper's envelope drawn (every pair MedAE_u/|U^| < 0.10, the best about 0.012; N_tracks/N_GT
1.03-1.8; t_covered above 0.83).

    python benchmarks/calibrate_lambda_z.py [--out calibration-output] [--sequences 4]
        [--duration-s 0.5] [--lambdas 0.3,1,3,6,12,24,50] [--workers 2] [--plot-only]

Writes ``benchmarks/results/calibration_lambda_z.csv`` (one row per lambda_z and pair) and
``benchmarks/figures/calibration_lambda_z.png``. Work files (data sets, grid results) stay in
``--out``; a rerun reuses them (generation resumes, stored cells are skipped). Every lambda_z uses
the same seed, so the particles, diameters and flow draws other than lambda_z are the same.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import matplotlib.ticker
import pandas as pd
from stella_bench.generators.dataset_gen import generate_dataset

from stella_bench.grid.runner import plan_grid, resolve_names, run_grid
from stella_bench.reports.leaderboard import build_leaderboard

HERE = Path(__file__).resolve().parent
DETECTORS = "dbscan,kdtree,image,pixelwise"
TRACKERS = "kalman,kalman-rts,spline,hybrid-xk-us,hybrid-xk-uks,hybrid-xks-uks"
#: The paper's Fig. 7 envelope for these pipelines on its synthetic data.
ENVELOPE = {
    "medae_u_rel": (None, 0.10),
    "n_tracks_over_n_gt": (1.03, 1.8),
    "t_covered": (0.83, None),
}
COLUMNS = ["medae_xy", "medae_u_rel", "t_covered", "n_tracks_over_n_gt", "hota", "n_gt_tracks"]


def sweep(out: Path, lambdas: list[float], n_sequences: int, duration_s: float, workers: int) -> pd.DataFrame:
    rows = []
    for lam in lambdas:
        name = f"lz{lam:g}"
        data = generate_dataset(
            "abc",
            out / name,
            seed=0,
            n_sequences=n_sequences,
            workers=workers,
            overrides={"lambda_z_px": lam, "lambda_z_spread_px": 0.0, "duration_s": duration_s},
        ).parent
        plan = plan_grid(
            data,
            out / f"{name}-results",
            resolve_names("detector", DETECTORS, {}),
            resolve_names("tracker", TRACKERS, {}),
            split="all",
        )
        run_grid(plan, workers=workers)
        board = build_leaderboard(out / f"{name}-results", split="all", n_boot=200)
        rows.append(board[["detector", "tracker", *COLUMNS]].assign(lambda_z_px=lam))
    return pd.concat(rows, ignore_index=True)


def plot(table: pd.DataFrame, path: Path, n_sequences: int, duration_s: float) -> None:
    by = table.groupby("lambda_z_px")
    panels = [  # column, label, log axis, higher is better
        ("medae_u_rel", "MedAE_u / |U^|", True, False),
        ("n_tracks_over_n_gt", "N_tracks / N_GT", True, None),
        ("t_covered", "t_covered", False, True),
    ]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for ax, (column, label, log, higher) in zip(axes, panels, strict=True):
        lo, hi = ENVELOPE[column]
        ax.axhspan(lo if lo is not None else 0, hi if hi is not None else 1.0, color="tab:green", alpha=0.15)
        names = {
            None: ("lowest", "highest"),
            True: ("worst pair", "best pair"),
            False: ("best pair", "worst pair"),
        }
        ax.plot(by[column].min().index, by[column].min(), "o-", label=names[higher][0])
        ax.plot(by[column].max().index, by[column].max(), "s--", label=names[higher][1])
        if column == "medae_u_rel":
            ax.axhline(0.012, color="tab:green", lw=1, ls=":", label="paper's best (0.012)")
        ax.axvline(12, color="grey", lw=1, ls=":", label="abc: 12 px")
        ax.set_xscale("log")
        if log:
            ax.set_yscale("log")
            ax.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
            ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        if column == "n_tracks_over_n_gt":
            ax.set_yticks([1, 1.5, 2, 3, 5, 7])
        ax.set_xlabel("lambda_z (px)")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    fig.suptitle(
        f"abc at 1280 x 720 px, {n_sequences} sequences x {duration_s:g} s per lambda_z; "
        "4 conventional detectors x 6 trackers at their defaults; green: the paper's Fig. 7 envelope",
        fontsize=9,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("calibration-output"))
    parser.add_argument("--sequences", type=int, default=4)
    parser.add_argument("--duration-s", type=float, default=0.5)
    parser.add_argument("--lambdas", default="0.3,1,3,6,12,24,50")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--plot-only", action="store_true", help="redraw the figure from the CSV")
    args = parser.parse_args()
    lambdas = [float(x) for x in args.lambdas.split(",")]
    csv = HERE / "results" / "calibration_lambda_z.csv"
    if args.plot_only:
        table = pd.read_csv(csv)
    else:
        table = sweep(args.out, lambdas, args.sequences, args.duration_s, args.workers)
        csv.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(csv, index=False, float_format="%.6g")
    plot(table, HERE / "figures" / "calibration_lambda_z.png", args.sequences, args.duration_s)
    summary = table.groupby("lambda_z_px").agg(
        best_u=("medae_u_rel", "min"),
        worst_u=("medae_u_rel", "max"),
        best_xy=("medae_xy", "min"),
        n_lo=("n_tracks_over_n_gt", "min"),
        n_hi=("n_tracks_over_n_gt", "max"),
        cov_lo=("t_covered", "min"),
        cov_hi=("t_covered", "max"),
    )
    print(summary.to_string(float_format=lambda v: f"{v:.3f}"))


if __name__ == "__main__":
    main()
