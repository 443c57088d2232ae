"""Body clearance: how far the chassis' underside stands above the ground at a pose.

The wheel-terrain model puts the four wheels on the ground and says nothing of the belly:
between the wheels a crest, a boulder or the far lip of a pothole can meet it first (the
Husky's floor is 0.136 m above level ground). The underside is the bottom face of the
chassis box (husky.urdf: 1.007 m x 0.571 m, 0.07 m past the wheels' leading edges at both
ends), sampled every ``UNDERSIDE_STEP`` m; its clearance at a pose is the least height of
those points above the ground beneath them.

The gate (``nav.body_clearance``) samples the face every ``UNDERSIDE_STEP``; the planner's
cost c_b (``clearance_cost``) every ``COST_STEP``: 7 x 4 points, a boulder of 0.2 m still
lies under one of them, at a quarter of the terrain lookups.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
import numpy as np

from uneven_planner.core.pose import surface, Terrain
from uneven_planner.core.stability import rotation_matrix
from uneven_planner.core.vehicle import Vehicle

UNDERSIDE_STEP = 0.1  # m between the sampled points of the underside, along both axes (gate)
COST_STEP = 0.2  # m between the points the planner's clearance cost looks at


def underside_points(vehicle: Vehicle = Vehicle(), step: float = UNDERSIDE_STEP) -> np.ndarray:
    """Return the (K, 3) points of the chassis' bottom face at most ``step`` apart, base_link."""
    counts = [int(np.ceil(2.0 * half / step)) + 1
              for half in (vehicle.chassis_half_length, vehicle.chassis_half_width)]
    u = np.linspace(-vehicle.chassis_half_length, vehicle.chassis_half_length, counts[0])
    v = np.linspace(-vehicle.chassis_half_width, vehicle.chassis_half_width, counts[1])
    uu, vv = np.meshgrid(u, v, indexing='ij')
    return np.column_stack([uu.ravel(), vv.ravel(), np.full(uu.size, -vehicle.chassis_floor)])


def underside_world(x: jax.Array, y: jax.Array, yaw: jax.Array, z: jax.Array,
                    roll: jax.Array, pitch: jax.Array, points: jax.Array,
                    xp: Any = jnp) -> jax.Array:
    """Return the (N, K, 3) world points of the (K, 3) base_link ``points`` at N poses.

    The rotation is ``stability.rotation_matrix``, R = Rz(yaw) Ry(pitch) Rx(roll), as
    everywhere in the package; jit- and grad-compatible with ``xp`` = ``jax.numpy``.
    """
    rot = rotation_matrix(*(xp.reshape(a, -1) for a in (roll, pitch, yaw)), xp=xp)
    origin = xp.stack([xp.reshape(a, -1) for a in (x, y, z)], axis=-1)
    return origin[:, None, :] + xp.einsum('nij,kj->nki', rot, xp.asarray(points, rot.dtype))


def clearance_cost(terrain: Terrain, x: jax.Array, y: jax.Array, yaw: jax.Array,
                   z: jax.Array, roll: jax.Array, pitch: jax.Array, points: jax.Array,
                   margin: float) -> jax.Array:
    """c_b = sum over poses and ``points`` of max(0, margin - height above the terrain), m.

    A hinge like the paper's c_s: zero while the underside keeps ``margin`` from the ground
    the planner plans on, and a constant pull out of the ground where it does not, through
    the position and, by the pose solve's implicit gradients, the attitude.
    """
    world = underside_world(x, y, yaw, z, roll, pitch, points)
    ground, _, _ = surface(terrain, world[..., 0], world[..., 1])
    return jnp.sum(jnp.maximum(0.0, margin - (world[..., 2] - ground)))


def body_clearance(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, z: np.ndarray,
                   roll: np.ndarray, pitch: np.ndarray,
                   ground: Callable[[np.ndarray], np.ndarray],
                   vehicle: Vehicle = Vehicle()) -> np.ndarray:
    """Return the (N,) least height of the underside above ``ground`` at each pose, m.

    ``ground`` maps (M, 2) world x, y to (M,) ground heights. Negative: the chassis would
    stand in the ground (the simulator reports such a pose as a chassis strike). NumPy
    throughout: a gate's pose count changes from cycle to cycle, and eager ``jax.numpy``
    would compile each of its operations for every new count (~1 s a cycle on a cold cache).
    """
    angles = [np.asarray(a, dtype=float) for a in (x, y, yaw, z, roll, pitch)]
    points = underside_world(*angles, underside_points(vehicle), xp=np)
    n, k, _ = points.shape
    heights = np.asarray(ground(points[..., :2].reshape(-1, 2)), dtype=float).reshape(n, k)
    return (points[..., 2] - heights).min(axis=1)
