"""Trajectory tracking, closed around a kinematic unicycle simulated here."""

import numpy as np
import pytest
from uneven_planner.nav.tracking import TrackingController

DT = 0.05


def arc_reference(radius=3.0, length=6.0, duration=12.0, step=0.2):
    """Rest-to-rest motion along a circle (quintic arc length), sampled like the planner's."""
    t = np.arange(0.0, duration + step / 2, step)
    u = t / duration
    s = length * (10 * u**3 - 15 * u**4 + 6 * u**5)
    ds = length * (30 * u**2 - 60 * u**3 + 30 * u**4) / duration
    dds = length * (60 * u - 180 * u**2 + 120 * u**3) / duration**2
    phi = s / radius
    pos = radius * np.c_[np.sin(phi), 1 - np.cos(phi)]
    tangent = np.c_[np.cos(phi), np.sin(phi)]
    normal = np.c_[-np.sin(phi), np.cos(phi)]
    vel = ds[:, None] * tangent
    acc = dds[:, None] * tangent + (ds**2 / radius)[:, None] * normal
    return t, pos, vel, acc


def simulate(controller, pose, duration, start=0.0, stall_until=-1.0):
    """Integrate a unicycle under the controller; return poses and commands per step."""
    x, y, yaw = pose
    poses, commands = [], []
    for k in range(int(duration / DT)):
        now = start + k * DT
        v, omega = controller.command(now, x, y, yaw)
        commands.append((now, v, omega))
        if now >= stall_until:
            x += v * np.cos(yaw) * DT
            y += v * np.sin(yaw) * DT
            yaw += omega * DT
        poses.append((now + DT, x, y, yaw))
    return np.array(poses), np.array(commands)


def test_converges_from_an_offset_onto_a_curved_reference_and_reaches_the_goal():
    t, pos, vel, acc = arc_reference()
    controller = TrackingController()
    controller.set_trajectory(t, pos, vel, acc, start_time=0.0)
    poses, commands = simulate(controller, (-0.3, 0.4, 0.4), duration=16.0)
    ref = np.c_[np.interp(poses[:, 0], t, pos[:, 0]), np.interp(poses[:, 0], t, pos[:, 1])]
    error = np.hypot(*(poses[:, 1:3] - ref).T)
    assert error[0] > 0.45
    assert error[(poses[:, 0] > 6.0) & (poses[:, 0] < 12.0)].max() < 0.05
    assert controller.reached
    assert np.hypot(*(poses[-1, 1:3] - pos[-1])) < 0.3
    assert tuple(commands[-1, 1:]) == (0.0, 0.0)


def test_feed_forward_alone_tracks_an_exact_start():
    t, pos, vel, acc = arc_reference()
    controller = TrackingController()
    controller.set_trajectory(t, pos, vel, acc, start_time=0.0)
    poses, commands = simulate(controller, (0.0, 0.0, 0.0), duration=13.0)
    ref = np.c_[np.interp(poses[:, 0], t, pos[:, 0]), np.interp(poses[:, 0], t, pos[:, 1])]
    assert np.hypot(*(poses[:, 1:3] - ref).T).max() < 0.03
    mid = np.argmin(np.abs(commands[:, 0] - 6.0))
    v, omega = commands[mid, 1:]
    assert v == pytest.approx(6.0 * 1.875 / 12.0, rel=0.02)
    assert omega == pytest.approx(v / 3.0, rel=0.05)


def test_limits_hold_for_a_bad_start_and_a_fast_reference():
    t, pos, vel, acc = arc_reference(radius=1.0, length=12.0, duration=8.0)
    controller = TrackingController(v_max=1.0, omega_max=1.5, a_max=1.0, alpha_max=3.0)
    controller.set_trajectory(t, pos, vel, acc, start_time=0.0)
    _, commands = simulate(controller, (1.0, -1.0, 2.5), duration=20.0)
    v, omega = commands[:, 1], commands[:, 2]
    assert np.abs(v).max() <= 1.0 + 1e-12 and np.abs(omega).max() <= 1.5 + 1e-12
    assert np.abs(v).max() > 0.9
    assert np.abs(np.diff(v)).max() <= 1.0 * DT + 1e-12
    assert np.abs(np.diff(omega)).max() <= 3.0 * DT + 1e-12


