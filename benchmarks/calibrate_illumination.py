"""Calibration study of abc's illumination against both panels of the paper's Fig. 7.

Two parameters the paper never printed decide how often a tracer particle is too dim to fire:
the uniform image background (``background``, DN) and the light sheet against the periodic z
domain (``sheet_sigma_px`` against ``z_range_px``). For each candidate, generate full-length
``abc`` sequences (1280 x 720 px, 2 s: N_tracks/N_GT grows with the sequence, 0.5 s hides it),
run the four conventional detectors with the Kalman trackers and the hybrids on the Kalman
positions at their registered defaults (no tuning), pool each pair over the sequences and
report both panels of Fig. 7 beside two properties of the data itself:

- the event rate per particle in view, events / s / (mean number of visible true particles), beside
  the paper's cylinder-wake recording (about 17 M events/s for 926 tracks, so about 18 k events/s a
  particle): how realistic the candidate's event stream is;
- the true tracks' visible stretches: a true track whose visibility (event evidence) breaks for
  longer than ``GAP_MS`` counts once more, so their count over N_GT is the fragmentation no
  detector can avoid.

    python benchmarks/calibrate_illumination.py [--out calibration-output/illumination]
        [--sequences 2] [--candidates all|NAME,...] [--seed 0] [--workers 2] [--plot-only]

The sequences are the first ``--sequences`` of ``abc`` at seed 0 (seq_000, ...), in the full
preset's train split, never its test split; every candidate shares the particles, sizes and flow
draws, so only the illumination differs; ``--seed 31`` repeats chosen candidates on a fresh seed.
Writes ``benchmarks/results/calibration_illumination.csv`` (``..._seed31.csv`` for another seed;
one row per candidate and pair, with the candidate's data properties) and
``benchmarks/figures/calibration_illumination.png`` (seed 0 only). Work files
stay in ``--out``; a rerun reuses them (generation resumes, stored cells are skipped). The
committed CSVs were made with generator 0.3.0's sensor (a 100 us refractory period); at 0.4.0's
25 us the chosen candidate's figures agree within 0.003 (docs/datasets/calibration.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from _sweep import candidate_board

from stella_bench import open_dataset

HERE = Path(__file__).resolve().parent
DETECTORS = "dbscan,kdtree,image,pixelwise"
#: The Kalman trackers and the hybrids on the Kalman positions; hybrid-xk-us and the spline fit
#: smoothing splines to every event (minutes a cell at these event counts) and are left out.
TRACKERS = "kalman,kalman-rts,kalman-rts-corr,hybrid-xk-uks,hybrid-xks-uks"
#: A visibility break longer than this (ms) starts a new visible stretch of a true track: 5 windows
#: of the detectors' default 2 ms, beyond every detector's stitching.
GAP_MS = 10.0
#: The paper's cylinder-wake recording: events per second per tracked particle.
PAPER_WAKE_EVENTS_PER_PARTICLE_S = 17e6 / 926
#: Fig. 7's envelope for these pipelines, as this calibration reads it: every pair's t_covered
#: from its lower bound and the best pair's from BEST_COVERAGE, the direct detectors' track ratio
#: within its bounds, every pair's velocity error below its upper bound.
ENVELOPE = {
    "t_covered": (0.83, None),
    "n_tracks_over_n_gt": (0.9, 1.8),
    "medae_u_rel": (None, 0.10),
}
BEST_COVERAGE = 0.93
COLUMNS = ["medae_xy", "medae_u_rel", "t_covered", "n_tracks_over_n_gt", "hota", "n_gt_tracks"]


def _candidate(background: float, sheet: float = 2.0, z_range: float = 12.0) -> tuple[str, dict]:
    name = f"bg{background:g}-sheet{sheet:g}-z{z_range:g}"
    return name, {"background": background, "sheet_sigma_px": sheet, "z_range_px": z_range}


#: The background sweep at generator 0.3.0's sheet, then the sheet against the z domain
#: (lambda_z = 12 px: z_range 12 or 24 px keeps a whole number of periods) at 0.3.0's 20 DN and at
#: a black background, then the wider sheets at the backgrounds between (where the first two
#: sweeps put the envelope).
CANDIDATES = dict(
    [_candidate(b) for b in (0.0, 1.0, 2.0, 5.0, 10.0, 20.0)]
    + [_candidate(b, s, z) for b in (20.0, 0.0) for s, z in ((3.0, 12.0), (4.0, 12.0), (4.0, 24.0))]
    + [_candidate(b, 3.0) for b in (2.0, 5.0)]
    + [_candidate(b, 4.0) for b in (5.0, 10.0)]
)


def data_properties(dataset: Path) -> dict[str, float]:
    """Events per second per visible particle, and visible stretches per visible true track."""
    ds = open_dataset(dataset)
    n_events = duration = particle_seconds = 0.0
    n_tracks = n_stretches = 0
    for entry in ds.sequences("all"):
        with ds.open(entry) as seq:
            n_events += seq.n_events
            gt = seq.ground_truth()
            duration += seq.duration_s
            rate = float(seq.attrs["gt_rate_hz"])
        visible = gt[gt["visible"]].sort_values(["track_id", "t"], kind="stable")
        particle_seconds += len(visible) / rate  # visible samples x their spacing
        tid, t = visible["track_id"].to_numpy(), visible["t"].to_numpy()
        new = np.r_[True, (tid[1:] != tid[:-1]) | (np.diff(t) > GAP_MS * 1e-3)]
        n_tracks += len(np.unique(tid))
        n_stretches += int(np.count_nonzero(new))
    return {
        "events_per_s": n_events / duration,
        "visible_particles": particle_seconds / duration,
        "events_per_particle_s": n_events / particle_seconds,
        "stretches_per_gt_track": n_stretches / max(n_tracks, 1),
    }


def sweep(out: Path, names: list[str], n_sequences: int, workers: int, seed: int = 0) -> pd.DataFrame:
    rows = []
    for name in names:
        folder = name if seed == 0 else f"{name}-seed{seed}"
        data, board = candidate_board(
            "abc",
            out / folder,
            out / f"{folder}-results",
            seed=seed,
            n_sequences=n_sequences,
            overrides=CANDIDATES[name],
            detectors=DETECTORS,
            trackers=TRACKERS,
            split="all",
            workers=workers,
        )
        props = data_properties(data)
        print(f"{name}: " + ", ".join(f"{k} {v:.4g}" for k, v in props.items()), flush=True)
        rows.append(
            board[["detector", "tracker", *COLUMNS]].assign(candidate=name, **CANDIDATES[name], **props)
        )
    return pd.concat(rows, ignore_index=True)


def summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per candidate (in the table's order): the ranges of both panels over the pairs, the data's
    properties, and whether the candidate meets the envelope (every pair's coverage and the best's,
    the direct detectors' track ratio, every pair's velocity error)."""
    order = list(dict.fromkeys(table["candidate"]))
    by = table.groupby("candidate")
    direct = table[table["detector"].isin(["dbscan", "kdtree", "pixelwise"])].groupby("candidate")
    image = table[table["detector"] == "image"].groupby("candidate")
    out = pd.DataFrame(
        {
            "background": by["background"].first(),
            "sheet_sigma_px": by["sheet_sigma_px"].first(),
            "z_range_px": by["z_range_px"].first(),
            "best_xy": by["medae_xy"].min(),
            "best_u": by["medae_u_rel"].min(),
            "worst_u": by["medae_u_rel"].max(),
            "cov_lo": by["t_covered"].min(),
            "cov_hi": by["t_covered"].max(),
            "n_lo_direct": direct["n_tracks_over_n_gt"].min(),
            "n_hi_direct": direct["n_tracks_over_n_gt"].max(),
            "n_hi_image": image["n_tracks_over_n_gt"].max(),
            "stretches": by["stretches_per_gt_track"].first(),
            "kev_per_particle_s": by["events_per_particle_s"].first() / 1e3,
            "mev_per_s": by["events_per_s"].first() / 1e6,
        }
    ).reindex(order)
    (cov_min, _), (n_min, n_max), (_, u_max) = (
        ENVELOPE[k] for k in ("t_covered", "n_tracks_over_n_gt", "medae_u_rel")
    )
    out["inside"] = (
        (out["cov_lo"] >= cov_min)
        & (out["cov_hi"] >= BEST_COVERAGE)
        & (out["n_lo_direct"] >= n_min)
        & (out["n_hi_direct"] <= n_max)
        & (out["worst_u"] < u_max)
    )
    out["rate_vs_paper"] = out["kev_per_particle_s"] * 1e3 / PAPER_WAKE_EVENTS_PER_PARTICLE_S
    return out


