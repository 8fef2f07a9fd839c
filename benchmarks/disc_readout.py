"""Why the disc at 10 Hz falls apart: the arbiter's throughput and the Kalman filter's process noise.

`disc-ci` (PI1 at 10 Hz, one rotation, |U^| = 16.43 px/ms) is generated with the readout off and
at several arbiter throughputs, and every direct detector runs with `kalman` at one window length
(``--dt-ms``), twice: with abc's acceleration noise (the default, 4e8 px^2/s^5) and with the
circular-jerk rule's (c w^3 |U^|^2, c = 0.77 reproduces abc's default; `stella_bench.grid.settings`).
The table gives the events the pixels fired and the readout kept, the paper's row-timestamp
ratio, and the four scores of Fig. 9.

    python benchmarks/disc_readout.py [--out DIR] [--rates 2e7,5e7,1e8] [--dt-ms 0.25]

Then, at the last throughput and the rule's noise, the windows of ``--windows-ms``. Writes
``benchmarks/results/disc_readout.csv`` and ``disc_windows.csv``. About 10 min on one core.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import pandas as pd
from stella_bench.generators.dataset_gen import generate_dataset

from stella_bench import open_dataset
from stella_bench.grid.runner import plan_grid, resolve_names, run_grid
from stella_bench.grid.settings import RULES
from stella_bench.reports.leaderboard import build_leaderboard

HERE = Path(__file__).resolve().parent
DETECTORS = ["dbscan", "kdtree", "image", "pixelwise"]
SCORES = ["medae_xy", "medae_u_rel", "t_covered", "n_tracks_over_n_gt"]
ABC_Q = 4e8  # px^2/s^5, the trackers' default (baselines/kalman.py)
JERK_C = 0.77  # c of the circular-jerk rule at which it gives abc's default


def _scores(data: Path, results: Path, dt: float, q: float) -> pd.DataFrame:
    """Every direct detector with kalman at window ``dt`` (s) and acceleration noise ``q``."""
    sets = {("detector", d): {"dt_s": dt} for d in DETECTORS}
    sets[("tracker", "kalman")] = {"dt_s": dt, "q_acceleration": q}
    plan = plan_grid(
        data,
        results,
        resolve_names("detector", DETECTORS, sets),
        resolve_names("tracker", ["kalman"], sets),
        split="all",
        settings={},  # the plugins' defaults under its own values, not the disc's chosen settings
    )
    run_grid(plan, workers=1, progress=False)
    board = build_leaderboard(results, split="all", n_boot=10)
    ours = board["tracker"].str.contains(f"q_acceleration={q}") & board["detector"].str.contains(f"dt_s={dt}")
    board = board[ours]
    return board.assign(detector=board["detector"].str.split("[").str[0])[["detector", *SCORES]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("/tmp/disc-readout"))
    ap.add_argument("--rates", default="2e7,5e7,1e8", help="arbiter throughputs, events/s")
    ap.add_argument("--dt-ms", type=float, default=0.25, help="window of every detector and tracker, ms")
    ap.add_argument("--windows-ms", default="0.1,0.25,0.5,1", help="windows swept at the last throughput, ms")
    args = ap.parse_args()
    readouts = [("none", {"readout": "none"})] + [
        (f"{float(r):.0e}", {"readout_rate_eps": float(r)}) for r in args.rates.split(",")
    ]
    rows, window_rows = [], []
    for name, overrides in readouts:
        data = args.out / f"data-{name}"
        generate_dataset("disc-ci", data, seed=0, overrides=overrides, progress=False)
        with open_dataset(data).open("seq_000") as seq:
            attrs, params, n_events = dict(seq.attrs), dict(seq.params), seq.n_events
        q_jerk = RULES["circular_jerk"].evaluate(attrs, params, c=JERK_C, rate_param="disc_rate_hz")
        info = {
            "readout_eps": name,
            "events": n_events,
            "lost_events": attrs.get("readout_lost_events", 0),
            "row_timestamp_ratio": attrs.get("row_timestamp_ratio", math.nan),
        }
        for q_name, q in (("abc", ABC_Q), ("jerk", q_jerk)):
            board = _scores(data, args.out / f"results-{name}", args.dt_ms * 1e-3, q)
            rows += [{**info, "q": q_name, "q_acceleration": q, **r} for r in board.to_dict("records")]
    for dt_ms in (float(w) for w in args.windows_ms.split(",")):
        board = _scores(data, args.out / f"results-{name}", dt_ms * 1e-3, q_jerk)
        window_rows += [{"readout_eps": name, "dt_ms": dt_ms, **r} for r in board.to_dict("records")]
    (HERE / "results").mkdir(exist_ok=True)
    tables = ((pd.DataFrame(rows), "disc_readout.csv"), (pd.DataFrame(window_rows), "disc_windows.csv"))
    for table, file in tables:
        table.to_csv(HERE / "results" / file, index=False, float_format="%.4g")
        with pd.option_context("display.width", 200, "display.max_rows", 200):
            print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"), end="\n\n")


if __name__ == "__main__":
    main()
