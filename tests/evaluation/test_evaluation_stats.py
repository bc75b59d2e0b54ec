"""Confidence intervals: Wilson for success rates, the seeded bootstrap for bounded metrics; the
exact sign test of two policies on the same episodes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from evaluation.intervals import mean_interval, proportion_interval, sign_test


def test_bootstrap_interval_of_known_values_is_deterministic() -> None:
    mean, low, high = mean_interval([1.0, 2.0, 3.0, 4.0])
    assert mean == 2.5 and 1.0 <= low < 2.5 < high <= 4.0
    assert mean_interval([1.0, 2.0, 3.0, 4.0]) == (mean, low, high)  # a fixed seed: the same interval
    assert mean_interval([0.1, 0.1, 0.1]) == (0.1, 0.1, 0.1)  # no rounding dust outside the values
    with pytest.raises(ValueError):
        mean_interval([])


def test_one_value_has_no_interval() -> None:
    assert mean_interval([7.0]) == (7.0, None, None)


def test_bounded_metrics_keep_their_bounds_where_student_t_did_not() -> None:
    # Skewed costs: one deadlocked episode among nine short ones (Student-t: low -103.7).
    costs = [20.0] * 9 + [1000.0]
    mean, low, high = mean_interval(costs)
    assert mean == 118.0 and 20.0 <= low < mean < high <= 1000.0
    # ISR near 1 (Student-t: high 1.10).
    isr = [1.0] * 9 + [0.2]
    mean, low, high = mean_interval(isr)
    assert 0.2 <= low < mean < high <= 1.0


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=2, max_size=60))
def test_bootstrap_interval_stays_inside_the_observed_values(values: list[float]) -> None:
    mean, low, high = mean_interval(values)
    assert 0.0 <= min(values) <= low <= mean <= high <= max(values) <= 1.0


def test_wilson_interval_of_known_values() -> None:
    assert proportion_interval(5, 10) == pytest.approx((0.5, 0.2366, 0.7634), abs=1e-4)
    rate, low, high = proportion_interval(10, 10)
    assert rate == 1.0 and high == 1.0 and low == pytest.approx(0.7225, abs=1e-4)
    rate, low, high = proportion_interval(0, 10)
    assert rate == 0.0 and low == 0.0 and high == pytest.approx(0.2775, abs=1e-4)
    with pytest.raises(ValueError):
        proportion_interval(3, 2)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 400).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_interval_holds_the_rate_inside_zero_one(case: tuple[int, int]) -> None:
    successes, n = case
    rate, low, high = proportion_interval(successes, n)
    assert 0.0 <= low <= rate <= high <= 1.0


def test_intervals_cover_the_true_value_about_95_percent_of_the_time() -> None:
    rng = np.random.default_rng(0)
    # The percentile bootstrap runs a little narrow at small n (about 93% at 30 values).
    means = [mean_interval(list(rng.normal(3.0, 2.0, size=30))) for _ in range(1000)]
    covered = np.mean([low <= 3.0 <= high for _, low, high in means])
    assert 0.91 <= covered <= 0.97
    rates = [proportion_interval(int(rng.binomial(40, 0.7)), 40) for _ in range(4000)]
    covered = np.mean([low <= 0.7 <= high for _, low, high in rates])
    assert covered == pytest.approx(0.95, abs=0.025)


def test_sign_test_of_known_counts() -> None:
    assert sign_test(8, 0) == 2 / 2**8  # all 8 discordant episodes one way
    assert sign_test(10, 2) == pytest.approx(2 * (1 + 12 + 66) / 2**12)
    assert sign_test(2, 10) == sign_test(10, 2)
    assert sign_test(5, 5) == 1.0 and sign_test(0, 0) == 1.0  # no evidence either way
    assert sign_test(15, 5) == pytest.approx(0.04139, abs=1e-5)  # R: binom.test(15, 20)$p.value
    with pytest.raises(ValueError):
        sign_test(-1, 3)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 60), st.integers(0, 60))
def test_sign_test_is_a_probability_that_falls_as_the_split_grows_lopsided(wins: int, losses: int) -> None:
    p = sign_test(wins, losses)
    assert 0.0 < p <= 1.0
    assert sign_test(wins + 1, losses) <= p or wins < losses  # one more win for the leader: stronger
