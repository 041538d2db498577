"""DAgger's β schedule, value by value: defaults, both kinds, the cutoff's boundary, the clip at 1, refusals."""

import pytest

from dexvil.algos.beta import SCHEDULES, BetaSchedule


def test_defaults_are_the_authors_schedule():
    schedule = BetaSchedule()
    assert (schedule.beta0, schedule.decay, schedule.kind, schedule.cutoff) == (1.0, 0.2, "exponential", 0.01)
    assert SCHEDULES == ("exponential", "linear")


def test_exponential_values_and_cutoff():
    schedule = BetaSchedule(beta0=0.8, decay=0.5)
    assert [schedule.beta(k) for k in range(8)] == [0.8, 0.4, 0.2, 0.1, 0.05, 0.025, 0.0125, 0.0]  # 0.00625 < 0.01
    assert BetaSchedule(beta0=0.6, decay=1.0).beta(5) == 0.6  # decay 1: constant
    assert BetaSchedule(beta0=0.7, decay=0.0).beta(0) == 0.7 and BetaSchedule(beta0=0.7, decay=0.0).beta(1) == 0.0


def test_a_value_equal_to_the_cutoff_is_kept_and_one_below_is_zero():
    schedule = BetaSchedule(beta0=0.5, decay=0.5, cutoff=0.25)
    assert [schedule.beta(k) for k in range(3)] == [0.5, 0.25, 0.0]
    linear = BetaSchedule(beta0=0.5, decay=0.25, kind="linear", cutoff=0.25)
    assert [linear.beta(k) for k in range(3)] == [0.5, 0.25, 0.0]


def test_values_above_one_are_clipped():
    schedule = BetaSchedule(beta0=0.5, decay=3.0)
    assert [schedule.beta(k) for k in range(3)] == [0.5, 1.0, 1.0]
    assert BetaSchedule(beta0=1.0, decay=0.5, kind="linear").beta(-1) == 1.0


def test_linear_values():
    schedule = BetaSchedule(beta0=1.0, decay=0.25, kind="linear")
    assert [schedule.beta(k) for k in range(6)] == [1.0, 0.75, 0.5, 0.25, 0.0, 0.0]
    assert BetaSchedule(beta0=0.5, decay=0.0, kind="linear").beta(9) == 0.5


@pytest.mark.parametrize("beta0, decay", [(0.0, 0.0), (1.0, 0.0), (0.0, 5.0), (1.0, 2.0)])
def test_edges_of_the_valid_range_are_accepted(beta0, decay):
    assert BetaSchedule(beta0=beta0, decay=decay).beta0 == beta0


@pytest.mark.parametrize("beta0, decay", [(-0.01, 0.2), (1.01, 0.2), (0.5, -0.01), (2.0, -1.0)])
def test_out_of_range_values_are_refused(beta0, decay):
    with pytest.raises(ValueError, match=r"^β0 must lie in \[0, 1\] and the decay be >= 0, got "):
        BetaSchedule(beta0=beta0, decay=decay)


def test_unknown_kind_is_refused_with_the_choices():
    with pytest.raises(ValueError, match=r"^Unknown β schedule 'cosine': choose one of exponential, linear\.$"):
        BetaSchedule(kind="cosine")
