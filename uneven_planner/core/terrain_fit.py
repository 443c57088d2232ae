"""Fit the paper's Fourier terrain model to a point cloud over the robot's 7 m patch.

Two fitters, both returning a :class:`FourierTerrain` in the patch's local frame:

- :func:`fit_ridge` (default): fixed low-wavenumber frequencies on a lattice, closed-form ridge
  least squares in float64. Because every wavevector sits on a lattice of spacing ``dk``, every
  entry of the normal equations is a sum of ``w_p exp(i q . u_p)`` for a lattice ``q``; those sums
  factor as ``X^T diag(w) Y`` with ``X = exp(i dk a u)``, ``Y = exp(i dk b v)`` (powers of one
  complex exponential per point), so the (2N x 2N) Gram matrix costs (4I+1)(2J+1) = 561 complex
  products per point for N = 100 instead of (2N)^2 = 40k, and no per-frequency sine or cosine.
  The result is exact, not an approximation.
- :func:`fit_gradient_descent`: the paper's method, Adam on all frequencies and weights of the
  least-squares loss, warm started from a previous fit.

Points are first binned on a square grid (``bin_size``): each occupied bin becomes one point at
the centroid of its points, carrying their mean height, all bins weighted equally. Binning makes
the fit an area-weighted one (a LiDAR's dense near field would otherwise dominate), averages
sensor noise, and bounds the work. Rows with a NaN or infinite coordinate are dropped (LiDAR
drivers mark missing returns that way); points outside the disc are ignored.
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache, partial
import time
from typing import Optional

import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
import optax
from scipy import ndimage

from uneven_planner.core import pose as pose_model
from uneven_planner.core.program_cache import Program
from uneven_planner.core.terrain import FourierTerrain, height, PATCH_RADIUS, Residual

DEFAULT_FREQUENCIES = 100
DEFAULT_RIDGE = 1e-8
DEFAULT_BIN_SIZE = 0.15
DEFAULT_MAX_POINTS = 8192
TERRAIN_MODELS = ('residual', 'fourier')
DEFAULT_TERRAIN_MODEL = 'residual'
# N of each model's series: the paper's 100, and 50 under the residual spline, where N = 25 to
# 200 gave the same held-out error (5.1-5.4 mm RMSE over patches fitted to LiDAR scans of the
# rough kinds, 8.5 mm for the paper's model) and N = 50 halves the ridge solve's cost.
MODEL_FREQUENCIES = {'residual': 50, 'fourier': DEFAULT_FREQUENCIES}
DEFAULT_KNOT_SPACING = 0.1  # metres, the residual spline's knots
# Metres, Gaussian of the residual's hole filling: Q1 from scans on the rough kinds (seed 1, 20
# poses, wheel3) had roll / pitch p95 1.13 / 1.17 / 1.39 deg at 0.15 / 0.3 / 0.6 m.
DEFAULT_FILL_SIGMA = 0.3
# Filled knots fade to zero below this Gaussian weight of observed knots around them.
FILL_WEIGHT = 0.05
# Longest period of the lattice, in patch diameters: >1 so that the disc's data need not be
# periodic across the lattice's period (no wrap-around constraint between opposite edges).
PERIOD_FACTOR = 1.25


def frequency_lattice(num_frequencies: int) -> np.ndarray:
    """Integer lattice indices (N + 1, 2) of the fit's wavevectors, lowest |k| first.

    A half plane (j > 0, or j = 0 and i >= 0) suffices, since cos and sin of -k are those of k up
    to sign. The cosine terms use rows 0..N-1 (row 0 is the zero frequency, the mean) and the
    sine terms rows 1..N, so all 2N basis functions are independent. Multiply by
    :func:`lattice_spacing` for wavenumbers in rad/m.
    """
    if num_frequencies < 1:
        raise ValueError(f'num_frequencies must be at least 1, got {num_frequencies}')
    extent = int(np.ceil(np.sqrt(2.0 * (num_frequencies + 1) / np.pi))) + 2
    i, j = np.meshgrid(np.arange(-extent, extent + 1), np.arange(0, extent + 1), indexing='ij')
    i, j = i.ravel(), j.ravel()
    keep = (j > 0) | (i >= 0)
    i, j = i[keep], j[keep]
    order = np.lexsort((np.arctan2(j, i), i * i + j * j))
    return np.column_stack([i[order], j[order]])[:num_frequencies + 1]


def lattice_spacing(radius: float) -> float:
    """Wavenumber spacing dk (rad/m) of the lattice for a patch of the given radius."""
    return 2.0 * np.pi / (2.0 * radius * PERIOD_FACTOR)


def _validated(points, center, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Finite points inside the disc, as local (u, v, z) rows, and the centre as floats."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f'points must be an (M, 3) array of x, y, z, got shape {pts.shape}')
    c = np.asarray(center, dtype=np.float64)
    if c.shape != (2,) or not np.all(np.isfinite(c)):
        raise ValueError(f'center must be two finite numbers x, y, got {center!r}')
    if not np.isfinite(radius) or radius <= 0.0:
        raise ValueError(f'radius must be a positive number, got {radius!r}')
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    local = pts - np.array([c[0], c[1], 0.0])
    return local[np.hypot(local[:, 0], local[:, 1]) <= radius], c


def _binned(local: np.ndarray, radius: float, bin_size: float, num_frequencies: int,
            max_points: int) -> np.ndarray:
    """Bin centroids as a (max_points, 4) array of u, v, z, weight (padding has weight 0).

    If more bins are occupied than ``max_points``, a fixed-seed random subset is kept.
    """
    if not np.isfinite(bin_size) or bin_size <= 0.0:
        raise ValueError(f'bin_size must be a positive number, got {bin_size!r}')
    cells = int(np.ceil(2.0 * radius / bin_size))
    ij = np.clip(((local[:, :2] + radius) / bin_size).astype(np.int64), 0, cells - 1)
    key = ij[:, 0] * cells + ij[:, 1]
    counts = np.bincount(key, minlength=cells * cells)
    occupied = np.flatnonzero(counts)
    needed = 2 * num_frequencies
    if occupied.size < needed:
        raise ValueError(
            f'too few points to fit {num_frequencies} frequencies: need points in at least '
            f'{needed} distinct {bin_size:g} m bins inside the {radius:g} m patch, got '
            f'{occupied.size} ({local.shape[0]} points)')
    sums = np.stack([np.bincount(key, local[:, k], minlength=cells * cells)[occupied]
                     for k in range(3)], axis=1)
    cent = sums / counts[occupied, None]
    if cent.shape[0] > max_points:
        cent = cent[np.random.default_rng(0).choice(cent.shape[0], max_points, replace=False)]
    out = np.zeros((max_points, 4))
    out[:cent.shape[0], :3] = cent
    out[:cent.shape[0], 3] = 1.0
    return out


def _lattice_sum_index(ab: np.ndarray, i_max: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Flat indices into F (a in [-2I, 2I], b in [0, 2J]) and conjugation signs for pairs ab.

    F(-q) = conj F(q) for real weights, so pairs with b < 0 read F(-a, -b) conjugated.
    """
    flip = ab[..., 1] < 0
    a = np.where(flip, -ab[..., 0], ab[..., 0])
    b = np.where(flip, -ab[..., 1], ab[..., 1])
    return (a + 2 * i_max) * width + b, np.where(flip, -1.0, 1.0)


