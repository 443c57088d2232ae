"""PyBullet Husky world: heightfield layout, mass properties, settling, sign conventions."""

import numpy as np
import pybullet
import pytest

from uneven_planner.core.terrain_file import TerrainGrid
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.transforms import matrix_to_rpy, rotation_matrix
from uneven_planner.sim.terrains import make_terrain
from uneven_planner.sim.world import HuskyWorld

TILT = np.radians(10.0)


def _plane(ax: float, ay: float, n: int = 61, res: float = 0.1) -> TerrainGrid:
    coords = (np.arange(n) - (n - 1) / 2) * res
    gx, gy = np.meshgrid(coords, coords)
    return TerrainGrid.centered(np.tan(ax) * gx + np.tan(ay) * gy, res)


def test_rotation_convention_round_trip():
    rng = np.random.default_rng(0)
    for roll, pitch, yaw in rng.uniform([-1, -1.4, -3], [1, 1.4, 3], size=(20, 3)):
        rot = rotation_matrix(roll, pitch, yaw)
        np.testing.assert_allclose(matrix_to_rpy(rot), (roll, pitch, yaw), atol=1e-12)
        # Matches PyBullet's quaternion of the same Euler angles.
        quat = pybullet.getQuaternionFromEuler([roll, pitch, yaw])
        theirs = np.reshape(pybullet.getMatrixFromQuaternion(quat), (3, 3))
        np.testing.assert_allclose(theirs, rot, atol=1e-6)


def test_heightfield_matches_grid_under_ray_tests():
    # An asymmetric terrain with an offset origin: a transposed or flipped field would fail.
    base = make_terrain('hills', 3, size=12.0, resolution=0.1)
    heights = base.heights[:, 20:] + 0.05 * np.arange(base.shape[1] - 20)[None, :] * 0.1
    grid = TerrainGrid(heights, 0.1, (2.0, -7.0))
    with HuskyWorld(grid) as world:
        world.reset(8.0, 2.0, 0.0)  # keep the robot out of the way of most rays
        rng = np.random.default_rng(5)
        xmin, xmax, ymin, ymax = grid.extent
        x = rng.uniform(xmin + 0.01, xmax - 0.01, 3000)
        y = rng.uniform(ymin + 0.01, ymax - 0.01, 3000)
        top = float(heights.max()) + 1.0
        bottom = float(heights.min()) - 1.0
        hits = pybullet.rayTestBatch([[a, b, top] for a, b in zip(x, y)],
                                     [[a, b, bottom] for a, b in zip(x, y)],
                                     physicsClientId=world.client)
        body = np.array([h[0] for h in hits])
        z = np.array([h[3][2] for h in hits])
        on_terrain = body == world.terrain_id
        assert on_terrain.mean() > 0.97
        error = np.abs(z[on_terrain] - grid.height_at(x[on_terrain], y[on_terrain]))
        assert error.max() < 0.01
        assert np.median(error) < 0.002


def test_mass_properties_match_vehicle_config():
    vehicle = Vehicle()
    with HuskyWorld(_plane(0.0, 0.0)) as world:
        assert world.total_mass == pytest.approx(vehicle.mass, abs=0.05)
        np.testing.assert_allclose(world.com_in_base_link(), vehicle.com, atol=2e-3)
        assert world.base_link_height == pytest.approx(vehicle.base_link_height)
        assert world.wheel_radius == pytest.approx(vehicle.wheel_radius)
        np.testing.assert_allclose(world.wheel_centers[:, :2],
                                   vehicle.wheel_centers()[:, :2], atol=1e-6)


def test_settles_flat_at_base_link_height():
    with HuskyWorld(_plane(0.0, 0.0)) as world:
        pose = world.settle(0.3, -0.2, 0.7)
        assert pose.settled and pose.wheels_in_contact == 4
        assert pose.z == pytest.approx(Vehicle().base_link_height, abs=3e-3)
        assert abs(pose.roll) < np.radians(0.2) and abs(pose.pitch) < np.radians(0.2)
        assert (pose.x, pose.y, pose.yaw) == pytest.approx((0.3, -0.2, 0.7), abs=5e-3)
        assert not world.chassis_touches_ground()
        assert world.base_link_pose()[2] == pytest.approx(pose.z)


