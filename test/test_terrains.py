"""Generated terrains: determinism, smoothness, slope limits, rough features, the default."""

import numpy as np
import pytest
from scipy import ndimage

from uneven_planner.core.terrain_file import load_terrain
from uneven_planner.sim.terrains import (
    default_terrain_path, HAZARD_GOAL, HAZARD_START, make_terrain, MAX_SLOPE_DEG,
    max_slope_deg, ROUGH_KINDS, ROUGH_MAX_SLOPE_DEG, SMOOTH_KINDS, STEEP_KINDS)


@pytest.mark.parametrize('kind', SMOOTH_KINDS)
@pytest.mark.parametrize('seed', [0, 1, 7])
def test_kinds_are_seeded_smooth_and_not_too_steep(kind, seed):
    grid = make_terrain(kind, seed)
    again = make_terrain(kind, seed)
    np.testing.assert_array_equal(grid.heights, again.heights)
    assert grid.shape == (301, 301) and grid.resolution == pytest.approx(0.1)
    assert grid.extent == pytest.approx((-15.0, 15.0, -15.0, 15.0))
    slope = max_slope_deg(grid)
    assert 3.0 < slope <= MAX_SLOPE_DEG + 1e-9
    # Smooth at the scale of a wheel: the slope changes by little from cell to cell
    # (curvature radius well above the 0.178 m wheel radius).
    gy, gx = np.gradient(grid.heights, grid.resolution)
    curvature = max(np.abs(np.gradient(gx, grid.resolution, axis=1)).max(),
                    np.abs(np.gradient(gy, grid.resolution, axis=0)).max())
    assert curvature < 1.0


def test_seeds_and_kinds_differ():
    a = make_terrain('hills', 0).heights
    assert not np.allclose(a, make_terrain('hills', 1).heights)
    assert not np.allclose(a, make_terrain('ridge', 0).heights)


def test_size_and_resolution():
    grid = make_terrain('slope', 3, size=10.0, resolution=0.2)
    assert grid.shape == (51, 51)
    assert grid.extent == pytest.approx((-5.0, 5.0, -5.0, 5.0))


def test_bad_arguments():
    with pytest.raises(ValueError, match='unknown terrain kind'):
        make_terrain('moon', 0)
    with pytest.raises(ValueError, match='resolution'):
        make_terrain('hills', 0, resolution=0.0)


def test_ditch_crosses_the_x_axis():
    # Along y = 0 the trench is the lowest stretch, close to the middle.
    grid = make_terrain('ditch', 2)
    xs = np.linspace(-8, 8, 161)
    profile = grid.height_at(xs, np.zeros_like(xs))
    assert abs(xs[np.argmin(profile)]) < 2.0
    assert profile.min() < np.median(profile) - 0.2


@pytest.mark.parametrize('seed', range(6))
def test_hazard_blocks_the_straight_line_but_not_a_detour(seed):
    grid = make_terrain('hazard', seed)
    (x0, y0), (x1, y1) = HAZARD_START, HAZARD_GOAL
    t = np.linspace(0.0, 1.0, 201)
    line = grid.height_at(x0 + t * (x1 - x0), y0 + t * (y1 - y0))
    mid = len(t) // 2
    relief = np.abs(line[mid - 10:mid + 11] - np.median(line)).max()
    assert relief > 0.35  # a hill or pit of tens of centimetres midway
    gy, gx = np.gradient(grid.heights, grid.resolution)
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))
    gxx, gyy = np.meshgrid(grid.xs, grid.ys)
    near_line = (np.abs(gyy) < 0.5) & (np.abs(gxx) < 2.0)
    assert slope[near_line].max() > 12.0
    # A side corridor 4 m off the line (well inside the 7 m patch) stays gentle.
    for side in (-1.0, 1.0):
        corridor = (np.abs(gyy - 4.0 * side) < 0.5) & (np.abs(gxx) < 5.0)
        assert slope[corridor].max() < 10.0


def test_default_terrain_is_hazard_seed_zero():
    path = default_terrain_path()
    assert path.is_file() and path.stat().st_size < 1_000_000
    grid = load_terrain(path)
    reference = make_terrain('hazard', seed=0)
    assert grid.origin == reference.origin and grid.resolution == reference.resolution
    np.testing.assert_allclose(grid.heights, reference.heights, atol=1e-6)