@lru_cache(maxsize=8)
def _ridge_solver(num_frequencies: int):
    """Ridge solve Program: (P, 4) rows u, v, z, w, dk, ridge -> (cos_freqs, a, sin_freqs, b).

    The N-frequency lattice's index tables are baked into the compiled function as constants.
    """
    n = num_frequencies
    lattice = frequency_lattice(n)
    i_max, j_max = int(np.abs(lattice[:, 0]).max()), int(lattice[:, 1].max())
    width = 2 * j_max + 1
    k = np.concatenate([lattice[:n], lattice[1:n + 1]])
    diff_idx, diff_sign = _lattice_sum_index(k[:, None] - k[None, :], i_max, width)
    sum_idx, _ = _lattice_sum_index(k[:, None] + k[None, :], i_max, width)
    lin_idx, _ = _lattice_sum_index(k, i_max, width)
    is_cos = np.arange(2 * n) < n
    cc = is_cos[:, None] & is_cos[None, :]
    ss = ~is_cos[:, None] & ~is_cos[None, :]

    def powers(e: jax.Array, count: int) -> list:
        out = [jnp.ones_like(e)]
        for _ in range(count):
            out.append(out[-1] * e)
        return out

    def solve(data: jax.Array, dk: jax.Array, ridge: jax.Array) -> jax.Array:
        u, v, z, w = data[:, 0], data[:, 1], data[:, 2], data[:, 3]
        total = jnp.sum(w)
        # Fit heights about their mean (a map frame may sit at an altitude of hundreds of metres).
        mean = jnp.sum(w * z) / total
        z = z - mean
        xp = powers(jnp.exp(1j * dk * u), 2 * i_max)
        x = jnp.stack([jnp.conj(p) for p in xp[:0:-1]] + xp, axis=1)
        y = jnp.stack(powers(jnp.exp(1j * dk * v), 2 * j_max), axis=1)
        # F[a, b] = sum_p w_p exp(i dk (a u_p + b v_p)), and the same weighted by z_p.
        f = jnp.concatenate([w[:, None] * x, (w * z)[:, None] * x], axis=1).T @ y
        f_w, f_z = f[:x.shape[1]].ravel(), f[x.shape[1]:].ravel()
        f_diff = f_w[diff_idx]
        f_diff = f_diff.real + 1j * diff_sign * f_diff.imag
        f_sum = f_w[sum_idx]
        # cos k.u cos l.u = (cos (k-l).u + cos (k+l).u) / 2; likewise sin sin and cos sin.
        gram = 0.5 * jnp.where(cc, (f_diff + f_sum).real,
                               jnp.where(ss, (f_diff - f_sum).real,
                                         jnp.where(is_cos[:, None], (f_sum - f_diff).imag,
                                                   (f_sum + f_diff).imag)))
        rhs = jnp.where(is_cos, f_z[lin_idx].real, f_z[lin_idx].imag)
        gram = gram / total + ridge * jnp.eye(2 * n)
        coef = jsl.cho_solve(jsl.cho_factor(gram), rhs / total)
        # Row 0 of the lattice is the zero frequency: its cosine is the constant 1.
        return dk * lattice[:n], coef[:n].at[0].add(mean), dk * lattice[1:n + 1], coef[n:]

    return Program(solve, 'ridge_solve', n)


