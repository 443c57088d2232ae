"""Rolling height map: binning, latest-wins updates, pruning and queries."""


from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from uneven_planner.nav.local_map import RollingMap


def test_bins_points_into_cells_with_mean_or_max_height():
    points = np.array([[0.01, 0.01, 1.0], [0.09, 0.05, 3.0], [0.15, 0.0, 5.0],
                       [-0.05, -0.05, 7.0]])
    for reduce, expected in (('mean', 2.0), ('max', 3.0)):
        grid = RollingMap(cell_size=0.1, reduce=reduce)
        assert grid.add(points, stamp=1.0) == 3
        out = grid.points((0, 0), 1.0)
        out = out[np.lexsort((out[:, 1], out[:, 0]))]
        np.testing.assert_allclose(out, [[-0.05, -0.05, 7.0], [0.05, 0.05, expected],
                                         [0.15, 0.05, 5.0]])


def test_latest_observation_wins_and_older_scans_do_not_overwrite():
    grid = RollingMap()
    grid.add(np.array([[1.02, 1.02, 0.5], [2.02, 2.02, 0.5]]), stamp=1.0)
    grid.add(np.array([[1.05, 1.05, 0.9]]), stamp=2.0)
    grid.add(np.array([[1.05, 1.05, 7.0], [2.05, 2.05, 0.7]]), stamp=1.5)
    heights = dict(zip(map(tuple, np.round(grid.points((0, 0), 5)[:, :2], 2)),
                       grid.points((0, 0), 5)[:, 2]))
    assert heights == {(1.05, 1.05): 0.9, (2.05, 2.05): 0.7}
    assert len(grid) == 2
    assert grid.age(3.0) == pytest.approx(1.0)


def test_prune_forgets_far_cells_and_queries_use_the_disc():
    grid = RollingMap(keep_radius=5.0)
    xs = np.arange(-10.0, 10.0, 0.1) + 0.05
    grid.add(np.c_[xs, np.zeros_like(xs) + 0.05, xs], stamp=0.0)
    assert len(grid) == 200
    removed = grid.prune((3.0, 0.0))
    assert removed == 200 - len(grid)
    kept = grid.points((3.0, 0.0), 100.0)
    assert np.all(np.abs(kept[:, 0] - 3.0) <= 5.0) and len(kept) == 100
    np.testing.assert_allclose(kept[:, 2], kept[:, 0])
    near = grid.points((3.0, 0.0), 1.0)
    assert len(near) == 20


def test_coverage_is_the_observed_fraction_of_the_disc():
    grid = RollingMap(cell_size=0.1)
    assert grid.coverage((0, 0), 2.0) == 0.0
    g = np.arange(-3.0, 3.0, 0.1) + 0.05
    xx, yy = np.meshgrid(g, g)
    full = np.c_[xx.ravel(), yy.ravel(), np.zeros(xx.size)]
    grid.add(full[full[:, 0] > 0], stamp=0.0)
    assert grid.coverage((0, 0), 2.0) == pytest.approx(0.5, abs=0.02)
    grid.add(full, stamp=1.0)
    assert grid.coverage((0, 0), 2.0) == 1.0
    assert grid.coverage((0.3, -0.2), 2.0) == 1.0


def test_memory_cap_keeps_cells_nearest_the_robot_or_the_newest():
    grid = RollingMap(max_cells=50)
    xs = np.arange(100) * 0.1 + 0.05
    grid.add(np.c_[xs[:60], np.full(60, 0.05), np.zeros(60)], stamp=0.0)
    assert len(grid) == 50
    grid.add(np.c_[xs[60:], np.full(40, 0.05), np.ones(40)], stamp=1.0)
    assert len(grid) == 50 and np.count_nonzero(grid.points((0, 0), 100)[:, 2] == 1.0) == 40
    grid.prune((0.0, 0.0))
    grid.add(np.c_[xs[:10], np.full(10, 0.05), np.ones(10)], stamp=2.0)
    assert len(grid) == 50 and grid.points((0, 0), 100)[:, 0].min() < 0.1


def test_skips_non_finite_and_absurd_points_and_validates():
    grid = RollingMap()
    assert grid.add(np.array([[np.nan, 0, 0], [1e300, 0, 0], [0, 0, np.inf]]), 0.0) == 0
    assert grid.add(np.empty((0, 3)), 0.0) == 0
    assert grid.age(5.0) == float('inf') and len(grid) == 0
    with pytest.raises(ValueError):
        grid.add(np.zeros((3, 2)), 0.0)
    with pytest.raises(ValueError):
        grid.add(np.zeros((3, 3)), float('nan'))
    for kwargs in ({'cell_size': 0}, {'keep_radius': -1}, {'max_cells': 0}, {'reduce': 'mid'}):
        with pytest.raises(ValueError):
            RollingMap(**kwargs)


