"""The route over the rolling map: cost-to-go round hazards, straight lines, what ranks by it."""

from hypothesis import given, settings, strategies as st
import numpy as np

from uneven_planner.nav.coverage import CoverageGrid
from uneven_planner.nav.local_goal import choose_local_goal
from uneven_planner.nav.progress import ProgressMonitor
from uneven_planner.nav.route import route_field, RouteConfig


def _map(height, half=12.0, known=lambda x, y: np.ones_like(x, dtype=bool)):
    """Map cell centres (0.1 m) and heights of ``height(x, y)`` over a square, where known."""
    xs = np.arange(-half, half, 0.1) + 0.05
    gx, gy = np.meshgrid(xs, xs)
    gx, gy = gx.ravel(), gy.ravel()
    keep = known(gx, gy)
    return np.column_stack([gx[keep], gy[keep], height(gx[keep], gy[keep])])


def _trench(x0=0.0, half_length=6.0, width=1.0, depth=0.5):
    """Flat ground with a trench across the way (x = x0), ``2 half_length`` m long in y."""
    def height(x, y):
        inside = (np.abs(x - x0) < 0.5 * width) & (np.abs(y) < half_length)
        return np.where(inside, -depth, 0.0)
    return height


def _flat(x, y):
    return np.zeros_like(x)


def test_on_open_ground_the_route_is_the_straight_line():
    route = route_field(_map(_flat), (-5.0, 0.0), (5.0, 1.0))
    straight = np.hypot(10.0, 1.0)
    assert straight <= route.to_goal(np.array([[-5.0, 0.0]]))[0] <= 1.09 * straight
    assert route.direct(np.array([[5.0, 1.0], [3.0, -3.0], [-2.0, 4.0]])).all()
    beyond = route_field(_map(_flat), (0.0, 0.0), (40.0, 0.0), RouteConfig(half_size=8.0))
    assert 40.0 <= beyond.to_goal(np.array([[0.0, 0.0]]))[0] <= 40.0 * 1.03  # past the window


@settings(max_examples=12, deadline=None)
@given(st.floats(-1.5, 1.5), st.floats(3.0, 7.0), st.floats(0.6, 1.4), st.floats(0.3, 0.6),
       st.floats(-2.0, 2.0))
def test_a_trench_across_the_way_is_gone_round(x0, half_length, width, depth, y_goal):
    height = _trench(x0, half_length, width, depth)
    start, goal = np.array([x0 - 4.0, 0.0]), np.array([x0 + 4.0, y_goal])
    route = route_field(_map(height), start, goal)
    # Round an end: at least the way to the trench's end and back, not the 8 m across.
    end = half_length + 1.0
    round_end = np.hypot(4.0, end) + np.hypot(4.0, end - y_goal)
    assert route.to_goal(start[None])[0] >= 0.9 * round_end
    across = np.array([[x0 + 1.5 + 0.5 * width, 0.0], goal])
    assert not route.direct(across).any()  # straight over the trench: not the way
    beside = np.array([[x0 - 2.5, 0.0], [x0 - 2.5, 3.0]])  # clear of its 1 m margin
    assert route.direct(beside).all()


def test_unobserved_ground_is_passable_but_dearer_than_observed():
    known = route_field(_map(_flat), (-5.0, 0.0), (5.0, 0.0))
    unseen = route_field(_map(_flat, known=lambda x, y: x < 0.0), (-5.0, 0.0), (5.0, 0.0))
    assert (known.to_goal(np.array([[-5.0, 0.0]]))[0]
            < unseen.to_goal(np.array([[-5.0, 0.0]]))[0] < np.inf)


def test_a_robot_inside_a_hazard_margin_still_has_a_way_out():
    height = _trench(0.0, 6.0, 1.0, 0.5)
    route = route_field(_map(height), (-0.8, 0.0), (-0.8, 8.0))  # 0.3 m from the rim
    out = np.array([[-2.0, 0.0], [-1.5, 1.0]])
    assert (route.from_start(out) < 5.0).all() and route.direct(out).all()


def test_the_local_goal_follows_the_route_round_a_trench_longer_than_the_patch():
    height = _trench(3.0, 8.0, 1.0, 0.5)
    points = _map(height)
    xs = np.arange(-8.0, 8.0, 0.1) + 0.05
    gx, gy = np.meshgrid(xs, xs)
    cells = np.column_stack([gx.ravel(), gy.ravel()])
    coverage = CoverageGrid(cells, (0.0, 0.0), 7.0, 0.5)

    def judge(x, y, yaw):  # nothing in or within 0.6 m of the trench stands
        bad = np.abs(x - 3.0) < 1.1
        return np.where(bad, -5.0, 40.0), np.zeros(len(x))

    def choose(route):
        return choose_local_goal(np.zeros(2), np.array([10.0, 0.0]), coverage, 6.0, judge,
                                 1.0, 0.3, 0.25, 10.0, 0.08, route=route)

    straight = choose(None)
    assert straight.point[0] > 4.0  # across the trench: the plan there would cross it
    routed = choose(route_field(points, (0.0, 0.0), (10.0, 0.0)))
    assert routed.point is not None and not routed.final
    assert abs(routed.point[1]) > 4.0 and routed.point[0] < 2.0  # heading for an end