def plot(table: pd.DataFrame, path: Path, n_sequences: int) -> None:
    s = summary(table)
    colors = dict(zip(s.index, plt.cm.turbo(np.linspace(0.05, 0.95, len(s))), strict=True))
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8), gridspec_kw={"width_ratios": [1, 1, 1.1]})
    for name, rows in table.groupby("candidate", sort=False):
        marker = "o" if s.loc[name, "sheet_sigma_px"] == 2 else "s"
        axes[0].scatter(rows["medae_xy"], rows["medae_u_rel"], color=colors[name], marker=marker, s=14)
        axes[1].scatter(
            rows["n_tracks_over_n_gt"], rows["t_covered"], color=colors[name], marker=marker, s=14
        )
    (cov_min, _), (n_min, n_max), (_, u_max) = (
        ENVELOPE[k] for k in ("t_covered", "n_tracks_over_n_gt", "medae_u_rel")
    )
    axes[0].axhspan(1e-3, u_max, color="tab:green", alpha=0.12)
    axes[0].set(
        xlabel="MedAE_xy (px)", ylabel="MedAE_u / |U^|", yscale="log", ylim=(3e-3, 0.2), title="Fig. 7a"
    )
    axes[1].add_patch(
        plt.Rectangle((n_min, cov_min), n_max - n_min, 1 - cov_min, color="tab:green", alpha=0.12)
    )
    axes[1].set(xlabel="N_tracks / N_GT", ylabel="t_covered", title="Fig. 7b (o: sheet 2 px, s: wider)")
    labels = [f"{name}{' *' if s.loc[name, 'inside'] else ''}" for name in s.index]
    axes[2].barh(labels, s["kev_per_particle_s"], color=[colors[n] for n in s.index])
    axes[2].axvline(
        PAPER_WAKE_EVENTS_PER_PARTICLE_S / 1e3, color="k", ls=":", label="the paper's wake, 18 k/s"
    )
    axes[2].set(
        xlabel="events / s per visible particle (thousands)", title="event rate (*: inside the envelope)"
    )
    axes[2].tick_params(axis="y", labelsize=7)
    axes[2].invert_yaxis()
    axes[2].legend(fontsize=7, loc="lower right")
    fig.suptitle(
        f"abc at 1280 x 720 px, {n_sequences} sequences x 2 s per candidate (seed 0, train split); "
        "4 conventional detectors x 5 Kalman/hybrid trackers at their defaults; green: the paper's "
        "envelope; colours as on the right",
        fontsize=9,
    )
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("calibration-output/illumination"))
    parser.add_argument("--sequences", type=int, default=2)
    parser.add_argument("--candidates", default="all", help="comma-separated names, or all")
    parser.add_argument("--seed", type=int, default=0, help="data set seed (0: the calibration sequences)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--plot-only", action="store_true", help="redraw the figure from the CSV")
    args = parser.parse_args()
    names = list(CANDIDATES) if args.candidates == "all" else args.candidates.split(",")
    unknown = sorted(set(names) - set(CANDIDATES))
    if unknown:
        parser.error(f"--candidates: unknown {', '.join(unknown)}; known: {', '.join(CANDIDATES)}")
    suffix = "" if args.seed == 0 else f"_seed{args.seed}"
    csv = HERE / "results" / f"calibration_illumination{suffix}.csv"
    if args.plot_only:
        table = pd.read_csv(csv)
    else:
        table = sweep(args.out, names, args.sequences, args.workers, args.seed)
        csv.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(csv, index=False, float_format="%.6g")
    if args.seed == 0:
        plot(table, HERE / "figures" / "calibration_illumination.png", args.sequences)
    print(summary(table).to_string(float_format=lambda v: f"{v:.3f}"))


if __name__ == "__main__":
    main()
