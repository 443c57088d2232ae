"""Pure JAX / NumPy core: terrain model, pose predictor, stability, trajectories, planners.

Nothing here imports rclpy or pybullet, so every function can be jit-compiled, vmapped,
tested and benchmarked alone.
"""

import jax

# The terrain fit's normal equations need float64 (condition number ~1e16); the rest of the
# core is written dtype-agnostic and runs in float64 by default.
jax.config.update('jax_enable_x64', True)
