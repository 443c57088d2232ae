"""Terrain fit: exact recovery, held-out accuracy, input handling, gradient-descent fit."""

import jax.numpy as jnp
import numpy as np
import pytest

from uneven_planner.core.terrain import FourierTerrain, height
from uneven_planner.core.terrain_fit import (
    bench_terrain_fit, fit_gradient_descent, fit_quality, fit_ridge, frequency_lattice,
    lattice_spacing)

CENTER = np.array([2.0, -1.0])


def disc_points(rng, count, center=CENTER, radius=7.0):
    """Uniform random (x, y) in the disc."""
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, count))
    phi = rng.uniform(-np.pi, np.pi, count)
    return center[0] + r * np.cos(phi), center[1] + r * np.sin(phi)


def grid_points(center=CENTER, radius=7.0, spacing=0.15):
    """One (x, y) at the middle of each fit bin in the disc, so binning is exact."""
    g = -radius + (np.arange(int(np.ceil(2 * radius / spacing))) + 0.5) * spacing
    gx, gy = np.meshgrid(g, g)
    keep = np.hypot(gx, gy) <= radius
    return gx[keep] + center[0], gy[keep] + center[1]


def gaussian_hills(seed, count=8, sigma=(1.0, 3.0), amplitude=0.4):
    """Analytic height function: a sum of Gaussian bumps of random sign around CENTER."""
    rng = np.random.default_rng(seed)
    bumps = [(CENTER + rng.uniform(-8, 8, 2), rng.uniform(*sigma), rng.normal(0, amplitude))
             for _ in range(count)]

    def f(x, y):
        return sum(a * np.exp(-((x - c[0]) ** 2 + (y - c[1]) ** 2) / (2 * s * s))
                   for c, s, a in bumps)
    return f


def cloud(f, x, y):
    return np.column_stack([x, y, f(x, y)])


def test_lattice_is_a_half_plane_sorted_by_wavenumber():
    lattice = frequency_lattice(100)
    assert lattice.shape == (101, 2)
    assert tuple(lattice[0]) == (0, 0)
    norms = np.hypot(lattice[:, 0], lattice[:, 1])
    assert np.all(np.diff(norms) >= 0.0)
    keys = {tuple(k) for k in lattice}
    assert len(keys) == 101
    assert not any((-i, -j) in keys for i, j in keys if (i, j) != (0, 0))


def test_recovers_a_terrain_made_of_lattice_frequencies():
    rng = np.random.default_rng(0)
    lattice, dk = frequency_lattice(100), lattice_spacing(7.0)
    true = FourierTerrain(cos_freqs=jnp.asarray(dk * lattice[:100]),
                          a=jnp.asarray(rng.normal(0.0, 0.02, 100)),
                          sin_freqs=jnp.asarray(dk * lattice[1:]),
                          b=jnp.asarray(rng.normal(0.0, 0.02, 100)),
                          center=jnp.asarray(CENTER), radius=jnp.asarray(7.0))

    def f(x, y):
        return np.asarray(height(true, x, y))

    held = cloud(f, *disc_points(rng, 5000))
    fit = fit_ridge(cloud(f, *grid_points()), CENTER, ridge=0.0)
    assert fit_quality(fit, held)['max_abs_m'] < 1e-8
    np.testing.assert_allclose(fit.cos_freqs, true.cos_freqs)
    np.testing.assert_allclose(fit.center, CENTER)
    # The default ridge weight costs micrometres.
    assert fit_quality(fit_ridge(cloud(f, *grid_points()), CENTER), held)['rmse_m'] < 1e-5


@pytest.mark.parametrize('noise', [0.0, 0.02])
def test_smooth_hills_held_out_error_is_millimetric(noise):
    rng = np.random.default_rng(1)
    f = gaussian_hills(seed=2)
    train = cloud(f, *disc_points(rng, 20000))
    train[:, 2] += rng.normal(0.0, noise, train.shape[0])
    quality = fit_quality(fit_ridge(train, CENTER), cloud(f, *disc_points(rng, 20000)))
    assert quality['rmse_m'] < (0.5e-3 if noise == 0.0 else 5e-3)
    assert quality['num_points'] == 20000


def test_points_outside_the_patch_and_non_finite_rows_are_ignored():
    rng = np.random.default_rng(3)
    f = gaussian_hills(seed=4)
    inside = cloud(f, *disc_points(rng, 3000))
    far = np.column_stack([CENTER[0] + rng.uniform(7.5, 9.0, 500), rng.normal(0, 5, 500),
                           np.full(500, 100.0)])
    bad = inside[:3].copy()
    bad[0, 0], bad[1, 2], bad[2, 1] = np.nan, np.inf, -np.inf
    reference = fit_ridge(inside, CENTER)
    polluted = fit_ridge(np.concatenate([far, inside, bad]), CENTER)
    np.testing.assert_allclose(polluted.a, reference.a, atol=1e-12)
    np.testing.assert_allclose(polluted.b, reference.b, atol=1e-12)