def fit_ridge(points, center, radius: float = PATCH_RADIUS,
              num_frequencies: int = DEFAULT_FREQUENCIES, ridge: float = DEFAULT_RIDGE,
              max_points: int = DEFAULT_MAX_POINTS,
              bin_size: float = DEFAULT_BIN_SIZE) -> FourierTerrain:
    """Closed-form ridge fit of the Fourier model on a fixed frequency lattice.

    Minimises mean_bins (f - z)^2 + ridge * (|a|^2 + |b|^2) in float64 by Cholesky of the
    normal equations (their condition number reaches ~1e16 without the ridge term).

    Args:
        points: (M, 3) world x, y, z; non-finite rows are dropped, points outside the disc
            of ``radius`` around ``center`` ignored.
        center: world (x, y) of the patch centre, the model's local origin.
        radius: patch radius in metres.
        num_frequencies: N; the model has N cosine and N sine terms.
        ridge: Tikhonov weight, relative to the mean squared residual in m^2.
        max_points: bins kept (a fixed-seed random subset beyond it); the padded, static size of
            the compiled solve.
        bin_size: side of the square bins in metres.

    Raises:
        ValueError: for a malformed array or centre, fewer than 2N occupied bins, or normal
            equations that are singular (only possible with ``ridge`` = 0).
    """
    local, c = _validated(points, center, radius)
    return _ridge_fit(local, c, radius, num_frequencies, ridge, max_points, bin_size)


def _ridge_fit(local: np.ndarray, c: np.ndarray, radius: float, num_frequencies: int,
               ridge: float, max_points: int, bin_size: float) -> FourierTerrain:
    """:func:`fit_ridge` on points already validated (``_validated``: local rows, centre)."""
    data = _binned(local, radius, bin_size, num_frequencies, max_points)
    if not np.isfinite(ridge) or ridge < 0.0:
        raise ValueError(f'ridge must be a non-negative number, got {ridge!r}')
    # NumPy scalars, not Python floats: the outputs are then not weakly typed, so functions
    # jitted on a fitted terrain compile once, not once more than for any other terrain.
    cos_freqs, a, sin_freqs, b = _ridge_solver(num_frequencies)(
        data, np.float64(lattice_spacing(radius)), np.float64(ridge))
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError(f'the normal equations are singular for these points; use a ridge '
                         f'weight above {ridge:g}')
    return FourierTerrain(cos_freqs=cos_freqs, a=a, sin_freqs=sin_freqs, b=b,
                          center=jnp.asarray(c), radius=jnp.asarray(float(radius)))


