"""PointCloud2 byte decoding and encoding without rclpy."""

import array

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from uneven_planner.nav import cloud_codec
from uneven_planner.nav.cloud_codec import check_layout, CloudError, CloudField, decode_xyz
from uneven_planner.nav.cloud_codec import encode_xyz

CODES = {1: 'i1', 2: 'u1', 3: 'i2', 4: 'u2', 5: 'i4', 6: 'u4', 7: 'f4', 8: 'f8'}


def _xyz_fields(datatype=cloud_codec.FLOAT32):
    size = np.dtype(CODES[datatype]).itemsize
    return [CloudField(axis, i * size, datatype, 1) for i, axis in enumerate('xyz')]


def _decode(fields, points_bytes, point_step, width, height=1, row_step=None, big=False,
            **kwargs):
    row_step = width * point_step if row_step is None else row_step
    return decode_xyz(fields, point_step, row_step, width, height, big, points_bytes, **kwargs)


def test_encode_decode_round_trip():
    points = np.random.default_rng(0).normal(size=(1000, 3)).astype(np.float32)
    fields, point_step, row_step, data = encode_xyz(points)
    assert (point_step, row_step, len(data)) == (12, 12000, 12000)
    assert isinstance(data, bytes)
    out = decode_xyz(fields, point_step, row_step, 1000, 1, False, data)
    assert out.dtype == np.float64 and out.shape == (1000, 3)
    np.testing.assert_array_equal(out, points.astype(np.float64))


def test_encode_rejects_bad_shape():
    with pytest.raises(ValueError):
        encode_xyz(np.zeros((4, 2)))


def test_padding_intensity_ring_and_row_padding():
    # A Velodyne-style layout: x y z (f4), 4 bytes padding, intensity f4, ring u2, 2 pad.
    dtype = np.dtype({'names': ['x', 'y', 'z', 'intensity', 'ring'],
                      'formats': ['<f4', '<f4', '<f4', '<f4', '<u2'],
                      'offsets': [0, 4, 8, 16, 20], 'itemsize': 24})
    width, height, row_step = 5, 3, 5 * 24 + 7
    cloud = np.zeros((height, width), dtype)
    cloud['x'] = np.arange(15).reshape(3, 5)
    cloud['y'] = 2.0
    cloud['z'] = -1.5
    cloud['intensity'] = 99.0
    data = b''.join(row.tobytes() + b'\xab' * 7 for row in cloud)
    fields = _xyz_fields() + [CloudField('intensity', 16, 7, 1), CloudField('ring', 20, 4, 1)]
    out = decode_xyz(fields, 24, row_step, width, height, False, data)
    np.testing.assert_array_equal(out[:, 0], np.arange(15))
    assert np.all(out[:, 1] == 2.0) and np.all(out[:, 2] == -1.5)


def test_float64_big_endian_and_odd_point_step():
    dtype = np.dtype({'names': ['z', 'x', 'y'], 'formats': ['>f8'] * 3,
                      'offsets': [1, 9, 17], 'itemsize': 27})
    cloud = np.zeros(4, dtype)
    cloud['x'], cloud['y'], cloud['z'] = [1, 2, 3, 4], [5, 6, 7, 8], [0.1, 0.2, 0.3, 0.4]
    fields = [CloudField('z', 1, 8, 1), CloudField('x', 9, 8, 1), CloudField('y', 17, 8, 1)]
    out = _decode(fields, cloud.tobytes(), 27, 4, big=True)
    np.testing.assert_array_equal(out, np.c_[[1, 2, 3, 4], [5, 6, 7, 8], [0.1, 0.2, 0.3, 0.4]])


def test_accepts_array_array_and_pointfield_like_objects():
    class PointFieldLike:
        def __init__(self, name, offset):
            self.name, self.offset, self.datatype, self.count = name, offset, 7, 1

    _, _, _, data = encode_xyz(np.ones((3, 3), np.float32))
    fields = [PointFieldLike(a, 4 * i) for i, a in enumerate('xyz')]
    out = _decode(fields, array.array('B', data), 12, 3)
    assert out.shape == (3, 3)


