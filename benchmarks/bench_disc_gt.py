"""disc-gt on full-size synthetic discs (EVK4, r_max 261.5 px, default pixel model, readout on):
accuracy against the generator's truth and time.

Run on demand: ``python benchmarks/bench_disc_gt.py [--cases PI1@2.5,PI1@10,PI2@10,PI1@30]``.

Per case: the pivot error (px), the rate error (relative), images and rings found against the
truth, the eccentricity error (px), the median radius error (px), the events' common delay (the
sensor's latency, which the events cannot tell: us), the median position error of the ground truth
without and with that latency given (px), the readout diagnostic, and the fit's wall time.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.optimize import linear_sum_assignment
from stella_bench.generators.disc import simulate_disc
from stella_bench.generators.disc_gt import estimate_disc
from stella_bench.generators.params import resolve_params
from stella_bench.generators.sequence_gen import generate_sequence


def one_case(pattern: str, rate_hz: float, seed: int = 0) -> dict:
    params = resolve_params(
        {
            "scene": "disc",
            "route": "analytic",
            "readout": True,
            "disc_pattern": pattern,
            "disc_rate_hz": rate_hz,
            "duration_s": max(0.1, 1.02 / rate_hz),
        }
    )
    start = time.perf_counter()
    events, gt, attrs, _, _ = generate_sequence(params, np.random.SeedSequence(seed))
    generate_s = time.perf_counter() - start
    scene = simulate_disc(params, np.random.default_rng(np.random.SeedSequence(seed)))
    start = time.perf_counter()
    disc = estimate_disc(events)
    fit_s = time.perf_counter() - start

    shown = gt.groupby("track_id")["visible"].any().to_numpy()
    fx = disc.fit.pivot_px[0] + disc.r_px * np.cos(disc.theta)
    fy = disc.fit.pivot_px[1] + disc.r_px * np.sin(disc.theta)
    tx, ty = scene.positions(0.0)
    cost = np.hypot(fx[:, None] - tx[None], fy[:, None] - ty[None])
    mine, true = linear_sum_assignment(cost)
    delay = -np.angle(np.exp(1j * (disc.theta[mine] - scene.theta[true]))) / scene.omega
    latency = float(np.median(delay))
    corrected = disc.theta[mine] + scene.omega * latency
    cx, cy = (
        disc.fit.pivot_px[0] + disc.r_px[mine] * np.cos(corrected),
        disc.fit.pivot_px[1] + disc.r_px[mine] * np.sin(corrected),
    )
    return {
        "case": f"{pattern}@{rate_hz:g}Hz",
        "events": len(events),
        "ratio": attrs["row_timestamp_ratio"],
        "generate_s": generate_s,
        "fit_s": fit_s,
        "pivot_px": float(np.hypot(*(np.array(disc.fit.pivot_px) - scene.centre))),
        "rate_rel": disc.fit.rate_hz / rate_hz - 1,
        "images": f"{len(disc.r_px)}/{int(shown.sum())}",
        "rings_ok": disc.summary()["ring_counts"] == np.bincount(scene.ring[shown], minlength=7)[1:].tolist(),
        "ecc_px": float(np.hypot(*(disc.eccentricity_px - scene.draws["eccentricity_px"]))),
        "radius_px": float(np.median(np.abs(disc.r_px[mine] - scene.r_px[true]))),
        "latency_us": latency * 1e6,
        "gt_raw_px": float(np.median(cost[mine, true])),
        "gt_with_latency_px": float(np.median(np.hypot(cx - tx[true], cy - ty[true]))),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="PI1@2.5,PI1@10,PI2@10,PI1@30")
    args = parser.parse_args()
    rows = []
    for case in args.cases.split(","):
        pattern, rate = case.split("@")
        rows.append(one_case(pattern, float(rate)))
        row = rows[-1]
        print(
            f"{row['case']:>12}: {row['events']:>9,} events (ratio {row['ratio']:.2f}), generate "
            f"{row['generate_s']:.1f} s, fit {row['fit_s']:.1f} s | pivot {row['pivot_px']:.3f} px, "
            f"rate {row['rate_rel']:+.1e}, images {row['images']}, "
            f"rings {'ok' if row['rings_ok'] else 'WRONG'}, "
            f"eccentricity {row['ecc_px']:.3f} px, radius {row['radius_px']:.3f} px | latency "
            f"{row['latency_us']:.0f} us: GT {row['gt_raw_px']:.2f} px as the events, "
            f"{row['gt_with_latency_px']:.3f} px given the latency",
            flush=True,
        )


if __name__ == "__main__":
    main()
