"""The trackers' noise models against STELLA's, on stored detections: which defaults keep what.

For each detector of a results folder (its stored cluster tables) and each tracker, score:

- STELLA's Kalman model: Q = (2e-6, 1, 4e5) added once per measurement (``noise_per_update``);
- the per-second model at the defaults, and at 0.3 and 3 x them;
- the point noise ``noise_points_px`` at 0.2, 0.25 (default) and 0.3 px;
- for points, the detections themselves (linearly interpolated), the accuracy a tracker should keep.

    python benchmarks/tracker_noise.py DATASET RESULTS [--detectors dbscan,image,recurrent]
        [--trackers kalman,kalman-rts,spline,hybrid-xks-uks] [--split all] [--sequences N]

Prints one row per detector, tracker and setting (MedAE_xy px, MedAE_u/|U^|, t_covered,
N_tracks/N_GT, outliers dropped) and writes ``benchmarks/results/tracker_noise.csv``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd
from stella_bench.baselines.kalman import Q_PER_SECOND, STELLA_Q_PER_UPDATE
from stella_bench.metrics import evaluate, pool

from stella_bench import open_dataset
from stella_bench.grid.registry import TRACKERS
from stella_bench.grid.results import read_table_npz

HERE = Path(__file__).resolve().parent
COLUMNS = ("medae_xy", "medae_u_rel", "t_covered", "n_tracks_over_n_gt", "n_dropped_outliers")


def settings(tracker: str) -> dict[str, dict]:
    out = {"default": {}}
    if "kalman" in tracker or "hybrid" in tracker:
        q = dict(zip(("q_position", "q_velocity", "q_acceleration"), STELLA_Q_PER_UPDATE, strict=True))
        out["STELLA per update"] = {**q, "noise_per_update": True}
        for factor in (0.3, 3.0):
            scaled = (v * factor for v in Q_PER_SECOND)
            out[f"q x {factor:g}"] = dict(
                zip(("q_position", "q_velocity", "q_acceleration"), scaled, strict=True)
            )
    for noise in (0.2, 0.3):
        out[f"noise_points_px {noise:g}"] = {"noise_points_px": noise}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("results", type=Path)
    parser.add_argument("--detectors", default="dbscan,image,recurrent")
    parser.add_argument("--trackers", default="kalman,kalman-rts,spline,hybrid-xks-uks")
    parser.add_argument("--split", default="all")
    parser.add_argument("--sequences", type=int, default=None, help="the split's first N only")
    args = parser.parse_args()
    ds = open_dataset(args.dataset)
    entries = ds.sequences(args.split)[: args.sequences]
    truth = {}
    for entry in entries:
        with ds.open(entry) as seq:
            truth[entry.name] = (seq.ground_truth(), seq.attrs["peak_velocity_px_s"])

    def clusters(detector: str, sequence: str) -> pd.DataFrame:
        found = sorted((args.results / "detections" / sequence).glob(f"{detector}-*/clusters.npz"))
        if not found:
            raise SystemExit(f"{args.results}: no stored detections of {detector} for {sequence}")
        return read_table_npz(found[-1])

    rows = []
    for detector in args.detectors.split(","):
        tables = {e.name: clusters(detector, e.name) for e in entries}
        points = {n: c[c["kind"] == "points"] for n, c in tables.items()}
        if all(len(p) for p in points.values()):
            scores = [
                evaluate(
                    pd.DataFrame(
                        {
                            "track_id": p["cluster_id"].to_numpy(),
                            "t": p["t"].to_numpy(),
                            "x": p["x"].to_numpy(),
                            "y": p["y"].to_numpy(),
                            "u": 0.0,
                            "v": 0.0,
                        }
                    ),
                    truth[n][0],
                    peak_velocity_px_s=truth[n][1],
                    outlier_factor=None,  # no velocities: nothing to call an outlier
                )
                for n, p in points.items()
            ]
            rows.append({"detector": detector, "tracker": "(detections)", "setting": "", **pool(scores)})
        for tracker in args.trackers.split(","):
            for name, params in settings(tracker).items():
                scores = [
                    evaluate(
                        TRACKERS.get(tracker)(**params).run(c), truth[n][0], peak_velocity_px_s=truth[n][1]
                    )
                    for n, c in tables.items()
                ]
                rows.append({"detector": detector, "tracker": tracker, "setting": name, **pool(scores)})
                print(
                    f"{detector:10s} {tracker:15s} {name:22s} "
                    + " ".join(f"{k} {rows[-1][k]:.4g}" for k in COLUMNS),
                    flush=True,
                )
    table = pd.DataFrame(rows)[["detector", "tracker", "setting", *COLUMNS]]
    out = HERE / "results" / "tracker_noise.csv"
    out.parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(out, index=False, float_format="%.5g")
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4f}" if np.isfinite(v) else "nan"))


if __name__ == "__main__":
    main()
