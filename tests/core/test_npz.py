"""save_npz: numpy.load reads it back exactly, and the same arrays always give the same bytes."""

from __future__ import annotations

import io
import zipfile

import numpy as np
import pytest

from stella_bench.data._npz import save_npz


@pytest.mark.parametrize("compress", [False, True])
def test_arrays_read_back_exactly_and_the_bytes_carry_no_time(compress):
    arrays = {"t": np.arange(5, dtype=np.int64), "x": np.linspace(0, 1, 7), "names": np.array(["a", "bc"])}
    buffers = []
    for _ in range(2):
        buffer = io.BytesIO()
        save_npz(buffer, arrays, compress=compress)
        buffers.append(buffer.getvalue())
    assert buffers[0] == buffers[1]
    archive = zipfile.ZipFile(io.BytesIO(buffers[0]))
    assert [i.filename for i in archive.infolist()] == ["t.npy", "x.npy", "names.npy"]
    assert {i.date_time for i in archive.infolist()} == {(1980, 1, 1, 0, 0, 0)}
    with np.load(io.BytesIO(buffers[0]), allow_pickle=False) as data:
        for name, array in arrays.items():
            assert data[name].dtype == array.dtype and np.array_equal(data[name], array)


def test_the_results_tables_are_written_without_a_time_stamp(tmp_path):
    import pandas as pd

    from stella_bench.grid.results import write_table_npz

    table = pd.DataFrame({"track_id": np.arange(3, dtype=np.int64), "t": [0.0, 0.1, 0.2]})
    write_table_npz(tmp_path / "a.npz", table)
    assert {i.date_time for i in zipfile.ZipFile(tmp_path / "a.npz").infolist()} == {(1980, 1, 1, 0, 0, 0)}
