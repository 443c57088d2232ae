"""Force-angle tip-over measure: sign convention, static tip angles, acceleration, cost."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uneven_planner.core.stability import (
    com_world, rotation_matrix, stability_cost, static_tip_angle, tipover_angles,
    TIPOVER_AXES)
from uneven_planner.core.vehicle import Vehicle

HUSKY = Vehicle()
# A COM off the centre line in x and y, so each edge has its own margin.
SKEWED = Vehicle(com=(0.05, 0.04, 0.1))
G = 9.81


def pose_points(vehicle, x=0.0, y=0.0, z=0.0, roll=0.0, pitch=0.0, yaw=0.0):
    """World contacts (4, 3) and COM (3,) of the rigid vehicle at a base_link pose."""
    rot = rotation_matrix(roll, pitch, yaw)
    contacts = jnp.array([x, y, z]) + jnp.asarray(vehicle.contact_offsets()) @ rot.T
    return contacts, com_world(z, roll, pitch, yaw, x, y, vehicle)


def hand_margins(vehicle):
    """atan2(horizontal COM-to-edge distance, COM height above the contact plane), by hand."""
    cx, cy, cz = vehicle.com
    h, w = vehicle.half_length, vehicle.half_width
    height = cz + vehicle.leg_length
    return np.arctan2([w - cy, h + cx, w + cy, h - cx], height)


@pytest.mark.parametrize('vehicle', [HUSKY, SKEWED])
def test_static_flat_margins_are_positive_and_analytic(vehicle):
    contacts, com = pose_points(vehicle, x=1.0, y=-2.0, z=0.3, yaw=0.7)
    theta = np.asarray(tipover_angles(contacts, com, jnp.zeros(3), vehicle.mass))
    np.testing.assert_allclose(theta, hand_margins(vehicle), atol=1e-12)
    assert np.all(theta > 0.0)
    analytic = [static_tip_angle(vehicle, axis) for axis in TIPOVER_AXES]
    np.testing.assert_allclose(theta, analytic, atol=1e-12)


def test_husky_margins_match_its_geometry():
    # COM 0.228 m above the ground, 0.067 m behind the axle midpoint.
    expected_deg = [51.379, 39.657, 51.379, 54.782]
    got = [np.degrees(static_tip_angle(HUSKY, i)) for i in range(4)]
    np.testing.assert_allclose(got, expected_deg, atol=1e-3)


def test_papers_literal_sign_rule_is_negative_in_its_wheel_order():
    # The paper's sigma = +1 iff (pi x nu) . e < 0 assumes clockwise numbering; FL, RL, RR, FR
    # is counter-clockwise from above, so the literal rule flags a resting vehicle as tipping.
    contacts, com = pose_points(HUSKY)
    p = np.asarray(contacts)
    e = np.roll(p, -1, axis=0) - p
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    arm = np.roll(p, -1, axis=0) - np.asarray(com)
    pi = arm - np.sum(arm * e, axis=1, keepdims=True) * e
    nu = np.array([0.0, 0.0, -G])
    turn = np.einsum('ij,ij->i', np.cross(pi, np.broadcast_to(nu, pi.shape)), e)
    assert np.all(turn > 0.0)  # literal sigma = -1 on every edge


def tilted_gravity_accel(contacts, com, edge, angle):
    """Acceleration making g - a a gravity tilted by ``angle`` outward across ``edge``."""
    p = np.asarray(contacts)
    a, b = p[edge], p[(edge + 1) % 4]
    e = (b - a) / np.linalg.norm(b - a)
    out = a - np.asarray(com)
    out = out - np.dot(out, e) * e
    out[2] = 0.0
    out /= np.linalg.norm(out)
    tilted = G * (np.sin(angle) * out - np.cos(angle) * np.array([0.0, 0.0, 1.0]))
    return jnp.asarray(np.array([0.0, 0.0, -G]) - tilted)


@pytest.mark.parametrize('edge', range(4))
def test_tilting_gravity_reaches_zero_at_the_static_tip_angle(edge):
    contacts, com = pose_points(SKEWED, yaw=0.3)
    tip = static_tip_angle(SKEWED, edge)
    for angle in (0.0, 0.5 * tip, tip, tip + 0.1, tip + 0.4):
        accel = tilted_gravity_accel(contacts, com, edge, angle)
        theta = np.asarray(tipover_angles(contacts, com, accel, SKEWED.mass))
        assert theta[edge] == pytest.approx(tip - angle, abs=1e-12)
    assert theta[edge] < 0.0


def test_rolling_and_pitching_the_vehicle_lowers_the_downhill_margin():
    static = np.array([static_tip_angle(HUSKY, i) for i in range(4)])
    # Positive roll (Rx) lifts the left wheels: the vehicle leans onto its right side.
    contacts, com = pose_points(HUSKY, roll=0.3, yaw=1.1)
    theta = np.asarray(tipover_angles(contacts, com, jnp.zeros(3), HUSKY.mass))
    np.testing.assert_allclose(theta[[0, 2]], [static[0] + 0.3, static[2] - 0.3], atol=1e-12)
    # Positive pitch (Ry) lowers the nose: the vehicle leans onto its front axle.
    contacts, com = pose_points(HUSKY, pitch=0.2, yaw=-2.0)
    theta = np.asarray(tipover_angles(contacts, com, jnp.zeros(3), HUSKY.mass))
    np.testing.assert_allclose(theta[[1, 3]], [static[1] + 0.2, static[3] - 0.2], atol=1e-12)
    # Tipping over the front edge starts exactly at the static angle.
    contacts, com = pose_points(HUSKY, pitch=static[3])
    theta = tipover_angles(contacts, com, jnp.zeros(3), HUSKY.mass)
    assert float(theta[3]) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize('yaw', [0.0, np.pi / 2, 2.5])
def test_accelerating_lowers_the_rear_margin_and_braking_the_front(yaw):
    contacts, com = pose_points(HUSKY, yaw=yaw)
    heading = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    static = tipover_angles(contacts, com, jnp.zeros(3), HUSKY.mass)
    speed_up = tipover_angles(contacts, com, jnp.asarray(2.0 * heading), HUSKY.mass)
    brake = tipover_angles(contacts, com, jnp.asarray(-2.0 * heading), HUSKY.mass)
    shift = np.arctan(2.0 / G)
    assert float(speed_up[1]) == pytest.approx(float(static[1]) - shift, abs=1e-12)
    assert float(speed_up[3]) == pytest.approx(float(static[3]) + shift, abs=1e-12)
    assert float(brake[3]) == pytest.approx(float(static[3]) - shift, abs=1e-12)
    assert float(brake[1]) == pytest.approx(float(static[1]) + shift, abs=1e-12)


def test_matches_the_papers_arccos_form_with_the_settled_sign():
    rng = np.random.default_rng(3)
    for _ in range(20):
        contacts, com = pose_points(SKEWED, *rng.uniform(-1, 1, 3), *rng.uniform(-0.5, 0.5, 2),
                                    rng.uniform(-np.pi, np.pi))
        accel = np.append(rng.normal(0.0, 3.0, 2), 0.0)
        theta = np.asarray(tipover_angles(contacts, com, jnp.asarray(accel), SKEWED.mass))
        p, nu = np.asarray(contacts), SKEWED.mass * (np.array([0, 0, -G]) - accel)
        for i in range(4):
            e = p[(i + 1) % 4] - p[i]
            e /= np.linalg.norm(e)
            proj = np.eye(3) - np.outer(e, e)
            pi = proj @ (p[(i + 1) % 4] - np.asarray(com))
            nu_i = proj @ nu
            pi_hat, nu_hat = pi / np.linalg.norm(pi), nu_i / np.linalg.norm(nu_i)
            sigma = 1.0 if np.dot(np.cross(pi_hat, nu_hat), e) > 0 else -1.0
            assert theta[i] == pytest.approx(sigma * np.arccos(np.dot(nu_hat, pi_hat)), abs=1e-9)


def test_gradient_is_finite_and_exact_at_the_tip_over_boundary():
    contacts, com = pose_points(HUSKY, pitch=static_tip_angle(HUSKY, 'front'))

    def front(ax):
        return tipover_angles(contacts, com, jnp.array([ax, 0.0, 0.0]), HUSKY.mass)[3]

    grad = float(jax.grad(front)(0.0))
    step = 1e-6
    fd = float(front(step) - front(-step)) / (2 * step)
    assert np.isfinite(grad) and grad != 0.0
    assert grad == pytest.approx(fd, rel=1e-6)


def test_vmaps_and_broadcasts_over_a_trajectory():
    rng = np.random.default_rng(0)
    poses = rng.uniform(-0.3, 0.3, (7, 6))
    contacts, com = jax.vmap(lambda p: pose_points(HUSKY, *p))(jnp.asarray(poses))
    accel = jnp.asarray(np.column_stack([rng.normal(size=(7, 2)), np.zeros(7)]))
    batched = tipover_angles(contacts, com, accel, HUSKY.mass)
    mapped = jax.jit(jax.vmap(lambda c, p, a: tipover_angles(c, p, a, HUSKY.mass)))(
        contacts, com, accel)
    assert batched.shape == (7, 4)
    np.testing.assert_allclose(batched, mapped, atol=1e-12)
    single = tipover_angles(contacts[2], com[2], accel[2], HUSKY.mass)
    np.testing.assert_allclose(batched[2], single, atol=1e-12)


def test_com_world_applies_rz_ry_rx():
    com = com_world(0.5, 0.0, 0.0, np.pi / 2, 1.0, 2.0, HUSKY)
    # Yawed 90 deg, the COM's -0.067 m x offset points along -y.
    np.testing.assert_allclose(com, [1.0, 2.0 - 0.067, 0.5 + 0.08307], atol=1e-12)
    roll, pitch, yaw = 0.2, -0.3, 0.9
    rx = np.array([[1, 0, 0], [0, np.cos(roll), -np.sin(roll)], [0, np.sin(roll), np.cos(roll)]])
    ry = np.array([[np.cos(pitch), 0, np.sin(pitch)], [0, 1, 0],
                   [-np.sin(pitch), 0, np.cos(pitch)]])
    rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    expected = np.array([0.1, 0.2, 0.3]) + rz @ ry @ rx @ np.array(HUSKY.com)
    np.testing.assert_allclose(com_world(0.3, roll, pitch, yaw, 0.1, 0.2, HUSKY), expected,
                               atol=1e-12)


def test_stability_cost_matches_a_hand_computation():
    theta = jnp.array([[0.5, 0.05, 0.3, -0.1], [0.2, 0.2, 0.2, 0.2]])
    eps, w = 0.1, 0.2
    hinge = (0.0 + 0.05 + 0.0 + 0.2) + 0.0
    spread = (0.45 ** 2 + 0.25 ** 2 + 0.4 ** 2 + 0.6 ** 2) + 0.0
    assert float(stability_cost(theta, eps, w)) == pytest.approx(hinge + w * spread, abs=1e-12)


def test_stability_cost_gradient_is_finite_at_the_kinks():
    eps, w = 0.1, 0.2
    # Every theta exactly at epsilon (the hinge's kink) and all equal (zero spread).
    grad = jax.grad(lambda t: stability_cost(t, eps, w))(jnp.full((3, 4), eps))
    assert np.all(np.isfinite(grad))
    assert np.all(np.abs(grad) <= 1.0)
    # Above epsilon only the spread term acts; below it the hinge adds -1.
    theta = jnp.array([[0.5, 0.3, 0.4, -0.2]])
    grad = np.asarray(jax.grad(lambda t: stability_cost(t, eps, w))(theta))[0]
    spread_grad = 2 * w * (2 * np.asarray(theta[0]) - np.roll(theta[0], -1)
                           - np.roll(theta[0], 1))
    np.testing.assert_allclose(grad, spread_grad + np.array([0, 0, 0, -1.0]), atol=1e-12)


def test_static_tip_angle_rejects_an_unknown_axis():
    with pytest.raises(ValueError, match='axis'):
        static_tip_angle(HUSKY, 'top')
    with pytest.raises(ValueError, match='axis'):
        static_tip_angle(HUSKY, 4)
