"""Bernstein trajectory basis, constraints, initial guess, costs and flat outputs."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.linalg import null_space
from scipy.special import comb
from uneven_planner.core import trajectory as tr

BASIS = tr.make_basis()
STATES = [
    ([0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [4.0, 3.0]),
    ([1.0, -2.0], [0.5, 0.3], [0.1, -0.2], [-3.0, 3.5]),
    ([0.2, 0.1], [-0.4, 0.0], [0.0, 0.05], [0.0, -4.5]),
]


def _monomial_to_bernstein(a):
    """Bernstein coefficients of sum_j a_j s^j (exact change of basis)."""
    n = len(a) - 1
    return np.array([sum(comb(i, j) / comb(n, j) * a[j] for j in range(i + 1))
                     for i in range(n + 1)])


def test_defaults_and_pytree():
    assert BASIS.W.shape == BASIS.Wd.shape == BASIS.Wdd.shape == (100, 11)
    assert BASIS.duration == pytest.approx(19.8)
    np.testing.assert_allclose(BASIS.times, 0.2 * np.arange(100))
    leaves, treedef = jax.tree_util.tree_flatten(BASIS)
    assert len(leaves) == 4
    rebuilt = jax.tree_util.tree_unflatten(treedef, leaves)
    assert (rebuilt.num_steps, rebuilt.dt, rebuilt.order) == (100, 0.2, 10)
    xi = tr.initial_guess(BASIS, *STATES[1])
    jitted = jax.jit(tr.kinematic_cost)(BASIS, xi)
    assert float(jitted) == pytest.approx(float(tr.kinematic_cost(BASIS, xi)), rel=1e-12)


@pytest.mark.parametrize('kwargs', [{'order': 4}, {'num_steps': 10}, {'dt': 0.0},
                                    {'dt': float('nan')}])
def test_make_basis_rejects_bad_sizes(kwargs):
    with pytest.raises(ValueError):
        tr.make_basis(**kwargs)


def test_basis_reproduces_polynomials_and_derivatives():
    rng = np.random.default_rng(0)
    s = np.linspace(0.0, 1.0, BASIS.num_steps)
    T = BASIS.duration
    for _ in range(5):
        a = rng.normal(size=11)
        poly = np.polynomial.Polynomial(a)
        c = _monomial_to_bernstein(a)
        np.testing.assert_allclose(BASIS.W @ c, poly(s), atol=1e-12)
        np.testing.assert_allclose(BASIS.Wd @ c, poly.deriv(1)(s) / T, atol=1e-12)
        np.testing.assert_allclose(BASIS.Wdd @ c, poly.deriv(2)(s) / T**2, atol=1e-12)


def test_partition_of_unity_and_end_points():
    np.testing.assert_allclose(BASIS.W.sum(axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(BASIS.Wd.sum(axis=1), 0.0, atol=1e-14)
    np.testing.assert_allclose(BASIS.W[0], np.eye(11)[0])
    np.testing.assert_allclose(BASIS.W[-1], np.eye(11)[-1])


def test_derivative_matrices_match_finite_differences():
    fine = tr.make_basis(num_steps=1981, dt=0.01)
    assert fine.duration == pytest.approx(BASIS.duration)
    xi = np.random.default_rng(1).normal(scale=3.0, size=22)
    pos, vel, acc = tr.evaluate(fine, xi)
    h = fine.dt
    fd_vel = (pos[2:] - pos[:-2]) / (2 * h)
    fd_acc = (vel[2:] - vel[:-2]) / (2 * h)
    np.testing.assert_allclose(vel[1:-1], fd_vel, atol=1e-5 * np.abs(vel).max())
    np.testing.assert_allclose(acc[1:-1], fd_acc, atol=1e-5 * np.abs(acc).max())
    coarse = tr.evaluate(BASIS, xi)
    for a, b in zip(coarse, (pos, vel, acc)):
        np.testing.assert_allclose(a, b[::20], atol=1e-12)


def test_bernstein_is_well_conditioned():
    cond = np.linalg.cond(BASIS.W)
    monomial = np.linalg.cond(np.vander(np.asarray(BASIS.times), 11, increasing=True))
    assert cond < 1e3
    assert monomial > 1e10


def test_evaluate_batches():
    xi = np.random.default_rng(2).normal(size=(3, 4, 22))
    pos, vel, acc = tr.evaluate(BASIS, xi)
    assert pos.shape == vel.shape == acc.shape == (3, 4, 100, 2)
    np.testing.assert_allclose(pos[1, 2], tr.evaluate(BASIS, xi[1, 2])[0], atol=1e-12)
    assert tr.kinematic_cost(BASIS, xi).shape == (3, 4)


@pytest.mark.parametrize('state', STATES)
def test_initial_guess_meets_boundary_conditions(state):
    start_pos, start_vel, start_acc, goal = state
    xi = tr.initial_guess(BASIS, *state)
    a_eq, b_eq = tr.boundary_constraints(BASIS, *state)
    assert a_eq.shape == (12, 22) and b_eq.shape == (12,)
    np.testing.assert_allclose(a_eq @ xi, b_eq, atol=1e-9)
    pos, vel, acc = tr.evaluate(BASIS, xi)
    np.testing.assert_allclose(pos[0], start_pos, atol=1e-9)
    np.testing.assert_allclose(vel[0], start_vel, atol=1e-9)
    np.testing.assert_allclose(acc[0], start_acc, atol=1e-9)
    np.testing.assert_allclose(pos[-1], goal, atol=1e-9)
    np.testing.assert_allclose(vel[-1], 0.0, atol=1e-9)
    np.testing.assert_allclose(acc[-1], 0.0, atol=1e-9)


@pytest.mark.parametrize('state', STATES)
def test_initial_guess_minimises_acceleration(state):
    a_eq, b_eq = (np.asarray(m) for m in tr.boundary_constraints(BASIS, *state))
    xi = np.asarray(tr.initial_guess(BASIS, *state))
    wdd = np.kron(np.eye(2), np.asarray(BASIS.Wdd))
    # Reference: minimise |Wdd xi|^2 over xi = xi_p + N z by least squares in z.
    xi_p = np.linalg.lstsq(a_eq, b_eq, rcond=None)[0]
    basis_null = null_space(a_eq)
    z = np.linalg.lstsq(wdd @ basis_null, -wdd @ xi_p, rcond=None)[0]
    reference = xi_p + basis_null @ z
    np.testing.assert_allclose(xi, reference, atol=1e-8)


def test_initial_guess_from_rest_is_a_straight_line():
    start, goal = np.array([1.0, -1.0]), np.array([-2.0, 3.0])
    xi = tr.initial_guess(BASIS, start, np.zeros(2), np.zeros(2), goal)
    pos = np.asarray(tr.evaluate(BASIS, xi)[0]) - start
    direction = (goal - start) / np.linalg.norm(goal - start)
    np.testing.assert_allclose(pos[:, 0] * direction[1] - pos[:, 1] * direction[0], 0.0,
                               atol=1e-12)
    along = pos @ direction
    assert np.all(np.diff(along) >= -1e-12)


def test_bound_constraints_match_positions():
    a, b = tr.bound_constraints(BASIS, [-1.0, -2.0], [3.0, 4.0])
    assert a.shape == (400, 22) and b.shape == (400,)
    rng = np.random.default_rng(3)
    for _ in range(20):
        xi = rng.normal(loc=1.0, scale=1.5, size=22)
        pos = np.asarray(tr.evaluate(BASIS, xi)[0])
        inside = np.all((pos >= [-1.0, -2.0]) & (pos <= [3.0, 4.0]))
        assert bool(np.all(a @ xi <= b)) == inside
        np.testing.assert_allclose((a @ xi)[:100], pos[:, 0], atol=1e-12)
        np.testing.assert_allclose((a @ xi)[300:], -pos[:, 1], atol=1e-12)


def _curved_xi():
    """Build a turning trajectory from rest to rest: the initial guess plus a bump."""
    xi = np.array(tr.initial_guess(BASIS, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [4.0, 0.0]))
    xi[11 + 3:11 + 8] += 2.0  # interior y control points: an arc to the left
    return xi


def test_heading_is_noise_at_rest_and_robust_heading_is_not():
    xi = _curved_xi()
    vel = tr.evaluate(BASIS, xi)[1]
    raw = np.asarray(tr.heading(vel))
    robust = np.asarray(tr.robust_heading(vel))
    np.testing.assert_allclose(robust[3:-3], raw[3:-3], atol=1e-12)
    # At-rest ends carry the nearest sample faster than 1 cm/s, close to the limit direction.
    assert np.linalg.norm(vel[1]) < 1e-2 <= np.linalg.norm(vel[2])
    np.testing.assert_allclose(robust[:3], raw[2], atol=1e-12)
    np.testing.assert_allclose(robust[-3:], raw[-3], atol=1e-12)
    assert robust[0] == pytest.approx(raw[1], abs=1e-2)
    assert 0.0 < robust[0] < np.pi / 2 and -np.pi / 2 < robust[-1] < 0.0
    # Coefficient noise of a 1e-6-accurate projection turns the raw end yaw around at will.
    rng = np.random.default_rng(4)
    raw_ends, robust_ends = [], []
    for _ in range(20):
        noisy = tr.evaluate(BASIS, xi + rng.normal(scale=1e-7, size=22))[1]
        raw_ends.append(np.asarray(tr.heading(noisy))[[0, -1]])
        robust_ends.append(np.asarray(tr.robust_heading(noisy))[[0, -1]])
    assert np.ptp(np.array(raw_ends), axis=0).max() > 1.0
    assert np.ptp(np.array(robust_ends), axis=0).max() < 1e-3


def test_robust_heading_gradient_is_bounded_and_rest_uses_fallback():
    xi = _curved_xi()

    def total_yaw(x):
        return jnp.sum(jnp.cos(tr.robust_heading(tr.evaluate(BASIS, x)[1])))

    grad = np.asarray(jax.grad(total_yaw)(xi))
    assert np.all(np.isfinite(grad)) and np.abs(grad).max() < 1e3
    at_rest = tr.initial_guess(BASIS, [1.0, 1.0], [0.0, 0.0], [0.0, 0.0], [1.0, 1.0])
    vel = tr.evaluate(BASIS, at_rest)[1]
    np.testing.assert_allclose(tr.robust_heading(vel, fallback=0.7), 0.7)
    batch = jax.vmap(tr.robust_heading)(jnp.stack([vel, tr.evaluate(BASIS, xi)[1]]))
    assert batch.shape == (2, 100)


def test_controls_follow_differential_flatness():
    xi = _curved_xi()
    speed, yaw_rate = (np.asarray(a) for a in tr.controls(BASIS, xi))
    vel = np.asarray(tr.evaluate(BASIS, xi)[1])
    np.testing.assert_allclose(speed, np.linalg.norm(vel, axis=1), atol=1e-12)
    yaw = np.unwrap(np.asarray(tr.heading(vel)))
    fd = (yaw[2:] - yaw[:-2]) / (2 * BASIS.dt)
    moving = slice(10, -10)
    np.testing.assert_allclose(yaw_rate[1:-1][moving], fd[moving], atol=5e-3)
    assert abs(yaw_rate[0]) < 1e-6 and abs(yaw_rate[-1]) < 1e-6


def test_kinematic_cost_matches_formula():
    xi = _curved_xi()
    _, vel, acc = (np.asarray(a) for a in tr.evaluate(BASIS, xi))
    eps = 1e-3
    kappa = (vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]) / (
        (vel**2).sum(axis=1) + eps) ** 1.5
    c_a = (acc**2).sum()
    c_k = (kappa**2).sum()
    assert float(tr.kinematic_cost(BASIS, xi, eps)) == pytest.approx(c_a + c_k, rel=1e-12)
    weighted = tr.kinematic_cost(BASIS, xi, eps, w_acc=2.0, w_curv=0.5)
    assert float(weighted) == pytest.approx(2.0 * c_a + 0.5 * c_k, rel=1e-12)
    straight = tr.initial_guess(BASIS, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [3.0, 2.0])
    acc_straight = np.asarray(tr.evaluate(BASIS, straight)[2])
    assert float(tr.kinematic_cost(BASIS, straight, w_curv=100.0)) == pytest.approx(
        (acc_straight**2).sum(), rel=1e-9)


def test_body_heading_keeps_the_heading_when_backing_up():
    t = np.linspace(0.0, 1.0, 50)
    vel = np.column_stack([-0.5 * np.ones_like(t), 0.1 * np.ones_like(t)])  # backwards
    forward = np.asarray(tr.body_heading(jnp.asarray(vel)))
    np.testing.assert_allclose(forward, np.arctan2(0.1, -0.5), atol=1e-9)  # no yaw given
    body = np.asarray(tr.body_heading(jnp.asarray(vel), start_yaw=0.1))
    np.testing.assert_allclose(body, np.arctan2(0.1, -0.5) - np.pi, atol=1e-9)
    # A cusp: forwards, stop, backwards; the body does not turn by pi.
    speed = np.cos(np.pi * t)[:, None] * np.array([1.0, 0.0])
    cusp = np.asarray(tr.body_heading(jnp.asarray(speed), start_yaw=0.0))
    np.testing.assert_allclose(cusp, 0.0, atol=1e-9)


def test_time_scale_plays_the_basis_faster():
    xi = jnp.asarray(np.random.default_rng(1).normal(size=22))
    pos, vel, acc = tr.evaluate(BASIS, xi)
    pos2, vel2, acc2 = tr.evaluate(BASIS, xi, 2.0)
    np.testing.assert_allclose(pos2, pos)
    np.testing.assert_allclose(vel2, 2.0 * np.asarray(vel))
    np.testing.assert_allclose(acc2, 4.0 * np.asarray(acc))