def _basis(u: jax.Array, v: jax.Array, cos_freqs: jax.Array,
           sin_freqs: jax.Array) -> jax.Array:
    """(P, 2N) design matrix of the cosine then sine terms at local (u, v)."""
    pc = u[:, None] * cos_freqs[:, 0] + v[:, None] * cos_freqs[:, 1]
    ps = u[:, None] * sin_freqs[:, 0] + v[:, None] * sin_freqs[:, 1]
    return jnp.concatenate([jnp.cos(pc), jnp.sin(ps)], axis=1)


@jax.jit
def _weights_for(data: jax.Array, cos_freqs: jax.Array, sin_freqs: jax.Array,
                 ridge: jax.Array) -> jax.Array:
    """Ridge-optimal weights (2N,) for arbitrary fixed frequencies (dense normal equations)."""
    w = data[:, 3]
    basis = _basis(data[:, 0], data[:, 1], cos_freqs, sin_freqs)
    gram = (basis * w[:, None]).T @ basis / jnp.sum(w)
    rhs = basis.T @ (w * data[:, 2]) / jnp.sum(w)
    return jsl.cho_solve(jsl.cho_factor(gram + ridge * jnp.eye(gram.shape[0])), rhs)


def _loss(params: tuple, data: jax.Array) -> jax.Array:
    """Weighted mean squared residual of the model (cos_freqs, a, sin_freqs, b) at the bins."""
    cos_freqs, a, sin_freqs, b = params
    pred = _basis(data[:, 0], data[:, 1], cos_freqs, sin_freqs) @ jnp.concatenate([a, b])
    w = data[:, 3]
    return jnp.sum(w * (pred - data[:, 2]) ** 2) / jnp.sum(w)


@partial(jax.jit, static_argnames=('steps',))
def _adam(params: tuple, data: jax.Array, steps: int, learning_rate: jax.Array) -> tuple:
    """Adam with a cosine-decayed step; returns the iterate of lowest loss (the start included)."""
    opt = optax.adam(optax.cosine_decay_schedule(learning_rate, steps, alpha=0.01))
    grad_fn = jax.value_and_grad(_loss)

    def keep_better(loss, p, best_l, best_p):
        better = loss < best_l
        return (jnp.where(better, loss, best_l),
                jax.tree_util.tree_map(lambda new, old: jnp.where(better, new, old), p, best_p))

    def step(carry, _):
        p, state, best_l, best_p = carry
        loss, g = grad_fn(p, data)
        best_l, best_p = keep_better(loss, p, best_l, best_p)
        updates, state = opt.update(g, state, p)
        return (optax.apply_updates(p, updates), state, best_l, best_p), None

    carry = (params, opt.init(params), jnp.asarray(jnp.inf), params)
    (last, _, best_l, best_p), _ = jax.lax.scan(step, carry, None, length=steps)
    return keep_better(_loss(last, data), last, best_l, best_p)[1]


