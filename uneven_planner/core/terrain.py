"""The terrain model of the patch: the paper's Fourier series, optionally plus a residual spline.

f(x, y) = sum_n a_n cos(w1n u + w2n v) + b_n sin(w3n u + w4n v) + r(x, y), with (u, v) =
(x, y) - center: the Fourier part lives in a local frame centred on the robot (the 7 m patch),
which keeps the phases small and the fit well conditioned. r is an optional residual
correction, a uniform bicubic B-spline on a square knot lattice (``Residual``, C2): the paper's
N = 100 series cannot resolve features of the robot's own size (1-3 m bumps, rocks, steps),
the spline at 0.1 m knots can. Without it (``residual=None``) the model is the paper's.
Evaluation takes world coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import jax
import jax.numpy as jnp

from uneven_planner.core.program_cache import Program

PATCH_RADIUS = 7.0  # metres, the paper's receding-horizon patch


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Residual:
    """Uniform bicubic B-spline r(x, y) = sum_ij coef[i, j] B(x / s - i) B(y / s - j).

    Attributes:
        coef: (nx, ny) control values, metres; knot [i, j] at world origin + s (i, j).
        origin: (2,) world x, y of knot [0, 0].
        spacing: knot spacing s, metres.
    """

    coef: jax.Array
    origin: jax.Array
    spacing: jax.Array


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class FourierTerrain:
    """Fitted terrain patch; a JAX pytree, so it can be passed into jit-compiled functions.

    Attributes:
        cos_freqs: (N, 2) wavenumbers (w1n, w2n) of the cosine terms, rad/m.
        a: (N,) cosine weights, metres.
        sin_freqs: (N, 2) wavenumbers (w3n, w4n) of the sine terms, rad/m.
        b: (N,) sine weights, metres.
        center: (2,) world x, y of the local frame's origin (the patch centre).
        radius: patch radius in metres (the model is trusted inside it only).
        residual: the residual spline added to the series, or None (the paper's model).
    """

    cos_freqs: jax.Array
    a: jax.Array
    sin_freqs: jax.Array
    b: jax.Array
    center: jax.Array
    radius: jax.Array
    residual: Optional[Residual] = None

    @property
    def num_frequencies(self) -> int:
        """N, the number of frequencies (cosine and sine terms each)."""
        return int(self.a.shape[-1])


def height(terrain: FourierTerrain, x: jax.Array, y: jax.Array) -> jax.Array:
    """Terrain height at world (x, y); broadcasts over any matching shapes."""
    return height_and_gradient(terrain, x, y)[0]


def _series_height(terrain: FourierTerrain, x: jax.Array, y: jax.Array) -> jax.Array:
    """The Fourier series alone (no residual spline) at world (x, y), a Program per shape.

    The smooth part of the model, against which the cycle measures how far observed ground
    departs from it (``nav.coverage.model_residual``).
    """
    u = jnp.asarray(x) - terrain.center[0]
    v = jnp.asarray(y) - terrain.center[1]
    pc = u[..., None] * terrain.cos_freqs[:, 0] + v[..., None] * terrain.cos_freqs[:, 1]
    ps = u[..., None] * terrain.sin_freqs[:, 0] + v[..., None] * terrain.sin_freqs[:, 1]
    return jnp.cos(pc) @ terrain.a + jnp.sin(ps) @ terrain.b


def _height_and_gradient(terrain: FourierTerrain, x: jax.Array,
                         y: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Height and its analytic gradient (z, dz/dx, dz/dy) at world (x, y).

    The gradient reuses the sines and cosines of the height, so it costs one evaluation.
    A Program (once per shape, loaded on later starts): op-by-op dispatch cost milliseconds
    per call on the replan path.
    """
    u = jnp.asarray(x) - terrain.center[0]
    v = jnp.asarray(y) - terrain.center[1]
    pc = u[..., None] * terrain.cos_freqs[:, 0] + v[..., None] * terrain.cos_freqs[:, 1]
    ps = u[..., None] * terrain.sin_freqs[:, 0] + v[..., None] * terrain.sin_freqs[:, 1]
    cc, sc = jnp.cos(pc), jnp.sin(pc)
    cs, ss = jnp.cos(ps), jnp.sin(ps)
    z = cc @ terrain.a + ss @ terrain.b
    da = -sc * terrain.a
    db = cs * terrain.b
    dzdx = da @ terrain.cos_freqs[:, 0] + db @ terrain.sin_freqs[:, 0]
    dzdy = da @ terrain.cos_freqs[:, 1] + db @ terrain.sin_freqs[:, 1]
    if terrain.residual is not None:
        r, rx, ry = residual_and_gradient(terrain.residual, x, y)
        z, dzdx, dzdy = z + r, dzdx + rx, dzdy + ry
    return z, dzdx, dzdy


series_height = Program(_series_height, 'series_height')
height_and_gradient = Program(_height_and_gradient, 'height_and_gradient')


def _bspline_weights(t: jax.Array) -> tuple[list, list]:
    """Cubic B-spline weights of knots floor - 1 .. floor + 2 at fraction t, and d/dt."""
    s = 1.0 - t
    values = [s ** 3 / 6.0, (3.0 * t ** 3 - 6.0 * t ** 2 + 4.0) / 6.0,
              (-3.0 * t ** 3 + 3.0 * t ** 2 + 3.0 * t + 1.0) / 6.0, t ** 3 / 6.0]
    slopes = [-s ** 2 / 2.0, (3.0 * t ** 2 - 4.0 * t) / 2.0,
              (-3.0 * t ** 2 + 2.0 * t + 1.0) / 2.0, t ** 2 / 2.0]
    return values, slopes


def residual_and_gradient(residual: Residual, x: jax.Array,
                          y: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The residual spline and its gradient at world (x, y).

    Points outside the lattice read the border cells' polynomials (the model is trusted
    inside the patch only, which the lattice covers).
    """
    x, y = jnp.broadcast_arrays(jnp.asarray(x), jnp.asarray(y))
    nx, ny = residual.coef.shape
    gx = (x - residual.origin[0]) / residual.spacing
    gy = (y - residual.origin[1]) / residual.spacing
    ix = jnp.clip(jnp.floor(gx), 1, nx - 3)
    iy = jnp.clip(jnp.floor(gy), 1, ny - 3)
    wx, dwx = _bspline_weights(gx - ix)
    wy, dwy = _bspline_weights(gy - iy)
    ix, iy = ix.astype(jnp.int32) - 1, iy.astype(jnp.int32) - 1
    z = jnp.zeros_like(gx)
    zx = jnp.zeros_like(gx)
    zy = jnp.zeros_like(gx)
    for a in range(4):
        row_v = jnp.zeros_like(gx)
        row_d = jnp.zeros_like(gx)
        for b in range(4):
            c = residual.coef[ix + a, iy + b]
            row_v = row_v + wy[b] * c
            row_d = row_d + dwy[b] * c
        z = z + wx[a] * row_v
        zx = zx + dwx[a] * row_v
        zy = zy + wx[a] * row_d
    return z, zx / residual.spacing, zy / residual.spacing
