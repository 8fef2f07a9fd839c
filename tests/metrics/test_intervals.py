"""Bootstrap intervals: exact pooled order statistics under multiplicities, and intervals worked out
by hand for tiny cases."""

import numpy as np
import pytest
from builders import as_truth, linear_track
from stella_bench.metrics import evaluate
from stella_bench.metrics.evaluate import SequenceScores
from stella_bench.metrics.intervals import bootstrap_intervals, pooled_order_statistics


def scores_with_errors(xy):
    xy = np.asarray(xy, np.float32)
    return SequenceScores(metrics={}, stats={}, errors={"xy": xy, "u": xy * 10, "u_rel": xy / 100})


@pytest.mark.parametrize("q", [0, 10, 25, 50, 75, 97.5, 100])
def test_pooled_order_statistics_equal_numpy_on_the_repeated_concatenation(q):
    rng = np.random.default_rng(1)
    errors = [rng.exponential(1.0, size=n) for n in (7, 1, 12, 4)]
    m = rng.integers(0, 4, size=(20, 4))
    m[m.sum(axis=1) == 0, 0] = 1
    ours = pooled_order_statistics(errors, m, q)
    for b in range(len(m)):
        multiset = np.concatenate(
            [np.repeat(e[None], k, axis=0).ravel() for e, k in zip(errors, m[b], strict=True)]
        )
        assert ours[b] == pytest.approx(np.percentile(multiset, q), rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("q", [0, 25, 50, 62.5, 75, 100])
def test_pooled_order_statistics_with_ties_unused_and_empty_sequences_equal_numpy(q):
    # Few distinct values, so the value at the next rank is often the same one and sometimes the
    # next drawn one (a value of an undrawn sequence must be skipped); one sequence is empty.
    rng = np.random.default_rng(4)
    errors = [rng.integers(0, 4, size=n).astype(float) for n in (6, 0, 9, 3)]
    errors[3] += 10.0  # only in sequence 3: skipped where it is not drawn
    m = rng.integers(0, 3, size=(200, 4))
    m[(m * [6, 0, 9, 3]).sum(axis=1) == 0, 0] = 1
    ours = pooled_order_statistics(errors, m, q)
    for b in range(len(m)):
        multiset = np.concatenate([np.tile(e, k) for e, k in zip(errors, m[b], strict=True)])
        assert ours[b] == pytest.approx(np.percentile(multiset, q), rel=1e-12, abs=1e-15)


def test_an_interval_of_a_statistic_metric_by_hand():
    # t_covered: sequence A covers 10 of 20 true instants, B all 20. Resamples {A, A}, {A, B},
    # {B, B} (chances 1/4, 1/2, 1/4) pool 20/40, 30/40 and 40/40: the 95 % interval is [0.5, 1].
    gt = as_truth(linear_track(0, 20, u=100))
    a = evaluate(linear_track(0, 10, u=100), gt, peak_velocity_px_s=100.0)
    b = evaluate(linear_track(0, 20, u=100), gt, peak_velocity_px_s=100.0)
    assert (a.metrics["t_covered"], b.metrics["t_covered"]) == (0.5, 1.0)
    interval = bootstrap_intervals([a, b], metrics=["t_covered"], n_boot=2000, seed=1)["t_covered"]
    assert interval == (0.5, 1.0)


def test_only_the_wanted_metrics_are_resampled():
    scores = [scores_with_errors(np.arange(1, n + 1)) for n in (3, 8, 5)]
    assert set(bootstrap_intervals(scores, metrics=["medae_u_rel", "skew_xy"])) == {"medae_u_rel", "skew_xy"}
    # The skewness interval is formed from the same resampled median as medae_xy's.
    both = bootstrap_intervals(scores, metrics=["medae_xy", "skew_xy"], seed=2)
    assert both["skew_xy"] == bootstrap_intervals(scores, metrics=["skew_xy"], seed=2)["skew_xy"]
    assert both["medae_xy"] == bootstrap_intervals(scores, metrics=["medae_xy"], seed=2)["medae_xy"]


def test_the_order_statistic_table_names_what_error_metrics_returns():
    from stella_bench.metrics.evaluate import _ERROR_METRICS, error_metrics

    errors = {"xy": np.array([1.0, 2.0, 3.0, 10.0]), "u": np.array([4.0, 8.0]), "u_rel": np.array([0.5, 0.3])}
    values = error_metrics(errors)
    assert set(values) == set(_ERROR_METRICS)
    for name, (key, what) in _ERROR_METRICS.items():  # each entry is the statistic it names
        if what != "skew":
            assert values[name] == np.percentile(errors[key], what)


def test_one_sequence_gives_a_degenerate_interval_at_its_value():
    lo, hi = bootstrap_intervals([scores_with_errors([1.0, 2.0, 4.0])], metrics=["medae_xy"])["medae_xy"]
    assert lo == hi == 2.0


def test_two_sequences_interval_spans_both_when_either_may_be_drawn_twice():
    # Resamples {A, A}, {A, B}, {B, B} with chances 1/4, 1/2, 1/4: medians 1, (1 + 3) / 2 = 2, 3.
    a, b = scores_with_errors([1.0] * 5), scores_with_errors([3.0] * 5)
    intervals = bootstrap_intervals([a, b], metrics=["medae_xy", "medae_u_rel"], n_boot=2000, seed=3)
    assert intervals["medae_xy"] == (1.0, 3.0)
    assert intervals["medae_u_rel"] == pytest.approx((0.01, 0.03))


def test_the_same_seed_gives_the_same_interval_and_bad_arguments_are_named():
    scores = [scores_with_errors(np.arange(1, n + 1)) for n in (3, 8, 5)]
    assert bootstrap_intervals(scores, metrics=["medae_xy"], seed=7) == bootstrap_intervals(
        scores, metrics=["medae_xy"], seed=7
    )
    with pytest.raises(ValueError, match="unknown metric"):
        bootstrap_intervals(scores, metrics=["nope"])
    with pytest.raises(ValueError, match="level"):
        bootstrap_intervals(scores, level=1.5)
    with pytest.raises(ValueError, match="at least one"):
        bootstrap_intervals([])
