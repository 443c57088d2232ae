"""Pose predictor: z, roll and pitch of the rigid vehicle resting on the terrain model.

Given the terrain f and the planar pose (x, y, yaw), the predictor solves a small non-linear
least squares (NLS) problem for the height z of the ``base_link`` origin, roll beta and pitch
gamma (R = Rz(yaw) Ry(pitch) Rx(roll), REP-103), and returns the four contact points and the
least-squares residual, which says whether four-wheel contact is possible (paper's Remark 1).

Sign convention, from R = Rz Ry Rx and the body z axis R e_z = Rz (sin g cos b, -sin b,
cos g cos b): on a plane with unit normal n, written (n_f, n_l, n_z) in the yawed frame
(forward, left, up), the vehicle rests with roll = -asin(n_l) and pitch = atan2(n_f, n_z).
Ground rising to the vehicle's left (n_l < 0) gives a positive roll (left side up); ground
rising ahead (n_f < 0) gives a negative pitch (nose up).

Models (``model``, static):
    ``'paper'``: the paper's form: 15 unknowns (z, beta, gamma, x_ci, y_ci, z_ci), 16 equations
        (12 loop closure p_og + R [delta_i h, r_i w, -l] - p_oc,i, 4 terrain z_ci - f(x_ci,
        y_ci)), Gauss-Newton with the contact blocks eliminated in closed form (the exact
        15-unknown step, solved through a 3x3 Schur complement).
    ``'reduced'``: loop closure substituted: 3 unknowns, 4 residuals z_ci - f(x_ci, y_ci) at
        the body contact points p_og + R [delta_i h, r_i w, -l].
    ``'wheel'`` (default): each wheel is a disc of radius r in the body x-z plane around its
        hub; the residual is the disc's signed distance to the terrain's tangent plane at the
        contact point (found by one refinement from the point under the hub), so the disc
        touches the surface along its normal, not at a point under the hub.
    ``'wheel3'``: one-sided contact with the wheel geometry: the rigid vehicle rests on three
        wheels, in one of the two stances that rock about the diagonal the four-wheel fit
        leaves floating; the lower one, blended with the other over the band where both are
        statically stable, so the pose is continuous where the stance flips (``_one_sided``).
        ``residual`` still reports the four-wheel least-squares residual (to second order).

Speed: evaluating the Fourier model (2N sines and cosines per point) dominates the cost, so the
fast path tabulates the model once per terrain fit (``terrain_grid``: values, slopes and the
twist on a 5 cm grid, built with four matrix products) and interpolates it with C1 bicubic
Hermite patches; every function here accepts either a ``FourierTerrain`` (exact, slow) or a
``TerrainGrid`` (fast). Gradients w.r.t. the terrain weights flow through the grid build.

Gradients: the solver's iterations are not differentiated. ``_implicit`` attaches the implicit
function theorem's derivative of the optimality condition grad_u 1/2 ||g||^2 = 0 to the solution
(a ``custom_jvp``, so forward and reverse mode both work), w.r.t. x, y, yaw, the terrain and the
vehicle geometry. The residual's gradient is its partial derivative at the optimum (envelope
theorem).

Iterations: from the flat start (z from the height under the centre, roll / pitch from the
terrain normal there) Gauss-Newton reaches 1e-10 in 4 iterations on smooth hills; the defaults
(``DEFAULT_ITERATIONS``) leave margin, and a warm start from a neighbouring pose needs 2-3.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
from typing import Any, Optional, Union

import jax
from jax.custom_derivatives import SymbolicZero
import jax.numpy as jnp
import numpy as np

from uneven_planner.core.terrain import FourierTerrain, height_and_gradient, PATCH_RADIUS
from uneven_planner.core.vehicle import Vehicle

MODELS = ('paper', 'reduced', 'wheel', 'wheel3')
# The best match to the PyBullet Husky in validate-pose (one-sided three-wheel contact).
DEFAULT_MODEL = 'wheel3'
DEFAULT_ITERATIONS = {'paper': 4, 'reduced': 4, 'wheel': 4, 'wheel3': 2}
WHEEL_REFINEMENTS = 1  # contact-point refinements of the 'wheel' models (see _wheel_contact)
STANCE_ITERATIONS = 2  # Newton steps per 'wheel3' stance after the fit's linearisation
GRID_RESOLUTION = 0.05  # metres
GRID_HALF_SIZE = PATCH_RADIUS + 0.5  # metres: the 7 m patch plus the wheels' reach


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class Pose:
    """Predicted pose(s) of the vehicle on the terrain; a pytree, any batch shape (...).

    Attributes:
        z: (...,) height of the ``base_link`` origin, metres.
        roll: (...,) roll beta, radians.
        pitch: (...,) pitch gamma, radians.
        contacts: (..., 4, 3) world contact points in the paper's wheel order (see module doc).
        residual: (...,) four-wheel least-squares residual, metres: sqrt of the sum of squared
            residuals (four gaps; the 16 equations for ``'paper'``). ~0 iff four wheels touch.
        gaps: (..., 4) signed distance of each wheel above the terrain at the returned pose
            (vertical gap of the body contact point for ``'paper'`` and ``'reduced'``).
        converged: (...,) whether the last solver step was below the tolerance.
    """

    z: jax.Array
    roll: jax.Array
    pitch: jax.Array
    contacts: jax.Array
    residual: jax.Array
    gaps: jax.Array
    converged: jax.Array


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


@functools.partial(jax.jit, static_argnames=('resolution', 'half_size', 'table_dtype'))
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
    returned in the terrain's dtype, with its origin computed in that dtype.
    """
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


