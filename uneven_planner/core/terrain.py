"""Fourier terrain model f(x, y) of the paper, and its height / gradient evaluation.

f(x, y) = sum_n a_n cos(w1n u + w2n v) + b_n sin(w3n u + w4n v), with (u, v) = (x, y) - center:
the model lives in a local frame centred on the robot (the 7 m patch), which keeps the phases
small and the fit well conditioned. Evaluation takes world coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp

PATCH_RADIUS = 7.0  # metres, the paper's receding-horizon patch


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
    """

    cos_freqs: jax.Array
    a: jax.Array
    sin_freqs: jax.Array
    b: jax.Array
    center: jax.Array
    radius: jax.Array

    @property
    def num_frequencies(self) -> int:
        """N, the number of frequencies (cosine and sine terms each)."""
        return int(self.a.shape[-1])


def height(terrain: FourierTerrain, x: jax.Array, y: jax.Array) -> jax.Array:
    """Terrain height at world (x, y); broadcasts over any matching shapes."""
    return height_and_gradient(terrain, x, y)[0]


@jax.jit
def height_and_gradient(terrain: FourierTerrain, x: jax.Array,
                        y: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Height and its analytic gradient (z, dz/dx, dz/dy) at world (x, y).

    The gradient reuses the sines and cosines of the height, so it costs one evaluation.
    Jitted (once per shape): op-by-op dispatch cost milliseconds per call on the replan path.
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
    return z, dzdx, dzdy
