"""sensor_msgs/PointCloud2 bytes to and from numpy, without rclpy.

The ROS shell passes the message's fields and buffers in; this module builds a structured
dtype from the field offsets and ``point_step`` and reads the buffer with ``np.frombuffer`` (no
per-point Python). Every way a message can be malformed ends in a :class:`CloudError` whose
``kind`` is a short stable string, so a node can throttle its log per kind.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

# sensor_msgs/PointField datatype codes.
INT8 = 1
UINT8 = 2
INT16 = 3
UINT16 = 4
INT32 = 5
UINT32 = 6
FLOAT32 = 7
FLOAT64 = 8

_DTYPE_CODES = {
    INT8: 'i1', UINT8: 'u1', INT16: 'i2', UINT16: 'u2',
    INT32: 'i4', UINT32: 'u4', FLOAT32: 'f4', FLOAT64: 'f8',
}
_SIZES = {code: int(np.dtype(char).itemsize) for code, char in _DTYPE_CODES.items()}

DEFAULT_MAX_POINTS = 500_000
# Coordinates a sensor or a map frame can hold, in metres (zero aside): beyond the Earth's
# diameter or below a picometre a value is byte-swapped data, e.g. little-endian floats
# under a wrong is_bigendian flag (their exponents then land anywhere in the float range).
MAX_COORDINATE = 1e8
MIN_COORDINATE = 1e-12


class CloudError(ValueError):
    """A PointCloud2 that cannot be decoded; ``kind`` names the reason for log throttling.

    Kinds: ``empty``, ``missing_field``, ``bad_datatype``, ``bad_layout``, ``bad_size``,
    ``too_large``, ``no_finite``.
    """

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


@dataclass(frozen=True)
class CloudField:
    """One sensor_msgs/PointField: name, byte offset in a point, datatype code, element count."""

    name: str
    offset: int
    datatype: int
    count: int = 1


def _as_int(value: Any, what: str) -> int:
    """Return ``value`` as a Python int, or raise ``CloudError('bad_layout')``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise CloudError('bad_layout', f'{what} must be an integer, got {value!r}')
    return int(value)


def _checked_fields(fields: Sequence[Any], point_step: int) -> dict[str, tuple[int, int]]:
    """Validate the field layout; return ``{name: (offset, datatype)}`` of every field.

    ``fields`` may hold :class:`CloudField` or anything with the same four attributes, such as
    a sensor_msgs/PointField. A count of 0 is read as 1, as several drivers publish it.
    """
    spans = []
    layout: dict[str, tuple[int, int]] = {}
    for field in fields:
        try:
            name, offset = field.name, field.offset
            datatype, count = field.datatype, field.count
        except AttributeError as error:
            raise CloudError('bad_layout', f'not a point field: {field!r}') from error
        if not isinstance(name, str):
            raise CloudError('bad_layout', f'field name must be a string, got {name!r}')
        offset = _as_int(offset, 'field offset')
        count = max(_as_int(count, 'field count'), 1)
        datatype = _as_int(datatype, 'field datatype')
        if datatype not in _DTYPE_CODES:
            raise CloudError('bad_datatype', f'field {name!r} has unknown datatype {datatype}')
        if name in layout:
            raise CloudError('bad_layout', f'field {name!r} appears twice')
        end = offset + _SIZES[datatype] * count
        if offset < 0 or end > point_step:
            raise CloudError(
                'bad_layout',
                f'field {name!r} spans bytes {offset}..{end}, outside point_step {point_step}')
        spans.append((offset, end, name))
        layout[name] = (offset, datatype)
    spans.sort()
    for (_, end, name), (start, _, next_name) in zip(spans, spans[1:]):
        if start < end:
            raise CloudError('bad_layout', f'fields {name!r} and {next_name!r} overlap')
    missing = [axis for axis in 'xyz' if axis not in layout]
    if missing:
        raise CloudError('missing_field', f'cloud has no {"/".join(missing)} field')
    return layout


@dataclass(frozen=True)
class CloudLayout:
    """A PointCloud2's checked sizes and x, y, z fields: ``{axis: (offset, datatype)}``."""

    point_step: int
    row_step: int
    width: int
    height: int
    xyz: dict[str, tuple[int, int]]