@jax.tree_util.register_dataclass
@dataclass(frozen=True)
class _Geometry:
    """Vehicle geometry as arrays, so a new vehicle does not recompile the solver."""

    contact: jax.Array  # (3, 4) paper's [delta_i h, r_i w, -l] in base_link, per component
    wheel: jax.Array  # (3, 4) wheel centres in base_link
    radius: jax.Array
    com: jax.Array  # (3,)


@functools.lru_cache(maxsize=32)
def _geometry(vehicle: Vehicle, dtype: Any) -> _Geometry:
    """Vehicle geometry in ``dtype``, cached per vehicle.

    NumPy arrays, so that a cache entry made while tracing holds no tracer and the call is
    safe inside any outer jit.
    """
    dtype = np.dtype(dtype)
    return _Geometry(contact=np.asarray(vehicle.contact_offsets().T, dtype),
                     wheel=np.asarray(vehicle.wheel_centers().T, dtype),
                     radius=np.asarray(vehicle.wheel_radius, dtype),
                     com=np.asarray(vehicle.com, dtype))


def _barrier(values):
    """Materialise values that several kernels consume, once (a tuple of same-shape arrays).

    XLA's CPU fusion otherwise recomputes cheap-looking producers (sines, the Hermite
    polynomials, the gather indices) inside every consumer kernel and for every element the
    consumer reads: that made an iteration ~5x slower. A reduction is not fused into its
    consumers, so the values go through one (sum of the value and a zero): ``optimization_
    barrier`` does not survive XLA's CPU pipeline.
    """
    values = tuple(jnp.broadcast_arrays(*values))
    stacked = jnp.stack(values + tuple(jnp.zeros_like(v) for v in values), axis=-1)
    summed = jnp.sum(stacked.reshape(stacked.shape[:-1] + (2, len(values))), axis=-2)
    return tuple(summed[..., i] for i in range(len(values)))


# The solver works per pose on tuples of component arrays (a 3-vector is (x, y, z), each of
# shape (4,) across the wheels, or scalars), so that every operation is elementwise: XLA then
# fuses an iteration into a few kernels, where stacked 3x3 matrices and batched tiny matrix
# products cost a kernel and a memory round trip each.

def _trig(yaw, roll, pitch):
    """(cos, sin) of yaw, roll and pitch, computed once (see ``_barrier``)."""
    ca, sa, cb, sb, cg, sg = _barrier(
        [jnp.cos(yaw), jnp.sin(yaw), jnp.cos(roll), jnp.sin(roll), jnp.cos(pitch),
         jnp.sin(pitch)])
    return (ca, sa), (cb, sb), (cg, sg)


def _rotate(trig, o):
    """R o with R = Rz(yaw) Ry(pitch) Rx(roll), for a body vector o = (ox, oy, oz)."""
    (ca, sa), (cb, sb), (cg, sg) = trig
    ox, oy, oz = o
    v1y = cb * oy - sb * oz
    v1z = sb * oy + cb * oz
    v2x = cg * ox + sg * v1z
    return ca * v2x - sa * v1y, sa * v2x + ca * v1y, cg * v1z - sg * ox


def rotation(yaw: jax.Array, roll: jax.Array, pitch: jax.Array) -> jax.Array:
    """R = Rz(yaw) Ry(pitch) Rx(roll), shape (..., 3, 3): base_link to world."""
    trig = _trig(yaw, roll, pitch)
    one, zero = jnp.ones_like(yaw), jnp.zeros_like(yaw)
    columns = [_rotate(trig, e) for e in ((one, zero, zero), (zero, one, zero),
                                          (zero, zero, one))]
    return jnp.stack([jnp.stack(c, axis=-1) for c in columns], axis=-1)


