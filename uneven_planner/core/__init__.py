"""Pure JAX / NumPy core: terrain model, pose predictor, stability, trajectories, planners.

Nothing here imports rclpy or pybullet, so every function can be jit-compiled, vmapped,
tested and benchmarked alone.
"""
