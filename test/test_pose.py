"""Pose predictor: analytic planes, four-wheel feasibility, implicit gradients vs differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uneven_planner.core import pose
from uneven_planner.core.patch import fit_patch
from uneven_planner.core.terrain import FourierTerrain, height
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.sim.terrains import make_terrain

VEHICLE = Vehicle()


def _terrain(cos_terms=(), sin_terms=()):
    """A FourierTerrain from (amplitude, kx, ky) terms, centred at the origin."""
    def split(terms):
        if not terms:
            return jnp.zeros((1, 2)), jnp.zeros(1)
        t = np.asarray(terms, dtype=float)
        return jnp.asarray(t[:, 1:]), jnp.asarray(t[:, 0])
    cf, a = split(cos_terms)
    sf, b = split(sin_terms)
    return FourierTerrain(cos_freqs=cf, a=a, sin_freqs=sf, b=b, center=jnp.zeros(2),
                          radius=jnp.asarray(7.0))


# z = 2 sin(0.05 x): slope 0.1 at the origin, curvature 0.005 1/m (locally a plane)
RAMP = _terrain(sin_terms=[(2.0, 0.05, 0.0)])
# a twist ~ k^2 x y near the origin: four rigid wheels cannot all touch it
TWIST = _terrain(cos_terms=[(0.5, 0.8, -0.8), (-0.5, 0.8, 0.8)])


@pytest.fixture(scope='module')
def hills():
    return fit_patch(make_terrain('hills', seed=0), (0.0, 0.0))


@pytest.mark.parametrize('model', pose.MODELS)
def test_ramp_matches_the_inclined_plane(model):
    slope = 0.1
    p = pose.predict_pose(RAMP, VEHICLE, 0.0, 0.0, 0.0, model=model)
    # ground rising ahead: nose up is a negative pitch (R = Rz Ry Rx)
    assert float(p.pitch) == pytest.approx(-np.arctan(slope), abs=2e-3)
    assert float(p.roll) == pytest.approx(0.0, abs=1e-6)
    # base_link stands leg_length above the surface along the body normal
    expected = float(height(RAMP, 0.0, 0.0)) + VEHICLE.leg_length / np.cos(np.arctan(slope))
    assert float(p.z) == pytest.approx(expected, abs=2e-3)
    assert float(p.residual) < 1e-3


@pytest.mark.parametrize('model', pose.MODELS)
def test_heading_across_the_ramp_turns_pitch_into_roll(model):
    p = pose.predict_pose(RAMP, VEHICLE, 0.0, 0.0, np.pi / 2, model=model)
    # facing +y, the ground rises to the right (+x): left side low, a negative roll
    assert float(p.roll) == pytest.approx(-np.arctan(0.1), abs=2e-3)
    assert float(p.pitch) == pytest.approx(0.0, abs=1e-3)


@pytest.mark.parametrize('model', ('paper', 'reduced', 'wheel'))
def test_residual_says_four_wheel_contact_is_impossible_on_a_twist(model):
    flat = pose.predict_pose(RAMP, VEHICLE, 0.0, 0.0, 0.3, model=model)
    twisted = pose.predict_pose(TWIST, VEHICLE, 0.0, 0.0, 0.0, model=model)
    assert float(flat.residual) < 1e-3
    assert float(twisted.residual) > 5e-3


def test_models_agree_on_smooth_ground(hills):
    xs, ys, yaws = np.array([0.5, -1.0, 2.0]), np.array([0.0, 1.5, -2.0]), np.array([0.1, 2, -1])
    results = {m: pose.predict_poses(hills, VEHICLE, xs, ys, yaws, model=m)
               for m in ('paper', 'reduced', 'wheel')}
    for m in ('paper', 'wheel'):
        np.testing.assert_allclose(results[m].z, results['reduced'].z, atol=2e-3)
        np.testing.assert_allclose(results[m].roll, results['reduced'].roll, atol=2e-3)
        np.testing.assert_allclose(results[m].pitch, results['reduced'].pitch, atol=2e-3)


@pytest.mark.parametrize('model', pose.MODELS)
def test_batch_equals_single(hills, model):
    xs, ys, yaws = np.array([0.5, -1.0]), np.array([0.2, 1.5]), np.array([0.4, -2.0])
    batch = pose.predict_poses(hills, VEHICLE, xs, ys, yaws, model=model)
    for i in range(2):
        single = pose.predict_pose(hills, VEHICLE, xs[i], ys[i], yaws[i], model=model)
        assert float(single.z) == pytest.approx(float(batch.z[i]), abs=1e-9)
        assert float(single.roll) == pytest.approx(float(batch.roll[i]), abs=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize('model', ('paper', 'wheel3'))
def test_implicit_gradients_match_central_differences(hills, model):
    point = jnp.array([0.7, -0.4, 0.6])

    @jax.jit
    def outputs(q):
        p = pose.predict_pose(hills, VEHICLE, q[0], q[1], q[2], model=model)
        return jnp.stack([p.z, p.roll, p.pitch])

    jac = np.asarray(jax.jit(jax.jacfwd(outputs))(point))
    h = 1e-5
    fd = np.stack([(np.asarray(outputs(point.at[j].add(h)))
                    - np.asarray(outputs(point.at[j].add(-h)))) / (2 * h) for j in range(3)],
                  axis=1)
    scale = np.maximum(np.abs(fd), 1e-3)
    assert np.max(np.abs(jac - fd) / scale) < 1e-4, (jac, fd)
    rev = np.asarray(jax.jit(jax.jacrev(outputs))(point))
    np.testing.assert_allclose(rev, jac, rtol=1e-8, atol=1e-10)