def test_turns_in_place_onto_a_plan_that_leaves_sideways():
    t = np.linspace(0.0, 6.0, 31)
    u = t / 6.0
    y = 2.0 * (10 * u**3 - 15 * u**4 + 6 * u**5)
    dy = 2.0 * (30 * u**2 - 60 * u**3 + 30 * u**4) / 6.0
    ddy = 2.0 * (60 * u - 180 * u**2 + 120 * u**3) / 36.0
    zeros = np.zeros_like(t)
    controller = TrackingController()
    controller.set_trajectory(t, np.c_[zeros, y], np.c_[zeros, dy], np.c_[zeros, ddy], 0.0)
    poses, _ = simulate(controller, (0.0, 0.0, 0.0), duration=10.0)
    assert controller.reached
    assert abs(poses[-1, 1]) < 0.1 and abs(poses[-1, 2] - 2.0) < 0.3


def test_keeps_approaching_the_goal_after_the_reference_ran_out():
    t, pos, vel, acc = arc_reference()
    controller = TrackingController(approach_speed=0.3)
    controller.set_trajectory(t, pos, vel, acc, start_time=0.0)
    poses, commands = simulate(controller, (0.0, 0.0, 0.0), duration=30.0, stall_until=9.0)
    # Braking from the catch-up speed at a_max takes under a second after the reference ends.
    late = commands[:, 0] > 13.0
    assert np.abs(commands[late, 1]).max() <= 0.3 + 1e-12
    assert controller.reached
    assert np.hypot(*(poses[-1, 1:3] - pos[-1])) <= 0.3


def test_zero_without_a_trajectory_when_reached_and_reset_by_a_new_one():
    controller = TrackingController()
    assert controller.command(0.0, 0.0, 0.0, 0.0) == (0.0, 0.0)
    t = np.array([0.0, 1.0])
    still = np.zeros((2, 2))
    controller.set_trajectory(t, still, still, still, start_time=0.0)
    assert controller.command(2.0, 0.1, 0.0, 0.0) == (0.0, 0.0) and controller.reached
    assert controller.command(2.1, 5.0, 5.0, 1.0) == (0.0, 0.0)
    controller.set_trajectory(t, np.array([[0.0, 0.0], [2.0, 0.0]]), still, still, 3.0)
    assert not controller.reached
    controller.clear()
    assert not controller.has_trajectory and controller.command(4.0, 0, 0, 0) == (0.0, 0.0)


def test_rejects_bad_trajectories_and_parameters():
    controller = TrackingController()
    t = np.array([0.0, 1.0, 2.0])
    ok = np.zeros((3, 2))
    for args in ((t[:1], ok[:1], ok[:1], ok[:1]), (t, ok[:2], ok, ok),
                 (np.array([0.0, 1.0, 1.0]), ok, ok, ok), (t, ok + np.nan, ok, ok)):
        with pytest.raises(ValueError):
            controller.set_trajectory(*args, start_time=0.0)
    for kwargs in ({'v_max': 0.0}, {'k_y': -1.0}, {'goal_tolerance': float('nan')}):
        with pytest.raises(ValueError):
            TrackingController(**kwargs)


def test_backing_up_along_the_body_heading():
    """A plan that reverses carries the body's heading: the robot backs up, never turns."""
    t, pos, vel, acc = arc_reference(radius=3.0, length=2.0, duration=6.0)
    pos, vel, acc = -pos * [1, -1], -vel * [1, -1], -acc * [1, -1]  # mirrored: backwards
    yaw = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]) + np.pi)
    yaw[0], yaw[-1] = yaw[1], yaw[-2]
    controller = TrackingController()
    controller.set_trajectory(t, pos, vel, acc, start_time=0.0, yaw=yaw)
    poses, commands = simulate(controller, (0.0, 0.0, 0.0), 7.0)
    assert commands[5:80, 1].max() < 0.0 and commands[:, 1].min() < -0.3  # reversing
    assert np.abs(poses[:, 3]).max() < 1.0  # no half turn
    assert np.hypot(poses[-1, 1] - pos[-1, 0], poses[-1, 2] - pos[-1, 1]) < 0.1
    with pytest.raises(ValueError, match='yaw'):
        controller.set_trajectory(t, pos, vel, acc, 0.0, yaw=yaw[:-1])
