"""Skid-steer base driver on flat ground: speed, yaw-rate tracking, limits and the timeout."""

import numpy as np
import pytest

from uneven_planner.core.terrain_file import TerrainGrid
from uneven_planner.sim.drive import SkidSteerDriver
from uneven_planner.sim.world import HuskyWorld

CONTROL_STEPS = 10  # physics steps per command: 24 Hz cmd_vel at 240 Hz physics


@pytest.fixture
def world():
    with HuskyWorld(TerrainGrid.centered(np.zeros((201, 201)), 0.1)) as flat:
        flat.settle(0.0, 0.0, 0.0)
        yield flat


def _drive(driver, v, omega, seconds):
    rates = []
    for _ in range(int(round(seconds * driver.world.dt ** -1 / CONTROL_STEPS))):
        driver.command(v, omega)
        driver.step(CONTROL_STEPS)
        rates.append(driver.measured_yaw_rate())
    return np.array(rates)


def test_straight_line_distance(world):
    driver = SkidSteerDriver(world)
    x0, y0, *_ = world.base_link_pose()
    _drive(driver, 0.5, 0.0, 4.0)
    x1, y1, _, _, _, yaw = world.base_link_pose()
    assert np.hypot(x1 - x0, y1 - y0) == pytest.approx(2.0, abs=0.3)
    assert abs(y1 - y0) < 0.05 and abs(yaw) < np.radians(2.0)


def test_turn_in_place_tracks_the_yaw_rate(world):
    driver = SkidSteerDriver(world)
    rates = _drive(driver, 0.0, 0.5, 4.0)
    settled = rates[len(rates) // 2:]
    assert np.mean(settled) == pytest.approx(0.5, rel=0.3)
    # Open loop the same wheel speeds would turn at only a fraction of the command.
    assert min(abs(w) for w in driver.wheel_speeds) > 0.5 * driver.track / 2


def test_open_loop_skid_steer_under_turns(world):
    driver = SkidSteerDriver(world, kp=0.0, ki=0.0)
    rates = _drive(driver, 0.0, 0.5, 3.0)
    assert np.mean(rates[len(rates) // 2:]) < 0.5 * 0.5


def test_silence_past_the_timeout_stops_the_robot(world):
    driver = SkidSteerDriver(world, timeout=0.5)
    _drive(driver, 0.5, 0.0, 2.0)
    assert not driver.timed_out
    driver.step(int(0.4 / world.dt))
    assert np.linalg.norm(world.base_velocity()[0]) > 0.3  # still within the timeout
    driver.step(int(1.5 / world.dt))
    assert driver.timed_out
    assert driver.wheel_speeds == (0.0, 0.0)
    x_stop = world.base_link_pose()[0]
    driver.step(int(1.0 / world.dt))
    assert abs(world.base_link_pose()[0] - x_stop) < 2e-3
    assert np.linalg.norm(world.base_velocity()[0]) < 0.01


def test_wheel_speed_and_acceleration_limits(world):
    driver = SkidSteerDriver(world, max_wheel_speed=0.8, max_acceleration=1.0)
    driver.command(3.0, 0.0)
    start = world.time
    driver.step(12)
    # The last update ran one physics step ago, before that step: 11 steps of 1 m/s^2.
    assert max(driver.wheel_speeds) == pytest.approx(world.time - world.dt - start, abs=1e-9)
    _drive(driver, 3.0, 0.0, 1.5)
    assert max(abs(w) for w in driver.wheel_speeds) <= 0.8 + 1e-9
    assert np.linalg.norm(world.base_velocity()[0]) == pytest.approx(0.8, abs=0.08)


def test_driver_is_silent_until_commanded(world):
    driver = SkidSteerDriver(world)
    assert driver.timed_out
    driver.step(48)
    assert driver.wheel_speeds == (0.0, 0.0)
    with pytest.raises(ValueError):
        SkidSteerDriver(world, timeout=0.0)
