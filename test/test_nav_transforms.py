"""Rotation conventions (R = Rz Ry Rx, quaternions x, y, z, w) and rigid transforms."""


from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from uneven_planner.nav.transforms import (
    Extrinsics, matrix_to_rpy, quat_to_matrix, quat_to_rpy, rotation_matrix, rpy_to_quat,
    transform_points, validate_quaternion)

angle = st.floats(-np.pi, np.pi)
pitch_angle = st.floats(-1.5, 1.5)


def test_yaw_turns_x_towards_y():
    np.testing.assert_allclose(rotation_matrix(0, 0, np.pi / 2) @ [1, 0, 0], [0, 1, 0],
                               atol=1e-12)


def test_positive_pitch_tips_nose_down_and_positive_roll_raises_left_side():
    # REP-103: pitch about +y rotates +x towards -z; roll about +x rotates +y towards +z.
    nose = rotation_matrix(0, 0.3, 0) @ [1, 0, 0]
    assert nose[2] < 0
    left = rotation_matrix(0.3, 0, 0) @ [0, 1, 0]
    assert left[2] > 0


def test_order_is_z_then_y_then_x():
    roll, pitch, yaw = 0.2, -0.4, 1.1

    def rx(a):
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])

    def ry(a):
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    def rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    np.testing.assert_allclose(rotation_matrix(roll, pitch, yaw), rz(yaw) @ ry(pitch) @ rx(roll))


def test_known_quaternion():
    q = rpy_to_quat(0, 0, np.pi / 2)
    np.testing.assert_allclose(q, [0, 0, np.sqrt(0.5), np.sqrt(0.5)])
    np.testing.assert_allclose(quat_to_rpy([0, 0, np.sqrt(0.5), np.sqrt(0.5)]),
                               [0, 0, np.pi / 2])


@settings(max_examples=200, deadline=None)
@given(roll=angle, pitch=pitch_angle, yaw=angle)
def test_rpy_quaternion_matrix_round_trip(roll, pitch, yaw):
    q = rpy_to_quat(roll, pitch, yaw)
    assert abs(np.linalg.norm(q) - 1) < 1e-12 and q[3] >= 0
    matrix = rotation_matrix(roll, pitch, yaw)
    np.testing.assert_allclose(quat_to_matrix(q), matrix, atol=1e-12)
    np.testing.assert_allclose(rotation_matrix(*quat_to_rpy(q)), matrix, atol=1e-9)
    np.testing.assert_allclose(rotation_matrix(*quat_to_rpy(-q)), matrix, atol=1e-9)


def test_gimbal_lock_still_gives_the_rotation():
    matrix = rotation_matrix(0.4, np.pi / 2, 0.9)
    np.testing.assert_allclose(rotation_matrix(*matrix_to_rpy(matrix)), matrix, atol=1e-9)


def test_validate_quaternion_normalises_small_errors_and_rejects_bad_ones():
    np.testing.assert_allclose(validate_quaternion([0, 0, 0, 1.05]), [0, 0, 0, 1])
    for bad in ([0, 0, 0, 0], [np.nan, 0, 0, 1], [0, 0, 0, 2], [0, 0, 0, 0.5], [1, 0, 0]):
        with pytest.raises(ValueError):
            validate_quaternion(bad)
    with pytest.raises(ValueError):
        quat_to_rpy([0, 0, 0, 0])


def test_transform_points_rotates_then_translates():
    out = transform_points(np.array([[1.0, 0, 0], [0, 0, 1]]), (1, 2, 3), (0, 0, np.pi / 2))
    np.testing.assert_allclose(out, [[1, 3, 3], [1, 2, 4]], atol=1e-12)
    with pytest.raises(ValueError):
        transform_points(np.zeros(3), (0, 0, 0), (0, 0, 0))


@settings(max_examples=50, deadline=None)
@given(a=st.tuples(angle, pitch_angle, angle), b=st.tuples(angle, pitch_angle, angle))
def test_extrinsics_chain_equals_two_transforms(a, b):
    sensor = Extrinsics((0.3, -0.1, 0.5), a)
    base = Extrinsics((4.0, 2.0, 0.2), b)
    points = np.random.default_rng(0).normal(size=(20, 3))
    np.testing.assert_allclose(sensor.then(base).apply(points), base.apply(sensor.apply(points)),
                               atol=1e-9)


def test_extrinsics_validate():
    assert Extrinsics([1, 2, 3], [0, 0, 0]).xyz == (1.0, 2.0, 3.0)
    for xyz, rpy in (((0, 0), (0, 0, 0)), ((0, 0, np.nan), (0, 0, 0)), ((0, 0, 0), (0, 0))):
        with pytest.raises(ValueError):
            Extrinsics(xyz, rpy)


def test_transform_100k_points_matches_the_matrix_product():
    """The scan size the node sees; its speed is in ``bench`` (transform_100k_ms)."""
    points = np.random.default_rng(2).normal(size=(100_000, 3))
    xyz, rpy = (1.0, 2.0, 0.5), (0.1, -0.2, 1.0)
    expected = np.einsum('ij,nj->ni', rotation_matrix(*rpy), points) + np.asarray(xyz)
    np.testing.assert_allclose(transform_points(points, xyz, rpy), expected, atol=1e-9)