def check_layout(fields: Sequence[Any], point_step: int, row_step: int, width: int,
                 height: int, data: Any, max_points: int = DEFAULT_MAX_POINTS) -> CloudLayout:
    """Check a PointCloud2's fields and sizes against its buffer without reading the points.

    Cheap (no pass over the data), so a subscription callback can drop a malformed cloud at
    once, before it supersedes a good one waiting for the map. Raises :class:`CloudError`.
    """
    point_step = _as_int(point_step, 'point_step')
    row_step = _as_int(row_step, 'row_step')
    width = _as_int(width, 'width')
    height = _as_int(height, 'height')
    if width < 0 or height < 0 or point_step < 0 or row_step < 0:
        raise CloudError('bad_layout', 'width, height, point_step and row_step must be >= 0')
    if width == 0 or height == 0:
        raise CloudError('empty', 'cloud has no points')
    if point_step == 0:
        raise CloudError('bad_layout', 'point_step is 0')
    if width * height > max_points:
        raise CloudError(
            'too_large', f'cloud has {width * height} points, more than {max_points}')
    layout = _checked_fields(fields, point_step)
    if row_step < width * point_step:
        raise CloudError(
            'bad_size', f'row_step {row_step} < width {width} * point_step {point_step}')
    nbytes = _buffer(data).nbytes
    if nbytes != height * row_step:
        raise CloudError(
            'bad_size',
            f'data has {nbytes} bytes, expected height {height} * row_step {row_step}')
    return CloudLayout(point_step, row_step, width, height,
                       {axis: layout[axis] for axis in 'xyz'})


def _buffer(data: Any) -> memoryview:
    """Return ``data`` as a flat byte memoryview, or raise ``CloudError('bad_size')``."""
    try:
        return memoryview(data).cast('B')
    except TypeError as error:
        raise CloudError('bad_size', f'data is not a byte buffer: {error}') from error


def decode_xyz(fields: Sequence[Any], point_step: int, row_step: int, width: int,
               height: int, is_bigendian: bool, data: Any,
               max_points: int = DEFAULT_MAX_POINTS) -> np.ndarray:
    """Return the finite x, y, z of a PointCloud2 as an (M, 3) float64 array.

    ``data`` is any buffer (bytes, bytearray, memoryview, ``array.array('B')``). Padding
    inside a point and at the end of a row is skipped; extra fields (intensity, ring, ...) are
    ignored; rows with a NaN or infinite coordinate are dropped (organised clouds mark missing
    returns that way), and so are rows with a coordinate beyond ``MAX_COORDINATE`` or below
    ``MIN_COORDINATE`` in magnitude; if those are most of the finite rows the cloud is
    byte-swapped data and rejected (kind 'implausible'). Raises :class:`CloudError` when the
    message cannot be decoded (:func:`check_layout` first, then the values).
    """
    checked = check_layout(fields, point_step, row_step, width, height, data, max_points)
    point_step, row_step = checked.point_step, checked.row_step
    width, height, layout = checked.width, checked.height, checked.xyz
    buffer = _buffer(data)
    order = '>' if is_bigendian else '<'
    dtype = np.dtype({
        'names': ['x', 'y', 'z'],
        'formats': [order + _DTYPE_CODES[layout[axis][1]] for axis in 'xyz'],
        'offsets': [layout[axis][0] for axis in 'xyz'],
        'itemsize': point_step,
    })
    if row_step == width * point_step:
        cloud = np.frombuffer(buffer, dtype=dtype, count=width * height)
    else:
        rows = np.frombuffer(buffer, dtype=np.uint8).reshape(height, row_step)
        cloud = np.ascontiguousarray(rows[:, :width * point_step]).view(dtype).reshape(-1)
    columns = [cloud[axis] for axis in 'xyz']  # strided views into the buffer, no copy
    finite = np.isfinite(columns[0]) & np.isfinite(columns[1]) & np.isfinite(columns[2])
    finite_count = int(np.count_nonzero(finite))
    if finite_count == 0:
        raise CloudError('no_finite', f'all {finite.size} points are NaN or infinite')
    keep = finite
    for column in columns:
        size = np.abs(column.astype(np.float64))
        keep = keep & (size <= MAX_COORDINATE) & ((size >= MIN_COORDINATE) | (size == 0.0))
    count = int(np.count_nonzero(keep))
    if 2 * count < finite_count:
        raise CloudError(
            'implausible', f'{finite_count - count} of {finite_count} finite points have a '
            f'coordinate beyond {MAX_COORDINATE:g} m or below {MIN_COORDINATE:g} m: byte-swapped '
            f'data (is the is_bigendian flag right?)')
    xyz = np.empty((count, 3))
    for i, column in enumerate(columns):  # column by column: masking (N, 3) rows is slower
        xyz[:, i] = column if count == keep.size else column[keep]
    return xyz


def encode_xyz(points: np.ndarray) -> tuple[list[CloudField], int, int, bytes]:
    """Pack (M, 3) points as little-endian float32 x, y, z for an unorganised PointCloud2.

    Returns ``(fields, point_step, row_step, data)``; the message has height 1, width M and
    ``is_bigendian`` false. Assigning ``data`` (bytes) to ``msg.data`` is the fast path.
    """
    points = np.asarray(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f'points must have shape (M, 3), got {points.shape}')
    packed = np.ascontiguousarray(points, dtype='<f4')
    fields = [CloudField('x', 0, FLOAT32, 1), CloudField('y', 4, FLOAT32, 1),
              CloudField('z', 8, FLOAT32, 1)]
    return fields, 12, 12 * packed.shape[0], packed.tobytes()
