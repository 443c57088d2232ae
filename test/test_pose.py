"""Pose predictor: analytic poses on planes, signs, residuals, models, batches, precision."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from uneven_planner.core import pose as pose_model
from uneven_planner.core.patch import fit_patch
from uneven_planner.core.pose import forms, grid as pose_grid, solver
from uneven_planner.core.terrain import FourierTerrain, height_and_gradient
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.sim.terrains import make_terrain

VEHICLE = Vehicle()
H, W = VEHICLE.half_length, VEHICLE.half_width
K = 24  # poses per batch everywhere, so each model compiles once for the whole module


def plane(sx: float, sy: float, z0: float = 0.3, w: float = 1e-4) -> FourierTerrain:
    """Plane z = z0 + sx x + sy y near the origin: sines of a 60 km wavelength (error < 1e-8 m)."""
    return FourierTerrain(cos_freqs=jnp.zeros((1, 2)), a=jnp.array([z0]),
                          sin_freqs=jnp.array([[w, 0.0], [0.0, w]]),
                          b=jnp.array([sx / w, sy / w]), center=jnp.zeros(2),
                          radius=jnp.asarray(7.0))


def saddle(c: float, w: float = 0.01) -> FourierTerrain:
    """Saddle z = c x y near the origin: c / (2 w^2) (cos w(x - y) - cos w(x + y))."""
    k = c / (2.0 * w * w)
    return FourierTerrain(cos_freqs=jnp.array([[w, -w], [w, w]]), a=jnp.array([k, -k]),
                          sin_freqs=jnp.zeros((1, 2)), b=jnp.zeros(1), center=jnp.zeros(2),
                          radius=jnp.asarray(7.0))


def hills(seed: int, amplitude: float, max_wavenumber: float, n: int = 40) -> FourierTerrain:
    """Random smooth hills: n cosines and n sines, wavenumbers up to ``max_wavenumber``."""
    rng = np.random.default_rng(seed)
    scale = amplitude / np.sqrt(n)
    return FourierTerrain(
        cos_freqs=jnp.asarray(rng.uniform(-max_wavenumber, max_wavenumber, (n, 2))),
        a=jnp.asarray(rng.normal(0.0, scale, n)),
        sin_freqs=jnp.asarray(rng.uniform(-max_wavenumber, max_wavenumber, (n, 2))),
        b=jnp.asarray(rng.normal(0.0, scale, n)), center=jnp.zeros(2), radius=jnp.asarray(7.0))


def plane_pose(sx, sy, x, y, yaw, z0=0.3):
    """Analytic (z, roll, pitch) of the vehicle resting on z = z0 + sx x + sy y.

    The body z axis is the plane normal n; in the yawed frame n = (n_f, n_l, n_z) and
    R e_z = (sin p cos r, -sin r, cos p cos r), so roll = -asin(n_l), pitch = atan2(n_f, n_z);
    base_link is the leg length above the plane along n.
    """
    k = np.sqrt(1.0 + sx * sx + sy * sy)
    n_f = (-sx * np.cos(yaw) - sy * np.sin(yaw)) / k
    n_l = (sx * np.sin(yaw) - sy * np.cos(yaw)) / k
    return z0 + sx * x + sy * y + VEHICLE.leg_length * k, -np.arcsin(n_l), np.arctan2(n_f, 1 / k)


def poses_on_ring(count: int, radius: float, seed: int = 0):
    """Planar poses (x, y, yaw) inside a disc, yaw anywhere."""
    rng = np.random.default_rng(seed)
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, count))
    a = rng.uniform(0.0, 2.0 * np.pi, count)
    yaw = rng.uniform(-np.pi, np.pi, count)
    return jnp.asarray(r * np.cos(a)), jnp.asarray(r * np.sin(a)), jnp.asarray(yaw)


@pytest.fixture(scope='module')
def rough():
    """Hills with 1-1.5 m wavelengths (slopes up to ~25 deg), exact and tabulated."""
    terrain = hills(3, 0.12, 4.0)
    return terrain, pose_model.terrain_grid(terrain)


def test_grid_matches_the_fourier_model(rough):
    terrain, grid = rough
    x, y, _ = poses_on_ring(2000, 7.0, seed=1)
    for got, want, tol in zip(pose_model.surface(grid, x, y), height_and_gradient(terrain, x, y),
                              (1e-6, 5e-5, 5e-5)):
        assert float(jnp.max(jnp.abs(got - want))) < tol


def test_grid_derivatives_are_the_interpolants_exact_partials(rough):
    _, grid = rough
    x, y, _ = poses_on_ring(K, 5.0, seed=2)
    args = (grid.table, grid.origin, grid.resolution)

    def z(px, py):
        return pose_grid._grid_eval(*args, px, py, 0)[0]

    # Plain autodiff through the polynomial (the cell index has no derivative) ...
    dz = [jax.grad(z, argnums=k) for k in (0, 1)]
    d2z = [[jax.grad(dz[i], argnums=k) for k in (0, 1)] for i in (0, 1)]
    want = [z, dz[0], dz[1], d2z[0][0], d2z[0][1], d2z[1][1]]
    got = pose_grid._grid_eval(*args, x, y, 2)
    for g, w in zip(got, want):
        np.testing.assert_allclose(g, jax.vmap(w)(x, y), rtol=1e-9, atol=1e-9)
    # ... is what the custom JVP of surface gives, in forward and reverse mode, to any order.
    for mode in (jax.jacfwd, jax.jacrev):
        slope = jax.vmap(mode(lambda px, py: pose_model.surface(grid, px, py)[1], argnums=(0, 1)))
        np.testing.assert_allclose(jnp.stack(slope(x, y)), jnp.stack(got[3:5]), rtol=1e-9,
                                   atol=1e-9)
    third = jax.vmap(jax.hessian(lambda px, py: pose_model.surface(grid, px, py)[2],
                                 argnums=(0, 1)))(x, y)
    np.testing.assert_allclose(third[0][1], jax.vmap(jax.grad(d2z[1][1], argnums=0))(x, y),
                               rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(third[1][1], jax.vmap(jax.grad(d2z[1][1], argnums=1))(x, y),
                               rtol=1e-8, atol=1e-8)
    # The table enters linearly: the JVP w.r.t. the table is the lookup of the tangent table.
    tangent = jnp.asarray(np.random.default_rng(0).normal(size=grid.table.shape))

    def on(table):
        return pose_model.surface(pose_model.TerrainGrid(table, grid.origin, grid.resolution),
                                  x, y)

    _, out = jax.jvp(on, (grid.table,), (tangent,))
    for a, b in zip(out, on(tangent)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize('model', pose_model.MODELS)
def test_inclined_plane_matches_the_analytic_pose(model):
    sx, sy = 0.25, -0.15
    terrain = plane(sx, sy)
    x, y, yaw = poses_on_ring(K, 2.0)
    surfaces = (terrain, pose_model.terrain_grid(terrain)) if model == 'reduced' else (
        pose_model.terrain_grid(terrain),)
    for surface in surfaces:
        p = pose_model.predict_poses(surface, VEHICLE, x, y, yaw, model=model)
        z, roll, pitch = plane_pose(sx, sy, np.asarray(x), np.asarray(y), np.asarray(yaw))
        np.testing.assert_allclose(p.z, z, atol=1e-8)
        np.testing.assert_allclose(p.roll, roll, atol=1e-8)
        np.testing.assert_allclose(p.pitch, pitch, atol=1e-8)
        assert float(jnp.max(p.residual)) < 1e-8 and float(jnp.max(jnp.abs(p.gaps))) < 1e-8
        on_plane = 0.3 + sx * p.contacts[..., 0] + sy * p.contacts[..., 1]
        np.testing.assert_allclose(p.contacts[..., 2], on_plane, atol=1e-8)
        assert bool(jnp.all(p.converged))


def test_roll_and_pitch_signs():
    slope = np.arctan(0.2)
    yaw = jnp.zeros(K).at[:4].set(jnp.array([0.0, np.pi / 2, -np.pi / 2, np.pi]))
    zeros = jnp.zeros(K)
    rising_left = pose_model.predict_poses(pose_model.terrain_grid(plane(0.0, 0.2)), VEHICLE,
                                           zeros, zeros, yaw)
    rising_ahead = pose_model.predict_poses(pose_model.terrain_grid(plane(0.2, 0.0)), VEHICLE,
                                            zeros, zeros, zeros)
    roll, pitch = np.asarray(rising_left.roll[:4]), np.asarray(rising_left.pitch[:4])
    # Facing +x, ground rising to the left (+y): left side up, a positive roll.
    assert roll[0] == pytest.approx(slope, abs=1e-9) and abs(pitch[0]) < 1e-9
    # Facing +y it rises ahead: nose up, a negative pitch (REP-103); facing -y, behind.
    assert pitch[1] == pytest.approx(-slope, abs=1e-9) and abs(roll[1]) < 1e-9
    assert pitch[2] == pytest.approx(slope, abs=1e-9) and abs(roll[2]) < 1e-9
    # Facing -x it rises to the right: a negative roll.
    assert roll[3] == pytest.approx(-slope, abs=1e-9) and abs(pitch[3]) < 1e-9
    assert float(rising_ahead.pitch[0]) == pytest.approx(-slope, abs=1e-9)
    assert abs(float(rising_ahead.roll[0])) < 1e-9


def test_twisted_ground_has_a_residual_and_three_wheel_contact():
    c = 0.1  # z = c x y: the wheel footprints' heights are +-c h w, a pure twist
    twist = c * H * W
    x, y, yaw = jnp.zeros(K), jnp.zeros(K), jnp.zeros(K)
    terrain = pose_model.terrain_grid(saddle(c))
    four = pose_model.predict_poses(terrain, VEHICLE, x, y, yaw, model='wheel')
    reduced = pose_model.predict_poses(terrain, VEHICLE, x, y, yaw, model='reduced')
    three = pose_model.predict_poses(terrain, VEHICLE, x, y, yaw, model='wheel3')
    # Four-wheel least squares: every gap +-twist, so the residual is 2 twist.
    assert float(reduced.residual[0]) == pytest.approx(2 * twist, rel=0.01)
    np.testing.assert_allclose(np.abs(reduced.gaps[0]), twist, rtol=0.02)
    assert float(four.residual[0]) == pytest.approx(2 * twist, rel=0.05)
    # One-sided contact: three wheels touch, one of the floating diagonal (rear-left or
    # front-right, whose ground is low) is lifted by about four times the twist.
    gaps = np.asarray(three.gaps[0])
    lifted = int(np.argmax(gaps))
    assert lifted in (1, 3)
    assert gaps[lifted] == pytest.approx(4 * twist, rel=0.05)
    # (The reported gaps are those of one contact refinement, within 1e-6 m of the exact.)
    assert np.max(np.abs(np.delete(gaps, lifted))) < 1e-6
    assert float(three.residual[0]) == pytest.approx(float(four.residual[0]), rel=1e-3)
    # Its centre of mass is lower than in the stance lifting the other wheel.
    other = 4 - lifted

    @jax.jit
    def com_height(wheel):
        mask = 1.0 - jax.nn.one_hot(wheel, 4)
        theta = (terrain, forms._geometry(VEHICLE, jnp.float64), 0.0, 0.0, 0.0)

        def step(v):
            return solver._gn_step(forms._wheel_gaps, v, theta, mask)

        u, _ = solver._iterate(step, solver._flat_start(theta), 8)
        return u[0] + pose_model.rotation(0.0, u[1], u[2])[2] @ jnp.asarray(VEHICLE.com)

    assert float(com_height(lifted)) < float(com_height(other))


def test_models_agree_on_smooth_ground():
    terrain = pose_model.terrain_grid(hills(5, 0.08, 0.8))
    x, y, yaw = poses_on_ring(K, 5.0, seed=3)
    poses = {m: pose_model.predict_poses(terrain, VEHICLE, x, y, yaw, model=m)
             for m in pose_model.MODELS}
    ref = poses['wheel']
    for model, p in poses.items():
        assert bool(jnp.all(p.converged)), model
        assert float(jnp.max(p.residual)) < 5e-3, model
        dz = jnp.abs(p.z - ref.z)
        dangle = jnp.maximum(jnp.abs(p.roll - ref.roll), jnp.abs(p.pitch - ref.pitch))
        if model == 'wheel3':
            # Resting on three wheels differs from the four-wheel fit by about its residual.
            assert bool(jnp.all(dz < ref.residual)) and bool(jnp.all(dangle < ref.residual / W))
        else:
            assert float(jnp.max(dz)) < 1e-4 and float(jnp.max(dangle)) < 2e-5, model


def test_batch_matches_single_poses(rough):
    _, grid = rough
    x, y, yaw = (v.reshape(2, 3) for v in poses_on_ring(6, 5.0, seed=4))
    batch = pose_model.predict_poses(grid, VEHICLE, x, y, yaw, model='reduced')
    assert batch.z.shape == (2, 3) and batch.contacts.shape == (2, 3, 4, 3)
    assert batch.gaps.shape == (2, 3, 4) and batch.converged.shape == (2, 3)
    for i in range(2):
        for j in range(3):
            one = pose_model.predict_pose(grid, VEHICLE, x[i, j], y[i, j], yaw[i, j],
                                          model='reduced')
            for name in ('z', 'roll', 'pitch', 'residual', 'contacts', 'gaps'):
                np.testing.assert_allclose(getattr(one, name), getattr(batch, name)[i, j],
                                           atol=1e-12)


@pytest.mark.parametrize('model', ['wheel', 'reduced'])
def test_attitude_is_the_poses_z_roll_pitch_on_the_host(rough, model):
    _, grid = rough
    for x, y, yaw in zip(*(np.asarray(v) for v in poses_on_ring(4, 5.0, seed=7))):
        attitude = pose_model.predict_attitude(grid, VEHICLE, x, y, yaw, model=model)
        one = pose_model.predict_pose(grid, VEHICLE, x, y, yaw, model=model)
        assert isinstance(attitude, np.ndarray) and attitude.shape == (3,)
        np.testing.assert_allclose(attitude, [one.z, one.roll, one.pitch], atol=1e-12)


@pytest.fixture(scope='module')
def hazard():
    """The fitted hazard patch: realistic rough ground (slopes to ~17 deg), tabulated."""
    return pose_model.terrain_grid(fit_patch(make_terrain('hazard', seed=0), (0.0, 0.0)))


def test_warm_start_from_a_neighbouring_pose(hazard):
    x, y, yaw = poses_on_ring(K, 5.0, seed=5)
    cold = pose_model.predict_poses(hazard, VEHICLE, x, y, yaw)
    moved = pose_model.predict_poses(hazard, VEHICLE, x + 0.02, y - 0.01, yaw + 0.01)
    warm = pose_model.predict_poses(hazard, VEHICLE, x + 0.02, y - 0.01, yaw + 0.01,
                                    iterations=2, warm=cold)
    tuple_warm = pose_model.predict_poses(hazard, VEHICLE, x + 0.02, y - 0.01, yaw + 0.01,
                                          iterations=2, warm=(cold.z, cold.roll, cold.pitch))
    for name in ('z', 'roll', 'pitch'):
        np.testing.assert_allclose(getattr(warm, name), getattr(moved, name), atol=1e-9)
        np.testing.assert_allclose(getattr(tuple_warm, name), getattr(warm, name), atol=0)


@pytest.mark.slow
@pytest.mark.parametrize('ground', ('hazard', 'rough'))
def test_default_iterations_converge(ground, request):
    grid = request.getfixturevalue(ground)
    grid = grid[1] if ground == 'rough' else grid
    x, y, yaw = poses_on_ring(K, 6.0, seed=6)
    for model in pose_model.MODELS:
        p = pose_model.predict_poses(grid, VEHICLE, x, y, yaw, model=model)
        ref = pose_model.predict_poses(grid, VEHICLE, x, y, yaw, model=model, iterations=12)
        if ground == 'hazard':
            assert bool(jnp.all(p.converged)), model
        # Very rough ground (residuals to 15 cm) converges linearly, yet to 1e-5 in 4 steps.
        for name in ('z', 'roll', 'pitch'):
            error = jnp.abs(getattr(p, name) - getattr(ref, name))
            # wheel3's two Newton steps per stance leave 2e-5 rad (0.001 deg) where the
            # stances rock by ~20 deg.
            bound = 1e-9 if ground == 'hazard' else (5e-5 if model == 'wheel3' else 1e-5)
            assert float(jnp.max(error)) < bound, (model, name)


def test_float32_changes_the_pose_by_less_than_003_mm_and_deg(hazard):
    grid = hazard
    x, y, yaw = poses_on_ring(K, 6.0, seed=7)
    grid32 = jax.tree.map(lambda a: a.astype(jnp.float32), grid)
    for model in ('wheel3',):
        p64 = pose_model.predict_poses(grid, VEHICLE, x, y, yaw, model=model)
        p32 = pose_model.predict_poses(grid32, VEHICLE, x, y, yaw, model=model)
        assert p32.z.dtype == jnp.float32
        assert float(jnp.max(jnp.abs(p32.z - p64.z))) < 3e-5
        for angle in ('roll', 'pitch'):
            error = jnp.max(jnp.abs(getattr(p32, angle) - getattr(p64, angle)))
            assert float(jnp.degrees(error)) < 0.03


def test_one_wheel_contact_refinement_is_enough(hazard):
    grid = hazard
    geometry = forms._geometry(VEHICLE, jnp.float64)
    x, y, yaw = poses_on_ring(K, 6.0, seed=8)
    p = pose_model.predict_poses(grid, VEHICLE, x, y, yaw, model='wheel3')

    def gaps(refinements):
        return jax.vmap(lambda *a: forms._wheel_contact(
            a[3:], (grid, geometry) + a[:3], refinements)[0])(x, y, yaw, p.z, p.roll, p.pitch)

    assert float(jnp.max(jnp.abs(gaps(1) - gaps(4)))) < 1e-6


def test_options_are_checked():
    terrain = plane(0.0, 0.0)
    with pytest.raises(ValueError, match='unknown pose model'):
        pose_model.predict_pose(terrain, VEHICLE, 0.0, 0.0, 0.0, model='tripod')
    with pytest.raises(ValueError, match='iterations'):
        pose_model.predict_poses(terrain, VEHICLE, 0.0, 0.0, 0.0, iterations=0)


def test_terrain_grid_covers_the_patch():
    terrain = hills(1, 0.05, 1.0)
    grid = pose_model.terrain_grid(terrain)
    n = int(round(2 * pose_model.GRID_HALF_SIZE / pose_model.GRID_RESOLUTION)) + 1
    assert grid.table.shape == (n, n, 4)
    np.testing.assert_allclose(grid.origin, -pose_model.GRID_HALF_SIZE)
    edge = pose_model.GRID_HALF_SIZE - 1e-9
    z, _, _ = pose_model.surface(grid, jnp.array([-edge, edge]), jnp.array([edge, -edge]))
    want, _, _ = height_and_gradient(terrain, jnp.array([-edge, edge]), jnp.array([edge, -edge]))
    np.testing.assert_allclose(z, want, atol=1e-9)