def fit_gradient_descent(points, center, radius: float = PATCH_RADIUS,
                         num_frequencies: int = DEFAULT_FREQUENCIES,
                         init: Optional[FourierTerrain] = None, steps: int = 300,
                         learning_rate: float = 3e-3, max_points: int = 4096,
                         bin_size: float = DEFAULT_BIN_SIZE,
                         ridge: float = DEFAULT_RIDGE) -> FourierTerrain:
    """Fit by the paper's method: Adam on all frequencies and weights of the least squares.

    The loss is the mean squared residual over the binned points (as :func:`fit_ridge`). The
    step size decays from ``learning_rate`` by a cosine schedule to 1 % of it, and the best
    iterate seen is returned, so the result is never worse than the start on this data.

    Start: ``init`` as given when its centre equals ``center``. A fit from another centre (the
    last planning cycle's) keeps its frequencies, and its weights are re-solved in closed form in
    the new frame: the paper's form has independent cosine and sine frequencies, so a shifted
    phase cos(k.u + phi) is not representable exactly, but the terrain's wavevectors carry over.
    Without ``init``: the lattice of :func:`fit_ridge` with all weights zero except the mean
    (a cold start, the paper's setting with no previous fit).

    What it reaches (N = 100, 7 m patch, 20k points, held-out RMSE, defaults): cold, 2.4 mm on
    smooth hills where the ridge fit has 0.04 mm, and 8.4 mm against 7.4 mm on rough terrain
    (bumps of 0.4-1 m width); warm from the ridge fit it keeps 0.04 mm and reaches 7.1 mm.
    300 steps on 4096 bins take 10-40 s on a shared 2-core CPU, against ~20 ms for the ridge fit.

    Raises:
        ValueError: as :func:`fit_ridge`, or for an ``init`` with another N.
    """
    if steps < 0:
        raise ValueError(f'steps must be non-negative, got {steps}')
    local, c = _validated(points, center, radius)
    data = _binned(local, radius, bin_size, num_frequencies, max_points)
    if init is None:
        lattice = frequency_lattice(num_frequencies)
        dk = lattice_spacing(radius)
        mean = float(np.sum(data[:, 2] * data[:, 3]) / np.sum(data[:, 3]))
        params = (jnp.asarray(dk * lattice[:num_frequencies]),
                  jnp.zeros(num_frequencies).at[0].set(mean),
                  jnp.asarray(dk * lattice[1:num_frequencies + 1]),
                  jnp.zeros(num_frequencies))
    else:
        if init.num_frequencies != num_frequencies:
            raise ValueError(f'init has {init.num_frequencies} frequencies, expected '
                             f'{num_frequencies}')
        params = (jnp.asarray(init.cos_freqs, jnp.float64), jnp.asarray(init.a, jnp.float64),
                  jnp.asarray(init.sin_freqs, jnp.float64), jnp.asarray(init.b, jnp.float64))
        if not np.allclose(np.asarray(init.center), c, rtol=0.0, atol=1e-9):
            coef = _weights_for(jnp.asarray(data), params[0], params[2], ridge)
            params = (params[0], coef[:num_frequencies], params[2], coef[num_frequencies:])
    best = _adam(params, jnp.asarray(data), steps, learning_rate)
    return FourierTerrain(cos_freqs=best[0], a=best[1], sin_freqs=best[2], b=best[3],
                          center=jnp.asarray(c), radius=jnp.asarray(float(radius)))


def fit_quality(terrain: FourierTerrain, points) -> dict:
    """Held-out error of a fit: RMSE and max |error| in metres over the finite points in its disc.

    Returns:
        dict with ``rmse_m``, ``max_abs_m`` and ``num_points`` (the points evaluated).

    Raises:
        ValueError: for a malformed array or no finite point inside the disc.
    """
    local, c = _validated(points, np.asarray(terrain.center), float(terrain.radius))
    if local.shape[0] == 0:
        raise ValueError('no finite point lies inside the terrain patch')
    err = np.asarray(height(terrain, local[:, 0] + c[0], local[:, 1] + c[1])) - local[:, 2]
    return {'rmse_m': float(np.sqrt(np.mean(err ** 2))), 'max_abs_m': float(np.abs(err).max()),
            'num_points': int(local.shape[0])}


def synthetic_cloud(num_points: int, center=(0.0, 0.0), radius: float = PATCH_RADIUS,
                    seed: int = 0) -> np.ndarray:
    """LiDAR-like (M, 3) cloud over smooth hills: ring density ~ 1/range, 2 cm height noise."""
    rng = np.random.default_rng(seed)
    r = rng.uniform(0.5, radius, num_points)
    phi = rng.uniform(-np.pi, np.pi, num_points)
    x, y = center[0] + r * np.cos(phi), center[1] + r * np.sin(phi)
    z = np.zeros(num_points)
    for _ in range(8):
        cx, cy = center + rng.uniform(-radius, radius, 2)
        s = rng.uniform(1.0, 3.0)
        z += rng.normal(0.0, 0.4) * np.exp(-((x - cx) ** 2 + (y - cy) ** 2) / (2 * s * s))
    return np.column_stack([x, y, z + rng.normal(0.0, 0.02, num_points)])


