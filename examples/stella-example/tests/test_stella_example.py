"""The example's own tests: the project's conformance kit on both plugins, and the entry points of
its pyproject.toml naming them (as an installed package would register them)."""

import tomllib
from pathlib import Path

from stella_example import SmoothGradient, WindowCentroid

from stella_bench.grid.registry import load_object
from stella_bench.testing import check_detector, check_tracker


def test_the_detector_meets_the_contract():
    check_detector(WindowCentroid)


def test_the_tracker_meets_the_contract_on_the_example_detector():
    check_tracker(SmoothGradient, WindowCentroid())


def test_the_entry_points_name_the_plugins():
    project = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    groups = project["project"]["entry-points"]
    assert load_object(groups["stella_bench.detectors"]["window-centroid"]) is WindowCentroid
    assert load_object(groups["stella_bench.trackers"]["smooth-gradient"]) is SmoothGradient