def test_a_goal_across_a_trench_within_reach_is_not_planned_to_straight():
    height = _trench(2.0, 8.0, 1.0, 0.5)
    xs = np.arange(-8.0, 8.0, 0.1) + 0.05
    gx, gy = np.meshgrid(xs, xs)
    coverage = CoverageGrid(np.column_stack([gx.ravel(), gy.ravel()]), (0.0, 0.0), 7.0, 0.5)

    def judge(x, y, yaw):
        return np.full(len(x), 40.0), np.zeros(len(x))

    goal = np.array([4.0, 0.0])
    direct = choose_local_goal(np.zeros(2), goal, coverage, 6.0, judge, 1.0, 0.3, 0.25, 10.0,
                               0.08)
    assert direct.final
    routed = choose_local_goal(np.zeros(2), goal, coverage, 6.0, judge, 1.0, 0.3, 0.25, 10.0,
                               0.08, route=route_field(_map(height), (0.0, 0.0), goal))
    assert not routed.final and abs(routed.point[1]) > 3.0
    assert routed.goal_unsafe is None  # safe to stand on, only not straight ahead


def test_progress_is_judged_on_the_latest_route():
    monitor = ProgressMonitor(stuck_time_s=5.0, min_progress_m=0.3, recoveries=0)
    goal = np.array([10.0, 0.0])

    def straight(points):
        return np.hypot(*(np.asarray(points) - goal).T)

    def longer(points):  # a hazard came into view: every way is 6 m longer
        return straight(points) + 6.0

    assert monitor.update(0.0, np.array([0.0, 0.0]), straight) == 'ok'
    assert monitor.update(4.0, np.array([1.0, 0.0]), longer) == 'ok'  # progress on the new route
    assert monitor.update(8.0, np.array([1.1, 0.0]), longer) == 'ok'  # 4 s since
    assert monitor.update(9.5, np.array([1.1, 0.0]), longer) == 'give_up'


def test_a_route_flipping_between_two_ways_round_is_no_progress_along_each_in_turn():
    monitor = ProgressMonitor(stuck_time_s=5.0, min_progress_m=0.3, recoveries=0)
    goal = np.array([10.0, 0.0])

    def way(waypoint):  # the route round one end of a ridge across x = 0
        waypoint = np.asarray(waypoint, dtype=float)
        return lambda points: (np.hypot(*(np.asarray(points) - waypoint).T)
                               + float(np.hypot(*(goal - waypoint))))

    north, south = way((0.0, 5.0)), way((0.0, -5.0))
    drive = [((0.0, y), north) for y in (0.0, 1.0, 2.0, 3.0)]
    drive += [((0.0, y), south) for y in (1.0, -1.0, -2.0, -3.0)]  # new ground south
    verdicts = [monitor.update(float(t), np.array(xy), route) for t, (xy, route) in
                enumerate(drive)]
    assert verdicts == ['ok'] * 8
    back_and_forth = [((0.0, y), north) for y in (-1.0, 1.0, 3.0)]
    back_and_forth += [((0.0, y), south) for y in (1.0, -1.0, -3.0)]
    verdicts = [monitor.update(float(t), np.array(xy), route) for t, (xy, route) in
                enumerate(back_and_forth, start=8)]
    assert verdicts == ['ok'] * 5 + ['give_up']  # nothing new since t = 7: 13 - 7 > 5 s


def test_the_route_keeps_off_hidden_drops_the_heights_do_not_show():
    # Level ground, but a hidden drop found across the way: the route goes round it.
    drop = np.column_stack([np.full(61, 2.0), np.linspace(-6.0, 6.0, 61)])
    plain = route_field(_map(_flat), (-2.0, 0.0), (6.0, 0.0))
    routed = route_field(_map(_flat), (-2.0, 0.0), (6.0, 0.0), hazards=drop)
    start = np.array([[-2.0, 0.0]])
    assert routed.to_goal(start)[0] > plain.to_goal(start)[0] + 5.0
    assert not routed.direct(np.array([[4.0, 0.0]]))[0] and plain.direct(np.array([[4.0, 0.0]]))[0]


def test_the_route_path_runs_from_the_robot_down_to_the_goal_round_the_trench():
    route = route_field(_map(_trench(0.0, 6.0, 1.0, 0.5)), (-4.0, 0.0), (4.0, 0.0))
    path = route.path()
    assert np.hypot(*(path[0] - (-4.0, 0.0))) < 0.2 and np.hypot(*(path[-1] - (4.0, 0.0))) < 0.2
    assert np.all(np.diff(route.to_goal(path)) < 0.0)  # downhill all the way
    assert np.abs(path[:, 1]).max() > 6.0  # round an end
    beyond = route_field(_map(_flat), (0.0, 0.0), (40.0, 0.0), RouteConfig(half_size=8.0)).path()
    assert beyond[-1, 0] > 7.5  # to the window's edge, towards the goal beyond