def test_rejects_malformed_input_and_too_few_points():
    rng = np.random.default_rng(5)
    points = cloud(gaussian_hills(seed=6), *disc_points(rng, 1000))
    with pytest.raises(ValueError, match=r'\(M, 3\)'):
        fit_ridge(points[:, :2], CENTER)
    with pytest.raises(ValueError, match='center'):
        fit_ridge(points, (np.nan, 0.0))
    with pytest.raises(ValueError, match='too few points'):
        fit_ridge(points[:150], CENTER)
    with pytest.raises(ValueError, match='too few points'):
        fit_ridge(points + [20.0, 0.0, 0.0], CENTER)
    with pytest.raises(ValueError, match='inside the terrain patch'):
        fit_quality(fit_ridge(points, CENTER), points[:10] + [30.0, 0.0, 0.0])


def test_singular_normal_equations_need_a_ridge_weight():
    # Three columns of points: the basis is rank deficient across x, so only ridge > 0 solves.
    y = np.linspace(-6.9, 6.9, 300)
    strip = np.concatenate([np.column_stack([np.full_like(y, x), y, np.sin(y)])
                            for x in (-0.15, 0.0, 0.15)])
    with pytest.raises(ValueError, match='singular'):
        fit_ridge(strip, (0.0, 0.0), ridge=0.0)
    with pytest.raises(ValueError, match='ridge'):
        fit_ridge(strip, (0.0, 0.0), ridge=-1.0)
    fit = fit_ridge(strip, (0.0, 0.0))
    assert fit_quality(fit, strip)['rmse_m'] < 2e-3


def test_heights_at_an_altitude_fit_as_well_as_near_zero():
    rng = np.random.default_rng(10)
    f = gaussian_hills(seed=11)
    train = cloud(f, *disc_points(rng, 10000))
    held = cloud(f, *disc_points(rng, 5000))
    near = fit_quality(fit_ridge(train, CENTER), held)['rmse_m']
    lifted = fit_quality(fit_ridge(train + [0.0, 0.0, 850.0], CENTER),
                         held + [0.0, 0.0, 850.0])['rmse_m']
    assert lifted == pytest.approx(near, rel=1e-3, abs=1e-7)


def test_fit_quality_reports_rmse_and_max_error():
    rng = np.random.default_rng(7)
    f = gaussian_hills(seed=8)
    x, y = grid_points(spacing=0.3)
    fit = fit_ridge(cloud(f, x, y), CENTER, bin_size=0.3)
    probe = cloud(lambda px, py: np.asarray(height(fit, px, py)), *disc_points(rng, 100))
    probe[:, 2] += np.where(np.arange(100) == 0, 0.05, 0.01)
    quality = fit_quality(fit, probe)
    assert quality['max_abs_m'] == pytest.approx(0.05, abs=1e-12)
    assert quality['rmse_m'] == pytest.approx(np.sqrt((0.05 ** 2 + 99 * 0.01 ** 2) / 100),
                                              abs=1e-12)


# A small problem (3 m patch, N = 20, one point per 0.25 m bin) keeps the descent quick; with
# one point per bin the fit's training loss is the squared RMSE over those points.
SMALL = {'radius': 3.0, 'num_frequencies': 20, 'bin_size': 0.25, 'max_points': 512}


def small_cloud(center, seed=9):
    f = gaussian_hills(seed=seed, count=12, sigma=(0.5, 1.5), amplitude=0.3)
    return cloud(f, *grid_points(center, SMALL['radius'], SMALL['bin_size']))


def test_gradient_descent_cold_start_improves_on_the_mean():
    points = small_cloud(CENTER)
    fit = fit_gradient_descent(points, CENTER, steps=150, learning_rate=1e-2, **SMALL)
    rmse = fit_quality(fit, points)['rmse_m']
    assert rmse < 0.5 * np.std(points[:, 2])


def test_gradient_descent_warm_started_from_ridge_does_not_get_worse():
    points = small_cloud(CENTER)
    ridge = fit_ridge(points, CENTER, **SMALL)
    fit = fit_gradient_descent(points, CENTER, init=ridge, steps=100, **SMALL)
    assert fit_quality(fit, points)['rmse_m'] <= fit_quality(ridge, points)['rmse_m'] + 1e-12
    np.testing.assert_allclose(fit.center, CENTER)


def test_gradient_descent_moves_a_previous_fit_to_the_new_centre():
    # The previous cycle's frequencies carry over and the weights are re-solved in the new
    # frame, so the start is the new centre's ridge fit and descent keeps it or improves it.
    old_center, new_center = CENTER, CENTER + [1.0, 0.5]
    previous = fit_ridge(small_cloud(old_center), old_center, **SMALL)
    points = small_cloud(new_center)
    fit = fit_gradient_descent(points, new_center, init=previous, steps=50, **SMALL)
    np.testing.assert_allclose(fit.center, new_center)
    np.testing.assert_allclose(fit.radius, SMALL['radius'])
    ridge_here = fit_ridge(points, new_center, **SMALL)
    assert fit_quality(fit, points)['rmse_m'] <= fit_quality(ridge_here, points)['rmse_m'] + 1e-9
    with pytest.raises(ValueError, match='frequencies'):
        fit_gradient_descent(points, new_center, init=previous, steps=1,
                             **{**SMALL, 'num_frequencies': 10})


def test_bench_reports_medians():
    result = bench_terrain_fit(num_points=5000, repeats=2)
    assert result['terrain_fit_points'] == 5000
    assert 0.0 < result['terrain_fit_ms'] < 5000.0
    assert result['terrain_fit_compile_ms'] > 0.0
