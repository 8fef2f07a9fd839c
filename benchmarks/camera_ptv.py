"""Conventional PTV on the camera frames: trackpy (locate, link) on every sequence's `/camera/frames`,
written as one tracks file per sequence for `stella-bench submit`.

    stella-bench generate abc-ci --out data --set camera=paper-700
    python benchmarks/camera_ptv.py data --out tracks-700 --split all      # needs `pip install trackpy`
    stella-bench submit data --tracks tracks-700 --name trackpy-700 --out results --split all
    stella-bench run data --out results --split all
    stella-bench leaderboard results --out board --split all

Each frame is stamped with its mid-exposure time (`SequenceFile.camera_t_us`), and velocities are
central differences along each trackpy trajectory. The settings are trackpy's usual ones for
spots of about 1 px sigma; they were not tuned on the test split.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from stella_bench.data.dataset import open_dataset
from stella_bench.data.track_files import write_tracks


def camera_tracks(
    frames: np.ndarray, t_us: np.ndarray, *, diameter: int, minmass: float, search_range: float, memory: int
):
    """trackpy's trajectories of ``frames`` as a track table (t in s from the mid-exposure times)."""
    import trackpy

    trackpy.quiet()
    located = trackpy.batch(frames.astype(np.float64), diameter, minmass=minmass, processes=1)
    if located.empty:
        return pd.DataFrame({c: pd.Series(dtype=float) for c in ("track_id", "t", "x", "y", "u", "v")})
    linked = trackpy.link(located, search_range, memory=memory)
    linked = linked.assign(t=t_us[linked["frame"].to_numpy()] * 1e-6).sort_values(["particle", "t"])
    parts = []
    for particle, path in linked.groupby("particle", sort=True):
        t, x, y = (path[c].to_numpy(float) for c in ("t", "x", "y"))
        u = np.gradient(x, t) if len(t) > 1 else np.zeros(1)
        v = np.gradient(y, t) if len(t) > 1 else np.zeros(1)
        parts.append(pd.DataFrame({"track_id": int(particle), "t": t, "x": x, "y": y, "u": u, "v": v}))
    return pd.concat(parts, ignore_index=True).astype({"track_id": np.int64})


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", help="a data set generated with camera=highspeed")
    parser.add_argument("--out", required=True, help="folder for one tracks CSV per sequence")
    parser.add_argument("--split", default="test", help="train, val, test or all")
    parser.add_argument("--diameter", type=int, default=5, help="trackpy feature diameter, px (odd)")
    parser.add_argument(
        "--minmass", type=float, default=300.0, help="trackpy minimum integrated brightness, DN"
    )
    parser.add_argument("--search-range", type=float, default=5.0, help="largest motion between frames, px")
    parser.add_argument("--memory", type=int, default=3, help="frames a particle may vanish for")
    args = parser.parse_args(argv)
    dataset = open_dataset(args.dataset)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for entry in dataset.sequences(None if args.split == "all" else args.split):
        with dataset.open(entry) as seq:
            if seq.n_camera_frames == 0:
                print(
                    f"{entry.name}: no camera frames; generate with --set camera=highspeed", file=sys.stderr
                )
                return 2
            frames, t_us, settings = seq.camera_frames(), seq.camera_t_us(), seq.camera_attrs
        tracks = camera_tracks(
            frames,
            t_us,
            diameter=args.diameter,
            minmass=args.minmass,
            search_range=args.search_range,
            memory=args.memory,
        )
        write_tracks(out / f"{entry.name}.csv", tracks)
        print(f"{entry.name}: {len(frames)} frames ({settings}), {tracks['track_id'].nunique()} tracks")
    return 0


if __name__ == "__main__":
    sys.exit(main())