def test_negative_coordinates_and_clear():
    grid = RollingMap(cell_size=0.5)
    grid.add(np.array([[-0.1, -0.1, 2.0], [-0.6, 0.1, 3.0]]), 0.0)
    np.testing.assert_allclose(np.sort(grid.points((0, 0), 2)[:, 0]), [-0.75, -0.25])
    grid.clear()
    assert len(grid) == 0


def _scan(rng, n, center):
    """Make a LiDAR-like scan: dense near the sensor, sparse far away, 30 m range."""
    r = 30.0 * rng.random(n) ** 2 + 0.5
    a = rng.uniform(-np.pi, np.pi, n)
    xy = np.c_[r * np.cos(a), r * np.sin(a)] + center
    return np.c_[xy, 0.3 * np.sin(xy[:, 0]) + rng.normal(0, 0.01, n)]


def test_100k_point_scans_of_a_driving_robot_fill_and_roll_the_map():
    """Scans of the size the node sees; their speed is in ``bench`` (map_insert_100k_ms)."""
    rng = np.random.default_rng(0)
    grid = RollingMap()
    scans = [_scan(rng, 100_000, (0.2 * i, 0.0)) for i in range(12)]
    grid.add(scans[0], 0.0)
    grid.prune((0.0, 0.0))
    for i, scan in enumerate(scans[1:], start=1):
        grid.add(scan, 0.1 * i)
        grid.prune((0.2 * i, 0.0))
        patch = grid.points((0.2 * i, 0.0), 7.0)
    assert len(grid) > 30_000 and len(patch) > 10_000
    assert np.all(np.hypot(patch[:, 0] - 2.2, patch[:, 1]) <= 7.0 + 0.1)


@settings(max_examples=80, deadline=None)
@given(scans=st.lists(st.tuples(st.integers(0, 2**32 - 1), st.integers(1, 60),
                                st.floats(0.0, 10.0), st.booleans()), min_size=1, max_size=6),
       reduce=st.sampled_from(['mean', 'max']))
def test_matches_a_dictionary_model_of_latest_wins(scans, reduce):
    # A far point makes the scan's bounding box too large for bincount: the sort path.
    grid, model = RollingMap(cell_size=0.5, reduce=reduce), {}
    for seed, count, stamp, wide in scans:
        points = np.random.default_rng(seed).uniform(-2.0, 2.0, size=(count, 3))
        if wide:
            points = np.vstack([points, [600.0, -600.0, 1.0]])
        grid.add(points, stamp)
        cells = {}
        for x, y, z in points:
            cells.setdefault((int(np.floor(x / 0.5)), int(np.floor(y / 0.5))), []).append(z)
        for cell, zs in cells.items():
            if cell not in model or model[cell][1] <= stamp:
                model[cell] = (np.mean(zs) if reduce == 'mean' else np.max(zs), stamp)
    out = grid.points((0.0, 0.0), 1000.0)
    got = {(int(np.floor(x / 0.5)), int(np.floor(y / 0.5))): z for x, y, z in out}
    assert got.keys() == model.keys()
    for cell, (z, _) in model.items():
        assert got[cell] == pytest.approx(z)
    assert grid.age(10.0) == pytest.approx(10.0 - max(scan[2] for scan in scans))


def test_after_a_prune_points_beyond_keep_radius_plus_margin_are_skipped():
    grid = RollingMap(keep_radius=12.0, crop_margin=2.0)
    far = np.array([[13.5, 0.0, 1.0], [0.0, -14.5, 1.0], [30.0, 30.0, 1.0]])
    assert grid.add(far, 0.0) == 3
    grid.clear()
    grid.prune((0.0, 0.0))
    assert grid.add(far, 0.0) == 1
    np.testing.assert_allclose(grid.points((0, 0), 20.0)[:, :2], [[13.55, 0.05]])


def test_queries_reject_a_non_finite_centre():
    grid = RollingMap()
    grid.add(np.zeros((1, 3)), 0.0)
    for call in (grid.prune, lambda c: grid.points(c, 1.0), lambda c: grid.coverage(c, 1.0)):
        with pytest.raises(ValueError):
            call((np.nan, 0.0))
    assert len(grid) == 1
