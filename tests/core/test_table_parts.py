"""Tables written in parts (`_hdf5.write_table_parts`, `write_sequence` with ground-truth parts):
stored as their concatenation, in the chunks one write stores, and refused part by part."""

import itertools

import h5py
import numpy as np
import pandas as pd
import pytest
from builders import ATTRS, make_ground_truth

from stella_bench import open_sequence, write_sequence
from stella_bench.data._hdf5 import TABLE_CHUNK, create_file, read_table, write_table, write_table_parts


def _table(n: int, seed: int = 0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"a": rng.random(n), "k": rng.integers(0, 1 << 40, n), "flag": rng.random(n) < 0.5})


def _split(table: pd.DataFrame, sizes: list[int]) -> list[pd.DataFrame]:
    cuts = np.cumsum([0, *sizes])
    assert cuts[-1] == len(table)
    return [table.iloc[a:b].reset_index(drop=True) for a, b in itertools.pairwise(cuts)]


def _chunks(dataset: h5py.Dataset) -> list[bytes]:
    """Every stored chunk's compressed bytes, in chunk order."""
    out = []
    for i in range(dataset.id.get_num_chunks()):
        offset = dataset.id.get_chunk_info(i).chunk_offset
        out.append(dataset.id.read_direct_chunk(offset)[1])
    return out


# 3.5 chunks of rows in parts that end anywhere: mid-chunk, on a chunk edge, a 5-row part, an empty one
SIZES = [10_000, 30_000, 5, 0, TABLE_CHUNK * 3 + TABLE_CHUNK // 2 - 40_005]


def test_parts_store_the_chunks_one_write_stores(tmp_path):
    table = _table(sum(SIZES))
    with create_file(tmp_path / "whole.h5") as f:
        write_table(f, "t", table)
    with create_file(tmp_path / "parts.h5") as f:
        assert write_table_parts(f, "t", _split(table, SIZES)) == len(table)
    with h5py.File(tmp_path / "whole.h5") as whole, h5py.File(tmp_path / "parts.h5") as parts:
        pd.testing.assert_frame_equal(read_table(parts["t"]), table, check_exact=True)
        for c in table.columns:
            assert parts["t"][c].chunks == whole["t"][c].chunks == (TABLE_CHUNK,)
            assert _chunks(parts["t"][c]) == _chunks(whole["t"][c])


def test_a_sequence_with_ground_truth_in_parts_reads_back_their_concatenation(tmp_path, events):
    gt = make_ground_truth(n_tracks=5)  # 5 tracks of 20 rows
    parts = [gt[gt.track_id <= 1], gt[gt.track_id == 2], gt[gt.track_id >= 3]]
    path = write_sequence(tmp_path / "s.h5", events, (p.reset_index(drop=True) for p in parts), ATTRS)
    with open_sequence(path) as seq:
        pd.testing.assert_frame_equal(seq.ground_truth(), gt, check_exact=True)
        assert seq.ground_truth_columns == list(gt.columns)


@pytest.mark.parametrize(
    ("parts", "message"),
    [
        (lambda gt: [gt[gt.track_id <= 1], gt[gt.track_id >= 1]], r"part 1 starts at track_id 1, not after"),
        (
            lambda gt: [gt[gt.track_id == 0], gt[gt.track_id == 1].drop(columns="peak")],
            r"ground_truth part 1 is missing column\(s\) \['peak'\]",
        ),
        (
            lambda gt: [gt[gt.track_id == 0], gt[gt.track_id == 1].assign(x=np.nan)],
            r"part 1\.x: 20 of 20 rows",
        ),
        (lambda gt: [gt[gt.track_id == 0], gt[gt.track_id == 1].assign(extra=1.0)], r"part 1 has columns"),
        (
            lambda gt: [gt[gt.track_id == 0], gt[gt.track_id == 1].values],
            r"part 1 must be a pandas DataFrame",
        ),
        (lambda gt: [], r"no parts given"),
    ],
)
def test_a_bad_part_stops_the_write_and_leaves_nothing(tmp_path, events, parts, message):
    gt = make_ground_truth(n_tracks=3)
    with pytest.raises(ValueError, match=message):
        write_sequence(tmp_path / "s.h5", events, iter(parts(gt)), ATTRS)
    assert list(tmp_path.iterdir()) == []
