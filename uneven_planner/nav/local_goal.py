"""Where to plan to next: the goal if the terrain patch reaches it, else a point towards it.

The planner models the terrain over a patch of radius ``patch_radius`` around the robot and
keeps the trajectory inside it, so a far goal is replaced by the point on the straight line
towards it at ``patch_radius - margin``; replanning as the robot moves walks it to the goal.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np


def choose_local_goal(robot_xy: Sequence[float], goal_xy: Sequence[float],
                      patch_radius: float, margin: float,
                      inside: Callable[[np.ndarray], bool] | None = None,
                      step: float = 0.1) -> tuple[np.ndarray, bool]:
    """Return ``(local_goal_xy, is_final)``; ``is_final`` is True when it is the goal itself.

    ``inside(xy)`` optionally says whether a point is usable (observed by the map, inside the
    terrain's known area); the candidate is then pulled back towards the robot along the ray,
    ``step`` metres at a time, until it is. If no point of the ray is usable the robot's own
    position comes back (not final): there is nowhere known to go, so hold.
    """
    robot = np.asarray(robot_xy, dtype=float)[:2]
    goal = np.asarray(goal_xy, dtype=float)[:2]
    reach = float(patch_radius) - float(margin)
    if not (np.all(np.isfinite(robot)) and np.all(np.isfinite(goal))):
        raise ValueError('robot and goal positions must be finite')
    if not np.isfinite(reach) or reach <= 0.0 or margin < 0.0:
        raise ValueError(f'need patch_radius > margin >= 0, got {patch_radius}, {margin}')
    if not np.isfinite(step) or step <= 0.0:
        raise ValueError(f'step must be positive, got {step!r}')
    offset = goal - robot
    distance = float(np.hypot(offset[0], offset[1]))
    if distance <= reach:
        candidate, is_final = goal, True
    else:
        candidate, is_final = robot + offset * (reach / distance), False
    if inside is None or inside(candidate):
        return candidate, is_final
    length = min(distance, reach)
    for back in np.arange(step, length, step):
        point = robot + offset * ((length - back) / distance)
        if inside(point):
            return point, False
    return robot.copy(), False
