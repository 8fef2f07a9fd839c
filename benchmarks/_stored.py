"""Reading a results folder's stored cells, shared by the accuracy scripts (run them from the
repository root)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from stella_bench.metrics.evaluate import InstantPairs, pair_instants

from stella_bench import __version__
from stella_bench.grid.results import ResultsStore, iter_cells, read_json, read_table_npz
from stella_bench.grid.runner import DEFAULT_SCORING
from stella_bench.grid.tasks import CLUSTERS_FILE, TRACKS_FILE


def stored_tracks(results: Path, sequence: str, pair: str) -> pd.DataFrame:
    """The track table of the current ok cell of ``pair`` (its method label, "detector+tracker")
    on ``sequence``."""
    wanted = (sequence, pair, "ok")
    for cell in iter_cells(results):
        if (cell["sequence"], cell["method"]["method"], cell.get("status")) == wanted:
            path = Path(cell["path"]) / TRACKS_FILE
            if not path.is_file():
                raise SystemExit(f"{path.parent}: no tracks kept (--keep scores); rerun with --keep all")
            return read_table_npz(path)
    raise SystemExit(f"{results}: no ok cell of {pair} for {sequence}")


def stored_clusters(results: Path, sequence: str, detector: str) -> pd.DataFrame:
    """The cluster table of the current ok detection of ``detector`` on ``sequence`` (of the folder's
    data set and this stella-bench version; the one written last where several are)."""
    sha = ResultsStore.open_existing(results)["dataset"]["manifest_sha256"]
    found = []
    for record_path in (Path(results) / "detections" / sequence).glob(f"{detector}-*/detection.json"):
        record = read_json(record_path)
        if (
            record.get("status") == "ok"
            and record.get("detector_label") == detector
            and record.get("version") == __version__
            and record.get("dataset", {}).get("manifest_sha256") == sha
        ):
            found.append((record_path.stat().st_mtime_ns, record_path.parent))
    if not found:
        raise SystemExit(
            f"{results}: no ok detection of {detector} for {sequence} (`run --keep scores` deletes them; "
            "run with --keep all)"
        )
    return read_table_npz(max(found)[1] / CLUSTERS_FILE)


def scored_pairs(pred: pd.DataFrame, gt: pd.DataFrame) -> InstantPairs:
    """The per-instant pairs the leaderboard's metrics see, with its default scoring."""
    return pair_instants(pred, gt, **DEFAULT_SCORING)


def peak_on_grid(gt: pd.DataFrame, dt_s: float) -> pd.Series:
    """The true peak irradiance (DN) of each ground-truth sample that falls on the grid t = k dt_s,
    indexed by (track_id, k)."""
    t = gt["t"].to_numpy()
    k = np.round(t / dt_s).astype(np.int64)
    on_grid = np.isclose(t / dt_s, k)
    return gt[on_grid].assign(k=k[on_grid]).set_index(["track_id", "k"])["peak"]
