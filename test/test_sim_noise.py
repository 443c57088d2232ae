"""Sensing as on a robot: drifting wheel odometry and a noisy LiDAR that drops returns.

The drift integrator and the LiDAR noise are checked alone; one short run of the real
husky_sim_node checks that ``odom`` (the robot's belief) parts from ``sim/ground_truth``
while driving with the noise on (the noise-off case: test_husky_sim_node's drive test).
"""

import math

from geometry_msgs.msg import Twist
import numpy as np
import pytest
from test_husky_sim_node import _gentle_terrain, odom_and_truth, SimProcess, STARTUP_S
from uneven_planner.core.terrain_file import TerrainGrid
from uneven_planner.ros import conversions
from uneven_planner.ros import husky_sim_node
from uneven_planner.sim.lidar import Lidar
from uneven_planner.sim.odometry_drift import OdometryDrift
from uneven_planner.sim.world import HuskyWorld

DEFAULTS = {spec.name: spec.default for spec in husky_sim_node.PARAMETERS}


def _drive_straight(drift, length=10.0, steps=500, yaw=0.3):
    """Drive the exact pose along a line; return the believed path (K, 3) and the last truth."""
    path = [drift.pose]
    for s in np.linspace(0.0, length, steps + 1)[1:]:
        path.append(drift.update(1.0 + s * math.cos(yaw), -2.0 + s * math.sin(yaw), yaw))
    return np.array(path), (1.0 + length * math.cos(yaw), -2.0 + length * math.sin(yaw), yaw)


@pytest.mark.parametrize('seed', [0, 1, 2, 3])
def test_default_drift_over_ten_metres_is_one_percent_and_five_degrees(seed):
    drift = OdometryDrift((1.0, -2.0, 0.3), DEFAULTS['odom_scale_error'],
                          DEFAULTS['odom_yaw_drift_deg_per_m'], seed)
    path, (tx, ty, tyaw) = _drive_straight(drift)
    x, y, yaw = path[-1]
    assert math.degrees(abs(yaw - tyaw)) == pytest.approx(5.0, rel=1e-6)
    travelled = np.sum(np.hypot(*np.diff(path[:, :2], axis=0).T))  # what the odometry read
    assert abs(travelled / 10.0 - 1.0) == pytest.approx(0.01, rel=1e-6)
    # The drifted heading bends the path: ~half the final yaw error times the distance.
    lateral = -(x - tx) * math.sin(tyaw) + (y - ty) * math.cos(tyaw)
    assert abs(lateral) == pytest.approx(0.5 * math.radians(5.0) * 10.0 * drift.scale, rel=0.01)
    assert drift.distance == pytest.approx(10.0)


def test_the_error_signs_follow_the_seed():
    signs = {(np.sign(d.scale - 1.0), np.sign(d.yaw_drift_per_m))
             for d in (OdometryDrift((0.0, 0.0, 0.0), 0.01, 0.5, seed) for seed in range(16))}
    assert len(signs) == 4  # both long and short, both left and right
    again = [OdometryDrift((0.0, 0.0, 0.0), 0.01, 0.5, 7) for _ in range(2)]
    assert (again[0].scale, again[0].yaw_drift_per_m) == (again[1].scale,
                                                          again[1].yaw_drift_per_m)


def test_zero_errors_give_the_truth_and_twist_is_scaled():
    drift = OdometryDrift((0.0, 0.0, 3.0), 0.0, 0.0, 5)
    rng = np.random.default_rng(0)
    x, y, yaw = 0.0, 0.0, 3.0
    for _ in range(300):  # a wandering path across the +-pi seam
        yaw += rng.normal(0.0, 0.1)
        yaw = math.atan2(math.sin(yaw), math.cos(yaw))
        x, y = x + 0.02 * math.cos(yaw), y + 0.02 * math.sin(yaw)
        pose = drift.update(x, y, yaw)
    assert pose == pytest.approx((x, y, yaw), abs=1e-9)
    drifting = OdometryDrift((0.0, 0.0, 0.0), 0.01, 0.5, 0)
    linear, angular = drifting.twist(np.array([1.0, 0.0, 0.1]), np.array([0.0, 0.0, 0.2]))
    assert linear == pytest.approx(drifting.scale * np.array([1.0, 0.0, 0.1]))
    assert angular[2] == pytest.approx(0.2 + drifting.yaw_drift_per_m)
    with pytest.raises(ValueError):
        OdometryDrift((0.0, 0.0, 0.0), -0.01, 0.5)


@pytest.fixture(scope='module')
def flat_world():
    with HuskyWorld(TerrainGrid.centered(np.zeros((201, 201)), 0.1)) as world:
        world.settle(0.0, 0.0, 0.4)
        yield world


def test_lidar_noise_has_its_sigma_and_drops_its_fraction(flat_world):
    exact = Lidar().scan(flat_world)
    lidar = Lidar(range_noise_m=DEFAULTS['lidar_range_noise_m'],
                  dropout=DEFAULTS['lidar_dropout'], seed=3)
    origin, rotation = lidar.sensor_pose(flat_world)
    counts, errors = [], []
    for _ in range(3):
        points = lidar.scan(flat_world).astype(np.float64)
        ranges = np.linalg.norm(points, axis=1)
        down = (points / ranges[:, None]) @ rotation.T
        errors.append(ranges - (-origin[2] / down[:, 2]))  # the plane z = 0 along each ray
        counts.append(len(points))
    errors = np.concatenate(errors)
    assert np.std(errors) == pytest.approx(0.02, rel=0.05)
    assert abs(np.mean(errors)) < 0.002
    assert 1.0 - np.mean(counts) / len(exact) == pytest.approx(0.05, abs=0.01)
    with pytest.raises(ValueError):
        Lidar(dropout=1.0)


@pytest.mark.slow
def test_odom_drifts_from_the_ground_truth_while_driving(tmp_path):
    _gentle_terrain(tmp_path / 'gentle.npz')
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv('ROS_DOMAIN_ID', '0')
        sim = SimProcess(tmp_path / 'sim.log', tmp_path / 'gentle.npz', 'odom_2d:=false',
                         'noise_seed:=1', 'lidar_azimuth_steps:=90')
        try:
            sim.spin_until(lambda: sim.odom and sim.truth, STARTUP_S)
            pub = sim.node.create_publisher(Twist, 'cmd_vel', 10)
            sim.spin_until(lambda: pub.get_subscription_count() > 0, 10.0)

            def distance_driven():
                track = np.array([(m.pose.pose.position.x, m.pose.pose.position.y)
                                  for m in sim.truth])
                return float(np.sum(np.hypot(*np.diff(track, axis=0).T)))

            t0 = sim.sim_time()  # 4 s of sim time at least, longer if a busy CPU starved it
            while (sim.sim_time() < t0 + 4.0
                   or (distance_driven() < 2.0 and sim.sim_time() < t0 + 20.0)):
                pub.publish(conversions.make_twist(0.8, 0.2))
                sim.spin_for(0.05)
            state, exact = odom_and_truth(sim)
            driven = distance_driven()
            assert driven > 1.5
            yaw_error = math.degrees(state.yaw - exact.yaw)
            assert abs(yaw_error) == pytest.approx(0.5 * driven, rel=0.25)
            error = math.hypot(state.x - exact.x, state.y - exact.y)
            assert 0.003 * driven < error < 0.05 * driven
            assert (state.z, state.roll, state.pitch) == pytest.approx(
                (exact.z, exact.roll, exact.pitch), abs=1e-6)  # 3-D: only x, y, yaw drift
        finally:
            sim.close()