def _vdot(a, b):
    """Inner product of component tuples."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _wsum(a):
    """Sum over the four wheels by explicit additions (they fuse; a reduction would not)."""
    return a[..., 0] + a[..., 1] + a[..., 2] + a[..., 3]


def _solve3(a, b):
    """Solve a 3x3 system (nested tuples of rows, or an array) by Cramer's rule."""
    c0 = _cross(a[1], a[2])
    c1 = _cross(a[2], a[0])
    c2 = _cross(a[0], a[1])
    det = _vdot(a[0], c0)
    return tuple((b[0] * c0[k] + b[1] * c1[k] + b[2] * c2[k]) / det for k in range(3))


def _cross(a, b):
    """Cross product of component tuples."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


# Residuals per pose. theta = (terrain, geometry, x, y, yaw); u = (z, roll, pitch) as scalars.

def _world(u, theta, points):
    """World positions of body points (components of shape (4,)) at pose u, and the trig."""
    _, _, x, y, yaw = theta
    trig = _trig(yaw, u[1], u[2])
    wx, wy, wz = _rotate(trig, tuple(points))
    return (x + wx, y + wy, u[0] + wz), trig


def _reduced_gaps(u, theta):
    """Vertical gap z_ci - f(x_ci, y_ci) of the body contact points."""
    terrain, geometry = theta[:2]
    c, _ = _world(u, theta, geometry.contact)
    return c[2] - surface(terrain, c[0], c[1])[0]


def _hubs(u, theta):
    """World wheel centres (components of shape (4,)), the axle and the body z axis at u."""
    c, trig = _world(u, theta, theta[1].wheel)
    zero, one = jnp.zeros_like(u[0]), jnp.ones_like(u[0])
    return c, _rotate(trig, (zero, one, zero)), _rotate(trig, (zero, zero, one))


def _below_hubs(hubs, radius):
    """Horizontal position of each disc's point straight below its hub in the body frame."""
    c, _, up = hubs
    return c[0] - radius * up[0], c[1] - radius * up[1]


def _disc(hubs, theta, q):
    """Signed distance of each wheel disc to the terrain's tangent plane at q, and its contact.

    A disc with centre c, radius r and axle a touches a plane with unit normal n at
    c - r m / |m|, m = n - (n.a) a (the normal projected onto the wheel plane), and its signed
    distance to the plane through Q = (q, f(q)) is n.(c - Q) - r |m|. Returns that distance
    and the touching point c - r m / |m|, whose horizontal part is the next q: the exact
    contact is the fixed point q*, where the distance is stationary in q for a touching wheel
    (d gap / dq = gap d(log n_z) / dq), so a wheel's gap and its derivatives at fixed q* are
    those of the exact contact.
    """
    terrain, geometry = theta[:2]
    c, axle, _ = hubs
    radius = geometry.radius
    zq, dzdx, dzdy = surface(terrain, q[0], q[1])
    scale = jax.lax.rsqrt(1.0 + dzdx * dzdx + dzdy * dzdy)
    normal = (-dzdx * scale, -dzdy * scale, scale)
    along = _vdot(normal, axle)
    side = jnp.sqrt(1.0 - along * along)
    direction = tuple((normal[k] - along * axle[k]) / side for k in range(3))
    gap = _vdot(normal, (c[0] - q[0], c[1] - q[1], c[2] - zq)) - radius * side
    return gap, tuple(c[k] - radius * direction[k] for k in range(3))


def _wheel_contact(u, theta, refinements=WHEEL_REFINEMENTS):
    """Signed distance of each wheel disc to the terrain, and the disc's contact point.

    The tangent point starts below the hub (``_below_hubs``) and is refined ``refinements``
    times through ``_disc``; the gap is measured to the tangent plane at the last point. That
    distance is stationary in the tangent point, so its error is second order in the
    remaining contact-point error.
    """
    hubs = _hubs(u, theta)
    q = _below_hubs(hubs, theta[1].radius)
    for _ in range(refinements + 1):
        gap, contact = _disc(hubs, theta, q)
        q = contact[:2]
    return gap, contact


def _wheel_gaps(u, theta):
    """Signed distance of each wheel disc to the terrain."""
    return _wheel_contact(u, theta)[0]


def _paper_residuals(u, theta):
    """The paper's 16 equations for u = (z, roll, pitch, x_c (4), y_c (4), z_c (4))."""
    terrain, geometry = theta[:2]
    body, _ = _world((u[0], u[1], u[2]), theta, geometry.contact)
    contacts = u[3:].reshape(3, 4)
    ground = contacts[2] - surface(terrain, contacts[0], contacts[1])[0]
    return jnp.concatenate([body[k] - contacts[k] for k in range(3)] + [ground])


