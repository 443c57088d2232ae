"""Property tests the codec and terrain-file suites lack: NaN masks, limits, save/load, lookups.

test_nav_cloud_codec.py already covers random layouts and garbage; test_terrain_file.py random
valid grids and corrupt files. Here: which rows survive the non-finite and implausible masks
(and in which order), encode/decode of arbitrary floats, a wrong is_bigendian flag, the
max_points boundary, and save_terrain -> load_terrain -> height_at (exact at cell centres,
bounded by the neighbouring cells between).
"""

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

from uneven_planner.core.terrain_file import load_terrain, save_terrain, TerrainGrid
from uneven_planner.nav.cloud_codec import CloudError, CloudField, decode_xyz, encode_xyz

_values = st.sampled_from([0.0, -1.5, 2.25, 1e30, -1e-30, np.nan, np.inf, -np.inf])


@settings(max_examples=200, deadline=None)
@given(rows=st.lists(st.tuples(_values, _values, _values), min_size=1, max_size=40),
       datatype=st.sampled_from([7, 8]), big=st.booleans(), pad=st.integers(0, 5))
def test_non_finite_rows_are_dropped_in_order(rows, datatype, big, pad):
    xyz = np.array(rows, dtype=float)
    fmt = ('>' if big else '<') + ('f4' if datatype == 7 else 'f8')
    size = np.dtype(fmt).itemsize
    step = 3 * size + pad
    dtype = np.dtype({'names': list('xyz'), 'formats': [fmt] * 3,
                      'offsets': [0, size, 2 * size], 'itemsize': step})
    cloud = np.zeros(len(rows), dtype)
    for i, axis in enumerate('xyz'):
        cloud[axis] = xyz[:, i]
    fields = [CloudField(axis, i * size, datatype) for i, axis in enumerate('xyz')]
    stored = np.column_stack([cloud[axis].astype(float) for axis in 'xyz'])
    _assert_decodes_to_plausible_rows(stored, (fields, step, step * len(rows), len(rows), 1,
                                               big, cloud.tobytes()))


def _assert_decodes_to_plausible_rows(stored, args):
    """decode_xyz(*args) keeps the finite, plausible rows of ``stored`` in order, or says why not.

    Plausible: every coordinate 0 or between 1e-12 and 1e8 m in magnitude; a cloud whose
    finite rows are mostly implausible is rejected as byte-swapped.
    """
    finite = np.all(np.isfinite(stored), axis=1)
    size = np.abs(np.where(np.isfinite(stored), stored, 0.0))
    keep = finite & np.all((size <= 1e8) & ((size >= 1e-12) | (size == 0.0)), axis=1)
    if not finite.any() or 2 * keep.sum() < finite.sum():
        with pytest.raises(CloudError) as info:
            decode_xyz(*args)
        assert info.value.kind == ('no_finite' if not finite.any() else 'implausible')
    else:
        np.testing.assert_array_equal(decode_xyz(*args), stored[keep])


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(*[st.floats(width=32, allow_nan=True, allow_infinity=True)] * 3),
                min_size=1, max_size=50))
def test_encode_decode_keeps_every_finite_float32_row(rows):
    xyz = np.array(rows, dtype=np.float32)
    fields, step, row_step, data = encode_xyz(xyz)
    _assert_decodes_to_plausible_rows(xyz.astype(np.float64),
                                      (fields, step, row_step, len(rows), 1, False, data))


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-100.0, 100.0, width=32)] * 3), min_size=8, max_size=50),
       st.sampled_from(['f4', 'f8']))
def test_a_wrong_is_bigendian_flag_is_rejected(rows, kind):
    """Sensor-like coordinates (|v| >= 1 cm) written little-endian, flagged big-endian."""
    xyz = np.array(rows, dtype=np.float64)
    xyz = np.where(np.abs(xyz) < 0.01, 0.5, xyz)
    step = 3 * np.dtype(kind).itemsize
    fields = [CloudField(axis, i * step // 3, 7 if kind == 'f4' else 8)
              for i, axis in enumerate('xyz')]
    data = xyz.astype('<' + kind).tobytes()
    with pytest.raises(CloudError) as info:
        decode_xyz(fields, step, step * len(rows), len(rows), 1, True, data)
    assert info.value.kind == 'implausible'


@given(width=st.integers(1, 50), height=st.integers(1, 4))
def test_max_points_is_inclusive(width, height):
    fields, step, _, data = encode_xyz(np.ones((width * height, 3)))
    limit = width * height
    out = decode_xyz(fields, step, width * step, width, height, False, data, max_points=limit)
    assert out.shape == (limit, 3)
    with pytest.raises(CloudError) as info:
        decode_xyz(fields, step, width * step, width, height, False, data,
                   max_points=limit - 1)
    assert info.value.kind == 'too_large'


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ny=st.integers(2, 9), nx=st.integers(2, 9), seed=st.integers(0, 2 ** 32 - 1),
       resolution=st.floats(0.01, 5.0), origin=st.tuples(st.floats(-100, 100),
                                                         st.floats(-100, 100)),
       frac=st.tuples(st.floats(0.0, 1.0), st.floats(0.0, 1.0)))
def test_saved_terrain_loads_and_interpolates_within_its_cells(
        tmp_path, ny, nx, seed, resolution, origin, frac):
    heights = np.random.default_rng(seed).normal(scale=3.0, size=(ny, nx))
    path = tmp_path / 'saved.npz'
    save_terrain(path, TerrainGrid(heights, resolution, origin))
    grid = load_terrain(path)
    np.testing.assert_array_equal(grid.heights, heights)
    gx, gy = np.meshgrid(grid.xs, grid.ys)
    np.testing.assert_allclose(grid.height_at(gx, gy), heights, rtol=0, atol=1e-9)
    xmin, xmax, ymin, ymax = grid.extent
    x = xmin + frac[0] * (xmax - xmin)
    y = ymin + frac[1] * (ymax - ymin)
    ix = min(int((x - xmin) / resolution), nx - 2)
    iy = min(int((y - ymin) / resolution), ny - 2)
    cell = heights[iy:iy + 2, ix:ix + 2]
    z = float(grid.height_at(x, y))
    assert cell.min() - 1e-9 <= z <= cell.max() + 1e-9