def bench_terrain_fit(num_points: int = 20000, repeats: int = 20,
                      num_frequencies: Optional[int] = None,
                      model: str = DEFAULT_TERRAIN_MODEL) -> dict:
    """Time the planner's terrain pipeline end to end on a LiDAR-like cloud of 20k points.

    One call is :func:`fit_terrain` (binning included) plus the grid the planner builds from it
    (``pose.terrain_grid`` in float32, as ``Planner.prepare``).

    Returns:
        dict with ``terrain_fit_ms`` (median after compilation), ``terrain_fit_compile_ms``
        (the first call), ``terrain_fit_points``, ``terrain_model`` and ``num_frequencies``.
    """
    cloud = synthetic_cloud(num_points)
    center = (0.0, 0.0)
    if num_frequencies is None:
        num_frequencies = MODEL_FREQUENCIES[model]

    def once() -> float:
        start = time.perf_counter()
        fitted = fit_terrain(cloud, center, model=model, num_frequencies=num_frequencies)
        jax.block_until_ready(pose_model.terrain_grid(fitted, table_dtype=jnp.float32).table)
        return 1e3 * (time.perf_counter() - start)

    compile_ms = once()
    times = [once() for _ in range(repeats)]
    return {'terrain_fit_ms': float(np.median(times)), 'terrain_fit_compile_ms': compile_ms,
            'terrain_fit_points': num_points, 'terrain_model': model,
            'num_frequencies': num_frequencies}


def fit_terrain(points, center, radius: float = PATCH_RADIUS,
                model: str = DEFAULT_TERRAIN_MODEL,
                num_frequencies: Optional[int] = None) -> FourierTerrain:
    """Fit the terrain model ``model`` (``TERRAIN_MODELS``) with its default settings.

    ``'fourier'``: :func:`fit_ridge`, the paper's model. ``'residual'``: :func:`fit_residual`,
    the same series plus a residual spline at 0.1 m knots. ``num_frequencies`` None: the
    model's N (``MODEL_FREQUENCIES``).

    Raises:
        ValueError: for an unknown model, or as the fitter does.
    """
    if model not in TERRAIN_MODELS:
        raise ValueError(f'unknown terrain model {model!r}; choose one of '
                         f'{", ".join(TERRAIN_MODELS)}')
    if num_frequencies is None:
        num_frequencies = MODEL_FREQUENCIES[model]
    if model == 'fourier':
        return fit_ridge(points, center, radius=radius, num_frequencies=num_frequencies)
    if model == 'residual':
        return fit_residual(points, center, radius=radius, num_frequencies=num_frequencies)