@pytest.mark.parametrize('ax, ay, roll, pitch', [
    # Terrain rising towards +y (the robot's left): left side up, roll positive.
    (0.0, TILT, TILT, 0.0),
    (0.0, -TILT, -TILT, 0.0),
    # Terrain rising ahead (+x): nose up, which is a negative pitch about +y.
    (TILT, 0.0, 0.0, -TILT),
    (-TILT, 0.0, 0.0, TILT),
])
def test_settles_on_tilted_planes_with_rep103_signs(ax, ay, roll, pitch):
    grid = _plane(ax, ay)
    with HuskyWorld(grid) as world:
        pose = world.settle(0.0, 0.0, 0.0)
        assert pose.settled and pose.wheels_in_contact == 4
        assert pose.roll == pytest.approx(roll, abs=np.radians(0.5))
        assert pose.pitch == pytest.approx(pitch, abs=np.radians(0.5))
        # base_link is 0.14493 m above the plane along its normal.
        expected = grid.height_at(pose.x, pose.y) + Vehicle().base_link_height / np.cos(TILT)
        assert pose.z == pytest.approx(expected, abs=3e-3)


def test_yawed_robot_on_side_slope_rolls():
    # Facing +y on a plane rising towards +x: the robot's right side is the high one.
    with HuskyWorld(_plane(TILT, 0.0)) as world:
        pose = world.settle(0.0, 0.0, np.pi / 2)
        assert pose.roll == pytest.approx(-TILT, abs=np.radians(0.5))
        assert abs(pose.pitch) < np.radians(0.5)


def test_settling_is_deterministic():
    grid = make_terrain('hills', 4, size=8.0)
    poses = []
    for _ in range(2):
        with HuskyWorld(grid) as world:
            poses.append(world.settle(0.5, -0.3, 1.0))
    assert poses[0] == poses[1]


def test_worlds_are_independent_and_driveable():
    flat = _plane(0.0, 0.0)
    with HuskyWorld(flat) as first, HuskyWorld(flat, rate_hz=200.0) as second:
        assert first.client != second.client
        first.settle(0.0, 0.0, 0.0)
        second.settle(0.0, 0.0, 0.0)
        start = second.time
        first.set_wheel_velocities(2.0, 2.0)
        first.step(240)
        second.step(200)
        assert second.time - start == pytest.approx(1.0)
        assert first.base_link_pose()[0] > 0.1
        assert abs(second.base_link_pose()[0]) < 5e-3
        linear, angular = first.base_velocity()
        assert linear[0] > 0.1 and abs(angular[2]) < 0.05


def test_off_terrain_pose_is_rejected():
    with HuskyWorld(_plane(0.0, 0.0)) as world:
        with pytest.raises(ValueError, match='inside the terrain'):
            world.reset(2.9, 0.0, 0.0)


def test_chassis_contact_is_reported():
    # A 0.3 m high kerb along x between the wheel tracks: the belly (0.136 m clearance) sits on it.
    n = 81
    coords = (np.arange(n) - (n - 1) / 2) * 0.05
    gx, gy = np.meshgrid(coords, coords)
    grid = TerrainGrid.centered(np.where(np.abs(gy) < 0.15, 0.3, 0.0), 0.05)
    with HuskyWorld(grid) as world:
        world.settle(0.0, 0.0, 0.0)
        assert world.chassis_touches_ground()


def test_settles_and_stays_on_uneven_terrain():
    grid = make_terrain('hills', 1, size=14.0)
    rng = np.random.default_rng(2)
    with HuskyWorld(grid) as world:
        for x, y, yaw in rng.uniform([-4, -4, -np.pi], [4, 4, np.pi], size=(5, 3)):
            pose = world.settle(x, y, yaw)
            assert pose.settled and pose.wheels_in_contact >= 3
            world.step(240)
            later = world.base_link_pose()
            assert np.hypot(later[0] - pose.x, later[1] - pose.y) < 5e-3
            assert abs(later[3] - pose.roll) < np.radians(0.2)