_GAPS = {'reduced': _reduced_gaps, 'wheel': _wheel_gaps}


def _residual_vector(model, u, theta, mask):
    """Residual vector of ``model`` at the array u, the wheel residuals weighted by ``mask``."""
    if model == 'paper':
        return _paper_residuals(u, theta)
    return _GAPS[model]((u[0], u[1], u[2]), theta) * mask


def _optimality(model, u, theta, mask):
    """grad_u 1/2 ||g||^2 = J^T g, the condition the implicit gradients differentiate.

    J comes from forward mode with the three tangents batched: differentiating that again
    (forward over forward) gives a graph that XLA compiles several times faster than one
    over a VJP or over three separate JVPs.
    """
    if model == 'paper':
        g, pullback = jax.vjp(lambda v: _paper_residuals(v, theta), u)
        return pullback(g)[0]

    def gaps(v):
        return _GAPS[model]((v[0], v[1], v[2]), theta) * mask

    g, jvp = jax.linearize(gaps, u)
    jac = jax.vmap(jvp, out_axes=1)(jnp.eye(3, dtype=u.dtype))
    return jnp.sum(jac * g[:, None], axis=0)


def _columns(fun, u):
    """fun(u) and its three partial derivatives, by forward mode w.r.t. one scalar each."""
    value = fun(u)
    columns = []
    for i in range(3):
        def partial(a, i=i):
            return fun(tuple(a if j == i else u[j] for j in range(3)))
        columns.append(jax.jvp(partial, (u[i],), (jnp.ones_like(u[i]),))[1])
    return value, columns


def _gn_step(gaps, u, theta, mask):
    """One Gauss-Newton step of a 3-unknown model: (J^T J) d = J^T g in closed form."""
    g, jac = _columns(lambda v: gaps(v, theta) * mask, u)
    normal = tuple(tuple(_wsum(jac[i] * jac[j]) for j in range(3)) for i in range(3))
    d = _solve3(normal, tuple(_wsum(jac[i] * g) for i in range(3)))
    return tuple(u[i] - d[i] for i in range(3))


def _paper_step(state, theta):
    """The exact Gauss-Newton step of the 15-unknown paper form.

    The contact unknowns enter the normal equations block-diagonally (D_i = I + t_i t_i^T with
    t_i = (-f_x, -f_y, 1)), so they are eliminated in closed form: with P_i = d(body_i)/d(z,
    beta, gamma), q_i = P_i^T t_i and s_i = 1 + |t_i|^2, the pose step solves
    (sum q q^T / s) dv = -sum q (t.L + T) / s and each contact step follows from dv.
    """
    terrain, geometry = theta[:2]
    v, contacts = state[:3], state[3:]
    body, p = _columns(lambda w: _world(w, theta, geometry.contact)[0], v)
    f, dzdx, dzdy = surface(terrain, contacts[0], contacts[1])
    loop = tuple(body[k] - contacts[k] for k in range(3))
    ground = contacts[2] - f
    t = (-dzdx, -dzdy, jnp.ones_like(f))
    s = 1.0 + _vdot(t, t)
    q = [_vdot(p[i], t) for i in range(3)]
    normal = tuple(tuple(_wsum(q[i] * q[j] / s) for j in range(3)) for i in range(3))
    weight = (_vdot(t, loop) + ground) / s
    dv = _solve3(normal, tuple(-_wsum(q[i] * weight) for i in range(3)))
    e = tuple(loop[k] - t[k] * ground + sum(p[i][k] * dv[i] for i in range(3))
              for k in range(3))
    te = _vdot(t, e) / s
    return (tuple(v[i] + dv[i] for i in range(3))
            + tuple(contacts[k] + e[k] - t[k] * te for k in range(3)))


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _implicit(model, u, theta, mask):
    """Identity on a converged solution u; its derivative is the implicit function theorem's.

    With F(u, theta) = J^T g = 0 at the optimum, du = -(dF/du)^-1 (dF/dtheta) dtheta, where
    dF/du is the full Hessian of 1/2 ||g||^2 (second-order terms included, since the residual
    need not vanish). Only the inputs with non-zero tangents are differentiated.
    """
    return u


