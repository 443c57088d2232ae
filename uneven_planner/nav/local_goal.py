"""Where to plan to next: the goal, or the observed, safe point nearest to it in the patch.

The planner models the terrain over the patch around the robot and keeps the trajectory in
the region of ``core.planner.goal_aligned_problem``, which reaches ``reach`` metres from the
patch centre in any direction. The goal is the local goal when it lies within that reach, on
observed ground (every coverage cell within the vehicle's reach holds points, and
``min_goal_coverage`` of the disc of ``goal_check_radius`` around it: an unobserved cell next
to observed ones may be the hidden wall of a pit), and
the robot can stand there: at rest, for the heading it arrives with (or 30 deg either side),
the tip-over margin is at least ``min_tipover_deg`` and the four-wheel residual at most
``max_residual_m`` on the fit (the planner's own pose model, not a slope limit), both there
and ``STOP_ROOM_M`` further along that heading (a robot braking at its plan's end may roll
a little past it), neither pose's footprint meeting a hidden drop (``nav.occlusion``: ground
the LiDAR had in view but never hit beside observed ground well below the fit, such as a
pit's near wall, which the fit bridges with a gentle slope), and the fit follows the observed
ground there to ``max_misfit_m`` (a steep wall it smooths over is no place to stand).
Otherwise the local goal is the coverage cell nearest to the goal that passes the same tests,
is ``min_progress`` closer to the goal than the start and has no wheel on hidden ground at
either pose, not a point on the straight ray: behind a hill or a ditch the ray's last observed
point is on its near flank. Nearest and closer are by the route's cost-to-go where a route
(``nav.route``) is given, which also keeps to points the robot reaches in a straight line
about as cheaply as by the route (the goal itself included): where the way bends round a
ridge or a trench longer than the patch, the local goal lies on the way round, not at the
hazard's near edge. Without a route, by the straight distance. Hidden ground is no hazard by
itself (the far side of a smooth crest is hidden until the robot is on it), so it does not make
the goal unsafe; but a point the planner picks for itself keeps off it, or local goals go round
a drop's mask to a pit's side walls, which the fit bridges too. A goal that is observed but
fails the standing test is reported unsafe, and the robot heads for the closest safe point
instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from uneven_planner.nav.coverage import CoverageGrid
from uneven_planner.nav.route import RouteField

CANDIDATES = 32  # goal + nearest cells judged per cycle (a fixed shape: compiled once)
YAW_OFFSETS = np.radians([0.0, 30.0, -30.0])
STOP_ROOM_M = 0.5  # the pose this far past a local goal, along the heading, must stand too

# judge(x (M,), y (M,), yaw (M,)) -> (smallest margin deg (M,), residual m (M,)) at rest.
Judge = Callable[[np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
# blocked((M, 2) points, (M,) yaws) -> two (M,) arrays: whether the vehicle at each pose
# meets a hidden drop, and whether a wheel there stands on hidden ground (never hit).
Blocked = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class LocalGoal:
    """The choice of one cycle.

    Attributes:
        point: where to plan to (odom x, y), or None when nowhere qualifies.
        final: whether ``point`` is the goal itself.
        goal_unsafe: why the observed goal cannot be stood on, or None.
        goal_observed: whether the goal lies within reach on observed ground.
        message: why there is no point (when ``point`` is None).
        creep: whether ``point`` is the start lane's exit (``nav.start_lane``), planned to
            from scratch, not from the last plan.
    """

    point: Optional[np.ndarray]
    final: bool
    goal_unsafe: Optional[str] = None
    goal_observed: bool = False
    message: str = ''
    creep: bool = False


def _poses(points: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the rest poses judged per point: (P*Y, 2) there, ``STOP_ROOM_M`` past, yaws."""
    travel = points - start
    heading = np.arctan2(travel[:, 1], travel[:, 0])
    yaws = (heading[:, None] + YAW_OFFSETS[None, :]).reshape(-1)
    at = np.repeat(points, len(YAW_OFFSETS), axis=0)
    past = at + STOP_ROOM_M * np.column_stack([np.cos(yaws), np.sin(yaws)])
    return at, past, yaws