def test_drops_nan_and_inf_rows():
    points = np.ones((5, 3), np.float32)
    points[1, 0] = np.nan
    points[3, 2] = np.inf
    fields, step, row, data = encode_xyz(points)
    out = decode_xyz(fields, step, row, 5, 1, False, data)
    assert out.shape == (3, 3)
    points[:] = np.nan
    with pytest.raises(CloudError) as error:
        decode_xyz(*encode_xyz(points)[:3], 5, 1, False, encode_xyz(points)[3])
    assert error.value.kind == 'no_finite'


@pytest.mark.parametrize('fields, point_step, width, height, row_step, size, kind', [
    ('xyz', 12, 0, 1, 0, 0, 'empty'),
    ('xyz', 12, 4, 0, 48, 0, 'empty'),
    ('xy', 12, 2, 1, 24, 24, 'missing_field'),
    ('bad_type', 12, 2, 1, 24, 24, 'bad_datatype'),
    ('overlap', 12, 2, 1, 24, 24, 'bad_layout'),
    ('xyz', 10, 2, 1, 20, 20, 'bad_layout'),
    ('duplicate', 16, 2, 1, 32, 32, 'bad_layout'),
    ('xyz', 12, 2, 1, 24, 23, 'bad_size'),
    ('xyz', 12, 2, 2, 24, 24, 'bad_size'),
    ('xyz', 12, 2, 1, 20, 20, 'bad_size'),
    ('xyz', 12, -2, 1, 24, 24, 'bad_layout'),
    ('xyz', 0, 2, 1, 0, 0, 'bad_layout'),
])
def test_malformed_clouds_raise_with_kind(fields, point_step, width, height, row_step, size,
                                          kind):
    layouts = {
        'xyz': _xyz_fields(),
        'xy': _xyz_fields()[:2],
        'bad_type': _xyz_fields()[:2] + [CloudField('z', 8, 9, 1)],
        'overlap': _xyz_fields()[:2] + [CloudField('z', 6, 7, 1)],
        'duplicate': _xyz_fields() + [CloudField('x', 12, 7, 1)],
    }
    with pytest.raises(CloudError) as error:
        decode_xyz(layouts[fields], point_step, row_step, width, height, False, bytes(size))
    assert error.value.kind == kind
    assert isinstance(error.value, ValueError) and str(error.value)
    with pytest.raises(CloudError) as early:  # what a subscription callback checks
        check_layout(layouts[fields], point_step, row_step, width, height, bytes(size))
    assert early.value.kind == kind


def test_the_layout_check_passes_a_well_formed_cloud_without_reading_its_values():
    points = np.full((4, 3), np.nan)
    fields, point_step, row_step, data = encode_xyz(points)
    layout = check_layout(fields, point_step, row_step, 4, 1, data)
    assert (layout.width, layout.height, layout.point_step) == (4, 1, 12)
    assert layout.xyz == {'x': (0, 7), 'y': (4, 7), 'z': (8, 7)}
    with pytest.raises(CloudError) as error:  # the values are judged when decoded
        decode_xyz(fields, point_step, row_step, 4, 1, False, data)
    assert error.value.kind == 'no_finite'


def test_too_large_is_refused_before_reading():
    with pytest.raises(CloudError) as error:
        _decode(_xyz_fields(), bytes(12 * 11), 12, 11, max_points=10)
    assert error.value.kind == 'too_large'


def test_decode_100k_points_keeps_every_point():
    """The scan size the node sees; its speed is in ``bench`` (cloud_decode_100k_ms)."""
    points = np.random.default_rng(1).normal(size=(100_000, 3)).astype(np.float32)
    fields, step, row, data = encode_xyz(points)
    out = decode_xyz(fields, step, row, 100_000, 1, False, data)
    np.testing.assert_array_equal(out, points.astype(np.float64))


