"""Local goal choice: the goal when it can be stood on, else the closest safe observed cell."""

import numpy as np

from uneven_planner.nav.coverage import CoverageGrid
from uneven_planner.nav.local_goal import CANDIDATES, choose_local_goal, STOP_ROOM_M


def _coverage(keep=lambda p: np.ones(len(p), dtype=bool)):
    xs = np.arange(-8.0, 8.0, 0.1) + 0.05
    gx, gy = np.meshgrid(xs, xs)
    points = np.column_stack([gx.ravel(), gy.ravel()])
    return CoverageGrid(points[keep(points)], (0.0, 0.0), 7.0, 0.5)


def _choose(goal, coverage, judge=None, start=(0.0, 0.0), blocked=None):
    calls = []

    def recording(x, y, yaw):
        calls.append(len(x))
        if judge is not None:
            return judge(x, y, yaw)
        return np.full(len(x), 40.0), np.zeros(len(x))

    local = choose_local_goal(np.asarray(start), np.asarray(goal), coverage, 6.0, recording,
                              1.0, 0.3, 0.25, 10.0, 0.08, blocked=blocked)
    assert calls == [6 * CANDIDATES]  # one fixed shape per cycle: at and past each point
    return local


def test_goal_within_reach_in_any_direction_is_final():
    for angle in np.radians([0.0, 37.0, 135.0, -100.0]):
        goal = 5.9 * np.array([np.cos(angle), np.sin(angle)])
        local = _choose(goal, _coverage())
        assert local.final and np.allclose(local.point, goal)


def test_far_goal_gives_the_observed_cell_nearest_to_it_at_the_patch_edge():
    local = _choose((20.0, 0.0), _coverage())
    assert not local.final and local.goal_unsafe is None
    assert 5.5 <= local.point[0] <= 6.0 and abs(local.point[1]) <= 0.5
    behind = _choose((-20.0, 5.0), _coverage())
    assert np.hypot(*behind.point) > 5.5 and behind.point[0] < -5.0


def test_unobserved_ground_is_avoided():
    local = _choose((20.0, 0.0), _coverage(lambda p: p[:, 0] < 2.0))
    assert local.point[0] < 2.5 and not local.goal_observed


def test_unsafe_goal_gives_the_closest_safe_point_and_says_why():
    def judge(x, y, yaw):  # nothing within 1 m of (3, 0) can be stood on
        bad = np.hypot(x - 3.0, y) < 1.0
        return np.where(bad, 5.0, 40.0), np.where(bad, 0.1, 0.0)

    local = _choose((3.0, 0.0), _coverage(), judge)
    assert not local.final and local.goal_observed
    assert 'tip-over margin 5.0' in local.goal_unsafe and 'residual 10.0 cm' in local.goal_unsafe
    assert 1.0 <= np.hypot(local.point[0] - 3.0, local.point[1]) <= 1.6
    there = _choose((3.0, 0.0), _coverage(), judge, start=local.point)
    assert there.point is None and there.goal_unsafe is not None  # nothing safe is closer


def test_a_local_goal_leaves_room_to_stop_short_of_unsafe_ground():
    def judge(x, y, yaw):  # a drop beyond x = 2.9
        bad = x > 2.9
        return np.where(bad, 5.0, 40.0), np.zeros(len(x))

    local = _choose((3.2, 0.0), _coverage(), judge)
    assert f'{STOP_ROOM_M:g} m past' in local.goal_unsafe
    # The cell centred at x = 2.75 stands, but rolling STOP_ROOM_M on from it does not.
    assert local.point[0] <= 2.9 - STOP_ROOM_M * np.cos(np.radians(30.0))
    assert local.point[0] >= 2.0


def test_a_local_goal_keeps_a_footprint_and_room_to_stop_off_a_hidden_drop():
    def blocked(xy, yaw):  # a pit's hidden wall beyond x = 2.9
        assert len(yaw) == len(xy)
        return np.asarray(xy)[:, 0] > 2.9, np.zeros(len(xy), dtype=bool)

    local = _choose((3.2, 0.0), _coverage(), blocked=blocked)
    assert 'hidden drop' in local.goal_unsafe and local.goal_observed
    assert 2.0 <= local.point[0] <= 2.9 - STOP_ROOM_M * np.cos(np.radians(30.0))


def test_hidden_ground_keeps_local_goals_off_it_but_leaves_the_goal_final():
    def blocked(xy, yaw):  # the hidden far side of a crest beyond x = 2.9, no drop
        return np.zeros(len(xy), dtype=bool), np.asarray(xy)[:, 0] > 2.9

    goal = _choose((3.2, 0.0), _coverage(), blocked=blocked)
    assert goal.final and goal.goal_unsafe is None
    local = _choose((20.0, 0.0), _coverage(), blocked=blocked)
    assert not local.final and local.goal_unsafe is None
    assert 2.0 <= local.point[0] <= 2.9  # (2.75, -2.75): arriving at -75 deg leaves room