def _implicit_jvp(model, primals, tangents):
    """Forward-mode rule of ``_implicit``; reverse mode transposes it."""
    u, theta, mask = primals
    leaves, treedef = jax.tree.flatten(theta)
    dleaves = treedef.flatten_up_to(tangents[1])
    active = [i for i, d in enumerate(dleaves) if not isinstance(d, SymbolicZero)]
    if not active:
        return u, jnp.zeros_like(u)

    def condition(values):
        full = list(leaves)
        for i, value in zip(active, values):
            full[i] = value
        return _optimality(model, u, treedef.unflatten(full), mask)

    hessian = jax.jacfwd(lambda v: _optimality(model, v, theta, mask))(u)
    _, dcond = jax.jvp(condition, ([leaves[i] for i in active],),
                       ([dleaves[i] for i in active],))
    if model == 'paper':
        return u, -jnp.linalg.solve(hessian, dcond)
    return u, -jnp.stack(_solve3(hessian, dcond))


_implicit.defjvp(_implicit_jvp, symbolic_zeros=True)


def _tolerance(dtype: Any) -> float:
    """Step size below which the solver counts as converged (metres / radians)."""
    return 1e-6 if jnp.finfo(dtype).bits == 64 else 1e-5


def _safe_norm(g: jax.Array) -> jax.Array:
    """Euclidean norm with a finite (zero) gradient at zero."""
    sq = jnp.sum(g * g)
    positive = sq > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, sq, 1.0)), 0.0)


def _flat_start(theta):
    """Initial guess: the body on the tangent plane under its centre."""
    terrain, geometry, x, y, yaw = theta
    f, dzdx, dzdy = surface(terrain, x, y)
    ca, sa = jnp.cos(yaw), jnp.sin(yaw)
    forward = -(ca * dzdx + sa * dzdy)  # unnormalised normal (forward, left, 1)
    left = sa * dzdx - ca * dzdy
    scale = jnp.sqrt(1.0 + dzdx * dzdx + dzdy * dzdy)
    roll = jnp.arctan2(-left, jnp.sqrt(forward * forward + 1.0))
    pitch = jnp.arctan2(forward, 1.0)
    return f - geometry.contact[2, 0] * scale, roll, pitch


def _iterate(step, u, iterations):
    """Run ``iterations`` solver steps on the tuple u; returns u and the last step's size.

    A loop rather than unrolled steps keeps the compile time short (the unrolled graph took
    10x longer to compile) at ~a microsecond per iteration.
    """
    def body(_, carry):
        v, _ = carry
        new = step(v)
        last = functools.reduce(jnp.maximum, [jnp.max(jnp.abs(a - b)) for a, b in zip(new, v)])
        return new, last

    return jax.lax.fori_loop(0, iterations, body, (u, jnp.full((), jnp.inf, u[0].dtype)),
                             unroll=True)


def _disc_step(u, q, theta, mask):
    """One Gauss-Newton step on the disc gaps with the contact points q held, and the new q.

    Held contacts make the Jacobian w.r.t. u a function of the hubs and the axle alone (no
    terrain curvature); it is exact for every wheel that touches (see ``_disc``), and the
    contacts converge with the pose. Returns the new u, the new q, the step's size and the
    gaps g and Jacobian columns at u (for ``_stances``).
    """
    def gaps(v):
        return _disc(_hubs(v, theta), theta, q)

    (g, contact), columns = _columns_aux(gaps, u)
    normal = tuple(tuple(_wsum(mask * columns[i] * columns[j]) for j in range(3))
                   for i in range(3))
    d = _solve3(normal, tuple(_wsum(mask * columns[i] * g) for i in range(3)))
    new = tuple(u[i] - d[i] for i in range(3))
    size = functools.reduce(jnp.maximum, [jnp.abs(di) for di in d])
    return new, contact[:2], size, g, columns


def _columns_aux(fun, u):
    """fun(u) = (value, aux) and the value's three partial derivatives (forward mode)."""
    value, aux = fun(u)
    columns = []
    for i in range(3):
        def partial(a, i=i):
            return fun(tuple(a if j == i else u[j] for j in range(3)))[0]
        columns.append(jax.jvp(partial, (u[i],), (jnp.ones_like(u[i]),))[1])
    return (value, aux), columns


def _null_vector(columns):
    """The twist direction: n with n^T J = 0 for the 4 x 3 Jacobian J (signed 3 x 3 minors).

    The four-wheel least-squares residual is |n.g| / |n| to first order, and the stance
    lifting wheel j (three gaps zero) leaves wheel j at n.g / n_j: whatever the pose, n.g
    cannot change to first order.
    """
    rows = [tuple(columns[k][i] for k in range(3)) for i in range(4)]

    def det(a, b, c):
        return _vdot(a, _cross(b, c))

    return (det(rows[1], rows[2], rows[3]), -det(rows[0], rows[2], rows[3]),
            det(rows[0], rows[1], rows[3]), -det(rows[0], rows[1], rows[2]))