@st.composite
def layouts(draw):
    """Draw a valid layout and its structured dtype (x, y, z among other fields)."""
    names = ['x', 'y', 'z'] + [f'extra{i}' for i in range(draw(st.integers(0, 3)))]
    order = draw(st.permutations(names))
    offset, offsets, types = 0, {}, {}
    for name in order:
        offset += draw(st.integers(0, 5))
        types[name] = draw(st.sampled_from([7, 8]) if name in 'xyz'
                           else st.sampled_from(sorted(CODES)))
        offsets[name] = offset
        offset += np.dtype(CODES[types[name]]).itemsize
    point_step = offset + draw(st.integers(0, 7))
    big = draw(st.booleans())
    dtype = np.dtype({'names': order, 'formats': [('>' if big else '<') + CODES[types[n]]
                                                  for n in order],
                      'offsets': [offsets[n] for n in order], 'itemsize': point_step})
    fields = [CloudField(n, offsets[n], types[n], 1) for n in order]
    return fields, dtype, point_step, big


@settings(max_examples=150, deadline=None)
@given(layout=layouts(), width=st.integers(1, 12), height=st.integers(1, 3),
       row_pad=st.integers(0, 9), seed=st.integers(0, 2**32 - 1))
def test_random_layouts_round_trip(layout, width, height, row_pad, seed):
    fields, dtype, point_step, big = layout
    rng = np.random.default_rng(seed)
    cloud = np.zeros((height, width), dtype)
    xyz = rng.uniform(-100, 100, size=(height, width, 3)).astype(np.float32)
    for i, axis in enumerate('xyz'):
        cloud[axis] = xyz[..., i]
    data = b''.join(row.tobytes() + bytes(row_pad) for row in cloud)
    out = decode_xyz(fields, point_step, width * point_step + row_pad, width, height, big,
                     data)
    np.testing.assert_array_equal(out, xyz.reshape(-1, 3).astype(np.float64))


field_strategy = st.builds(
    CloudField, name=st.sampled_from(['x', 'y', 'z', 'i', 'ring']),
    offset=st.integers(-4, 40), datatype=st.integers(0, 10), count=st.integers(-1, 3))


@settings(max_examples=300, deadline=None)
@given(fields=st.lists(field_strategy, max_size=6), point_step=st.integers(-2, 40),
       row_step=st.integers(-2, 400), width=st.integers(-2, 12), height=st.integers(-1, 4),
       big=st.booleans(), data=st.binary(max_size=400))
def test_garbage_only_raises_cloud_error(fields, point_step, row_step, width, height, big,
                                         data):
    try:
        out = decode_xyz(fields, point_step, row_step, width, height, big, data)
    except CloudError as error:
        assert error.kind in {'empty', 'missing_field', 'bad_datatype', 'bad_layout',
                              'bad_size', 'too_large', 'no_finite', 'implausible'}
    else:
        assert out.ndim == 2 and out.shape[1] == 3 and np.all(np.isfinite(out))


@settings(max_examples=200, deadline=None)
@given(width=st.integers(1, 20), datatype=st.sampled_from([7, 8]), big=st.booleans(),
       data=st.data())
def test_right_sized_garbage_decodes_or_is_rejected(width, datatype, big, data):
    """Random bytes: plausible finite points, or no finite / mostly implausible points."""
    fields = _xyz_fields(datatype)
    step = 3 * np.dtype(CODES[datatype]).itemsize
    payload = data.draw(st.binary(min_size=width * step, max_size=width * step))
    try:
        out = _decode(fields, payload, step, width, big=big)
    except CloudError as error:
        assert error.kind in ('no_finite', 'implausible')
    else:
        assert 1 <= out.shape[0] <= width and np.all(np.isfinite(out))
        assert np.all(np.abs(out) <= cloud_codec.MAX_COORDINATE)
