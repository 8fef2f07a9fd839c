"""Choose the rotating disc's recommended settings on `disc-val`, never on `disc` (all test).

A documented sweep in stages, each on the val split of a `disc-val` data set (PI1-PI4 at 7.5, 15
and 25 Hz: rates `disc` does not hold), every direct detector with `kalman`, scores pooled over the
split (`stella_bench.reports.leaderboard`):

1. the window (``displacement`` rule: a particle at |U^| moves ``px`` pixels per window, for every
   detector and tracker), at the Kalman acceleration noise that abc calibrates (``circular_jerk``
   rule, c = 0.77);
2. at that window, the noise's ``c``;
3. how the direct detectors continue a cluster at the disc's speeds: kdtree's ball
   (``ball_extra_px``; the ball is centred on the cluster's last position, so it must reach as
   far as a particle moves in a window) and pixelwise's ``connectivity`` (a spot that crosses a
   pixel faster than the sensor's refractory period leaves few events per pixel, a trail whose
   pixels touch at corners);
4. the ON-event correction's ``beta`` (the ``-corr`` trackers, `kalman-corr` measured).

A candidate of stages 1 and 2 earns a point for each detector and each Fig. 9 target it meets
(MedAE_u/|U^| < 3.1 %, t_covered >= 0.95, N_tracks/N_GT <= 1.5 for pixelwise and kdtree, MedAE_xy
<= 1.0 px); the most points wins, ties to the smaller median |N_tracks/N_GT - 1| over detectors
(fewer fragments; DBSCAN's and image's count here though the paper lets them fragment), then to
the smaller median MedAE_u/|U^|. Stage 3 takes, per detector, the value whose N_tracks/N_GT is
nearest 1 (ties: smaller MedAE_xy), stage 4 the beta with the smallest median MedAE_xy over
detectors. A candidate whose detections equal an earlier one's starts from a hard-linked copy of
that one's results folder (its cells removed), so they are not computed again; stage 1 keeps only
its scores and makes the chosen window's detections once more for the later stages (stage 3's
candidates keep only their scores too). Writes
``benchmarks/results/disc_settings_*.csv`` and prints the chosen table (the disc presets carry
it: `generators/presets.py`).

    python benchmarks/choose_disc_settings.py --data DISC_VAL_DIR [--out DIR]

About 45 min on one core.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
from pathlib import Path

import pandas as pd
from stella_bench.generators.presets import disc_settings

from stella_bench import open_dataset
from stella_bench.grid.runner import plan_grid, resolve_names, run_grid
from stella_bench.reports.leaderboard import build_leaderboard

HERE = Path(__file__).resolve().parent
DETECTORS = ["dbscan", "kdtree", "image", "pixelwise"]
SCORES = ["medae_xy", "medae_u_rel", "t_covered", "n_tracks_over_n_gt"]
#: The disc issue's Fig. 9 targets: (score, test); N_tracks/N_GT only binds pixelwise and kdtree
#: (DBSCAN and image with nearest-neighbour matching fragment in the paper too).
TARGETS = {
    "medae_u_rel": lambda v, det: v < 0.031,
    "t_covered": lambda v, det: v >= 0.95,
    "n_tracks_over_n_gt": lambda v, det: v <= 1.5 or det in ("dbscan", "image"),
    "medae_xy": lambda v, det: v <= 1.0,
}
#: Stage 3: the parameter by which a direct detector continues its clusters, its default, and the
#: candidates beside it (from the command line).
CONTINUATION = {
    "kdtree": ("ball_extra_px", 4.0, lambda args: [float(v) for v in args.ball.split(",")]),
    "pixelwise": ("connectivity", 4, lambda args: [int(v) for v in args.connectivity.split(",")]),
}
ABC_C = 0.77  # the circular-jerk factor that gives abc's own default noise (4e8 px^2/s^5)
CORR = "kalman-corr"


def scores(
    data: Path, results: Path, settings: dict, trackers: list[str], detectors=DETECTORS, keep="all"
) -> pd.DataFrame:
    """``detectors`` with ``trackers`` under ``settings``, pooled over the val split; ``keep``
    'scores' drops each detection once its cells are made (`plan_grid`)."""
    plan = plan_grid(
        data,
        results,
        resolve_names("detector", detectors, {}),
        resolve_names("tracker", trackers, {}),
        split="val",
        settings=settings,
        keep=keep,
    )
    run_grid(plan, workers=1, progress=False)
    board = build_leaderboard(results, split="val", n_boot=10)
    return board[["detector", "tracker", *SCORES]].reset_index(drop=True)


def reuse(done: Path, new: Path) -> Path:
    """``new`` as a hard-linked copy of results folder ``done`` without its cells: the stored
    detections are found again by identity."""
    if not new.exists():
        subprocess.run(["cp", "-al", str(done), str(new)], check=True)
        shutil.rmtree(new / "cells", ignore_errors=True)
        # A hard-linked lock is one inode with the original's: two folders would lock each other.
        (new / ".lock").unlink(missing_ok=True)
    return new


def points(board: pd.DataFrame) -> int:
    met = [test(row[s], row["detector"]) for _, row in board.iterrows() for s, test in TARGETS.items()]
    return int(sum(met))


def best(rows: list[pd.DataFrame], by: list[str]) -> tuple:
    """The candidate (values of ``by``) with the most points, ties to the smaller median
    |N_tracks/N_GT - 1| over detectors (fewer fragments), then to the smaller median
    MedAE_u/|U^|; and all rows as one table."""
    sweep = pd.concat(rows, ignore_index=True)
    sweep["n_off"] = (sweep["n_tracks_over_n_gt"] - 1).abs()
    ranked = sweep.groupby(by).agg(
        points=("points", "first"), n_off=("n_off", "median"), u=("medae_u_rel", "median")
    )
    top = ranked.sort_values(["points", "n_off", "u"], ascending=[False, True, True]).index[0]
    return (top if isinstance(top, tuple) else (top,)), sweep  # one key: pandas gives a scalar


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, required=True, help="a disc-val data set")
    ap.add_argument("--out", type=Path, default=Path("/tmp/disc-settings"))
    ap.add_argument("--px", default="2,3,4,6", help="window displacements to try, px at |U^|")
    ap.add_argument("--c", default="0.08,0.25,2.5", help="circular-jerk factors to try beside 0.77")
    ap.add_argument("--ball", default="6,8", help="kdtree ball_extra_px to try beside its 4, px")
    ap.add_argument("--connectivity", default="8", help="pixelwise connectivity to try beside its 4")
    ap.add_argument("--beta", default="0,0.4,0.8,1.0,1.2,1.4,1.6,2.0", help="correction betas to try")
    args = ap.parse_args()
    preset = open_dataset(args.data).manifest.preset
    if preset != "disc-val":
        raise SystemExit(f"--data: {args.data} is preset {preset!r}; settings are chosen on disc-val only")
    floats = lambda text: [float(v) for v in text.split(",")]  # noqa: E731
    folder = lambda name: args.out / name  # noqa: E731

    # Stage 1 keeps only the scores: at generator 0.4.0's sensor one window's detections of
    # disc-val take about 18 GB, and only the chosen window's are read again (made once more,
    # with its tracks, as the base the later stages link to).
    rows = []
    for px in floats(args.px):
        board = scores(
            args.data, folder(f"px{px:g}-scores"), disc_settings(px, ABC_C), ["kalman"], keep="scores"
        )
        rows.append(board.assign(px=px, c=ABC_C, points=points(board)))
    (px,), _ = best(rows, ["px"])
    scores(args.data, folder(f"px{px:g}-c0.77"), disc_settings(px, ABC_C), ["kalman"])
    for c in floats(args.c):
        results = reuse(folder(f"px{px:g}-c0.77"), folder(f"px{px:g}-c{c:g}"))
        board = scores(args.data, results, disc_settings(px, c), ["kalman"])
        rows.append(board.assign(px=px, c=c, points=points(board)))
    (px, c), sweep = best(rows, ["px", "c"])
    chosen = folder(f"px{px:g}-c{c:g}")

    # Stage 3, per direct detector that continues clusters on its own: its candidates beside its
    # default (the stage's rows), on that detector alone; nearest one track per particle wins.
    base = sweep[(sweep.px == px) & (sweep.c == c)]
    rows, extra = [], {}
    for det, (name, default, values) in CONTINUATION.items():
        rows.append(base[base.detector == det].assign(param=name, value=default))
        for value in values(args):
            given = {("detector", det): {name: value}}
            results = reuse(chosen, folder(f"px{px:g}-c{c:g}-{det}-{name}{value:g}"))
            # Only scores: the chosen continuation is made again below with every detector.
            board = scores(args.data, results, disc_settings(px, c, given), ["kalman"], [det], keep="scores")
            rows.append(board.assign(param=name, value=value))
    continued = pd.concat(rows, ignore_index=True)[["detector", "tracker", *SCORES, "param", "value"]]
    continued["n_off"] = (continued["n_tracks_over_n_gt"] - 1).abs()
    for det, (name, default, _) in CONTINUATION.items():
        mine = continued[continued.detector == det].sort_values(["n_off", "medae_xy"])
        value = mine.iloc[0]["value"]
        if value != default:
            extra[("detector", det)] = {name: type(default)(value)}
    if extra:  # every detector's results at the chosen continuation
        chosen = reuse(chosen, folder(f"px{px:g}-c{c:g}-continued"))
        scores(args.data, chosen, disc_settings(px, c, extra), ["kalman"])

    rows = []
    for beta in floats(args.beta):
        with_beta = {**extra, ("tracker", CORR): {"beta": beta}}
        results = reuse(chosen, folder(f"{chosen.name}-beta{beta:g}"))
        rows.append(scores(args.data, results, disc_settings(px, c, with_beta), [CORR]).assign(beta=beta))
    betas = pd.concat(rows, ignore_index=True)
    beta = float(betas.groupby("beta")["medae_xy"].median().idxmin())

    (HERE / "results").mkdir(exist_ok=True)
    for frame, name in ((sweep, "window_noise"), (continued, "continuation"), (betas, "beta")):
        frame.to_csv(HERE / "results" / f"disc_settings_{name}.csv", index=False, float_format="%.4g")
        with pd.option_context("display.width", 200, "display.max_rows", 500):
            print(frame.to_string(index=False, float_format=lambda v: f"{v:.4g}"), end="\n\n")
    named = ", ".join(f"{det} {k} = {v:g}" for (_, det), d in extra.items() for k, v in d.items())
    named = named or "continuation: defaults"
    print(f"chosen on {args.data} (val): px = {px:g}, c = {c:g}, {named}, beta = {beta:g}")
    print(json.dumps(disc_settings(px, c, {**extra, ("tracker", CORR): {"beta": beta}}), indent=1))


if __name__ == "__main__":
    main()