@pytest.mark.parametrize('kind', ROUGH_KINDS)
@pytest.mark.parametrize('seed', [0, 5])
def test_rough_kinds_are_seeded_bounded_and_fit_the_largest_size(kind, seed):
    grid = make_terrain(kind, seed)
    np.testing.assert_array_equal(grid.heights, make_terrain(kind, seed).heights)
    assert not np.allclose(grid.heights, make_terrain(kind, seed + 1).heights)
    assert 10.0 < max_slope_deg(grid) <= ROUGH_MAX_SLOPE_DEG + 1e-9
    # Relief over 20 m (the central 20 m x 20 m): up to ~1 m.
    assert 0.3 < np.ptp(grid.heights[50:251, 50:251]) < 1.25
    big = make_terrain(kind, seed, size=40.0, resolution=0.2)
    assert big.extent == pytest.approx((-20.0, 20.0, -20.0, 20.0))
    assert max_slope_deg(big) <= ROUGH_MAX_SLOPE_DEG + 1e-9


def test_sizes_above_forty_metres_are_refused():
    with pytest.raises(ValueError, match='at most 40'):
        make_terrain('bumpy', 0, size=40.5)


def _high_pass(heights, resolution, sigma):
    return heights - ndimage.gaussian_filter(heights, sigma / resolution)


def _correlation_length(residual, resolution):
    """Distance at which the residual's autocorrelation (along x) drops below one half."""
    spectrum = np.fft.rfft2(residual - residual.mean())
    auto = np.fft.irfft2(np.abs(spectrum) ** 2, s=residual.shape)
    return np.argmax(auto[0] / auto[0, 0] < 0.5) * resolution


@pytest.mark.parametrize('seed', [0, 3])
def test_bumpy_has_robot_sized_bumps(seed):
    grid = make_terrain('bumpy', seed)
    residual = _high_pass(grid.heights, grid.resolution, 2.0)
    # Gaussian bumps of FWHM D correlate to one half at ~0.7 D: D in 0.8-3 m.
    assert 0.6 < _correlation_length(residual, grid.resolution) < 2.0
    # Smooth hills are wider.
    hills = _high_pass(make_terrain('hills', seed).heights, grid.resolution, 2.0)
    assert _correlation_length(hills, grid.resolution) > 1.6
    # Crest to trough within every 3 m x 3 m window: 0.1-0.4 m (median), never above 0.6 m.
    windows = residual[:300, :300].reshape(10, 30, 10, 30).transpose(0, 2, 1, 3)
    spans = np.ptp(windows.reshape(100, -1), axis=1)
    assert 0.1 < np.median(spans) < 0.4 and spans.max() < 0.6


@pytest.mark.parametrize('seed', [0, 4])
def test_rocks_are_boulders_of_the_specified_size(seed):
    grid = make_terrain('rocks', seed)
    h, res = grid.heights, grid.resolution
    residual = h - ndimage.median_filter(h, size=int(1.6 / res))
    peaks = (residual == ndimage.maximum_filter(residual, size=9)) & (residual > 0.05)
    heights, across = [], []
    for iy, ix in zip(*np.nonzero(peaks)):
        if min(iy, ix, h.shape[0] - 1 - iy, h.shape[1] - 1 - ix) < 8:
            continue
        window = residual[iy - 7:iy + 8, ix - 7:ix + 8]
        labels, _ = ndimage.label(window > residual[iy, ix] / 2)
        area = np.sum(labels == labels[7, 7]) * res * res
        heights.append(residual[iy, ix])
        across.append(2.0 * np.sqrt(area / np.pi))
    assert len(heights) > 40  # scattered, one per ~12 m^2
    # On the 0.1 m grid a rock's top falls between cells and the ground estimate is rough.
    assert 0.06 < min(heights) and max(heights) < 0.25
    assert 0.3 < min(across) and max(across) < 0.9


@pytest.mark.parametrize('seed', [0, 2, 6])
def test_gully_is_a_channel_across_the_way(seed):
    grid = make_terrain('gully', seed)
    xs = np.arange(-6.0, 6.0, 0.02)
    for y in (-4.0, 0.0, 4.0):
        profile = grid.height_at(xs, np.full_like(xs, y))
        low = int(np.argmin(profile))
        assert abs(xs[low]) < 2.0
        # Depth below the straight line between the banks 2.5 m either side.
        left, right = np.searchsorted(xs, xs[low] - 2.5), np.searchsorted(xs, xs[low] + 2.5)
        t = (xs[low] - xs[left]) / (xs[right] - xs[left])
        depth = profile[left] + t * (profile[right] - profile[left]) - profile[low]
        assert 0.25 < depth < 0.7
        below = profile[left:right] < profile[low] + depth / 2
        width = below.sum() * 0.02
        assert 0.8 < width < 2.4  # 1-2 m across, crossed at up to 0.3 rad off square


