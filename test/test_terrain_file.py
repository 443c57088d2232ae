"""Terrain grid and ``.npz`` file format: interpolation, validation and a fuzzed loader."""

import zipfile

from hypothesis import given, HealthCheck, settings, strategies as st
import numpy as np
import pytest

from uneven_planner.core.terrain_file import (
    load_terrain, save_terrain, TerrainFileError, TerrainGrid)


def _plane_grid(nx=21, ny=11, res=0.5, origin=(-3.0, 2.0)):
    xs = origin[0] + res * np.arange(nx)
    ys = origin[1] + res * np.arange(ny)
    gx, gy = np.meshgrid(xs, ys)
    return TerrainGrid(0.3 * gx - 0.2 * gy + 1.0, res, origin)


def test_layout_rows_along_y_columns_along_x():
    grid = _plane_grid()
    assert grid.shape == (11, 21)
    assert grid.xs[0] == -3.0 and grid.xs[-1] == pytest.approx(7.0)
    assert grid.ys[0] == 2.0 and grid.ys[-1] == pytest.approx(7.0)
    assert grid.extent == pytest.approx((-3.0, 7.0, 2.0, 7.0))
    # heights[iy, ix] is the height at (xs[ix], ys[iy]).
    assert grid.height_at(grid.xs[4], grid.ys[2]) == pytest.approx(grid.heights[2, 4])


def test_bilinear_is_exact_on_a_plane_and_vectorised():
    grid = _plane_grid()
    rng = np.random.default_rng(1)
    x = rng.uniform(-3.0, 7.0, size=(50, 3))
    y = rng.uniform(2.0, 7.0, size=(50, 3))
    z = grid.height_at(x, y)
    assert z.shape == (50, 3)
    np.testing.assert_allclose(z, 0.3 * x - 0.2 * y + 1.0, atol=1e-12)
    # The far edges are on the grid.
    assert grid.height_at(7.0, 7.0) == pytest.approx(0.3 * 7 - 0.2 * 7 + 1.0)


def test_bilinear_between_cells():
    grid = TerrainGrid.centered(np.array([[0.0, 1.0], [2.0, 5.0]]), 1.0)
    assert grid.origin == (-0.5, -0.5)
    assert grid.height_at(0.0, 0.0) == pytest.approx(2.0)
    assert grid.height_at(0.5, -0.5) == pytest.approx(1.0)


def test_off_grid_points_raise():
    grid = _plane_grid()
    with pytest.raises(TerrainFileError, match='off the terrain'):
        grid.height_at([0.0, 7.01], [3.0, 3.0])
    assert grid.contains([0.0, 7.01], [3.0, 3.0]).tolist() == [True, False]
    assert not bool(grid.contains(6.8, 3.0, margin=0.5))


def test_centered_grid_is_centered():
    grid = TerrainGrid.centered(np.zeros((5, 7)), 0.25)
    xmin, xmax, ymin, ymax = grid.extent
    assert xmin == pytest.approx(-xmax) and ymin == pytest.approx(-ymax)
    assert xmax - xmin == pytest.approx(6 * 0.25)


def test_points_in_disc():
    grid = _plane_grid(nx=41, ny=41, res=0.25, origin=(-5.0, -5.0))
    pts = grid.points_in_disc((1.0, -0.5), 2.0)
    assert pts.shape[1] == 3
    assert np.all(np.hypot(pts[:, 0] - 1.0, pts[:, 1] + 0.5) <= 2.0 + 1e-12)
    np.testing.assert_allclose(pts[:, 2], grid.height_at(pts[:, 0], pts[:, 1]), atol=1e-12)
    # About pi r^2 / res^2 points.
    assert abs(len(pts) - np.pi * 4 / 0.0625) < 0.05 * np.pi * 4 / 0.0625
    assert grid.points_in_disc((50.0, 50.0), 1.0).shape == (0, 3)


@pytest.mark.parametrize('heights, resolution, origin, message', [
    (np.zeros(5), 0.1, (0, 0), '2-D'),
    (np.zeros((2, 2, 2)), 0.1, (0, 0), '2-D'),
    (np.zeros((1, 5)), 0.1, (0, 0), '2x2'),
    (np.array([[0, np.nan], [0, 0]]), 0.1, (0, 0), 'NaN'),
    (np.array([[0, np.inf], [0, 0]]), 0.1, (0, 0), 'NaN'),
    (np.zeros((3, 3)), 0.0, (0, 0), 'positive'),
    (np.zeros((3, 3)), float('nan'), (0, 0), 'positive'),
    (np.zeros((3, 3)), 0.1, (0, 0, 0), 'origin'),
    (np.zeros((3, 3)), 0.1, (0, float('inf')), 'origin'),
])
def test_grid_validation(heights, resolution, origin, message):
    with pytest.raises(TerrainFileError, match=message):
        TerrainGrid(heights, resolution, origin)


def test_grid_is_immutable():
    grid = _plane_grid()
    with pytest.raises(ValueError):
        grid.heights[0, 0] = 3.0


def test_round_trip_and_default_origin(tmp_path):
    grid = _plane_grid()
    path = tmp_path / 'terrain.npz'
    save_terrain(path, grid)
    back = load_terrain(path)
    np.testing.assert_array_equal(back.heights, grid.heights)
    assert back.resolution == grid.resolution and back.origin == grid.origin
    # Without an origin the grid is centred on (0, 0); any file name works.
    other = tmp_path / 'no_origin.dem'
    with open(other, 'wb') as stream:
        np.savez(stream, heights=np.ones((4, 6)), resolution=0.5)
    loaded = load_terrain(other)
    assert loaded.origin == (-1.25, -0.75)