def _unblocked(blocked: Optional[Blocked], points: np.ndarray, start: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """Return, per point and yaw (P, Y), whether both poses keep off a drop, off hidden ground."""
    shape = (2, len(points), len(YAW_OFFSETS))
    if blocked is None:
        return np.ones(shape[1:], dtype=bool), np.ones(shape[1:], dtype=bool)
    at, past, yaws = _poses(points, start)
    drop, hidden = blocked(np.vstack([at, past]), np.tile(yaws, 2))
    return (~np.asarray(drop).reshape(shape).any(axis=0),
            ~np.asarray(hidden).reshape(shape).any(axis=0))


def choose_local_goal(start: np.ndarray, goal: np.ndarray, coverage: CoverageGrid,
                      reach: float, judge: Judge, goal_check_radius: float,
                      min_goal_coverage: float, min_progress: float, min_tipover_deg: float,
                      max_residual_m: float, max_misfit_m: float = np.inf,
                      footprint: float = 0.5, blocked: Optional[Blocked] = None,
                      route: Optional[RouteField] = None) -> LocalGoal:
    """Return the local goal of a cycle planned from ``start`` (see the module docstring).

    Points where the terrain model misses the observed ground by more than ``max_misfit_m``
    within ``goal_check_radius`` (``CoverageGrid.add_misfit``) cannot be stood on either, nor
    points with an unobserved cell within ``footprint`` (the vehicle's reach).
    """
    start = np.asarray(start, dtype=float)[:2]
    goal = np.asarray(goal, dtype=float)[:2]
    center = coverage.center
    direct_goal = route is None or bool(route.direct(goal[None])[0])
    observed = (np.hypot(*(goal - center)) <= reach
                and coverage.fraction(goal, footprint) >= 1.0
                and coverage.fraction(goal, goal_check_radius) >= min_goal_coverage)
    centres = coverage.centres().reshape(-1, 2)
    if route is None:
        left = np.hypot(centres[:, 0] - goal[0], centres[:, 1] - goal[1])
        from_start = np.hypot(*(start - goal))
    else:
        left = route.to_goal(centres)
        from_start = float(route.to_goal(start[None])[0])
    usable = ((np.hypot(centres[:, 0] - center[0], centres[:, 1] - center[1]) <= reach)
              & (coverage.fraction_map(footprint).reshape(-1) >= 1.0)
              & (coverage.fraction_map(goal_check_radius).reshape(-1) >= min_goal_coverage)
              & (coverage.misfit_map(goal_check_radius).reshape(-1) <= max_misfit_m)
              & (left <= from_start - min_progress))
    if route is not None:
        usable[usable] = route.direct(centres[usable])
    clear, seen = _unblocked(blocked, np.vstack([goal[None], centres[usable]]), start)
    seen[0] = True  # the goal itself may lie on hidden ground; only a drop rules it out
    # Shortlist cells with a clear heading before judging (a fixed number of) them.
    cells = np.flatnonzero(usable)
    ok = (clear[1:] & seen[1:]).any(axis=1)
    pick = np.flatnonzero(ok)[np.argsort(left[cells[ok]], kind='stable')][:CANDIDATES - 1]
    order = cells[pick]
    rows = np.concatenate([[0], 1 + pick, np.zeros(CANDIDATES - 1 - pick.size, dtype=int)])
    clear, seen = clear[rows], seen[rows]
    points = np.vstack([goal[None], centres[order]])
    valid = np.zeros(CANDIDATES, dtype=bool)
    valid[0] = observed
    valid[1:1 + order.size] = True
    points = np.vstack([points, np.repeat(goal[None], CANDIDATES - len(points), axis=0)])
    at, past, yaws = _poses(points, start)
    margin, residual = judge(np.concatenate([at[:, 0], past[:, 0]]),
                             np.concatenate([at[:, 1], past[:, 1]]), np.tile(yaws, 2))
    # The worse of the two poses, per candidate and yaw.
    margin = np.asarray(margin).reshape(2, CANDIDATES, -1).min(axis=0)
    residual = np.asarray(residual).reshape(2, CANDIDATES, -1).max(axis=0)
    stands = np.any((margin >= min_tipover_deg) & (residual <= max_residual_m) & clear & seen,
                    axis=1)
    misfit = float(coverage.misfit_at(goal[None], goal_check_radius)[0])
    if observed and stands[0] and misfit <= max_misfit_m and direct_goal:
        return LocalGoal(goal, True, goal_observed=True)
    unsafe = None
    if observed and misfit > max_misfit_m:
        unsafe = (f'the goal is unsafe to stand on: the terrain model misses the ground there '
                  f'by {100 * misfit:.0f} cm (limit {100 * max_misfit_m:g}): too steep or '
                  'rough')
    elif observed and not clear[0].any():
        unsafe = (f'the goal is unsafe to stop at: standing there or {STOP_ROOM_M:g} m past it '
                  'meets a hidden drop (ground the LiDAR never hit beside ground well below '
                  'the terrain model)')
    elif observed and not stands[0]:  # not only off the route's straight way
        best = int(np.argmax(np.where(clear[0], margin[0], -np.inf)))
        unsafe = (f'the goal is unsafe to stop at (standing there or {STOP_ROOM_M:g} m past '
                  f'it): tip-over margin {margin[0, best]:.1f} deg '
                  f'(limit {min_tipover_deg:g}), four-wheel residual '
                  f'{100 * residual[0, best]:.1f} cm (limit {100 * max_residual_m:g})')
    safe = np.flatnonzero(valid[1:] & stands[1:])
    if safe.size:
        return LocalGoal(points[1 + safe[0]], False, goal_unsafe=unsafe, goal_observed=observed)
    return LocalGoal(None, False, goal_unsafe=unsafe, goal_observed=observed,
                     message='no observed ground safe to stand on closer to the goal inside '
                             'the patch')
