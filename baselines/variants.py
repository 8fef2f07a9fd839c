"""Registered variants of the trackers with the paper's position correction switched on.

STELLA leaves the correction off; on event-based clusters it removes most of the ON-event lead
(the spot case of the tests: about 1.3 px down to 0.05-0.10 px), so each tracker has
a ``-corr`` twin whose only change is that default.
"""

from __future__ import annotations

import dataclasses

from stella_bench.plugins import Tracker, param

from .hybrid import HybridXksUks, HybridXkUks, HybridXkUs
from .kalman import KalmanRtsTracker, KalmanTracker
from .spline import SplineTracker

__all__ = ["corrected"]


def corrected(cls: type[Tracker]) -> type[Tracker]:
    """A subclass of tracker ``cls`` named ``<name>-corr`` whose ``correction`` defaults to True."""
    params = dataclasses.make_dataclass(
        f"{cls.Params.__name__}Corrected",
        [("correction", bool, param(True, "", "shift positions against the motion by beta sigma_perp (on)"))],
        bases=(cls.Params,),
        frozen=True,
    )
    return type(
        f"{cls.__name__}Corrected",
        (cls,),
        {
            "name": f"{cls.name}-corr",
            "Params": params,
            "__module__": __name__,
            "description": f"{cls.description}; position correction on",
        },
    )


KalmanCorr = corrected(KalmanTracker)
KalmanRtsCorr = corrected(KalmanRtsTracker)
SplineCorr = corrected(SplineTracker)
HybridXkUsCorr = corrected(HybridXkUs)
HybridXkUksCorr = corrected(HybridXkUks)
HybridXksUksCorr = corrected(HybridXksUks)
