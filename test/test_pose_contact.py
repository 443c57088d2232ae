"""One-sided contact ('wheel3'): exact stances, continuity at stance switches, gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uneven_planner.core import pose as pose_model
from uneven_planner.core.pose import forms, one_sided, solver
from uneven_planner.core.stability import com_world, stability_cost, tipover_angles
from uneven_planner.core.terrain import FourierTerrain
from uneven_planner.core.vehicle import Vehicle

# Centre of mass on the wheelbase's centre: on a twisted saddle it sits on the rocking
# diagonal, so a path across the saddle crosses the point where the stance flips.
CENTRED = Vehicle(com=(0.0, 0.0, 0.08307))
C = 0.1  # saddle z = C x y: a 7 mm four-wheel twist, the rocking range ~2.9 deg
N = 401  # poses per path (one compilation)


def saddle(c: float, w: float = 0.01) -> FourierTerrain:
    """Saddle z = c x y near the origin: c / (2 w^2) (cos w(x - y) - cos w(x + y))."""
    k = c / (2.0 * w * w)
    return FourierTerrain(cos_freqs=jnp.array([[w, -w], [w, w]]), a=jnp.array([k, -k]),
                          sin_freqs=jnp.zeros((1, 2)), b=jnp.zeros(1), center=jnp.zeros(2),
                          radius=jnp.asarray(7.0))


@pytest.fixture(scope='module')
def grid():
    return pose_model.terrain_grid(saddle(C))


def exact_stances(grid, vehicle, x, y, yaw):
    """All four three-wheel stances by 12 Newton steps each: poses (4, 3) and CoM heights."""
    geometry = forms._geometry(vehicle, jnp.float64)
    theta = (grid, geometry, x, y, yaw)

    def solve(mask):
        u = solver._flat_start(theta)
        q = forms._below_hubs(forms._hubs(u, theta), geometry.radius)
        for _ in range(12):
            u, q, _, _, _ = one_sided._disc_step(u, q, theta, mask)
        return jnp.stack(u)

    poses = jax.vmap(solve)(1.0 - jnp.eye(4))
    com_z = jax.vmap(lambda u: com_world(u[0], u[1], u[2], yaw, x, y, vehicle)[2])(poses)
    return poses, com_z


def margins(grid, vehicle, x, y, yaw):
    """Poses, tip-over angles (K, 4) and per-pose stability costs at rest along a path."""
    p = pose_model.predict_poses(grid, vehicle, x, y, yaw, model='wheel3')
    com = com_world(p.z, p.roll, p.pitch, yaw, x, y, vehicle)
    theta = tipover_angles(p.contacts, com, jnp.zeros_like(com), vehicle.mass)
    cost = jax.vmap(lambda t: stability_cost(t, np.radians(36.0), 0.2))(theta)
    return p, theta, cost


def test_the_ends_of_a_switch_are_the_lower_exact_stances(grid):
    for x in (-2.5, 2.5):
        poses, com_z = exact_stances(grid, CENTRED, x, 0.0, 0.0)
        # The floating diagonal of z = C x y is rear-left / front-right (wheels 1 and 3).
        lower = 1 if com_z[1] < com_z[3] else 3
        p = pose_model.predict_pose(grid, CENTRED, x, 0.0, 0.0, model='wheel3')
        np.testing.assert_allclose(jnp.stack([p.z, p.roll, p.pitch]), poses[lower], atol=1e-8)
    # The two ends rest on different stances, ~2.9 deg apart.
    # The two ends rest on different stances (the rocking range ~3 deg; the band is |x| < ~1.5 m).
    ends = pose_model.predict_poses(grid, CENTRED, jnp.array([-2.5, 2.5]), jnp.zeros(2),
                                    jnp.zeros(2), model='wheel3')
    assert abs(np.degrees(float(ends.pitch[1] - ends.pitch[0]))) > 2.5


def test_cost_and_margin_are_continuous_across_the_switch(grid):
    """Max change per step shrinks with the step (Lipschitz), where the rigid choice jumps."""
    biggest = {}
    for step in (1e-2, 2.5e-3):
        x = jnp.asarray(step * (np.arange(N) - N // 2))
        zeros = jnp.zeros(N)
        p, theta, cost = margins(grid, CENTRED, x, zeros, zeros)
        series = {'roll': p.roll, 'pitch': p.pitch, 'z': p.z, 'margin': jnp.min(theta, axis=1),
                  'cost': cost}
        biggest[step] = {k: float(jnp.max(jnp.abs(jnp.diff(v)))) for k, v in series.items()}
        # Tilt and rocking change at most ~3 C rad per metre along the path.
        for k in ('roll', 'pitch', 'margin'):
            assert biggest[step][k] < 3.0 * C * step, (k, step)
    for k in biggest[1e-2]:
        assert biggest[2.5e-3][k] < 0.35 * biggest[1e-2][k], k


def _fd(fun, args, index, h):
    """Central difference of fun w.r.t. args[index]."""
    up = list(args)
    down = list(args)
    up[index] = args[index] + h
    down[index] = args[index] - h
    return (fun(*up) - fun(*down)) / (2 * h)


@pytest.mark.parametrize('x0', (-2.5, -0.3, 2e-3, 1.6))
def test_implicit_gradients_match_finite_differences_near_the_switch(grid, x0):
    def pose_vector(x, y, yaw):
        p = pose_model.predict_pose(grid, CENTRED, x, y, yaw, model='wheel3')
        return jnp.stack([p.z, p.roll, p.pitch, p.contacts[0, 0], p.gaps[1]])

    args = (jnp.asarray(x0), jnp.asarray(0.01), jnp.asarray(0.02))
    forward = jax.jacfwd(pose_vector, argnums=(0, 1, 2))(*args)
    reverse = jax.jacrev(pose_vector, argnums=(0, 1, 2))(*args)
    for i in range(3):
        want = _fd(pose_vector, args, i, 1e-6)
        np.testing.assert_allclose(forward[i], want, atol=2e-6)
        np.testing.assert_allclose(reverse[i], forward[i], atol=1e-12)


def test_gradients_w_r_t_the_terrain_match_finite_differences(grid):
    direction = jnp.asarray(np.random.default_rng(0).normal(0.0, 1e-3, grid.table.shape))

    def pose_vector(scale, x):
        g = pose_model.TerrainGrid(grid.table + scale * direction, grid.origin,
                                   grid.resolution)
        p = pose_model.predict_pose(g, CENTRED, x, 0.01, 0.02, model='wheel3')
        return jnp.stack([p.z, p.roll, p.pitch])

    for x0 in (-2.5, 1e-3):
        got = jax.jvp(lambda s: pose_vector(s, x0), (0.0,), (1.0,))[1]
        want = _fd(pose_vector, (0.0, x0), 0, 1e-4)
        np.testing.assert_allclose(got, want, atol=1e-7)
