"""`generate --frames` spools the rendered frames to disk as they are made: the spool gives back
what went in, a sequence file written from it holds the same frames as one written from an
array, and a generated data set stores the frames the route renders."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
from builders import DURATION_S, HEIGHT, WIDTH
from scenes import TINY

from stella_bench import open_sequence, write_sequence
from stella_bench.data.frame_spool import FrameSpool


def test_the_spool_gives_back_each_frame_even_when_the_caller_reuses_its_array(tmp_path):
    frames = np.random.default_rng(0).integers(0, 256, (3, 5, 7), dtype=np.uint8)
    with FrameSpool(7, 5, tmp_path) as spool:
        buffer = np.empty((5, 7), np.uint8)
        for frame in frames:
            buffer[:] = frame
            spool.append(buffer)
        buffer[:] = 0
        assert spool.shape == (3, 5, 7) and len(spool) == 3
        for k in (2, 0, 1):
            assert np.array_equal(spool[k], frames[k])
        with pytest.raises(IndexError):
            spool[3]
    assert list(tmp_path.iterdir()) == []  # an unnamed file: nothing left in the folder


def test_a_wrong_frame_is_named_with_its_index():
    with FrameSpool(7, 5) as spool:
        spool.append(np.zeros((5, 7), np.uint8))
        with pytest.raises(ValueError, match=r"frame 1: must be uint8 of shape \(5, 7\); got uint16"):
            spool.append(np.zeros((5, 7), np.uint16))
        with pytest.raises(ValueError, match=r"frame 1: .* got uint8 of shape \(7, 5\)"):
            spool.append(np.zeros((7, 5), np.uint8))


def test_a_file_written_from_a_spool_is_the_file_written_from_the_array(tmp_path, events, ground_truth):
    frames = np.random.default_rng(1).integers(0, 256, (4, HEIGHT, WIDTH), dtype=np.uint8)
    attrs = {"duration_s": DURATION_S}
    from_array = write_sequence(tmp_path / "a.h5", events, ground_truth, attrs, frames=frames)
    with FrameSpool(WIDTH, HEIGHT) as spool:
        for frame in frames:
            spool.append(frame)
        from_spool = write_sequence(tmp_path / "s.h5", events, ground_truth, attrs, frames=spool)
    with open_sequence(from_spool) as seq:
        assert np.array_equal(seq.frames(), frames)
    digest = [hashlib.sha256(p.read_bytes()).hexdigest() for p in (from_array, from_spool)]
    assert digest[0] == digest[1]


def test_a_spool_of_another_size_is_refused(tmp_path, events):
    with FrameSpool(WIDTH + 1, HEIGHT) as spool:
        spool.append(np.zeros((HEIGHT, WIDTH + 1), np.uint8))
        with pytest.raises(ValueError, match="frames must be uint8 of shape"):
            write_sequence(tmp_path / "x.h5", events, None, {"duration_s": DURATION_S}, frames=spool)
    assert not (tmp_path / "x.h5").exists()


def test_generate_with_frames_stores_the_rendered_frames_and_the_same_events(tmp_path):
    from stella_bench.generators.dataset_gen import generate_dataset, sequence_seed
    from stella_bench.generators.params import restore_params
    from stella_bench.generators.sequence_gen import generate_sequence

    generate_dataset("abc-ci", tmp_path / "f", seed=3, overrides=TINY, frames=True, progress=False)
    generate_dataset("abc-ci", tmp_path / "n", seed=3, overrides=TINY, progress=False)
    with open_sequence(tmp_path / "f" / "seq_000.h5") as seq:
        stored, events, params = seq.frames(), seq.events(), seq.params
    with open_sequence(tmp_path / "n" / "seq_000.h5") as seq:
        assert seq.frames() is None and seq.events().equals(events)
    in_memory = generate_sequence(restore_params(params), sequence_seed(3, 0), frames=True)
    assert stored.shape == (round(TINY["duration_s"] * params["frame_rate_hz"]) + 1, 64, 96)
    assert np.array_equal(stored, in_memory.frames) and in_memory.events.equals(events)