@jax.custom_jvp
def _stance(u, q, theta, mask):
    """Identity on a converged stance u (three gaps zero); its derivative is the implicit one.

    With the three touching gaps g_M(u, theta) = 0, du = -J_M^-1 (dg_M / dtheta) dtheta; at the
    held exact contacts q both J_M and dg_M / dtheta are partial derivatives (see ``_disc``),
    so no terrain curvature enters.
    """
    return u


def _stance_jvp(primals, tangents):
    """Forward-mode rule of ``_stance``; reverse mode transposes it."""
    u, q, theta, mask = primals
    dtheta = tangents[2]
    leaves, treedef = jax.tree.flatten(theta)
    dleaves = treedef.flatten_up_to(dtheta)
    active = [i for i, d in enumerate(dleaves) if not isinstance(d, SymbolicZero)]
    if not active:
        return u, jnp.zeros_like(u)
    v = (u[0], u[1], u[2])

    def gaps(values):
        full = list(leaves)
        for i, value in zip(active, values):
            full[i] = value
        full = treedef.unflatten(full)
        return _disc(_hubs(v, full), full, q)[0]

    _, dg = jax.jvp(gaps, ([leaves[i] for i in active],), ([dleaves[i] for i in active],))
    (_, _), columns = _columns_aux(lambda w: _disc(_hubs(w, theta), theta, q), v)
    normal = tuple(tuple(_wsum(mask * columns[i] * columns[j]) for j in range(3))
                   for i in range(3))
    du = _solve3(normal, tuple(_wsum(mask * columns[i] * dg) for i in range(3)))
    return u, -jnp.stack(du)


_stance.defjvp(_stance_jvp, symbolic_zeros=True)


