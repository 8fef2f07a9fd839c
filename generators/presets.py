"""Data set presets as data: name -> sequence count, split shares and parameter overrides.

``abc`` is the STELLA paper's synthetic benchmark (142 sequences of 2 s at 1280 x 720 px, splits
70/10/20, |U^| = 600 px/s, rendered 1 kHz frames). ``abc-analytic`` is the same scene through the
exact sub-stepped route; ``abc-ci`` the same physics at a size that takes seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from stella_bench.schema import SPLITS

__all__ = ["PRESETS", "Preset"]


@dataclass(frozen=True)
class Preset:
    """A named data set recipe."""

    name: str
    description: str
    n_sequences: int
    overrides: dict[str, Any] = field(default_factory=dict)
    split_shares: tuple[float, float, float] = (0.7, 0.1, 0.2)  # train, val, test

    def splits(self, n: int | None = None) -> list[str]:
        """The split of each of the first ``n`` sequences: train first, then val, then test.

        Val and test get round(share x n) sequences, at least one each when n >= 3; train the rest.
        """
        n = self.n_sequences if n is None else n
        _, val_share, test_share = self.split_shares
        n_val = max(1 if n >= 3 else 0, round(val_share * n))
        n_test = max(1 if n >= 3 else 0, round(test_share * n))
        n_train = max(0, n - n_val - n_test)
        labels = [SPLITS[0]] * n_train + [SPLITS[1]] * n_val + [SPLITS[2]] * n_test
        return (labels + [SPLITS[2]] * n)[:n]


_CI = {"width_px": 256, "height_px": 192, "n_particles": 30, "n_particles_spread": 5, "duration_s": 0.25}

PRESETS: dict[str, Preset] = {
    p.name: p
    for p in (
        Preset(
            "abc", "the STELLA paper's synthetic benchmark: ABC-like vortex flow, rendered 1 kHz frames", 142
        ),
        Preset(
            "abc-analytic", "abc through the exact sub-stepped irradiance route", 142, {"route": "analytic"}
        ),
        Preset("abc-ci", "abc physics at 256 x 192 px, ~30 particles, 0.25 s: seconds to make", 3, _CI),
    )
}
