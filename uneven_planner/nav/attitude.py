"""The base's z, roll and pitch when odometry is 2-D: from an IMU or from the fitted terrain.

A stock base's localisation runs in 2-D mode (robot_localization's ``two_d_mode``, as on
Clearpath's Jazzy stack): its odometry has z, roll and pitch zero. The planner needs all six:
clouds in a sensor frame go into odom through the base pose, and the footprint is put into
the map at it. :class:`AttitudeEstimator` completes such odometry before the planner sees it:

- roll and pitch from a recent IMU sample (``sensor_msgs/Imu``): its orientation, or, when
  the driver publishes none (``orientation_covariance[0] == -1``), a complementary filter:
  the direction of "up" in the body frame is carried forward by the gyro and pulled, with
  time constant ``gravity_time_constant_s``, towards the accelerometer's specific force less
  the acceleration the odometry shows (dv/dt along the body's x, v * yaw rate across it), so
  braking and turning do not read as pitch and roll (1 m/s^2 would read as 5.8 deg); the
  IMU's yaw is never used;
- without a recent IMU sample, roll and pitch from the planner's own pose model: the vehicle
  resting on the last fitted terrain patch at the odometry's x, y, yaw;
- z always from the pose model (odometry's z origin is arbitrary in 2-D mode anyway: the
  first clouds, placed at z = 0, define the map's heights, and later poses follow the map).

Limits, without an IMU: the attitude comes from a map built with earlier attitudes, so the
start is taken as level (a robot started on a slope maps the world tilted by that slope), and
map and attitude feed each other (through the clouds and the footprint put into the map):
measured on a hill course with up to 6 deg of roll, the plans' roll was off by the start's
1.5 deg and their pitch p95 by 2.9 to 9.2 deg over three runs, against 0.3 / 0.5 deg with an
IMU. Outside the fitted patch (or before the first fit) the last terrain estimate is held.
With an IMU the margins follow gravity, not the map: use one.

Odometry is 2-D when ``mode`` says so ('true'), or in 'auto' mode when its z, roll and pitch
are all exactly zero (what a 2-D localisation publishes; a 3-D one never does exactly).
The planar velocity of 2-D odometry (body velocity turned by yaw only) is re-rotated with the
estimated roll and pitch, so on a slope the horizontal speed is not overestimated.
Pure Python and JAX: no rclpy, so it is testable alone.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Callable, Optional, Sequence

import numpy as np

from uneven_planner.core import pose as pose_model
from uneven_planner.core.patch import footprint_reach
from uneven_planner.core.stability import GRAVITY
from uneven_planner.core.terrain import FourierTerrain
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.odometry import OdomState
from uneven_planner.nav.transforms import quat_to_matrix, rotation_matrix

ODOM_2D_MODES = ('auto', 'true', 'false')
_ACCEL_TIME_CONSTANT_S = 0.1  # low-pass of the odometry's speed derivative
SOURCES = {  # where the last z, roll, pitch came from: what the node logs and reports
    'odometry': 'the odometry (3-D)',
    'imu': 'the IMU (roll, pitch) and the pose model on the fitted terrain (z)',
    'terrain': 'the pose model on the fitted terrain (no recent IMU sample)',
    'held': 'the last estimate (outside the fitted patch, or the IMU late before a fit)',
    'level': 'none yet: level and z = 0 until the first terrain fit',
}


@dataclass(frozen=True)
class ImuSample:
    """A sensor_msgs/Imu as plain numbers, in the IMU's frame.

    Attributes
    ----------
    stamp
        header time, seconds.
    orientation
        (x, y, z, w) of the IMU frame in a gravity-aligned (ENU) frame, or None when the
        driver publishes no orientation (``orientation_covariance[0] == -1``).
    linear_acceleration
        specific force (acceleration minus gravity), m/s^2: +9.81 along z at rest, level.
    angular_velocity
        rad/s.

    """

    stamp: float
    orientation: Optional[tuple[float, float, float, float]]
    linear_acceleration: tuple[float, float, float]
    angular_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)


def roll_pitch_from_quaternion(q: Sequence[float], mount: np.ndarray = np.eye(3)
                               ) -> tuple[float, float]:
    """Return the base's (roll, pitch) from an IMU orientation (x, y, z, w).

    ``mount`` is the IMU frame's rotation in base_link: the base's attitude is
    R_imu mount^T. The yaw of the IMU's reference frame does not change roll and pitch.
    """
    base = quat_to_matrix(q) @ np.asarray(mount, dtype=float).T
    return _roll_pitch(base[2])  # the third row of R is R^T e_z: "up" in the body frame


def roll_pitch_from_gravity(specific_force: Sequence[float], mount: np.ndarray = np.eye(3)
                            ) -> tuple[float, float]:
    """Return the base's (roll, pitch) from an accelerometer's specific force at rest.

    At rest the IMU reads R^T (0, 0, g) in its frame; in base_link (``mount`` f) that is
    g (-sin pitch, cos pitch sin roll, cos pitch cos roll) for R = Rz Ry Rx.
    Raises ValueError for a reading with no usable magnitude (free fall, zeros).
    """
    f = np.asarray(mount, dtype=float) @ np.asarray(specific_force, dtype=float)
    norm = float(np.linalg.norm(f))
    if not math.isfinite(norm) or norm < 1.0:
        raise ValueError(f'accelerometer reading {f.tolist()} shows no gravity')
    return _roll_pitch(f)


def _roll_pitch(up: np.ndarray) -> tuple[float, float]:
    """Return (roll, pitch) whose body frame sees "up" along ``up`` (any positive length)."""
    return math.atan2(up[1], up[2]), math.atan2(-up[0], math.hypot(up[1], up[2]))


def is_planar(state: OdomState) -> bool:
    """Tell whether odometry is 2-D: z, roll and pitch exactly zero."""
    return state.z == 0.0 and state.roll == 0.0 and state.pitch == 0.0


def tilted_velocity(state: OdomState, roll: float, pitch: float) -> tuple[float, float]:
    """Return the odom-frame planar velocity of 2-D odometry under the true roll and pitch.

    2-D odometry turns the body velocity by yaw only; the body moves along its tilted x
    axis, so its horizontal velocity is the x, y of R(roll, pitch, yaw) v_body.
    """
    c, s = math.cos(state.yaw), math.sin(state.yaw)
    body = np.array([c * state.vx + s * state.vy, -s * state.vx + c * state.vy, 0.0])
    world = rotation_matrix(roll, pitch, state.yaw) @ body
    return float(world[0]), float(world[1])


class AttitudeEstimator:
    """Completes 2-D odometry with z, roll, pitch from an IMU or the fitted terrain.

    Call :meth:`on_imu` with each IMU sample, :meth:`set_terrain` with each fitted patch and
    :meth:`complete` with each odometry state; :attr:`source` says where the last attitude
    came from (one of ``SOURCES``). ``set_terrain`` may run on another thread than the rest
    (the terrain and its grid are swapped as one reference); the others share one thread.
    """

    def __init__(self, vehicle: Vehicle = Vehicle(), mode: str = 'auto',
                 model: str = pose_model.DEFAULT_MODEL,
                 imu_rpy: Sequence[float] = (0.0, 0.0, 0.0), imu_timeout_s: float = 0.5,
                 gravity_time_constant_s: float = 1.0,
                 prepare: Callable[[FourierTerrain], pose_model.TerrainGrid]
                 = pose_model.terrain_grid) -> None:
        """Configure; ``imu_rpy`` is the IMU's orientation in base_link (R = Rz Ry Rx).

        ``prepare`` tabulates a fitted patch for the pose solver (the planner's
        ``Planner.prepare``, so the attitude comes from the same surface as the plan's poses).
        """
        mode = str(mode).strip().lower()
        if mode not in ODOM_2D_MODES:
            raise ValueError(f'odom_2d must be one of {", ".join(ODOM_2D_MODES)}, got {mode!r}')
        if model not in pose_model.MODELS:
            raise ValueError(f'unknown pose model {model!r}')
        for name, value in (('imu_timeout_s', imu_timeout_s),
                            ('gravity_time_constant_s', gravity_time_constant_s)):
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'{name} must be positive, got {value!r}')
        rpy = tuple(float(v) for v in imu_rpy)
        if len(rpy) != 3 or not all(math.isfinite(v) for v in rpy):
            raise ValueError(f'imu_rpy must be three finite numbers, got {list(imu_rpy)}')
        self.vehicle = vehicle
        self.mode = mode
        self.model = model
        self.imu_timeout_s = float(imu_timeout_s)
        self.gravity_time_constant_s = float(gravity_time_constant_s)
        self._mount = rotation_matrix(*rpy)
        self._reach = footprint_reach(vehicle)
        self._prepare = prepare
        # the patch, its grid, centre x, y and radius, swapped as one reference
        self._terrain: Optional[tuple[FourierTerrain, pose_model.TerrainGrid, float, float,
                                      float]] = None
        self._imu_stamp = -math.inf
        self._imu_rp: Optional[tuple[float, float]] = None
        self._up: Optional[np.ndarray] = None  # the filter's unit "up", base frame
        self._speed = (-math.inf, 0.0)  # (stamp, body speed) of the last odometry
        self._body_accel = 0.0  # low-passed d(body speed)/dt, m/s^2
        self._held = (0.0, 0.0, 0.0)  # last terrain z, roll, pitch
        self.source = 'odometry'

    def on_imu(self, sample: ImuSample) -> None:
        """Take an IMU sample; raises ValueError for one without a usable attitude."""
        stamp = float(sample.stamp)
        if sample.orientation is not None:
            self._imu_rp = roll_pitch_from_quaternion(sample.orientation, self._mount)
            self._up = None
        else:
            self._imu_rp = self._filter(sample, stamp - self._imu_stamp)
        self._imu_stamp = stamp

    def _filter(self, sample: ImuSample, dt: float) -> tuple[float, float]:
        """Advance the complementary filter by one raw IMU sample; return (roll, pitch)."""
        force = self._mount @ np.asarray(sample.linear_acceleration, dtype=float)
        rate = self._mount @ np.asarray(sample.angular_velocity, dtype=float)
        roll_pitch_from_gravity(force)  # reject a reading without gravity
        # Gravity: the specific force less the acceleration the odometry shows (planar
        # motion, base frame), in units of g; "up" is low-passed in those units.
        measured = (force - np.array([self._body_accel, self._speed[1] * rate[2], 0.0])) \
            / GRAVITY
        if np.linalg.norm(measured) < 0.1:
            measured = force / GRAVITY  # the odometry's acceleration is implausible
        if self._up is None or not 0.0 < dt < self.imu_timeout_s:
            self._up = measured  # first sample, a gap or a clock jump: restart
        else:
            up = self._up - np.cross(rate, self._up) * dt  # a fixed world vector, body frame
            gain = 1.0 - math.exp(-dt / self.gravity_time_constant_s)
            self._up = up + gain * (measured - up)
        return _roll_pitch(self._up)

    def set_terrain(self, terrain: Optional[FourierTerrain]) -> None:
        """Use this fitted patch for the pose model from now on (None: keep the last)."""
        if terrain is not None and (self._terrain is None or terrain is not self._terrain[0]):
            center = np.asarray(terrain.center, dtype=float)  # read once, not per message
            self._terrain = (terrain, self._prepare(terrain), float(center[0]),
                             float(center[1]), float(terrain.radius))

    def planar(self, state: OdomState) -> bool:
        """Tell whether this odometry is treated as 2-D (by ``mode``)."""
        return self.mode == 'true' or (self.mode == 'auto' and is_planar(state))

    def complete(self, state: OdomState) -> OdomState:
        """Return ``state`` with z, roll, pitch (and the planar velocity) filled if it is 2-D."""
        self._note_speed(state)
        if not self.planar(state):
            self.source = 'odometry'
            return state
        z, roll, pitch, source = self._terrain_pose(state)
        if self._imu_rp is not None and abs(state.stamp - self._imu_stamp) <= self.imu_timeout_s:
            (roll, pitch), source = self._imu_rp, 'imu'
        self.source = source
        vx, vy = tilted_velocity(state, roll, pitch)
        return replace(state, z=z, roll=roll, pitch=pitch, vx=vx, vy=vy)

    def _note_speed(self, state: OdomState) -> None:
        """Track the body speed of odometry and its low-passed rate of change."""
        c, s = math.cos(state.yaw), math.sin(state.yaw)
        speed = c * state.vx + s * state.vy
        last, previous = self._speed
        dt = state.stamp - last
        if 0.0 < dt < self.imu_timeout_s:
            gain = 1.0 - math.exp(-dt / _ACCEL_TIME_CONSTANT_S)
            self._body_accel += gain * ((speed - previous) / dt - self._body_accel)
        elif dt != 0.0:
            self._body_accel = 0.0  # the first sample, a gap or a clock jump
        if dt != 0.0:
            self._speed = (float(state.stamp), speed)

    def _terrain_pose(self, state: OdomState) -> tuple[float, float, float, str]:
        """Return (z, roll, pitch, source) of the vehicle resting on the patch at the state."""
        if self._terrain is None:
            if self._imu_rp is not None:  # a late IMU sample before the first fit: keep its
                return (self._held[0], *self._imu_rp, 'held')  # attitude, not level
            return (*self._held, 'level')
        _, grid, cx, cy, radius = self._terrain
        if math.hypot(state.x - cx, state.y - cy) + self._reach > radius:
            return (*self._held, 'held')
        values = tuple(float(v) for v in pose_model.predict_attitude(
            grid, self.vehicle, state.x, state.y, state.yaw, model=self.model))
        if not all(math.isfinite(v) for v in values):
            return (*self._held, 'held')
        self._held = values
        return (*values, 'terrain')

    def warm_up(self, terrain: FourierTerrain) -> None:
        """Compile the grid build and the pose model for ``terrain``'s shapes (at start-up)."""
        grid = self._prepare(terrain)
        center = np.asarray(terrain.center, dtype=float)
        pose_model.predict_attitude(grid, self.vehicle, center[0], center[1], 0.0,
                                    model=self.model)
