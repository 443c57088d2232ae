"""Rotations and rigid transforms in the package's convention, R = Rz(yaw) Ry(pitch) Rx(roll).

Quaternions are (x, y, z, w), the order of geometry_msgs/Quaternion. Angles are radians.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

QUATERNION_TOLERANCE = 0.1
_GIMBAL_EPS = 1e-9


def rotation_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Return the 3x3 matrix Rz(yaw) Ry(pitch) Rx(roll) (body to parent frame)."""
    cr, sr = np.cos(roll), np.sin(roll)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cy, sy = np.cos(yaw), np.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def matrix_to_rpy(matrix: np.ndarray) -> tuple[float, float, float]:
    """Return (roll, pitch, yaw) of a rotation matrix; at pitch = ±90° roll is set to 0."""
    m = np.asarray(matrix, dtype=float)
    pitch = float(np.arcsin(np.clip(-m[2, 0], -1.0, 1.0)))
    if np.hypot(m[0, 0], m[1, 0]) < _GIMBAL_EPS:
        return 0.0, pitch, float(np.arctan2(-m[0, 1], m[1, 1]))
    return (float(np.arctan2(m[2, 1], m[2, 2])), pitch, float(np.arctan2(m[1, 0], m[0, 0])))


def validate_quaternion(q: Sequence[float],
                        tolerance: float = QUATERNION_TOLERANCE) -> np.ndarray:
    """Return ``q`` (x, y, z, w) normalised; raise ValueError if it is not nearly unit.

    Messages carry rounding error, so a norm within ``tolerance`` of 1 is accepted; NaN, zero
    and clearly wrong quaternions (an uninitialised message has all zeros) are rejected.
    """
    q = np.asarray(q, dtype=float)
    if q.shape != (4,):
        raise ValueError(f'quaternion must have 4 components (x, y, z, w), got {q.shape}')
    if not np.all(np.isfinite(q)):
        raise ValueError(f'quaternion has non-finite components: {q.tolist()}')
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > tolerance:
        raise ValueError(f'quaternion norm {norm:.3g} is not close to 1: {q.tolist()}')
    return q / norm


def quat_to_matrix(q: Sequence[float]) -> np.ndarray:
    """Return the rotation matrix of a quaternion (x, y, z, w), validated first."""
    x, y, z, w = validate_quaternion(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quat_to_rpy(q: Sequence[float]) -> tuple[float, float, float]:
    """Return (roll, pitch, yaw) of a quaternion (x, y, z, w)."""
    return matrix_to_rpy(quat_to_matrix(q))


def rpy_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Return the unit quaternion (x, y, z, w) of Rz(yaw) Ry(pitch) Rx(roll), with w >= 0."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    q = np.array([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ])
    return -q if q[3] < 0 else q


def transform_points(points: np.ndarray, xyz: Sequence[float],
                     rpy: Sequence[float]) -> np.ndarray:
    """Map (M, 3) points from a child frame into its parent: R(rpy) p + xyz."""
    points = np.asarray(points, dtype=float)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'points must have shape (M, 3), got {points.shape}')
    # A C-ordered right operand: with the transposed view OpenBLAS took its threaded path and,
    # on a busy 2-core machine, 100k points took up to 150 ms instead of 0.2 ms. Adding the
    # translation in place is also ~3x faster than a broadcast into a new array.
    out = points @ np.ascontiguousarray(rotation_matrix(*rpy).T)
    out += np.asarray(xyz, dtype=float)
    return out


@dataclass(frozen=True)
class Extrinsics:
    """Pose of a child frame in its parent (e.g. the LiDAR in ``base_link``): xyz m, rpy rad."""

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        """Store plain float tuples and reject anything but three finite numbers each."""
        for name in ('xyz', 'rpy'):
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != 3 or not np.all(np.isfinite(value)):
                raise ValueError(f'extrinsics {name} must be three finite numbers, got {value}')
            object.__setattr__(self, name, value)

    @property
    def matrix(self) -> np.ndarray:
        """Return the 3x3 rotation child -> parent."""
        return rotation_matrix(*self.rpy)

    def apply(self, points: np.ndarray) -> np.ndarray:
        """Map (M, 3) child-frame points into the parent frame."""
        return transform_points(points, self.xyz, self.rpy)

    def then(self, outer: Extrinsics) -> Extrinsics:
        """Chain: ``self`` (child -> parent) followed by ``outer`` (parent -> grandparent).

        ``sensor_in_base.then(base_in_odom).apply(points)`` maps a scan straight into odom with
        one matrix product.
        """
        rotation = outer.matrix @ self.matrix
        xyz = outer.matrix @ np.asarray(self.xyz) + np.asarray(outer.xyz)
        return Extrinsics(tuple(xyz), matrix_to_rpy(rotation))
