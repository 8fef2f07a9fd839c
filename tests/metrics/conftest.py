import numpy as np
import pytest
from scenes import random_scene


@pytest.fixture
def rng_scene():
    """A random crowded scene with a noisy, fragmented, partly swapped prediction (seed 0)."""
    return random_scene(np.random.default_rng(0))
