"""Metric speed and memory at the paper's scale: 300 true tracks x 2 s, evaluated at 1 ms.

Run on demand: ``python benchmarks/bench_metrics.py`` (pins BLAS/OpenMP to one thread). Reports the
median over ``--repeat`` runs of each stage, the paper metrics (resampling, candidates, pairing,
error statistics) apart from HOTA, CLEAR/IDF1 and ISBI, plus the whole `evaluate`, and peak RSS.
Results are checked while timing (the prediction is the truth plus 0.3 px noise, fragmented).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import resource  # noqa: E402

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from _timing import print_machine, timed  # noqa: E402
from stella_bench.metrics import evaluate  # noqa: E402
from stella_bench.metrics.clear import clear_stats, identity_stats  # noqa: E402
from stella_bench.metrics.hota import hota_stats  # noqa: E402
from stella_bench.metrics.isbi import isbi_stats  # noqa: E402
from stella_bench.metrics.matching import assign, candidate_pairs  # noqa: E402
from stella_bench.metrics.paper import error_summary, outlier_track_ids  # noqa: E402
from stella_bench.metrics.sampling import resample  # noqa: E402


def scene(n_tracks: int, duration_s: float, gt_rate_hz: float, seed: int = 0):
    """Smooth sinusoidal paths in 1280 x 720 px; truth at gt_rate_hz, prediction at 1 kHz shifted by
    half a period, 0.3 px noise, each track cut into 3 fragments, 5 % spurious tracks."""
    rng = np.random.default_rng(seed)
    n = round(duration_s * gt_rate_hz)
    t = np.arange(n) / gt_rate_hz
    cx, cy = rng.uniform(100, 1180, n_tracks), rng.uniform(100, 620, n_tracks)
    amp, omega, phase = (
        rng.uniform(20, 80, n_tracks),
        rng.uniform(5, 15, n_tracks),
        rng.uniform(0, 6.3, n_tracks),
    )

    def table(times, ids, noise):
        tt = np.tile(times, n_tracks)
        i = np.repeat(np.arange(n_tracks), len(times))
        arg = omega[i] * tt + phase[i]
        return pd.DataFrame(
            {
                "track_id": ids(i, tt).astype(np.int64),
                "t": tt,
                "x": cx[i] + amp[i] * np.sin(arg) + rng.normal(0, noise, len(tt)),
                "y": cy[i] + amp[i] * np.cos(arg) + rng.normal(0, noise, len(tt)),
                "u": amp[i] * omega[i] * np.cos(arg),
                "v": -amp[i] * omega[i] * np.sin(arg),
            }
        )

    gt = table(t, lambda i, tt: i, 0.0)
    gt = gt.assign(z=0.0, w=0.0, sigma_px=1.5, peak=100.0, visible=True)
    tp = np.arange(int(duration_s * 1000)) / 1000 + 0.0005
    pred = table(tp[tp <= t[-1]], lambda i, tt: i * 3 + np.minimum((tt / duration_s * 3).astype(int), 2), 0.3)
    n_spurious = n_tracks // 20
    spurious = pd.DataFrame(
        {
            "track_id": np.repeat(np.arange(n_spurious) + 10 * n_tracks, 200),
            "t": np.tile(np.arange(200) / 1000, n_spurious),
            "x": rng.uniform(0, 1280, 200 * n_spurious),
            "y": rng.uniform(0, 720, 200 * n_spurious),
            "u": 0.0,
            "v": 0.0,
        }
    )
    return gt, pd.concat([pred, spurious], ignore_index=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tracks", type=int, default=300)
    parser.add_argument("--duration-s", type=float, default=2.0)
    parser.add_argument("--gt-rate-hz", type=float, default=1000.0, help="ground-truth sample rate")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    print_machine()
    gt, pred = scene(args.tracks, args.duration_s, args.gt_rate_hz)
    gate, dt = 5.0, 1e-3

    def paper():
        dropped = outlier_track_ids(pred, 2.5)
        p, g = resample(pred[~pred["track_id"].isin(dropped)], dt), resample(gt, dt, visible_only=True)
        cand = candidate_pairs(p, g, gate)
        paired = assign(cand.pred, cand.gt, cand.d, cand.group, most_pairs=True)
        return p, g, cand, error_summary(cand.d[paired], "xy"), paired

    t_paper, (p, g, cand, summary, paired) = timed(paper, args.repeat)
    assert 0.2 < summary["medae_xy"] < 0.6, summary  # 0.3 px noise per axis: Rayleigh median ~0.35
    t_hota, _ = timed(lambda: hota_stats(p, g, cand, gate), args.repeat)
    t_clear, _ = timed(lambda: (clear_stats(p, g, cand, gate), identity_stats(p, g, cand)), args.repeat)
    t_isbi, _ = timed(lambda: isbi_stats(p, g, cand, gate), args.repeat)
    t_all, scores = timed(lambda: evaluate(pred, gt, peak_velocity_px_s=600.0), args.repeat)
    m = scores.metrics
    assert m["t_covered"] > 0.99 and m["n_tracks_over_n_gt"] > 2.9 and m["hota"] > 0.5, m
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024

    print(
        f"truth: {len(gt):,} samples ({args.tracks} tracks x {args.duration_s} s at {args.gt_rate_hz:g} Hz); "
        f"prediction: {len(pred):,} samples, {pred['track_id'].nunique()} tracks; "
        f"{len(g):,} truth / {len(p):,} predicted grid instants; {len(cand):,} candidate pairs, "
        f"{int(paired.sum()):,} paired"
    )
    print(f"paper metrics (resample, candidates, pairing, errors): {t_paper:7.3f} s")
    print(f"HOTA:                                                  {t_hota:7.3f} s")
    print(f"CLEAR + IDF1:                                          {t_clear:7.3f} s")
    print(f"ISBI:                                                  {t_isbi:7.3f} s")
    print(
        f"evaluate() (everything, once):                         {t_all:7.3f} s   (median of {args.repeat})"
    )
    print(f"peak RSS: {peak_mb:.0f} MB")
    print(
        f"medae_xy {m['medae_xy']:.4f} px, t_covered {m['t_covered']:.4f}, hota {m['hota']:.4f}, "
        f"idf1 {m['idf1']:.4f}, isbi_alpha {m['isbi_alpha']:.4f}"
    )


if __name__ == "__main__":
    main()
