"""Ray-cast LiDAR: geometry of the hits, self-filtering and batching."""


import numpy as np
import pytest

from uneven_planner.core.terrain_file import TerrainGrid
from uneven_planner.sim import lidar as lidar_module
from uneven_planner.sim.lidar import Lidar
from uneven_planner.sim.terrains import make_terrain
from uneven_planner.sim.world import HuskyWorld


def _to_world(lidar, world, points):
    origin, rot = lidar.sensor_pose(world)
    return points.astype(np.float64) @ rot.T + origin


@pytest.fixture(scope='module')
def flat_world():
    with HuskyWorld(TerrainGrid.centered(np.zeros((201, 201)), 0.1)) as world:
        world.settle(0.0, 0.0, 0.4)
        yield world


def test_flat_ground_hits_lie_at_zero(flat_world):
    lidar = Lidar()
    points = lidar.scan(flat_world)
    assert points.dtype == np.float32 and points.shape[1] == 3
    # Every downward ray whose ground point is within range and on the grid hits it.
    origin, rot = lidar.sensor_pose(flat_world)
    dirs = lidar.directions @ rot.T
    reach = np.where(dirs[:, 2] < 0, -origin[2] / np.minimum(dirs[:, 2], -1e-12), np.inf)
    ground = origin + reach[:, None] * dirs
    expected = (reach <= lidar.max_range) & flat_world.grid.contains(ground[:, 0], ground[:, 1])
    assert abs(len(points) - int(expected.sum())) <= 3
    assert len(points) > 6 * 360
    world_points = _to_world(lidar, flat_world, points)
    assert np.abs(world_points[:, 2]).max() < 0.01
    ranges = np.linalg.norm(points, axis=1)
    assert ranges.min() >= lidar.min_range and ranges.max() <= lidar.max_range
    # Points are in the sensor frame: the sensor is ~0.64 m above the ground.
    assert np.median(points[:, 2]) == pytest.approx(-0.64, abs=0.02)


def test_rays_ignore_the_robot(flat_world):
    # Starting at the sensor (no minimum range), rays would hit the chassis; those are dropped.
    lidar = Lidar(min_range=0.0, mount_xyz=(0.0, 0.0, 0.2), min_elevation_deg=-60.0,
                  max_elevation_deg=-20.0, channels=8, azimuth_steps=90)
    world_points = _to_world(lidar, flat_world, lidar.scan(flat_world))
    assert len(world_points) > 0
    assert np.abs(world_points[:, 2]).max() < 0.01


def test_terrain_hits_match_the_grid_and_rays_are_batched(monkeypatch):
    monkeypatch.setattr(lidar_module, 'MAX_RAYS_PER_BATCH', 1000)
    grid = make_terrain('hazard', 0, size=16.0)
    with HuskyWorld(grid) as world:
        world.settle(-4.0, 0.5, 0.2)
        lidar = Lidar(azimuth_steps=180)
        world_points = _to_world(lidar, world, lidar.scan(world))
        assert len(world_points) > 0.25 * lidar.ray_count
        inside = grid.contains(world_points[:, 0], world_points[:, 1])
        error = world_points[inside, 2] - grid.height_at(world_points[inside, 0],
                                                         world_points[inside, 1])
        assert np.abs(error).max() < 0.01


def test_upward_channels_see_nothing_on_open_ground(flat_world):
    lidar = Lidar(channels=4, min_elevation_deg=1.0, max_elevation_deg=15.0)
    assert lidar.scan(flat_world).shape == (0, 3)


def test_bad_parameters():
    with pytest.raises(ValueError):
        Lidar(min_range=5.0, max_range=1.0)
    with pytest.raises(ValueError):
        Lidar(channels=0)


def test_rays_are_cast_only_within_the_heights_of_the_world():
    """Up, down and level rays from 1 m above a slab of ground from z = -0.5 to 0.2 m."""
    lidar = Lidar(channels=1, azimuth_steps=1, min_range=0.5, max_range=20.0)
    dir_z = np.array([0.5, -0.5, 0.0, -1e-9])
    near, far = lidar._span(dir_z, 1.0, (-0.5, 0.2))
    assert near[0] >= far[0]  # upwards: nothing to hit
    np.testing.assert_allclose([near[1], far[1]], [1.6, 3.0])  # enters at z = 0.2, leaves at -0.5
    assert near[2] >= far[2]  # level above the ground
    assert near[3] == pytest.approx(8e8) and near[3] >= far[3]  # nearly level: beyond range
    near, far = lidar._span(dir_z, 0.0, (-0.5, 0.2))
    np.testing.assert_allclose([near[0], far[0]], [0.5, 0.4])  # leaves the slab before 0.5 m
    np.testing.assert_allclose([near[2], far[2]], [0.5, 20.0])  # level inside: whole range