def _write(path, **arrays):
    with open(path, 'wb') as stream:
        np.savez(stream, **arrays)
    return path


@pytest.mark.parametrize('arrays, message', [
    ({'resolution': 0.1}, 'heights'),
    ({'heights': np.zeros((3, 3))}, 'resolution'),
    ({'heights': np.zeros(9), 'resolution': 0.1}, '2-D'),
    ({'heights': np.zeros((3, 3, 3)), 'resolution': 0.1}, '2-D'),
    ({'heights': np.full((3, 3), np.nan), 'resolution': 0.1}, 'NaN'),
    ({'heights': np.zeros((3, 3)), 'resolution': -1.0}, 'positive'),
    ({'heights': np.zeros((3, 3)), 'resolution': np.nan}, 'positive'),
    ({'heights': np.zeros((3, 3)), 'resolution': [0.1, 0.2]}, 'resolution'),
    ({'heights': np.zeros((3, 3)), 'resolution': 0.1, 'origin': [1.0]}, 'origin'),
    ({'heights': np.array([['a', 'b'], ['c', 'd']]), 'resolution': 0.1}, 'real numbers'),
])
def test_load_rejects_bad_content(tmp_path, arrays, message):
    path = _write(tmp_path / 'bad.npz', **arrays)
    with pytest.raises(TerrainFileError, match=message) as info:
        load_terrain(path)
    text = str(info.value)
    assert 'bad.npz' in text and '\n' not in text


def test_load_rejects_bad_files(tmp_path):
    with pytest.raises(TerrainFileError, match='does not exist'):
        load_terrain(tmp_path / 'missing.npz')
    with pytest.raises(TerrainFileError, match='not a regular file'):
        load_terrain(tmp_path)
    text = tmp_path / 'text.npz'
    text.write_text('heights,resolution\n1,2\n')
    with pytest.raises(TerrainFileError, match='text.npz'):
        load_terrain(text)
    npy = tmp_path / 'single.npy'
    np.save(npy, np.zeros((3, 3)))
    with pytest.raises(TerrainFileError, match='not an .npz'):
        load_terrain(npy)
    broken = tmp_path / 'broken.npz'
    with zipfile.ZipFile(broken, 'w') as archive:
        archive.writestr('heights.npy', b'not an npy payload')
        archive.writestr('resolution.npy', b'\x93NUMPY garbage')
    with pytest.raises(TerrainFileError, match='broken.npz'):
        load_terrain(broken)


_dims = st.integers(min_value=2, max_value=12)


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(ny=_dims, nx=_dims, seed=st.integers(0, 2 ** 32 - 1),
       resolution=st.floats(1e-3, 10.0), with_origin=st.booleans(),
       origin=st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)))
def test_property_valid_grids_round_trip(tmp_path, ny, nx, seed, resolution, with_origin,
                                         origin):
    heights = np.random.default_rng(seed).normal(scale=2.0, size=(ny, nx))
    path = tmp_path / 'valid.npz'
    arrays = {'heights': heights, 'resolution': resolution}
    if with_origin:
        arrays['origin'] = np.array(origin)
    _write(path, **arrays)
    grid = load_terrain(path)
    np.testing.assert_array_equal(grid.heights, heights)
    assert grid.resolution == resolution
    if with_origin:
        assert grid.origin == origin
    else:
        assert np.allclose(np.add(grid.extent[::2], grid.extent[1::2]), 0.0,
                           atol=1e-9 * resolution * max(nx, ny))


_corrupt_values = st.one_of(
    st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True),
    st.text(max_size=5),
    st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=5),
    st.integers(1, 3).flatmap(lambda n: st.lists(
        st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=n, max_size=n),
        min_size=1, max_size=3)),
)


@settings(max_examples=150, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_property_corrupt_inputs_raise_terrain_file_error(tmp_path, data):
    path = tmp_path / 'fuzz.npz'
    how = data.draw(st.sampled_from(['bytes', 'truncate', 'arrays']))
    if how == 'bytes':
        path.write_bytes(data.draw(st.binary(max_size=200)))
    elif how == 'truncate':
        _write(path, heights=np.zeros((3, 3)), resolution=0.1)
        payload = path.read_bytes()
        path.write_bytes(payload[:data.draw(st.integers(0, len(payload) - 1))])
    else:
        arrays = {}
        for key in ('heights', 'resolution', 'origin'):
            if data.draw(st.booleans()):
                arrays[key] = np.asarray(data.draw(_corrupt_values))
        if 'heights' in arrays and 'resolution' in arrays:
            # Make sure at least one of the present entries is invalid.
            arrays['heights'] = data.draw(st.sampled_from(
                [np.zeros(4), np.zeros((1, 3)), np.full((2, 2), np.nan), arrays['heights']]))
            if arrays['heights'].ndim == 2 and arrays['heights'].shape >= (2, 2) \
                    and np.all(np.isfinite(arrays['heights'])):
                arrays['resolution'] = np.asarray(data.draw(st.sampled_from(
                    [0.0, -1.0, float('nan'), 'x', [1.0, 2.0]])))
        _write(path, **arrays)
    with pytest.raises(TerrainFileError) as info:
        load_terrain(path)
    assert '\n' not in str(info.value)
