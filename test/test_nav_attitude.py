"""nav.attitude: roll and pitch from an IMU (orientation or gravity), z/roll/pitch from terrain."""

from dataclasses import replace
import math

import numpy as np
import pytest
from uneven_planner.core.terrain_fit import fit_ridge
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav import attitude
from uneven_planner.nav.attitude import AttitudeEstimator, ImuSample
from uneven_planner.nav.odometry import OdomState
from uneven_planner.nav.transforms import matrix_to_rpy, rotation_matrix, rpy_to_quat

GRAVITY = 9.81
SLOPE_X, SLOPE_Y = 0.15, 0.08  # the plane z = 0.15 x + 0.08 y (8.5 deg along x)


def _odom(x=1.0, y=-0.5, yaw=0.7, z=0.0, roll=0.0, pitch=0.0, vx=0.0, vy=0.0, stamp=10.0):
    return OdomState(x=x, y=y, z=z, roll=roll, pitch=pitch, yaw=yaw, vx=vx, vy=vy,
                     yaw_rate=0.0, stamp=stamp)


def _at_rest(roll, pitch, yaw, mount=np.eye(3)):
    """Specific force an IMU mounted at ``mount`` in base_link reads at rest."""
    body = rotation_matrix(roll, pitch, yaw)
    return mount.T @ body.T @ np.array([0.0, 0.0, GRAVITY])


def _plane_attitude(x, y, yaw, height):
    """Analytic z of base_link, roll and pitch of the vehicle resting on the plane."""
    normal = np.array([-SLOPE_X, -SLOPE_Y, 1.0])
    normal /= np.linalg.norm(normal)
    c, s = math.cos(yaw), math.sin(yaw)
    forward, left = normal[0] * c + normal[1] * s, -normal[0] * s + normal[1] * c
    foot = np.array([x, y]) - height * normal[:2]  # base_link is ``height`` along the normal
    z = SLOPE_X * foot[0] + SLOPE_Y * foot[1] + height * normal[2]
    return z, -math.asin(left), math.atan2(forward, normal[2])


@pytest.fixture(scope='module')
def plane():
    axis = np.arange(-8.0, 8.01, 0.1)
    gx, gy = np.meshgrid(axis, axis)
    points = np.column_stack([gx.ravel(), gy.ravel(), (SLOPE_X * gx + SLOPE_Y * gy).ravel()])
    return fit_ridge(points, (0.0, 0.0))


@pytest.mark.parametrize('roll, pitch, yaw', [(0.0, 0.0, 0.0), (0.2, -0.1, 2.5),
                                              (-0.35, 0.3, -1.2), (0.05, 0.6, 3.0)])
def test_quaternion_and_gravity_give_the_same_roll_and_pitch(roll, pitch, yaw):
    got = attitude.roll_pitch_from_quaternion(rpy_to_quat(roll, pitch, yaw))
    assert got == pytest.approx((roll, pitch), abs=1e-12)
    got = attitude.roll_pitch_from_gravity(_at_rest(roll, pitch, yaw))
    assert got == pytest.approx((roll, pitch), abs=1e-12)


def test_a_rotated_imu_mount_is_undone():
    mount = rotation_matrix(math.pi, 0.0, math.pi / 2)  # upside down, turned 90 deg
    roll, pitch, yaw = 0.15, -0.25, 1.0
    imu_in_odom = rotation_matrix(roll, pitch, yaw) @ mount
    q = rpy_to_quat(*matrix_to_rpy(imu_in_odom))
    assert attitude.roll_pitch_from_quaternion(q, mount) == pytest.approx((roll, pitch))
    got = attitude.roll_pitch_from_gravity(_at_rest(roll, pitch, yaw, mount), mount)
    assert got == pytest.approx((roll, pitch))


