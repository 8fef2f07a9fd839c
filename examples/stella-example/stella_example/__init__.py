"""A worked stella-bench plugin: `WindowCentroid` (a detector) and `SmoothGradient` (a tracker)."""

from .detect import WindowCentroid
from .track import SmoothGradient

__all__ = ["SmoothGradient", "WindowCentroid"]
