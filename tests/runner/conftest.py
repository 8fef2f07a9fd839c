"""A tiny generated data set (three sequences, one per split) shared by the runner's tests."""

from __future__ import annotations

import pytest
from stella_bench.generators.dataset_gen import generate_dataset

TINY = {"width_px": 96, "height_px": 64, "n_particles": 8, "n_particles_spread": 0, "duration_s": 0.06}


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny") / "abc-tiny"
    generate_dataset("abc-ci", out, seed=3, overrides=TINY, progress=False)
    return out
