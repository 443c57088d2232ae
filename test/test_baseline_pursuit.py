"""The baseline's regulated pure pursuit: straight at speed, slower on curves, turns in place."""

import numpy as np
import pytest
from uneven_planner.nav.baseline.pure_pursuit import PurePursuit, PursuitConfig


def _settle(pursuit, path, yaw=0.0, costs=None, final=False, steps=200):
    """Command repeatedly at 25 Hz from the origin; return the last command."""
    for k in range(steps):
        v, omega = pursuit.command(0.04 * k, 0.0, 0.0, yaw, path, costs, final)
    return v, omega


def test_straight_path_is_driven_at_full_speed_within_the_accel_limit():
    path = np.column_stack([np.linspace(0.0, 10.0, 101), np.zeros(101)])
    pursuit = PurePursuit()
    first = [pursuit.command(0.04 * k, 0.0, 0.0, 0.0, path)[0] for k in range(3)]
    assert first[0] == 0.0 and first[2] == pytest.approx(0.08)  # 1 m/s^2 at 25 Hz
    v, omega = _settle(pursuit, path, final=False)
    assert v == pytest.approx(1.0) and abs(omega) < 1e-9


def test_curvature_slows_down_and_the_yaw_rate_is_capped():
    t = np.linspace(0.0, np.pi / 2, 60)
    tight = np.column_stack([0.5 * np.sin(t), 0.5 - 0.5 * np.cos(t)])  # radius 0.5 m, left
    v, omega = _settle(PurePursuit(), tight)
    assert 0.0 < v < 0.8 and omega > 0.0
    assert omega <= PursuitConfig().max_yaw_rate + 1e-9


def test_a_path_behind_is_turned_to_in_place():
    behind = np.column_stack([np.linspace(0.0, -5.0, 51), np.linspace(0.0, 0.5, 51)])
    pursuit = PurePursuit()
    v, omega = _settle(pursuit, behind)
    assert v == 0.0 and omega == pytest.approx(1.0)
    assert pursuit.mode == 'rotate'


def test_high_cost_ahead_and_the_goal_approach_slow_down():
    path = np.column_stack([np.linspace(0.0, 10.0, 101), np.zeros(101)])
    v_costly, _ = _settle(PurePursuit(), path, costs=np.full(101, 0.9))
    assert v_costly == pytest.approx(1.0 - 0.8 * 0.9)
    short = np.column_stack([np.linspace(0.0, 0.4, 5), np.zeros(5)])
    v_end, _ = _settle(PurePursuit(), short, final=True)
    assert v_end == pytest.approx(0.4 / PursuitConfig().approach_distance)


def test_an_empty_path_is_an_error():
    with pytest.raises(ValueError):
        PurePursuit().command(0.0, 0.0, 0.0, 0.0, np.zeros((0, 2)))
