"""The arbiter readout model and the paper's N_unique/N_total diagnostic, on cases worked by hand."""

from __future__ import annotations

import numpy as np
import pytest
from stella_bench.generators.readout import arbiter_readout

from stella_bench.data.diagnostics import readout_ok, row_timestamp_ratio
from stella_bench.data.events import EventStream


def stream(x, y, t, width=16, height=8):
    return EventStream(x, y, t, np.ones(len(t), int), width, height)


def test_the_ratio_by_hand():
    # Row 0: times 1, 1, 2 -> 2 / 3; row 3: times 5, 6 -> 1; mean 5 / 6.
    events = stream([0, 1, 2, 0, 1], [0, 0, 0, 3, 3], [1, 1, 2, 5, 6])
    assert row_timestamp_ratio(events) == pytest.approx(5 / 6)
    assert np.isnan(row_timestamp_ratio(stream([], [], [])))
    assert readout_ok(0.21) and not readout_ok(0.2)


def test_at_low_load_nothing_is_lost_or_delayed():
    t = np.arange(0, 100_000, 100)  # one event per 100 us; the arbiter serves one in 0.1 us
    events = stream(t % 16, (t // 100) % 8, t)
    served, lost = arbiter_readout(events, rate_eps=10e6, queue_events=64)
    assert lost == 0 and served.equals(events)
    assert row_timestamp_ratio(served) == 1.0


def test_a_busy_arbiter_reads_a_row_out_at_one_time_in_arrival_order():
    # Rate 1e6 events/s: 1 us per event. Row 0 gets 3 events at t = 0; row 1 one at t = 1.
    events = stream([5, 6, 7, 1], [0, 0, 0, 1], [0, 0, 0, 1])
    served, lost = arbiter_readout(events, rate_eps=1e6, queue_events=64)
    # Row 0 is served at 0 (busy until 3 us); row 1 waits until 3.
    assert lost == 0
    assert served.t.tolist() == [0, 0, 0, 3] and served.x.tolist() == [5, 6, 7, 1]


def test_events_beyond_a_full_queue_are_lost():
    # 10 events arrive at one time (an arrival is taken before a service due at the same time);
    # the queue holds 4, so 6 are lost.
    events = stream(np.zeros(10, int), np.arange(10) % 8, np.zeros(10, int), height=8)
    served, lost = arbiter_readout(events, rate_eps=1e6, queue_events=4)
    assert lost == 6 and len(served) == 4


def test_the_ratio_falls_and_losses_appear_as_the_rate_rises_and_rows_keep_their_order():
    rng = np.random.default_rng(0)
    ratios, losses = [], []
    for events_per_us in (0.01, 0.5, 2.0, 8.0):
        n = int(events_per_us * 20_000)
        t = np.sort(rng.integers(0, 20_000, n))
        events = EventStream(rng.integers(0, 64, n), rng.integers(0, 16, n), t, np.ones(n, int), 64, 16)
        served, lost = arbiter_readout(events, rate_eps=1e6, queue_events=256)
        ratios.append(row_timestamp_ratio(served))
        losses.append(lost)
        # Never reordered within a row: each row's x sequence is a subsequence of the input's.
        for row in range(16):
            before = events.x[events.y == row].tolist()
            after = iter(before)
            assert all(any(v == w for w in after) for v in served.x[served.y == row].tolist())
        assert np.all(np.diff(served.t) >= 0) and np.all(served.t >= events.t.min())
    assert ratios == sorted(ratios, reverse=True) and ratios[0] > 0.99 and ratios[-1] < 0.5
    assert losses[0] == losses[1] == 0 and losses[-1] > 0


def test_a_generated_sequence_records_its_readout(tmp_path):
    from stella_bench.generators.dataset_gen import generate_dataset

    from stella_bench import open_sequence

    tiny = {"width_px": 64, "height_px": 48, "n_particles": 6, "n_particles_spread": 0, "duration_s": 0.03}
    for name, readout in (
        ("off", {}),
        ("slow", {"readout": True, "readout_rate_eps": 5e4, "readout_queue_events": 32}),
    ):
        out = tmp_path / name
        generate_dataset("abc-ci", out, n_sequences=1, overrides={**tiny, **readout}, progress=False)
        with open_sequence(out / "seq_000.h5") as seq:
            attrs, events = seq.attrs, seq.events()
        assert attrs["row_timestamp_ratio"] == pytest.approx(row_timestamp_ratio(events))
        if readout:
            assert attrs["readout_lost_events"] > 0 and attrs["row_timestamp_ratio"] < 0.9
        else:
            assert "readout_lost_events" not in attrs and attrs["row_timestamp_ratio"] > 0.9


def test_on_a_disc_rate_sweep_the_ratio_falls_and_losses_appear():
    from scenes import SMALL_DISC
    from stella_bench.generators.params import resolve_params
    from stella_bench.generators.sequence_gen import generate_sequence

    ratios, losses = [], []
    slow = {"readout": True, "readout_rate_eps": 20e6}  # far below the EVK4's: saturates this small disc
    for rate_hz in (2.5, 10.0, 49.5):  # the same disc, faster: more events per row and us
        params = resolve_params({**SMALL_DISC, "disc_rate_hz": rate_hz, "duration_s": 0.004, **slow})
        _, _, attrs, _, _ = generate_sequence(params, np.random.SeedSequence(2))
        ratios.append(attrs["row_timestamp_ratio"])
        losses.append(attrs["readout_lost_events"])
    assert ratios == sorted(ratios, reverse=True) and ratios[0] > 0.9 and ratios[-1] < 0.2
    assert losses[0] == 0 and losses[-1] > losses[1]
