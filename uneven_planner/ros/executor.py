"""The executor this package's processes spin on: rclpy's EventsExecutor where it exists.

Measured on the 2-core machines here (rclpy 7.1.6), a node taking ~95 Odometry messages a
second in callbacks that do nothing spent 12 % of a core in ``SingleThreadedExecutor``
(which rebuilds its wait set in Python for every callback) and 5 % in ``EventsExecutor``
(C++). Jazzy's rclpy has it in ``rclpy.experimental`` from 7.1.4 (April 2025); an older
install spins on ``SingleThreadedExecutor``. Both run every callback on the spinning thread,
one at a time.
"""

from __future__ import annotations

from typing import Optional

import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor

try:
    from rclpy.experimental import EventsExecutor
except ImportError:  # rclpy before 7.1.4
    EventsExecutor = None


def make_executor(context: Optional[rclpy.Context] = None) -> Executor:
    """Return a single-threaded executor for ``context`` (None: the default context)."""
    if EventsExecutor is not None:
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)
