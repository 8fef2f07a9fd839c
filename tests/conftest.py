"""Shared fixtures: sequence files and data sets built from `builders` (fixed seeds)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from builders import ATTRS, HEIGHT, WIDTH, make_events, make_ground_truth

from stella_bench import EventStream, Manifest, sequence_entry, write_manifest, write_sequence


@pytest.fixture
def events() -> EventStream:
    return make_events()


@pytest.fixture
def ground_truth() -> pd.DataFrame:
    return make_ground_truth()


@pytest.fixture
def sequence_path(tmp_path, events, ground_truth):
    frames = np.random.default_rng(1).integers(0, 256, (4, HEIGHT, WIDTH), dtype=np.uint8)
    return write_sequence(tmp_path / "seq.h5", events, ground_truth, ATTRS, frames=frames)


@pytest.fixture
def dataset_dir(tmp_path):
    """A data set of three sequences in the three splits."""
    directory = tmp_path / "ds"
    entries = []
    for i, split in enumerate(("train", "val", "test")):
        write_sequence(
            directory / f"seq_{i:03d}.h5",
            make_events(seed=i),
            make_ground_truth(),
            {**ATTRS, "split": split, "seed": i},
        )
        entries.append(sequence_entry(directory, f"seq_{i:03d}.h5", split))
    manifest = Manifest(
        name="tiny",
        generator="hand-built",
        generator_version="0",
        sequences=entries,
        preset="none",
        params={"k": 1},
        seed=0,
    )
    write_manifest(directory, manifest)
    return directory
