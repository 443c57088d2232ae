"""When the next planning cycle is due: a fixed rate in ROS time, as a ROS timer keeps it."""

from __future__ import annotations

from typing import Optional


def cycle_due(last_start: float, now: float, period: float) -> Optional[float]:
    """Return the start time to record for a cycle due at ``now``, or None if none is due.

    Cycles keep the phase of the first (each starts one ``period`` after the previous one was
    due), so neither the polling delay nor a cycle's own duration stretches the period. After
    a stall of more than a period the phase restarts at ``now``: no burst of late cycles.
    ``last_start`` is -inf before the first cycle.
    """
    due = last_start + period
    if now < due:
        return None
    return due if now - due < period else now
