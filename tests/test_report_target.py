"""The report's time to a target error: the time after which the running
error stays below the target, and a flag for runs that cross it twice."""

import pytest

from clrender.report import metrics


def test_a_dip_below_the_target_does_not_count():
    t = [1.0, 2.0, 4.0, 8.0, 16.0]
    v = [4.0, 0.5, 3.0, 2.0, 0.5]          # a firefly at pass 3 after an early dip
    seconds, how = metrics.time_to_reach(t, v, 1.0)
    # Between passes 4 (2.0 at 8 s) and 5 (0.5 at 16 s), in log-log: 2^(3 + 1/2) s.
    assert how == "measured" and seconds == pytest.approx(2.0 ** 3.5)
    assert metrics.target_crossings(v, 1.0) == 2


def test_still_above_at_the_end_is_extrapolated():
    seconds, how = metrics.time_to_reach([1.0, 2.0], [0.5, 2.0], 1.0)
    assert how == "extrapolated" and seconds == pytest.approx(4.0)
    assert metrics.target_crossings([0.5, 2.0], 1.0) == 1


def test_below_from_the_start():
    assert metrics.time_to_reach([1.0, 2.0], [0.5, 0.25], 1.0) == (1.0, "measured")
    assert metrics.target_crossings([0.5, 0.25], 1.0) == 1
    assert metrics.target_crossings([2.0, 1.5], 1.0) == 0
