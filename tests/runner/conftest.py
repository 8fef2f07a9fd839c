"""A tiny generated data set (three sequences, one per split) shared by the runner's tests."""

from __future__ import annotations

import pytest
import scenes


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    return scenes.tiny_dataset(tmp_path_factory.mktemp("tiny") / "abc-tiny")
