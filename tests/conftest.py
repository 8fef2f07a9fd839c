"""Shared fixtures: sequence files and data sets built from `builders` (fixed seeds)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import scenes
from builders import ATTRS, HEIGHT, WIDTH, make_events, make_ground_truth

from stella_bench import EventStream, Manifest, sequence_entry, write_manifest, write_sequence


def pytest_configure(config):
    """Compile the generator's numba kernels into numba's cache once, in the controller, before
    any test (or xdist worker) starts. The fault tests of `generate` (a full disk, Ctrl-C) time
    processes that must not be compiling: on a fresh clone a cold cache made their generate run
    compile for tens of seconds under the suite's load, and a file-size limit made numba's own
    cache write the first thing to fail. (A Ctrl-C during that first compile is a known problem
    of its own, reported in issue 19's note.)"""
    if hasattr(config, "workerinput"):  # an xdist worker: the controller has done it
        return
    import tempfile

    from stella_bench.generators.dataset_gen import generate_dataset

    with tempfile.TemporaryDirectory() as tmp:
        generate_dataset(
            "abc-ci", f"{tmp}/warm", n_sequences=1, overrides={"duration_s": 0.02}, progress=False
        )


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


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """A tiny generated data set (three sequences, one per split), shared by the runner's and the
    tuning's tests."""
    return scenes.tiny_dataset(tmp_path_factory.mktemp("tiny") / "abc-tiny")
