"""The baseline's A*: straight on free ground, around a lethal wall, a clean failure boxed in."""

import math

import numpy as np
from uneven_planner.nav.baseline.astar import search
from uneven_planner.nav.baseline.costmap import LETHAL


def _length(cells):
    return float(np.hypot(*np.diff(cells, axis=0).T).sum())


def test_free_ground_gives_the_straight_line():
    cost = np.zeros((40, 40))
    found = search(cost, (20, 5), (20.0, 35.0))
    assert found.reaches_goal_cell and found.reason == ''
    assert _length(found.cells) == 30.0
    assert np.all(found.cells[:, 0] == 20)


def test_a_lethal_wall_is_walked_around_without_cutting_its_corner():
    cost = np.zeros((40, 40))
    cost[:30, 20] = LETHAL
    found = search(cost, (10, 5), (10.0, 35.0))
    assert found.reaches_goal_cell
    assert not np.any(cost[found.cells[:, 0], found.cells[:, 1]] >= LETHAL)
    assert found.cells[:, 0].max() >= 30


def test_cost_bends_the_path_and_unknown_ground_follows_allow_unknown():
    cost = np.zeros((30, 30))
    cost[5:25, 15] = 0.9
    straight = search(cost, (15, 2), (15.0, 28.0), weight=0.0)
    bent = search(cost, (15, 2), (15.0, 28.0), weight=10.0)
    assert _length(straight.cells) < _length(bent.cells)
    unknown = np.zeros((30, 30))
    unknown[:, 15] = np.nan
    assert search(unknown, (15, 2), (15.0, 28.0), allow_unknown=True).reaches_goal_cell
    assert not search(unknown, (15, 2), (15.0, 28.0), allow_unknown=False).reaches_goal_cell


def test_boxed_in_fails_cleanly():
    cost = np.zeros((30, 30))
    yy, xx = np.mgrid[:30, :30]
    ring = np.abs(np.hypot(yy - 15, xx - 15) - 6) < 1.0
    cost[ring] = LETHAL
    found = search(cost, (15, 15), (15.0, 28.0))
    assert not found.reaches_goal_cell and found.expanded < 200  # only the inside explored
    end = tuple(found.cells[-1])  # as near to the goal as the box allows ...
    assert end[1] > 15 and cost[end] < LETHAL
    again = search(cost, end, (15.0, 28.0))
    assert again.cells is None and again.reason == 'no_progress'  # ... and no farther
    walled = np.full((30, 30), LETHAL)
    assert search(walled, (15, 15), (15.0, 28.0)).reason == 'no_target'


def test_a_goal_off_the_grid_or_behind_a_wall_is_approached_as_near_as_possible():
    cost = np.zeros((30, 30))
    off = search(cost, (15, 2), (15.0, 100.0))
    assert not off.reaches_goal_cell and tuple(off.cells[-1]) == (15, 29)
    walled = np.zeros((30, 30))
    walled[:, 20] = LETHAL
    near = search(walled, (15, 2), (15.0, 28.0))
    assert near.cells is not None and not near.reaches_goal_cell
    assert near.cells[-1, 1] == 19
    assert math.isclose(near.cells[-1, 0], 15)


def test_a_robot_on_a_lethal_cell_may_leave_it_nearby_only():
    cost = np.zeros((30, 30))
    cost[10:20, 10:20] = LETHAL  # the robot stands in the middle of a lethal patch
    assert search(cost, (15, 15), (15.0, 28.0), escape_cells=1.0).cells is None
    found = search(cost, (15, 15), (15.0, 28.0), escape_cells=6.0)
    assert found.reaches_goal_cell
    assert np.all(cost[found.cells[5:, 0], found.cells[5:, 1]] < LETHAL)  # straight out