def _smoothstep(t):
    """C1 step from 0 (t <= -1) to 1 (t >= 1)."""
    x = jnp.clip(0.5 + 0.5 * t, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _one_sided(start, theta, live, iterations, tol, unrolled):
    """'wheel3': the rigid vehicle on the two three-wheel stances of its rocking diagonal.

    ``iterations`` Gauss-Newton steps of the four-wheel fit (contacts held, ``_disc_step``)
    give the linearisation g + J du whose twist n.g (``_null_vector``) names the floating
    diagonal: the stances lifting either of its wheels are the two in which the vehicle can
    rest. From the last linearisation each stance is a 3 x 3 solve; ``STANCE_ITERATIONS``
    Newton steps per stance, batched, make them exact.

    Which stance: rocking by phi from one stance to the other about the supporting diagonal
    moves the centre of mass, at height h above that axis, sideways by h phi. Where its
    heights in the two stances differ by more than h phi^2 / 2 (a horizontal distance from
    the axis beyond h phi / 2) only the lower stance is statically stable, and the vehicle
    rests there. Within that band both are (the centre of mass rises in between): which one
    the robot sits in depends on how it got there, and the rigid choice of the lower one
    would make the pose jump by phi where the heights cross. There the stances are blended,
    a C1 ``_smoothstep`` of the height difference over the band, so the pose is continuous,
    moving at most ~1.5 / h radians per metre of the centre of mass's travel.

    ``theta`` is held (no gradient), ``live`` carries the gradients (``_stance``). Returns the
    blended pose, the twist direction n / |n| at the fit (for the residual) and whether the
    stances converged.
    """
    geometry, yaw = live[1], live[4]
    dtype = geometry.radius.dtype
    ones = jnp.ones(4, dtype)
    u = start
    q = _below_hubs(_hubs(u, theta), geometry.radius)
    for _ in range(iterations):
        at = u
        u, q, _, g, columns = _disc_step(u, q, theta, ones)
    n = jnp.stack(_null_vector(columns))
    n = n / jnp.sqrt(jnp.sum(n * n))
    twist = jnp.sum(n * g) * (n[0] - n[1] + n[2] - n[3])
    lifted = jnp.where(twist > 0, jnp.array([0, 2]), jnp.array([1, 3]))
    masks = 1.0 - jax.nn.one_hot(lifted, 4, dtype=dtype)

    def stance(mask):
        normal = tuple(tuple(_wsum(mask * columns[i] * columns[j]) for j in range(3))
                       for i in range(3))
        d = _solve3(normal, tuple(_wsum(mask * columns[i] * g) for i in range(3)))
        v, p = tuple(at[i] - d[i] for i in range(3)), q
        for _ in range(STANCE_ITERATIONS):
            v, p, size, _, _ = _disc_step(v, p, theta, mask)
        v = jnp.stack(v)
        if not unrolled:
            v = _stance(jax.lax.stop_gradient(v), jax.lax.stop_gradient(p), live, mask)
        return v, size

    poses, sizes = jax.vmap(stance)(masks)
    trig = _trig(yaw, poses[:, 1], poses[:, 2])
    com_z = poses[:, 0] + _rotate(trig, tuple(geometry.com))[2]
    zero, one = jnp.zeros_like(com_z), jnp.ones_like(com_z)
    up = _rotate(trig, (zero, zero, one))
    tilt = _cross(tuple(a[0] for a in up), tuple(a[1] for a in up))  # |.| = rocking angle
    height = geometry.com[2] - geometry.contact[2, 0]  # of the centre of mass above the axis
    band = 0.5 * height * (_vdot(tilt, tilt) + jnp.asarray(1e-12, dtype))
    w = _smoothstep((com_z[1] - com_z[0]) / band)
    # A Newton step of size s leaves an error of about s^2 (the systems curve by < 1 / m).
    converged = jnp.all(sizes * sizes < tol)
    return w * poses[0] + (1.0 - w) * poses[1], jax.lax.stop_gradient(n), converged


def _predict_one(model, iterations, unrolled, theta, warm):
    """Pose of one planar pose; theta = (terrain, geometry, x, y, yaw).

    With ``unrolled`` the solver's iterations are differentiated instead of the optimality
    condition (slower; a reference for the implicit gradients).
    """
    terrain, geometry = theta[:2]
    tol = _tolerance(geometry.radius.dtype)
    fixed = theta if unrolled else jax.lax.stop_gradient(theta)
    start = _flat_start(fixed) if warm is None else (warm[0], warm[1], warm[2])
    if not unrolled:
        start = jax.lax.stop_gradient(start)
    ones = jnp.ones(4, geometry.radius.dtype)
    if model == 'wheel3':
        u, twist, converged = _one_sided(start, fixed, theta, iterations, tol, unrolled)
        pose = (u[0], u[1], u[2])
        gaps, contacts = _wheel_contact(pose, theta)
        # n.g is the four-wheel residual whatever the pose, to first order (_null_vector).
        return Pose(z=u[0], roll=u[1], pitch=u[2], contacts=jnp.stack(contacts, axis=-1),
                    residual=jnp.abs(jnp.sum(twist * gaps)), gaps=gaps, converged=converged)
    if model == 'paper':
        body, _ = _world(start, fixed, geometry.contact)
        ground = surface(terrain, body[0], body[1])[0]
        state, last = _iterate(lambda s: _paper_step(s, fixed),
                               start + (body[0], body[1], ground), iterations)
        u = four = jnp.concatenate([jnp.stack(state[:3])] + list(state[3:]))
    else:
        state, last = _iterate(lambda v: _gn_step(_GAPS[model], v, fixed, ones), start,
                               iterations)
        u = four = jnp.stack(state)
    converged = last < tol
    if not unrolled:
        u = _implicit(model, jax.lax.stop_gradient(u), theta, ones)
        four = jax.lax.stop_gradient(four)  # the residual's gradient is its partial derivative
    residual = _safe_norm(_residual_vector(model, four, theta, ones))
    pose = (u[0], u[1], u[2])
    if model == 'paper':
        contacts = jnp.stack([u[3:7], u[7:11], u[11:15]], axis=-1)
        gaps = _reduced_gaps(pose, theta)
    elif model == 'reduced':
        contacts = jnp.stack(_world(pose, theta, geometry.contact)[0], axis=-1)
        gaps = _reduced_gaps(pose, theta)
    else:
        gaps, contacts = _wheel_contact(pose, theta)
        contacts = jnp.stack(contacts, axis=-1)
    return Pose(z=u[0], roll=u[1], pitch=u[2], contacts=contacts, residual=residual,
                gaps=gaps, converged=converged)


def _terrain_dtype(terrain: Terrain) -> Any:
    """The float dtype the terrain is stored in; the predictor computes in it."""
    return (terrain.table if isinstance(terrain, TerrainGrid) else terrain.a).dtype


def _as(value: Any, dtype: Any) -> jax.Array:
    """``value`` as a JAX array of ``dtype``, without a conversion (~70 us) if it is one."""
    if isinstance(value, jax.Array) and value.dtype == dtype:
        return value
    return jnp.asarray(value, dtype)


def _warm_start(warm, dtype):
    """(..., 3) array of (z, roll, pitch) from a Pose, a tuple or None."""
    if warm is None:
        return None
    if isinstance(warm, Pose):
        warm = (warm.z, warm.roll, warm.pitch)
    return jnp.stack(jnp.broadcast_arrays(*[_as(w, dtype) for w in warm]), axis=-1)


@functools.partial(jax.jit, static_argnames=('model', 'iterations', 'unrolled'))
def _predict_single(terrain, geometry, x, y, yaw, warm, model, iterations, unrolled):
    """Jitted single-pose prediction."""
    return _predict_one(model, iterations, unrolled, (terrain, geometry, x, y, yaw), warm)


@functools.partial(jax.jit, static_argnames=('model', 'iterations', 'unrolled'))
def _predict_batch(terrain, geometry, x, y, yaw, warm, model, iterations, unrolled):
    """Jitted prediction vmapped over the broadcast batch shape of x, y, yaw."""
    x, y, yaw = jnp.broadcast_arrays(x, y, yaw)
    shape = x.shape
    flat = [v.reshape(-1) for v in (x, y, yaw)]
    if warm is not None:
        warm = jnp.broadcast_to(warm, shape + (3,)).reshape(-1, 3)

    def one(xi, yi, yawi, wi):
        return _predict_one(model, iterations, unrolled, (terrain, geometry, xi, yi, yawi), wi)

    poses = jax.vmap(one, in_axes=(0, 0, 0, None if warm is None else 0))(*flat, warm)
    return jax.tree.map(lambda a: a.reshape(shape + a.shape[1:]), poses)


def _check(model: str, iterations: Optional[int]) -> int:
    """Validate the static options; returns the iteration count."""
    if model not in MODELS:
        raise ValueError(f'unknown pose model {model!r}; choose one of {", ".join(MODELS)}')
    iterations = DEFAULT_ITERATIONS[model] if iterations is None else int(iterations)
    if iterations < 1:
        raise ValueError(f'iterations must be at least 1, got {iterations}')
    return iterations


def predict_pose(terrain: Terrain, vehicle: Vehicle, x: jax.Array, y: jax.Array,
                 yaw: jax.Array, *, model: str = 'wheel', iterations: Optional[int] = None,
                 warm: Any = None, unrolled: bool = False) -> Pose:
    """Pose of the vehicle at one planar pose (x, y, yaw), in the terrain's dtype.

    ``terrain`` is a ``FourierTerrain`` (exact) or its ``terrain_grid`` (fast); ``warm`` is a
    previous ``Pose`` or (z, roll, pitch) (then 2-3 iterations suffice). Differentiable w.r.t.
    x, y, yaw, the terrain and through implicit gradients; ``unrolled`` differentiates the
    iterations instead (a slower reference).
    """
    iterations = _check(model, iterations)
    dtype = _terrain_dtype(terrain)
    x, y, yaw = (_as(v, dtype) for v in (x, y, yaw))
    warm = _warm_start(warm, dtype)
    return _predict_single(terrain, _geometry(vehicle, dtype), x, y, yaw, warm,
                           model=model, iterations=iterations, unrolled=bool(unrolled))


def predict_attitude(terrain: Terrain, vehicle: Vehicle, x: float, y: float, yaw: float, *,
                     model: str = 'wheel', iterations: Optional[int] = None) -> np.ndarray:
    """(z, roll, pitch) of the vehicle at one planar pose, as a NumPy array.

    For callers at a message rate (2-D odometry at 50 Hz): one jitted call and one copy to
    the host, where ``predict_pose``'s eager conversions and three scalar reads cost ~1 ms.
    """
    iterations = _check(model, iterations)
    dtype = _terrain_dtype(terrain)
    planar = np.array([x, y, yaw], dtype)
    return np.asarray(_attitude_single(terrain, _geometry(vehicle, dtype), planar,
                                       model=model, iterations=iterations))


@functools.partial(jax.jit, static_argnames=('model', 'iterations'))
def _attitude_single(terrain, geometry, planar, model, iterations):
    """Jitted (z, roll, pitch) of one planar pose (x, y, yaw)."""
    pose = _predict_one(model, iterations, False,
                        (terrain, geometry, planar[0], planar[1], planar[2]), None)
    return jnp.stack([pose.z, pose.roll, pose.pitch])


def predict_poses(terrain: Terrain, vehicle: Vehicle, x: jax.Array, y: jax.Array,
                  yaw: jax.Array, *, model: str = 'wheel', iterations: Optional[int] = None,
                  warm: Any = None, unrolled: bool = False) -> Pose:
    """Poses for a batch of planar poses; x, y, yaw (and warm) broadcast to a shape (...).

    Options as for ``predict_pose``; one compilation per model, iteration count and shape.
    """
    iterations = _check(model, iterations)
    dtype = _terrain_dtype(terrain)
    x, y, yaw = (_as(v, dtype) for v in (x, y, yaw))
    warm = _warm_start(warm, dtype)
    return _predict_batch(terrain, _geometry(vehicle, dtype), x, y, yaw, warm,
                          model=model, iterations=iterations, unrolled=bool(unrolled))
