"""The image-based detector (the paper's pseudo-frame pipeline).

Per window of dt: pseudo-frame (255 where an event fell, 1 elsewhere), a normalised disc
(circular averaging) filter of radius ``disc_radius_px``, Otsu's threshold, 8-connected
components, regions of more than ``min_area_px`` pixels; the region's centroid at the window's
centre time is the detection.

The filter, the threshold and the labelling are computed sparsely (`pixel_grid`): the filtered
frame is 1 + 254 c / K at a pixel that c of the disc's K pixels cover with events, and exactly 1
everywhere else, so Otsu's threshold follows from the covered pixels' counts and the number of
untouched ones. Outside the sensor the pseudo-frame counts as background (1), and Otsu works on
the K + 1 exact grey levels rather than their 8-bit roundings.

Detections are matched frame to frame by a Hungarian assignment within ``match_px``. The events
inside each region stay with the cluster (kind 'events') for the position correction; trackers
measure the detections (kind 'points').
"""

from __future__ import annotations

from dataclasses import dataclass

import pandas as pd

from stella_bench.data.events import EventStream
from stella_bench.plugins import Detector, Range, check_fields, param

from .dbscan import SchemeParams
from .pixel_grid import PixelGrid
from .scheme import DetectionBook, match_hungarian, scheme_windows

__all__ = ["ImageDetector", "ImageParams", "match_hungarian"]


@dataclass(frozen=True)
class ImageParams(SchemeParams):
    disc_radius_px: int = param(3, "px", "radius of the circular averaging filter", search=Range(1, 6))
    min_area_px: int = param(5, "px", "regions must be larger than this many pixels", search=Range(1, 20))

    def __post_init__(self) -> None:
        super().__post_init__()
        check_fields(self, non_negative=("disc_radius_px", "min_area_px"))


class ImageDetector(Detector):
    name = "image"
    description = "pseudo-frames, disc filter, Otsu threshold, connected regions, Hungarian matching"
    Params = ImageParams

    def _detect(self, events: EventStream) -> pd.DataFrame:
        p = self.params
        stream, steps = scheme_windows(events, p)
        grid = PixelGrid(events.width, events.height)
        book = DetectionBook(p.match_px, len(stream))
        for k, t0, t1, window in steps:
            if len(window) == 0:
                continue
            centres, under = grid.disc_regions(grid.keys(window.x, window.y), p.disc_radius_px, p.min_area_px)
            if len(centres):
                book.add(k, (t0 + t1) / 2, centres, under, window)
        stream = steps = window = None  # the ON events' copy (85 MB on a 13 M-event sequence): not pruned
        return book.table(p)