def test_a_reading_without_gravity_is_rejected():
    with pytest.raises(ValueError, match='no gravity'):
        attitude.roll_pitch_from_gravity((0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match='no gravity'):
        AttitudeEstimator().on_imu(ImuSample(1.0, None, (np.nan, 0.0, 9.8)))


def test_gravity_is_low_passed_against_vibration():
    estimator = AttitudeEstimator(gravity_time_constant_s=0.5)
    rng = np.random.default_rng(0)
    truth = (0.1, -0.2)
    for k in range(200):  # 4 s at 50 Hz, 2 m/s^2 of vibration on every axis
        f = _at_rest(*truth, 0.3) + rng.normal(0.0, 2.0, 3)
        estimator.on_imu(ImuSample(k * 0.02, None, tuple(f)))
    state = estimator.complete(_odom(stamp=199 * 0.02))
    assert estimator.source == 'imu'
    assert (state.roll, state.pitch) == pytest.approx(truth, abs=math.radians(1.5))
    one = attitude.roll_pitch_from_gravity(_at_rest(*truth, 0.3) + rng.normal(0.0, 2.0, 3))
    assert max(abs(one[0] - truth[0]), abs(one[1] - truth[1])) > 0.0  # single ones are noisy


def _accelerating_and_turning(estimator, mount=np.eye(3)):
    """Return the worst roll/pitch error, deg, of a drive on level ground.

    0.4 s at rest, 0.8 s accelerating at 1 m/s^2, then 2 s turning at 0.8 m/s and 1 rad/s,
    with 2-D odometry and the IMU at 50 Hz.
    """
    worst, yaw, v = 0.0, 0.0, 0.0
    for k in range(160):
        t = k * 0.02
        accel, omega = (0.0, 0.0) if t < 0.4 else (1.0, 0.0) if t < 1.2 else (0.0, 1.0)
        v, yaw = v + accel * 0.02, yaw + omega * 0.02
        force = np.array([accel, v * omega, GRAVITY])  # specific force, level base frame
        estimator.on_imu(ImuSample(t, None, tuple(mount.T @ force),
                                   tuple(mount.T @ np.array([0.0, 0.0, omega]))))
        state = estimator.complete(_odom(yaw=yaw, vx=v * math.cos(yaw), vy=v * math.sin(yaw),
                                         stamp=t))
        worst = max(worst, abs(state.roll), abs(state.pitch))
    return math.degrees(worst)


def test_accelerating_and_turning_do_not_read_as_roll_and_pitch():
    # Without the odometry's acceleration 1 m/s^2 reads as 5.8 deg of pitch and
    # v * omega = 0.8 m/s^2 as 4.7 deg of roll; the filter removes it (a transient of the
    # odometry's speed derivative at the steps remains).
    mount = rotation_matrix(0.0, 0.0, 0.4)
    assert _accelerating_and_turning(AttitudeEstimator(imu_rpy=(0.0, 0.0, 0.4)), mount) < 1.0


def test_the_gyro_carries_the_attitude_between_accelerometer_updates():
    # Driving onto a 10 deg ramp in 0.5 s: the gyro's pitch rate moves the estimate at once,
    # where the accelerometer alone would lag by its time constant (2 s here).
    estimator = AttitudeEstimator(gravity_time_constant_s=2.0)
    rate = math.radians(10.0) / 0.5
    pitch = 0.0
    for k in range(40):
        t = k * 0.02
        pitch_rate = rate if 0.1 <= t < 0.6 else 0.0
        pitch += pitch_rate * 0.02
        estimator.on_imu(ImuSample(t, None, tuple(_at_rest(0.0, pitch, 0.0)),
                                   (0.0, pitch_rate, 0.0)))
    state = estimator.complete(_odom(yaw=0.0, stamp=0.78))
    assert state.pitch == pytest.approx(math.radians(10.0), abs=math.radians(0.3))


def test_three_d_odometry_is_left_alone():
    estimator = AttitudeEstimator()
    estimator.on_imu(ImuSample(10.0, tuple(rpy_to_quat(0.3, 0.3, 0.0)), (0.0, 0.0, GRAVITY)))
    state = _odom(z=1.2, roll=0.01, pitch=-0.02, vx=0.5)
    assert estimator.complete(state) is state
    assert estimator.source == 'odometry'
    forced = AttitudeEstimator(mode='false')
    flat = _odom()
    assert forced.complete(flat) is flat


def test_two_d_odometry_takes_roll_and_pitch_from_a_recent_imu(plane):
    estimator = AttitudeEstimator()
    estimator.set_terrain(plane)
    roll, pitch = 0.12, -0.07
    estimator.on_imu(ImuSample(10.0, tuple(rpy_to_quat(roll, pitch, -2.0)), (0.0, 0.0, 9.8)))
    state = estimator.complete(_odom(stamp=10.2))
    assert estimator.source == 'imu'
    assert (state.roll, state.pitch) == pytest.approx((roll, pitch), abs=1e-9)
    z, _, _ = _plane_attitude(1.0, -0.5, 0.7, Vehicle().base_link_height)
    assert state.z == pytest.approx(z, abs=0.01)  # z from the terrain all the same
    stale = estimator.complete(_odom(stamp=11.0))  # the IMU is 1 s old: the terrain decides
    assert estimator.source == 'terrain'
    assert stale.roll != pytest.approx(roll, abs=0.01)


def test_a_late_imu_sample_before_the_first_fit_holds_its_attitude_not_level():
    estimator = AttitudeEstimator()
    roll, pitch = 0.12, -0.07
    estimator.on_imu(ImuSample(10.0, tuple(rpy_to_quat(roll, pitch, -2.0)), (0.0, 0.0, 9.8)))
    assert estimator.complete(_odom(stamp=10.2)).roll == pytest.approx(roll, abs=1e-9)
    late = estimator.complete(_odom(stamp=11.0))  # the IMU is 1 s old and no terrain yet
    assert estimator.source == 'held'
    assert (late.roll, late.pitch) == pytest.approx((roll, pitch), abs=1e-9)


@pytest.mark.parametrize('x, y, yaw', [(1.0, -0.5, 0.7), (-2.0, 1.5, 2.0), (0.5, 3.0, -1.0)])
def test_without_imu_the_pose_model_rests_the_vehicle_on_the_plane(plane, x, y, yaw):
    vehicle = Vehicle()
    estimator = AttitudeEstimator(vehicle)
    before = estimator.complete(_odom(x, y, yaw))
    assert estimator.source == 'level'  # no terrain yet: level, z = 0
    assert (before.z, before.roll, before.pitch) == (0.0, 0.0, 0.0)
    estimator.set_terrain(plane)
    state = estimator.complete(_odom(x, y, yaw))
    assert estimator.source == 'terrain'
    z, roll, pitch = _plane_attitude(x, y, yaw, vehicle.base_link_height)
    assert state.z == pytest.approx(z, abs=0.01)
    assert state.roll == pytest.approx(roll, abs=math.radians(0.3))
    assert state.pitch == pytest.approx(pitch, abs=math.radians(0.3))
    assert max(abs(roll), abs(pitch)) > math.radians(3.0)  # not trivially level
    far = estimator.complete(_odom(x + 9.0, y, yaw))  # off the patch: the last one is held
    assert estimator.source == 'held'
    assert (far.z, far.roll, far.pitch) == (state.z, state.roll, state.pitch)


def test_forced_two_d_mode_replaces_odometry_z_roll_pitch(plane):
    estimator = AttitudeEstimator(mode='TRUE')
    estimator.set_terrain(plane)
    state = estimator.complete(_odom(z=5.0, roll=0.01))
    assert estimator.source == 'terrain'
    assert state.z == pytest.approx(_plane_attitude(1.0, -0.5, 0.7, 0.14493)[0], abs=0.01)


def test_planar_velocity_follows_the_slope():
    pitch = math.radians(-20.0)  # nose up, driving along +x at 1 m/s along the body axis
    state = _odom(yaw=0.0, vx=1.0)
    vx, vy = attitude.tilted_velocity(state, 0.0, pitch)
    assert (vx, vy) == pytest.approx((math.cos(pitch), 0.0))
    vx, vy = attitude.tilted_velocity(replace(state, yaw=math.pi / 2, vx=0.0, vy=1.0), 0.0, 0.0)
    assert (vx, vy) == pytest.approx((0.0, 1.0))


@pytest.mark.parametrize('kwargs, message', [
    ({'mode': 'maybe'}, 'odom_2d'), ({'model': 'nope'}, 'pose model'),
    ({'imu_timeout_s': 0.0}, 'imu_timeout_s'), ({'imu_rpy': (0.0, 1.0)}, 'imu_rpy'),
    ({'gravity_time_constant_s': math.nan}, 'gravity_time_constant_s'),
])
def test_bad_settings_name_the_setting(kwargs, message):
    with pytest.raises(ValueError, match=message):
        AttitudeEstimator(**kwargs)
