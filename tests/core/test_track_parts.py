"""Parts of a table sorted by track_id, cut where a track starts (`stella_bench.data.track_parts`)."""

import numpy as np
import pytest

from stella_bench.data.track_parts import track_starts, whole_track_parts


def test_parts_are_cut_only_where_a_track_starts():
    # Tracks of 3, 2, 4 and 1 rows (an id with no rows between the last two): starts 0, 3, 5, 9, 9.
    starts = np.array([0, 3, 5, 9, 9, 10])
    assert whole_track_parts(starts, 4) == [(0, 5), (5, 9), (9, 10)]
    assert whole_track_parts(starts, 3) == [(0, 3), (3, 9), (9, 10)]
    assert whole_track_parts(starts, 1) == [(0, 3), (3, 5), (5, 9), (9, 10)]
    assert whole_track_parts(starts, 10) == whole_track_parts(starts, None) == [(0, 10)]
    assert whole_track_parts(np.array([0]), 5) == [(0, 0)]
    with pytest.raises(ValueError, match="rows_per_part must be an int >= 1 or None; got 0"):
        whole_track_parts(starts, 0)


def test_a_last_track_longer_than_a_part_gives_no_empty_part():
    # Tracks of 3 and 7 rows: the cut after 3 rows leaves one track, which runs to the end.
    starts = track_starts(np.array([0, 0, 0, 1, 1, 1, 1, 1, 1, 1]))
    assert starts.tolist() == [0, 3, 10]
    assert whole_track_parts(starts, 2) == [(0, 3), (3, 10)]
    assert track_starts(np.zeros(0, np.int64)).tolist() == [0]