def fit_residual(points, center, radius: float = PATCH_RADIUS,
                 num_frequencies: int = MODEL_FREQUENCIES['residual'],
                 spacing: float = DEFAULT_KNOT_SPACING, ridge: float = DEFAULT_RIDGE,
                 bin_size: float = DEFAULT_BIN_SIZE,
                 fill_sigma: float = DEFAULT_FILL_SIGMA) -> FourierTerrain:
    """The Fourier fit of :func:`fit_ridge` plus a residual cubic B-spline at ``spacing`` knots.

    1. The series is fitted as by :func:`fit_ridge` (its 0.15 m bins, N frequencies).
    2. The points are binned on the knot lattice (bins centred on the knots; the lattice's phase
       is the first point's position modulo ``spacing``, so gridded input such as a DEM or the
       rolling map lands on the knots), and each bin's mean height less the series at the bin's
       centroid is the residual at its knot (exact for gridded input; for scattered points the
       residual's own slope times the centroid's offset is the error).
    3. Knots without a point get the Gaussian-weighted (``fill_sigma``) mean of the residuals
       around them, faded to zero (the series alone) where no point is within ~2 sigma: holes
       behind crests and beyond the scans fall back to the smooth series without a step.
    4. The knot residuals are the spline's control values as they are: the spline smooths
       them ([1, 4, 1] / 6 along each axis at the knots), so a knot's noise does not become a
       slope. Interpolating them instead (the cubic quasi-interpolant (-1, 8, -1) / 6 first)
       turned the robot's own map, whose cells carry centimetres of LiDAR noise and odometry
       drift, into 45 deg ripples where the ground sloped 7 deg, and the pose solve there
       into upside-down poses (docs/terrains.md, "Smoothing, not interpolating").

    The lattice covers the square of half side ``pose.GRID_HALF_SIZE`` around the centre (the
    patch and the wheels' reach). Arguments as :func:`fit_ridge`.

    Raises:
        ValueError: as :func:`fit_ridge`, or for a non-positive spacing.
    """
    if not np.isfinite(spacing) or spacing <= 0.0:
        raise ValueError(f'spacing must be a positive number, got {spacing!r}')
    local, c = _validated(points, center, radius)
    base = _ridge_fit(local, c, radius, num_frequencies, ridge, DEFAULT_MAX_POINTS, bin_size)
    residual = _zero_residual(c, np.mod(local[0, :2] + c, spacing), spacing)
    size = residual.coef.shape[0]
    origin = np.asarray(residual.origin)
    table = np.asarray(pose_model.terrain_grid(replace(base, residual=residual),
                                               table_dtype=jnp.float32).table)
    # Bins centred on the inner knots (those the table covers).
    knots = (local[:, :2] + c - origin) / spacing
    ij = np.clip(np.rint(knots).astype(np.int64), 1, size - 2)
    key = ij[:, 0] * size + ij[:, 1]
    counts = np.bincount(key, minlength=size * size)
    occupied = np.flatnonzero(counts)
    n = counts[occupied]
    dx, dy, mean_z = (np.bincount(key, w, minlength=counts.size)[occupied] / n
                      for w in (knots[:, 0] - ij[:, 0], knots[:, 1] - ij[:, 1], local[:, 2]))
    # The series at the bin's centroid, from its value and slope at the knot (the table's
    # fields are f, h f_x, h f_y; the offsets are in knots): second-order error ~1e-4 m.
    node = table[occupied // size - 1, occupied % size - 1]
    series = node[:, 0] + dx * node[:, 1] + dy * node[:, 2]
    coef = _residual_coefficients(occupied, mean_z - series, size, fill_sigma / spacing)
    return replace(base, residual=replace(residual, coef=jnp.asarray(coef)))


def _zero_residual(center: np.ndarray, phase: np.ndarray, spacing: float) -> Residual:
    """A zero residual spline on the lattice of the given phase, covering the patch square.

    Its inner knots cover the square of half side ``pose.GRID_HALF_SIZE`` around ``center``.
    The knot count does not depend on the phase, so every fit has the same shapes.
    """
    half = pose_model.GRID_HALF_SIZE
    inner = int(round(2.0 * half / spacing)) + 2
    origin = np.floor((center - half - phase) / spacing) * spacing + phase - spacing
    return Residual(coef=jnp.zeros((inner + 2, inner + 2)), origin=jnp.asarray(origin),
                    spacing=jnp.asarray(float(spacing)))


def empty_terrain(num_frequencies: Optional[int] = None,
                  model: str = DEFAULT_TERRAIN_MODEL) -> FourierTerrain:
    """A flat terrain at the origin with the structure and shapes of ``model``'s fits.

    For compiling ahead of the first fit (``Planner.warmup``): jitted functions compile once
    per structure and shape.
    """
    if model not in TERRAIN_MODELS:
        raise ValueError(f'unknown terrain model {model!r}; choose one of '
                         f'{", ".join(TERRAIN_MODELS)}')
    num_frequencies = num_frequencies or MODEL_FREQUENCIES[model]
    zeros = jnp.zeros(num_frequencies)
    flat = FourierTerrain(cos_freqs=jnp.zeros((num_frequencies, 2)), a=zeros,
                          sin_freqs=jnp.zeros((num_frequencies, 2)), b=zeros,
                          center=jnp.zeros(2), radius=jnp.asarray(PATCH_RADIUS))
    if model == 'fourier':
        return flat
    return replace(flat, residual=_zero_residual(np.zeros(2), np.zeros(2),
                                                 DEFAULT_KNOT_SPACING))


def _residual_coefficients(occupied: np.ndarray, values: np.ndarray, size: int,
                           sigma_knots: float) -> np.ndarray:
    """B-spline control values (size, size): the occupied knots' residuals, holes filled."""
    known = np.zeros(size * size, dtype=bool)
    known[occupied] = True
    known = known.reshape(size, size)
    sampled = np.zeros(size * size)
    sampled[occupied] = values
    sampled = sampled.reshape(size, size)
    weight = ndimage.gaussian_filter(known.astype(float), sigma_knots, mode='constant')
    total = ndimage.gaussian_filter(sampled, sigma_knots, mode='constant')
    # The mean of the residuals around a hole, faded out where its weight falls below that of
    # a point's own half-neighbourhood.
    fade = np.clip(weight / FILL_WEIGHT, 0.0, 1.0)
    return np.where(known, sampled, fade * total / np.maximum(weight, 1e-12))
