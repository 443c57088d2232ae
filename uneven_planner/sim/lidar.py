"""Simulated spinning 3-D LiDAR (VLP-16-like) built on PyBullet ray casts.

Rays start at the minimum range, so they begin outside the Husky's body, and hits on the
robot itself are dropped as well. The default 16 x 360 rays (1 degree azimuth steps instead
of a VLP-16's 0.2 degrees) keep a scan within a 10 Hz budget on one core. Optionally the scan
is what a real sensor returns: Gaussian noise along each ray (a VLP-16 is specified at
+-3 cm) and a fraction of the returns dropped at random; both are off by default here, so the
class alone gives the exact hits.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pybullet

from uneven_planner.nav.transforms import rotation_matrix
from uneven_planner.sim.world import HuskyWorld

MAX_RAYS_PER_BATCH = 16384  # PyBullet's limit for one rayTestBatch call
# Mounting in base_link: centred on the top plate (0.245 m above base_link) on a 0.25 m mast.
DEFAULT_MOUNT = (0.0, 0.0, 0.495)


class Lidar:
    """Ray-cast LiDAR with evenly spaced channels and azimuth steps, mounted on base_link."""

    def __init__(self, channels: int = 16, min_elevation_deg: float = -15.0,
                 max_elevation_deg: float = 15.0, azimuth_steps: int = 360,
                 min_range: float = 0.5, max_range: float = 20.0,
                 mount_xyz: Sequence[float] = DEFAULT_MOUNT,
                 mount_rpy: Sequence[float] = (0.0, 0.0, 0.0),
                 num_threads: int = 1, range_noise_m: float = 0.0, dropout: float = 0.0,
                 seed: int = 0) -> None:
        """Set up the ray pattern.

        Parameters
        ----------
        channels
            number of vertical channels (laser rings).
        min_elevation_deg, max_elevation_deg
            elevation of the lowest / highest channel.
        azimuth_steps
            rays per channel over a full turn.
        min_range, max_range
            metres; rays start at ``min_range`` from the sensor.
        mount_xyz
            sensor origin in base_link, metres.
        mount_rpy
            sensor orientation in base_link, R = Rz Ry Rx, radians.
        num_threads
            threads PyBullet may use for the ray casts.
        range_noise_m
            standard deviation of the Gaussian noise added to each range, metres.
        dropout
            fraction of the returns dropped at random, in [0, 1).
        seed
            seed of the noise and the dropped returns.

        """
        if channels < 1 or azimuth_steps < 1:
            raise ValueError('a LiDAR needs at least one channel and one azimuth step')
        if not 0.0 <= min_range < max_range:
            raise ValueError(f'need 0 <= min_range < max_range, got {min_range}, {max_range}')
        if len(mount_xyz) != 3 or len(mount_rpy) != 3:
            raise ValueError('mount_xyz and mount_rpy take three numbers each')
        if range_noise_m < 0.0 or not 0.0 <= dropout < 1.0:
            raise ValueError(f'need range_noise_m >= 0 and 0 <= dropout < 1, got '
                             f'{range_noise_m}, {dropout}')
        self.range_noise_m = float(range_noise_m)
        self.dropout = float(dropout)
        self._rng = np.random.default_rng([int(seed), 0])
        self.min_range = float(min_range)
        self.max_range = float(max_range)
        self.mount_xyz = np.asarray(mount_xyz, dtype=np.float64)
        self.mount_rotation = rotation_matrix(*(float(a) for a in mount_rpy))
        self.num_threads = int(num_threads)
        elevation = np.radians(np.linspace(min_elevation_deg, max_elevation_deg, channels))
        azimuth = np.arange(azimuth_steps) * (2.0 * np.pi / azimuth_steps)
        el, az = np.meshgrid(elevation, azimuth, indexing='ij')
        # Unit ray directions in the sensor frame (x forward, y left, z up), channel-major.
        self.directions = np.column_stack([
            (np.cos(el) * np.cos(az)).ravel(),
            (np.cos(el) * np.sin(az)).ravel(),
            np.sin(el).ravel(),
        ])

    @property
    def ray_count(self) -> int:
        """Rays per scan."""
        return len(self.directions)

    def sensor_pose(self, world: HuskyWorld) -> tuple[np.ndarray, np.ndarray]:
        """(origin (3,), rotation (3, 3) sensor-to-world) of the sensor in the world."""
        return self.sensor_pose_at(world.base_link_pose())

    def sensor_pose_at(self, base_pose: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """(origin, rotation sensor-to-frame) for base_link at (x, y, z, roll, pitch, yaw)."""
        x, y, z, roll, pitch, yaw = (float(v) for v in base_pose)
        body = rotation_matrix(roll, pitch, yaw)
        return np.array([x, y, z]) + body @ self.mount_xyz, body @ self.mount_rotation

    def scan(self, world: HuskyWorld) -> np.ndarray:
        """Cast every ray once; return the hits as (M, 3) float32 points in the sensor frame.

        With ``range_noise_m`` or ``dropout`` the returns are what the sensor reports: each
        range perturbed along its ray (never below zero), a random ``dropout`` fraction gone.

        Each ray is cast only over the part of [min_range, max_range] inside the heights
        spanned by the world's bodies (but the Husky): nothing outside them can be hit, so
        the hits are the same, and the rays above the terrain (half of them on level ground)
        cost nothing.
        """
        origin, rot = self.sensor_pose(world)
        world_dirs = self.directions @ rot.T
        near, far = self._span(world_dirs[:, 2], origin[2], _height_span(world))
        cast = np.flatnonzero(near < far)
        starts = origin + near[cast, None] * world_dirs[cast]
        ends = origin + far[cast, None] * world_dirs[cast]
        fractions = np.full(cast.size, np.nan)
        for lo in range(0, cast.size, MAX_RAYS_PER_BATCH):
            hi = min(lo + MAX_RAYS_PER_BATCH, cast.size)
            # Lists, not arrays: PyBullet silently returns no hits for numpy arguments.
            results = pybullet.rayTestBatch(starts[lo:hi].tolist(), ends[lo:hi].tolist(),
                                            numThreads=self.num_threads,
                                            physicsClientId=world.client)
            for i, hit in enumerate(results, start=lo):
                if hit[0] >= 0 and hit[0] != world.husky_id:
                    fractions[i] = hit[2]
        hit = np.isfinite(fractions)
        rays = cast[hit]
        ranges = near[rays] + fractions[hit] * (far[rays] - near[rays])
        if self.dropout > 0.0:
            kept = self._rng.random(rays.size) >= self.dropout
            rays, ranges = rays[kept], ranges[kept]
        if self.range_noise_m > 0.0:
            ranges = np.maximum(ranges + self._rng.normal(0.0, self.range_noise_m, rays.size),
                                0.0)
        return (self.directions[rays] * ranges[:, None]).astype(np.float32)

    def _span(self, dir_z: np.ndarray, origin_z: float,
              heights: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
        """Per ray, the distances (near, far) between which it lies within ``heights``."""
        low, high = heights
        with np.errstate(divide='ignore', invalid='ignore'):
            t_low, t_high = (low - origin_z) / dir_z, (high - origin_z) / dir_z
        level = dir_z == 0.0
        entry = np.where(level, -np.inf, np.minimum(t_low, t_high))
        exit_ = np.where(level, np.inf, np.maximum(t_low, t_high))
        if not low <= origin_z <= high:
            exit_ = np.where(level, -np.inf, exit_)  # a level ray above or below: no hit
        return np.maximum(self.min_range, entry), np.minimum(self.max_range, exit_)


def _height_span(world: HuskyWorld, margin: float = 0.01) -> tuple[float, float]:
    """Lowest and highest z of the world's bodies other than the Husky (their AABBs)."""
    low, high = np.inf, -np.inf
    for index in range(pybullet.getNumBodies(physicsClientId=world.client)):
        body = pybullet.getBodyUniqueId(index, physicsClientId=world.client)
        if body == world.husky_id:
            continue
        lower, upper = pybullet.getAABB(body, physicsClientId=world.client)
        low, high = min(low, lower[2]), max(high, upper[2])
    return low - margin, high + margin
