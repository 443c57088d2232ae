"""Body clearance: the chassis' underside above the ground (core.clearance, nav.body_clearance)."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from uneven_planner.core.clearance import body_clearance, underside_points, underside_world
from uneven_planner.core.terrain_fit import fit_terrain
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.body_clearance import check_body_clearance

VEHICLE = Vehicle()
FLOOR = VEHICLE.base_link_height - VEHICLE.chassis_floor  # 0.136 m over level ground


def level(xy):
    return np.zeros(len(xy))


def test_the_underside_spans_the_urdf_box_and_clears_level_ground_by_its_floor():
    points = underside_points(VEHICLE)
    assert points[:, 0].min() == pytest.approx(-0.5037) and points[:, 0].max() == 0.5037
    assert points[:, 1].min() == pytest.approx(-0.28545)
    gap = body_clearance(np.zeros(1), np.zeros(1), np.zeros(1),
                         np.full(1, VEHICLE.base_link_height), np.zeros(1), np.zeros(1), level)
    assert gap[0] == pytest.approx(FLOOR) and FLOOR == pytest.approx(0.136, abs=1e-3)


@pytest.mark.parametrize('pitch_deg', [-12.0, 5.0, 12.0])
@pytest.mark.parametrize('yaw', [0.0, 1.0, -2.5])
def test_a_pitched_body_lowers_one_end_by_its_reach(pitch_deg, yaw):
    pitch = math.radians(pitch_deg)
    z = np.full(1, VEHICLE.base_link_height)
    gap = body_clearance(np.zeros(1), np.zeros(1), np.full(1, yaw), z, np.zeros(1),
                         np.full(1, pitch), level)[0]
    # The low end: x = +-0.5037 at depth chassis_floor, rotated by the pitch.
    low = -0.5037 * abs(math.sin(pitch)) - VEHICLE.chassis_floor * math.cos(pitch)
    assert gap == pytest.approx(VEHICLE.base_link_height + low, abs=1e-9)
    world = underside_world(np.zeros(1), np.zeros(1), np.full(1, yaw), z, np.zeros(1),
                            np.full(1, pitch))
    # The underside turns with the yaw: its long axis points along the heading.
    along = world[0] @ np.array([math.cos(yaw), math.sin(yaw), 0.0])
    assert np.ptp(along) == pytest.approx(2 * 0.5037 * math.cos(pitch), abs=1e-9)


def _fit(points):
    return fit_terrain(points, center=(0.0, 0.0), radius=3.5)


def _ground(rock=None):
    """Level ground on 0.1 m cells, with a rock (x, y, height) 0.3 m across if given."""
    xs = np.arange(-4.0, 4.01, 0.1)
    gx, gy = np.meshgrid(xs, xs)
    points = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    if rock is not None:
        near = np.hypot(points[:, 0] - rock[0], points[:, 1] - rock[1]) < 0.15
        points[near, 2] = rock[2]
    return points


def _poses(n):
    return SimpleNamespace(z=np.full(n, VEHICLE.base_link_height), roll=np.zeros(n),
                           pitch=np.zeros(n))


def test_a_rock_under_the_belly_in_the_fit_refuses_the_plan():
    pos = np.column_stack([np.linspace(-2.0, 2.0, 41), np.zeros(41)])
    yaw, mask = np.zeros(41), np.ones(41, dtype=bool)
    assert check_body_clearance(_fit(_ground()), pos, yaw, _poses(41), mask, 0.05, VEHICLE,
                                'ahead') is None
    # A 0.25 m rock between the wheel tracks at x = 1.5, which the residual fit follows.
    rocky = _fit(_ground((1.5, 0.0, 0.25)))
    status = check_body_clearance(rocky, pos, yaw, _poses(41), mask, 0.05, VEHICLE, 'ahead')
    assert status.reason == 'unsafe' and 'chassis would clear the ground by' in status.message
    # Only the checked samples count; a limit of 0 turns the gate off.
    before = pos[:, 0] < 0.5
    assert check_body_clearance(rocky, pos, yaw, _poses(41), before, 0.05, VEHICLE,
                                'ahead') is None
    assert check_body_clearance(rocky, pos, yaw, _poses(41), mask, 0.0, VEHICLE,
                                'ahead') is None


def test_the_validation_table_bins_predicted_clearance_by_contact():
    from uneven_planner.experiments.clearance import bin_table
    records = [{'map': c, 'contact': hit} for c, hit in
               ((-0.01, True), (0.01, True), (0.03, False), (0.06, False), (0.2, False),
                (0.01, False))]
    rows = bin_table(records, 'map')
    assert [r['samples'] for r in rows] == [1, 2, 1, 1, 1]
    assert [r['contact'] for r in rows] == [1, 1, 0, 0, 0]
    assert rows[0]['from_m'] is None and rows[-1]['to_m'] is None and rows[1]['rate'] == 0.5
