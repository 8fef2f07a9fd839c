"""Choose the `trackpy` pipeline's defaults on a val split: a documented search, never the test split.

    stella-bench generate abc-camera --out cam700                              # 700 Hz, 79.6 us
    stella-bench generate abc-camera --out cam129 --set camera=paper-129       # 129 Hz, 325 us
    python benchmarks/choose_trackpy.py cam700 cam129 --out trackpy-sweep.csv

Three stages, each choosing by the best mean HOTA over the data sets (the leaderboard's order):

1. diameter x minmass x memory x min_frames, at max_speed_px_s = 1000;
2. max_speed_px_s in `MAX_SPEEDS_PX_S`, the rest at stage 1's best;
3. minmass x memory x min_frames again (minmass >= 50), at stage 2's speed and stage 1's diameter.

For each diameter trackpy locates every val frame once at the lowest minmass; a higher minmass
keeps exactly the features whose mass exceeds it (`TrackpyPipeline.features`), so every other
setting is a link and a score, not a new locate. Each setting is scored as `run` scores a cell
and pooled over the val sequences. On abc-camera (2 val sequences per setting) stage 1 took 52
min on one core per data set (most of it linking the noise features of minmass 25), stages 2 and
3 about 4 min each; `benchmarks/results/trackpy_defaults.csv` holds every row (those of stages 2
and 3 rounded to 4 digits, as they were logged), and the defaults are stage 3's best: diameter 7
px, minmass 100, memory 1 frame, trajectories of at least 5 frames, 2000 px/s.
"""

from __future__ import annotations

import argparse
import itertools
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import pandas as pd
from stella_bench.baselines.trackpy_ptv import TrackpyPipeline, frame_rate_hz, quiet_trackpy

from stella_bench.data.dataset import open_dataset
from stella_bench.grid.runner import DEFAULT_SCORING
from stella_bench.plugins import SequenceInput

DIAMETERS_PX = (5, 7, 9)
MINMASSES = (25.0, 50.0, 100.0, 200.0)
MEMORIES = (1, 3)
MIN_FRAMES = (3, 5)
STAGE1_SPEED_PX_S = 1000.0
MAX_SPEEDS_PX_S = (1000.0, 1500.0, 2000.0)
SHOWN = ("medae_xy", "medae_u_rel", "t_covered", "n_tracks_over_n_gt", "hota")
KEYS = ("diameter_px", "minmass", "memory_frames", "min_frames", "max_speed_px_s")


def _located(path: str, split: str, diameter: int, least_minmass: float) -> list[tuple]:
    """Per val sequence: trackpy's features at ``least_minmass``, frame times, rate, truth, |U^|."""
    dataset = open_dataset(path)
    entries = dataset.sequences(split)
    if not entries:
        raise SystemExit(f"{path}: no sequence in split {split!r}")
    out = []
    for entry in entries:
        with dataset.open(entry) as seq:
            if seq.n_camera_frames == 0:
                raise SystemExit(f"{dataset.file_path(entry)}: no camera frames")
            sequence = SequenceInput.from_file(entry.name, seq)
            features = TrackpyPipeline(diameter_px=diameter, minmass=least_minmass - 1e-9).features(sequence)
            out.append(
                (
                    features,
                    sequence.camera_t_us(),
                    frame_rate_hz(sequence),
                    seq.ground_truth(),
                    float(seq.attrs["peak_velocity_px_s"]),
                    sequence.camera_attrs,
                )
            )
    return out


def _score(path: str, located: list[tuple], stage: int, **params) -> dict:
    from stella_bench.metrics import evaluate, pool

    pipeline = TrackpyPipeline(**params)
    scores = [
        evaluate(pipeline.link(f, t_us, rate), gt, peak_velocity_px_s=peak, **DEFAULT_SCORING)
        for f, t_us, rate, gt, peak, _ in located
    ]
    pooled, camera = pool(scores), located[0][5]
    row = {
        "stage": stage,
        "dataset": Path(path).name,
        "camera": f"{camera['rate_hz']:g} Hz, {camera['exposure_us']:g} us",
        **{k: params[k] for k in KEYS},
        **{m: float(pooled[m]) for m in SHOWN},
    }
    print(row, flush=True)
    return row


def stage1(path: str, split: str) -> list[dict]:
    """Diameter x minmass x memory x min_frames at `STAGE1_SPEED_PX_S`."""
    rows = []
    with quiet_trackpy():
        for diameter in DIAMETERS_PX:
            located = _located(path, split, diameter, min(MINMASSES))
            for minmass, memory, min_frames in itertools.product(MINMASSES, MEMORIES, MIN_FRAMES):
                rows.append(
                    _score(
                        path,
                        located,
                        1,
                        diameter_px=diameter,
                        minmass=minmass,
                        memory_frames=memory,
                        min_frames=min_frames,
                        max_speed_px_s=STAGE1_SPEED_PX_S,
                    )
                )
    return rows


def later_stages(path: str, split: str, best: dict) -> list[dict]:
    """Stage 2 (the speed, the rest at ``best``) and stage 3 (minmass x memory x min_frames at
    stage 2's best speed, which the caller passes back in ``best`` once known)."""
    rows = []
    with quiet_trackpy():
        located = _located(path, split, best["diameter_px"], 50.0)
        if "max_speed_px_s" not in best:
            for speed in MAX_SPEEDS_PX_S:
                rows.append(_score(path, located, 2, **{**best, "max_speed_px_s": speed}))
            return rows
        for minmass, memory, min_frames in itertools.product((50.0, 100.0, 200.0), MEMORIES, MIN_FRAMES):
            params = {**best, "minmass": minmass, "memory_frames": memory, "min_frames": min_frames}
            rows.append(_score(path, located, 3, **params))
    return rows


def _flat(lists) -> list:
    return [row for rows in lists for row in rows]


def _best(table: pd.DataFrame) -> dict:
    mean = table.groupby(list(KEYS))["hota"].mean().sort_values(ascending=False)
    return {k: v.item() if hasattr(v, "item") else v for k, v in zip(KEYS, mean.index[0], strict=True)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="+", help="data sets with camera frames (one per camera setting)")
    parser.add_argument("--split", default="val", help="the split the settings are chosen on")
    parser.add_argument("--out", required=True, help="CSV of every setting's scores")
    args = parser.parse_args(argv)
    if args.split == "test":
        print("choose_trackpy: settings are chosen on val (or train), never on test", file=sys.stderr)
        return 2
    n = len(args.datasets)
    with ProcessPoolExecutor(max_workers=n) as pool:
        rows = _flat(pool.map(stage1, args.datasets, [args.split] * n))
        best = _best(pd.DataFrame(rows))
        best.pop("max_speed_px_s")
        stage2 = _flat(pool.map(later_stages, args.datasets, [args.split] * n, [best] * n))
        speed = _best(pd.DataFrame(stage2))["max_speed_px_s"]
        best["max_speed_px_s"] = speed
        stage3 = _flat(pool.map(later_stages, args.datasets, [args.split] * n, [best] * n))
    table = pd.DataFrame(rows + stage2 + stage3)
    table.to_csv(args.out, index=False, float_format="%.6g")
    chosen = _best(pd.DataFrame(stage3))
    print(f"\nchosen (best mean HOTA of stage 3 over {n} data set(s)): {chosen}")
    pick = (table["stage"] == 3) & (table[list(KEYS)] == pd.Series(chosen)).all(axis=1)
    print(table.loc[pick, ["dataset", "camera", *SHOWN]].to_string(index=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
