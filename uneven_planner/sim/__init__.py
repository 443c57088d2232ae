"""PyBullet world: terrain heightfields, the Husky, a simulated LiDAR, wheel control."""
