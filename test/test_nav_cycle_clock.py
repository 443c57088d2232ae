"""The planning cycles' fixed rate: late polls do not stretch the period, stalls no burst."""

import math

from hypothesis import given, strategies as st
from uneven_planner.nav.cycle_clock import cycle_due


def test_the_first_cycle_starts_at_once_and_none_is_due_before_a_period():
    assert cycle_due(-math.inf, 12.3, 0.5) == 12.3
    assert cycle_due(12.3, 12.79, 0.5) is None


@given(st.lists(st.floats(0.0, 0.3), min_size=20, max_size=60))
def test_polling_late_keeps_the_rate(delays):
    """Polls every 0.05 s, each cycle taking up to 0.3 s: 2 cycles per second, exactly."""
    now, last, starts = 0.0, -math.inf, []
    for delay in delays:
        while (start := cycle_due(last, now, 0.5)) is None:
            now += 0.05
        last = start
        starts.append(start)
        now += delay  # the cycle's own duration
    assert starts == [starts[0] + 0.5 * i for i in range(len(starts))]


def test_a_stall_restarts_the_phase_without_a_burst():
    assert cycle_due(10.0, 10.7, 0.5) == 10.5  # late by 0.2 s: keeps the phase
    assert cycle_due(10.0, 11.6, 0.5) == 11.6  # late by more than a period: restarts
    assert cycle_due(11.6, 11.7, 0.5) is None
