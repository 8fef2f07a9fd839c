"""A worker keeps the last sequence's events and ground truth for the next cell of the same
sequence, and never hands out a rewritten file's old contents."""

from __future__ import annotations

import os
import shutil
from types import SimpleNamespace

import pytest

from stella_bench.data.dataset import open_dataset
from stella_bench.grid import tasks


@pytest.fixture
def dataset(tiny_dataset, tmp_path):
    copy = tmp_path / "abc-tiny"
    shutil.copytree(tiny_dataset, copy)
    tasks._forget_inputs()
    yield copy
    tasks._forget_inputs()


def cell(dataset, name):
    return SimpleNamespace(dataset_dir=str(dataset), sequence=name)


def test_the_next_cell_of_a_sequence_reuses_its_inputs_and_another_sequence_reads_its_own(dataset):
    first, second = (e.name for e in open_dataset(dataset).sequences()[:2])
    record_a, record_b = {}, {}
    events, gt, peak = tasks._cell_inputs(cell(dataset, first), record_a)
    again = tasks._cell_inputs(cell(dataset, first), record_b)
    assert again[0] is events and again[1] is gt and again[2] == peak
    assert record_a == record_b and "duration_s" in record_a  # the extras reach every record
    other = tasks._cell_inputs(cell(dataset, second), {})
    with open_dataset(dataset).open(second) as seq:
        assert len(other[0]) == seq.n_events
        assert other[1].equals(seq.ground_truth())


def test_a_rewritten_file_is_read_again(dataset):
    first, second = (e.name for e in open_dataset(dataset).sequences()[:2])
    events, _, _ = tasks._cell_inputs(cell(dataset, first), {})
    # The first sequence's file replaced by the second's: its size and time change.
    folder = open_dataset(dataset)
    shutil.copyfile(folder.file_path(second), folder.file_path(first))
    stat = os.stat(folder.file_path(first))
    os.utime(folder.file_path(first), ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    reread, _, _ = tasks._cell_inputs(cell(dataset, first), {})
    assert reread is not events
    with folder.open(second) as seq:
        assert len(reread) == seq.n_events != len(events)
