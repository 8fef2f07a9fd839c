"""Data and models for the learned detectors' tests. Without torch (the 'ai' extra) they skip;
CI installs it (`make ai`)."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import scenes
from scenes import ideal_events, line_scene
from stella_bench.generators.dataset_gen import generate_dataset

if importlib.util.find_spec("torch") is None:  # only the test of what happens without torch runs
    collect_ignore_glob = ["test_[!w]*.py"]


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    return scenes.tiny_dataset(tmp_path_factory.mktemp("learned-tiny") / "abc-tiny")


@pytest.fixture(scope="session")
def abc_ci_heatmap(tmp_path_factory):
    """The heatmap network trained on abc-ci (seed 0): about 20 s on one core."""
    from stella_bench.baselines.learned.training import recipe_for, train

    folder = tmp_path_factory.mktemp("abc-ci")
    generate_dataset("abc-ci", folder / "abc-ci", seed=0, progress=False)
    recipe = recipe_for("heatmap", {"epochs": 8, "steps_per_epoch": 100})
    return train("heatmap", folder / "abc-ci", folder / "heatmap.npz", recipe=recipe, progress=False)


@pytest.fixture(scope="session")
def thousand_spots():
    """1000 spots on a 40 x 25 grid 16 px apart (640 x 400 px), moving at 500 px/s in directions
    spread over the circle, for 12 ms. Returns the events and the scene's parameters."""
    gx, gy = np.meshgrid(8.0 + 16 * np.arange(40), 8.0 + 16 * np.arange(25))
    angle = np.random.default_rng(5).uniform(0, 2 * np.pi, gx.size)
    u, v = 500 * np.cos(angle), 500 * np.sin(angle)
    scene = line_scene(u, 0.012, x0=gx.ravel(), y0=gy.ravel(), vy_px_s=v, sigma=0.92, n_samples=121)
    return ideal_events(scene, 640, 400, 0.012), (gx.ravel(), gy.ravel(), u, v)


@pytest.fixture(scope="session")
def one_spot_events():
    """The baselines' moving spot: y = 30 from x = 10 at 500 px/s for 160 ms, 128 x 64 px."""
    return ideal_events(line_scene(500.0, 0.16, x0=10.0, y0=30.0, sigma=0.92), 128, 64, 0.16)