@pytest.mark.parametrize('seed', [0, 1, 8])
def test_ledges_are_terraces_with_5_to_15_cm_steps(seed):
    grid = make_terrain('ledges', seed)
    gy, gx = np.gradient(grid.heights, grid.resolution)
    flat = np.hypot(gx, gy) < 1e-6
    assert flat.mean() > 0.4  # treads are level
    labels, count = ndimage.label(flat)
    sizes = ndimage.sum(flat, labels, np.arange(1, count + 1))
    treads = [i + 1 for i in np.flatnonzero(sizes > 50)]
    level = {i: float(np.median(grid.heights[labels == i])) for i in treads}
    steps = []
    for i in treads:
        near = ndimage.binary_dilation(labels == i, iterations=9)
        for j in treads:
            if j > i and np.any(near & (labels == j)) and abs(level[i] - level[j]) > 1e-4:
                steps.append(abs(level[i] - level[j]))
    assert len(steps) >= 5
    assert 0.049 < min(steps) and max(steps) < 0.151


def _passable(grid, limit_deg=20.0, half_width=0.4):
    """Cells a Husky's footprint fits on with no slope under it above ``limit_deg``."""
    slope = np.degrees(np.arctan(np.hypot(*np.gradient(grid.heights, grid.resolution))))
    reach = int(np.ceil(half_width / grid.resolution))
    return ndimage.binary_erosion(slope <= limit_deg, np.ones((2 * reach + 1,) * 2, bool))


def _cell(grid, x, y):
    """Row and column index (or arrays of them) of the cells holding points (x, y)."""
    return (np.rint((np.asarray(y) - grid.origin[1]) / grid.resolution).astype(int),
            np.rint((np.asarray(x) - grid.origin[0]) / grid.resolution).astype(int))


@pytest.mark.parametrize('kind', STEEP_KINDS)
@pytest.mark.parametrize('seed', [0, 1, 2])
def test_steep_kinds_block_the_way_and_leave_a_way_round_unless_closed(kind, seed):
    grid = make_terrain(kind, seed)
    np.testing.assert_array_equal(grid.heights, make_terrain(kind, seed).heights)
    xs = np.linspace(-8.0, 8.0, 321)
    profile = grid.height_at(xs, np.zeros_like(xs))
    slope = np.degrees(np.arctan(np.hypot(*np.gradient(grid.heights, grid.resolution))))
    rows, cols = _cell(grid, xs, np.zeros_like(xs))
    # The straight line meets ground steeper than the Husky holds (30 deg of side slope).
    assert slope[rows, cols].max() > 30.0, profile.ptp()
    labels, _ = ndimage.label(_passable(grid))
    start = labels[_cell(grid, -8.0, 0.0)]
    goal = labels[_cell(grid, 0.0 if kind == 'moat' else 8.0, 0.0)]
    if kind == 'boulders':
        return  # the ends may stand on one; the way between them: the test below
    assert start > 0 and goal > 0  # both ends stand on safe ground
    if kind == 'moat':
        assert start != goal  # no safe way onto the island
    else:
        assert start == goal


@pytest.mark.parametrize('seed', [0, 3])
def test_boulders_stand_taller_than_the_belly_clearance(seed):
    grid = make_terrain('boulders', seed)
    h, res = grid.heights, grid.resolution
    residual = h - ndimage.median_filter(h, size=int(2.5 / res))
    labels, count = ndimage.label(residual > 0.03)
    tops = ndimage.maximum(residual, labels, np.arange(1, count + 1))
    assert count > 50
    assert np.all(tops > 0.13) and np.all(tops < 0.42)
    assert np.percentile(tops, 90) > 0.3
    passable = _passable(grid)
    labels, _ = ndimage.label(passable)  # ground between them joins the ends
    ends = []
    for x in (-8.0, 8.0):  # the safe cell nearest to each end of the way
        free = np.argwhere(passable)
        ends.append(tuple(free[np.argmin(np.hypot(*(free - _cell(grid, x, 0.0)).T))]))
    assert labels[ends[0]] == labels[ends[1]] > 0
