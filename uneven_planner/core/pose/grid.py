"""The terrain model tabulated for speed: a C1 bicubic Hermite grid and its derivatives.

Evaluating the Fourier model (2N sines and cosines per point) dominates the pose solver's cost,
so the fast path tabulates the model once per terrain fit (``terrain_grid``: values, slopes and
the twist on a 5 cm grid, built with four matrix products) and interpolates it with C1 bicubic
Hermite patches; every function of the pose package accepts either a ``FourierTerrain`` (exact,
slow) or a ``TerrainGrid`` (fast), through ``surface``. Gradients w.r.t. the terrain weights
flow through the grid build.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
from typing import Any, Optional, Union

import jax
from jax.custom_derivatives import SymbolicZero
import jax.numpy as jnp

from uneven_planner.core.pose.elementwise import _barrier
from uneven_planner.core.program_cache import Program
from uneven_planner.core.terrain import FourierTerrain, height_and_gradient, PATCH_RADIUS

GRID_RESOLUTION = 0.05  # metres
GRID_HALF_SIZE = PATCH_RADIUS + 0.5  # metres: the 7 m patch plus the wheels' reach


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class TerrainGrid:
    """Terrain model tabulated on a square grid for fast C1 bicubic Hermite lookup.

    Attributes:
        table: (nx, ny, 4) node values (f, h f_x, h f_y, h^2 f_xy), node [i, j] at world
            origin + h (i, j).
        origin: (2,) world x, y of node [0, 0].
        resolution: grid step h, metres.
    """

    table: jax.Array
    origin: jax.Array
    resolution: jax.Array


Terrain = Union[FourierTerrain, TerrainGrid]


def terrain_grid(terrain: FourierTerrain, resolution: float = GRID_RESOLUTION,
                 half_size: float = GRID_HALF_SIZE, table_dtype: Any = None) -> TerrainGrid:
    """Tabulate the terrain model around its centre, exactly, with separable matrix products.

    cos(w1 u + w2 v) = cos(w1 u) cos(w2 v) - sin(w1 u) sin(w2 v), so the heights, slopes and
    twist on an n x n grid are four (n, 4N) x (4N, n) products. The Hermite interpolation error
    is about h^4 max|f''''| / 384: < 1e-6 m at h = 5 cm for wavelengths above ~0.6 m.

    A terrain with a residual spline is tabulated on the spline's knot lattice less its border
    knots (``resolution`` and ``half_size`` are then the lattice's): a bicubic Hermite cell with
    the exact values, slopes and twists at its corners reproduces the spline's bicubic piece on
    that cell, so the grid is exact for the residual; the Fourier part's Hermite error at
    h = 0.1 m is below ~1e-5 m for N <= 100 on the 7 m patch. The residual's four fields are
    3-tap stencils of the control values.

    ``table_dtype`` (e.g. float32, 2-4x faster) is the dtype the table is built in; it is
    returned in the terrain's dtype, with its origin computed in that dtype. A Program per
    ``resolution``, ``half_size`` and ``table_dtype``.
    """
    build = None if table_dtype is None else jnp.dtype(table_dtype).name
    return _grid_program(float(resolution), float(half_size), build)(terrain)


@functools.lru_cache(maxsize=16)
def _grid_program(resolution: float, half_size: float, table_dtype: Optional[str]) -> Program:
    """The tabulation's Program for one resolution, half size and table dtype."""
    return Program(functools.partial(_tabulate, resolution=resolution, half_size=half_size,
                                     table_dtype=table_dtype),
                   'terrain_grid', (resolution, half_size, str(table_dtype)))


def _tabulate(terrain: FourierTerrain, resolution: float, half_size: float,
              table_dtype: Optional[str]) -> TerrainGrid:
    """:func:`terrain_grid`'s body, traced once per :func:`_grid_program`."""
    dtype = terrain.a.dtype
    build = dtype if table_dtype is None else jnp.dtype(table_dtype)
    residual = terrain.residual
    if residual is None:
        n = int(round(2.0 * half_size / resolution)) + 1
        h = jnp.asarray(resolution, dtype)
        offsets_x = offsets_y = jnp.arange(n, dtype=dtype) * h - half_size
        origin = terrain.center - half_size
    else:
        nx, ny = residual.coef.shape
        h = residual.spacing.astype(dtype)
        origin = residual.origin + h
        offsets_x = origin[0] - terrain.center[0] + h * jnp.arange(nx - 2, dtype=dtype)
        offsets_y = origin[1] - terrain.center[1] + h * jnp.arange(ny - 2, dtype=dtype)
    cast = jax.tree.map(lambda a: a.astype(build), terrain)
    table = _fourier_table(cast, offsets_x.astype(build), offsets_y.astype(build),
                           h.astype(build))
    if residual is not None:
        table = table + _residual_table(cast.residual.coef)
    return TerrainGrid(table=table.astype(dtype), origin=origin, resolution=h)


def _fourier_table(terrain: FourierTerrain, offsets_x: jax.Array, offsets_y: jax.Array,
                   h: jax.Array) -> jax.Array:
    """(nx, ny, 4) Hermite table (f, h f_x, h f_y, h^2 f_xy) of the series at the offsets."""
    (w1, w2), (w3, w4) = terrain.cos_freqs.T, terrain.sin_freqs.T
    a, b = terrain.a, terrain.b
    c1, s1 = jnp.cos(offsets_x[:, None] * w1), jnp.sin(offsets_x[:, None] * w1)
    c2, s2 = jnp.cos(offsets_y[:, None] * w2), jnp.sin(offsets_y[:, None] * w2)
    c3, s3 = jnp.cos(offsets_x[:, None] * w3), jnp.sin(offsets_x[:, None] * w3)
    c4, s4 = jnp.cos(offsets_y[:, None] * w4), jnp.sin(offsets_y[:, None] * w4)
    right = jnp.concatenate([c2, s2, c4, s4], axis=1)  # (ny, 4N), along y
    left = jnp.stack([
        jnp.concatenate([c1 * a, -s1 * a, s3 * b, c3 * b], axis=1),
        h * jnp.concatenate([-s1 * a * w1, -c1 * a * w1, c3 * b * w3, -s3 * b * w3], axis=1),
        h * jnp.concatenate([-s1 * a * w2, -c1 * a * w2, c3 * b * w4, -s3 * b * w4], axis=1),
        h * h * jnp.concatenate([-c1 * a * w1 * w2, s1 * a * w1 * w2,
                                 -s3 * b * w3 * w4, -c3 * b * w3 * w4], axis=1),
    ])  # (4, nx, 4N), along x
    return jnp.einsum('kin,jn->ijk', left, right)


def _residual_table(coef: jax.Array) -> jax.Array:
    """(nx - 2, ny - 2, 4) Hermite table of a cubic B-spline at its inner knots.

    At a knot the spline is (c[-1] + 4 c[0] + c[1]) / 6 along each axis and its slope in knot
    units (h f_x) is (c[1] - c[-1]) / 2.
    """
    def value(c, axis):
        lo, mid, hi = (jax.lax.slice_in_dim(c, k, c.shape[axis] - 2 + k, axis=axis)
                       for k in range(3))
        return (lo + 4.0 * mid + hi) / 6.0

    def slope(c, axis):
        lo = jax.lax.slice_in_dim(c, 0, c.shape[axis] - 2, axis=axis)
        hi = jax.lax.slice_in_dim(c, 2, c.shape[axis], axis=axis)
        return (hi - lo) / 2.0

    vx, dx = value(coef, 0), slope(coef, 0)
    return jnp.stack([value(vx, 1), value(dx, 1), slope(vx, 1), slope(dx, 1)], axis=-1)


def _partials(order):
    """(i, j) of the partial derivatives d^(i+j) f / dx^i dy^j up to total ``order``."""
    return tuple((i, n - i) for n in range(order + 1) for i in range(n, -1, -1))


def _hermite(k, r, lo, hi, lo_slope, hi_slope):
    """k-th derivative in r of the cubic Hermite interpolant on [0, 1] (k <= 3)."""
    if k == 0:
        r2 = r * r
        return (lo + r2 * (3.0 - 2.0 * r) * (hi - lo) + r * (1.0 - r) ** 2 * lo_slope
                + r2 * (r - 1.0) * hi_slope)
    if k == 1:
        return (6.0 * r * (1.0 - r) * (hi - lo) + (1.0 - r) * (1.0 - 3.0 * r) * lo_slope
                + r * (3.0 * r - 2.0) * hi_slope)
    if k == 2:
        return ((6.0 - 12.0 * r) * (hi - lo) + (6.0 * r - 4.0) * lo_slope
                + (6.0 * r - 2.0) * hi_slope)
    return 12.0 * (lo - hi) + 6.0 * (lo_slope + hi_slope)


def _grid_eval(table, origin, resolution, x, y, order):
    """Partial derivatives (``_partials(order)``) of the bicubic Hermite model at world (x, y).

    Outside the grid the border cells' polynomials are continued (the model is only trusted
    inside the patch anyway).
    """
    nx, ny = table.shape[:2]
    x, y = jnp.broadcast_arrays(x, y)
    gx = (x - origin[0]) / resolution
    gy = (y - origin[1]) / resolution
    # Materialised as floats: XLA folds the integer version of the barrier away.
    ix, iy = _barrier([jnp.clip(jnp.floor(gx), 0, nx - 2), jnp.clip(jnp.floor(gy), 0, ny - 2)])
    s, t = gx - ix, gy - iy
    # One (2, 8) slice per point: x nodes i, i+1; y nodes j, j+1 with their 4 fields each.
    start = [ix.astype(jnp.int32), 4 * iy.astype(jnp.int32)]
    dims = jax.lax.GatherDimensionNumbers(offset_dims=(x.ndim, x.ndim + 1),
                                          collapsed_slice_dims=(), start_index_map=(0, 1))
    w = jax.lax.gather(table.reshape(nx, ny * 4), jnp.stack(start, axis=-1), dims, (2, 8),
                       mode=jax.lax.GatherScatterMode.PROMISE_IN_BOUNDS)
    along_t = {}  # (x node, t order) -> (height, h * slope) interpolated along t

    def interpolated(a, j):
        if (a, j) not in along_t:
            along_t[a, j] = tuple(_hermite(j, t, w[..., a, k], w[..., a, 4 + k], w[..., a, k + 2],
                                           w[..., a, 6 + k]) for k in (0, 1))
        return along_t[a, j]

    out = []
    for i, j in _partials(order):
        if i > 3 or j > 3:
            out.append(jnp.zeros_like(s))
            continue
        (z0, x0), (z1, x1) = interpolated(0, j), interpolated(1, j)
        out.append(_hermite(i, s, z0, z1, x0, x1) / resolution ** (i + j))
    return tuple(out)


def _is_zero(t) -> bool:
    """Whether a custom_jvp tangent is a symbolic zero."""
    return isinstance(t, SymbolicZero)


@functools.partial(jax.custom_jvp, nondiff_argnums=(5,))
def _lookup(table, origin, resolution, x, y, order):
    """The grid model's partial derivatives up to ``order``.

    Its JVP is the next order's partials times (dx, dy), so derivatives of any order are
    plain products of one gather's polynomials, never autodiff through them.
    """
    return _grid_eval(table, origin, resolution, x, y, order)


def _lookup_jvp(order, primals, tangents):
    """d(partial_ij) = partial_(i+1)j dx + partial_i(j+1) dy, plus the table's linear part.

    The grid resolution is a build constant and is not differentiated.
    """
    table, origin, resolution, x, y = primals
    dtable, dorigin, _, dx, dy = tangents
    lower, higher = _partials(order), _partials(order + 1)
    values = _lookup(table, origin, resolution, x, y, order + 1)
    index = {ij: k for k, ij in enumerate(higher)}
    dx = jnp.zeros_like(values[0]) if _is_zero(dx) else dx
    dy = jnp.zeros_like(values[0]) if _is_zero(dy) else dy
    if not _is_zero(dorigin):
        dx, dy = dx - dorigin[0], dy - dorigin[1]
    tangent = [values[index[i + 1, j]] * dx + values[index[i, j + 1]] * dy for i, j in lower]
    if not _is_zero(dtable):
        linear = _lookup(dtable, origin, resolution, x, y, order)
        tangent = [a + b for a, b in zip(tangent, linear)]
    return values[:len(lower)], tuple(tangent)


_lookup.defjvp(_lookup_jvp, symbolic_zeros=True)


def surface(terrain: Terrain, x: jax.Array,
            y: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Height and gradient (z, dz/dx, dz/dy) of either terrain representation."""
    if isinstance(terrain, TerrainGrid):
        return _lookup(terrain.table, terrain.origin, terrain.resolution, x, y, 1)
    return height_and_gradient(terrain, x, y)


def _surface_height(terrain: Terrain, x: jax.Array, y: jax.Array) -> jax.Array:
    """The height alone of either terrain representation at world (x, y)."""
    return surface(terrain, x, y)[0]


# For heights asked from Python (the gates): a grid's lookup is ~28x faster than the
# series with its residual spline (2048 points: 0.31 against 8.7 ms), within 2 um of it.
surface_height = Program(_surface_height, 'surface_height')
