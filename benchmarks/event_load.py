"""The sensor's load per sequence: events per second, per visible particle and per pixel a particle
travels, and the share the readout lost, beside the paper's wake experiment.

A particle image crossing the sensor fires events at a rate proportional to its speed, so the
figure that does not depend on the flow is the events per pixel of travel (fired events, the
readout's losses included, over the summed path of the visible particles). The paper's wake
recording gives about 17 M events/s for 926 tracks at about 700 px/s (its free stream): about
26 events per pixel of travel. A data set far above that loads its readout harder than the
paper's sensor was.

    python benchmarks/event_load.py DATASET [DATASET ...] [--split all] [--sequences N]

Prints one row per sequence and writes ``benchmarks/results/event_load.csv``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from stella_bench import open_dataset

HERE = Path(__file__).resolve().parent
#: The paper's wake experiment: events/s, mean active tracks, particle speed (px/s).
WAKE_EVENTS_PER_S, WAKE_TRACKS, WAKE_SPEED_PX_S = 17e6, 926, 700.0
WAKE_EVENTS_PER_PX = WAKE_EVENTS_PER_S / WAKE_TRACKS / WAKE_SPEED_PX_S


def sequence_load(sequence) -> dict:
    """One sequence's load: fired and lost events, the visible particles' path (px) and time (s)."""
    attrs = sequence.attrs
    gt = sequence.ground_truth(["u", "v", "visible"])
    dt_s = 1.0 / float(attrs["gt_rate_hz"])
    visible = gt["visible"].to_numpy(bool)
    speed = np.hypot(gt["u"].to_numpy(), gt["v"].to_numpy())
    lost = int(attrs.get("readout_lost_events", 0))
    fired = sequence.n_events + lost
    path_px = float(speed[visible].sum() * dt_s)
    particle_s = float(visible.sum() * dt_s)
    return {
        "events_per_s_M": fired / sequence.duration_s / 1e6,
        "events_per_particle_s_k": fired / particle_s / 1e3 if particle_s else np.nan,
        "events_per_px": fired / path_px if path_px else np.nan,
        "lost_share": lost / fired if fired else 0.0,
        "median_speed_px_s": float(np.median(speed[visible])) if visible.any() else np.nan,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", type=Path, nargs="+")
    parser.add_argument("--split", default="all", help="train, val, test or all (default: all)")
    parser.add_argument("--sequences", type=int, default=None, help="each split's first N only")
    args = parser.parse_args()
    rows = []
    for folder in args.datasets:
        ds = open_dataset(folder)
        for entry in ds.sequences(None if args.split == "all" else args.split)[: args.sequences]:
            with ds.open(entry) as seq:
                params = seq.params
                rows.append(
                    {
                        "dataset": ds.manifest.name,
                        "sequence": entry.name,
                        "pattern": params.get("disc_pattern", ""),
                        "rate_hz": params.get("disc_rate_hz", np.nan),
                        **sequence_load(seq),
                    }
                )
    table = pd.DataFrame(rows)
    pd.set_option("display.width", 160)
    print(table.round(3).to_string(index=False))
    print(f"the paper's wake: {WAKE_EVENTS_PER_PX:.1f} events per px of travel per particle")
    out = HERE / "results" / "event_load.csv"
    table.to_csv(out, index=False, float_format="%.6g")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
