"""No silent waits: progress towards the goal over time, recovery, then a named outcome.

Whatever holds the robot back (an unsafe plan, an unobserved goal, wheels spinning on a
slope), ``ProgressMonitor`` sees the distance to the goal stop shrinking. The distance is the
route's cost-to-go (``nav.route``) or the straight line; as the route changes with the map,
every point the robot has stood on for this goal (kept every ``min_progress_m / 2``) is judged
again on each cycle's route and the best of them is the one to beat, so a way round that grows
longer when a hazard comes into view is not taken for a stall, nor a shorter one for progress,
nor a route that flips between two ways round for progress along each in turn (a run whose
local goals flipped between two ways round a ridge for 100 s ended in the run's timeout, not
a named outcome, when only the point best on an earlier route was kept: the reading of its
log, not traced cycle by cycle). The price: driving back over ground already driven is no
progress, so a dead end the route leaves by the way it came counts against ``stuck_time_s``
until the robot passes its best point on the new route. After
``stuck_time_s`` without ``min_progress_m`` of progress it asks for a recovery (the
planner backs off and re-plans), up to ``recoveries`` times, and then gives the goal up, so
a run ends with a named outcome before its timeout.
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

# to_goal((M, 2) points) -> (M,) distance to the goal (the route's cost-to-go, or straight).
ToGoal = Callable[[np.ndarray], np.ndarray]


class ProgressMonitor:
    """Where the robot has stood for this goal, and when it last got closer than all of it."""

    def __init__(self, stuck_time_s: float, min_progress_m: float, recoveries: int) -> None:
        """Give up after ``recoveries`` recoveries, each after ``stuck_time_s`` idle."""
        if not (stuck_time_s > 0.0 and min_progress_m > 0.0 and recoveries >= 0):
            raise ValueError('need stuck_time_s > 0, min_progress_m > 0 and recoveries >= 0')
        self.stuck_time_s = float(stuck_time_s)
        self.min_progress_m = float(min_progress_m)
        self.recoveries = int(recoveries)
        self.reset(-math.inf)

    def reset(self, now: float) -> None:
        """Start afresh (a new goal) at ``now``."""
        self._visited = np.zeros((0, 2))
        self._since = float(now)
        self._left = self.recoveries

    @property
    def used(self) -> int:
        """Return the recoveries asked for since the last reset (the goal's back-offs)."""
        return self.recoveries - self._left

    def hold(self, now: float) -> None:
        """Restart the clock without a verdict (a recovery manoeuvre is under way)."""
        self._since = float(now)

    def pause(self, seconds: float) -> None:
        """Take ``seconds`` off the clock (time without planning, as while stopped)."""
        self._since += max(float(seconds), 0.0)

    def update(self, now: float, robot: np.ndarray, to_goal: ToGoal) -> str:
        """Return 'ok', 'recover' or 'give_up' for the robot at (x, y) ``robot`` at ``now``."""
        if not math.isfinite(self._since):
            self._since = float(now)
        robot = np.asarray(robot, dtype=float)[:2]
        distance = np.asarray(to_goal(np.vstack([robot, self._visited])), dtype=float)
        best = float(distance[1:].min(initial=math.inf))
        gap = math.inf if not len(self._visited) else float(
            np.hypot(*(self._visited[-1] - robot)))
        if gap >= self.min_progress_m / 2.0 or distance[0] < best:
            self._visited = np.vstack([self._visited, robot])
        if distance[0] < best - self.min_progress_m:
            self._since = float(now)
            return 'ok'
        if now - self._since <= self.stuck_time_s:
            return 'ok'
        if self._left > 0:
            self._left -= 1
            self._since = float(now)
            return 'recover'
        return 'give_up'
