"""Steep terrain kinds: ground where a Husky can really tip over or high-centre.

Each hazard sits across the *way*, the x axis through the origin (a course from (-L, 0) to
(L, 0) meets it midway), turned off the axis by up to ~23 deg, on gently rolling ground
(2 deg); every kind but ``moat`` leaves a safe way round (slopes of 15 deg at most):

- ``embankment``: a berm 0.8-2 m high beside the way whose face, 30-45 deg, bulges across it
  for ~6-10 m: the straight line runs along the face (a side slope beyond the Husky's 30 deg);
  safe ground lies below the face (and on the berm above it).
- ``steep_ridge``: a ridge across the way, 0.5-1.2 m high, 8-16 m long, with flanks (and
  ends) of 35-45 deg and a flat crest 0.8-2 m wide.
- ``dropoff``: a step 0.3-1 m down across the way, a wall of 60-80 deg 6-12 m long, whose
  ends ramp down at 12 deg: the ground below is reached round an end.
- ``trench``: 0.5-1.2 m wide at the top, 0.3-0.6 m deep, walls of 55-75 deg (a floor of at
  least 0.1 m), 8-16 m long across the way.
- ``boulders``: steep-sided boulders (ellipsoid caps, so their flanks end near vertical)
  0.15-0.4 m high and 0.5-1.2 m across, one on the way midway, at least 1.2 m of ground
  between neighbours: every one is taller than the Husky's 0.13 m of belly clearance.
- ``moat``: a closed course: the goal, the origin, stands on an island of radius 1.5-3 m
  ringed by a trench 0.8-1.5 m wide and 0.5-1 m deep with walls of 55-75 deg; no safe way in.

Heights are not rescaled to a slope cap; on a 0.1 m grid a wall steeper than ~60 deg is a
step of one or two cells. Pure NumPy; equal arguments give equal grids.
"""

from __future__ import annotations

import math

import numpy as np

from uneven_planner.sim import terrain_shapes as shapes

OBLIQUE_RAD = 0.4  # the hazard's turn off the way, at most


def _across(rng: np.random.Generator, gx: np.ndarray,
            gy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return (d, a): distance across and position along a hazard line through the origin.

    The line crosses the way at 90 deg +- ``OBLIQUE_RAD``.
    """
    direction = math.pi / 2 + rng.uniform(-OBLIQUE_RAD, OBLIQUE_RAD)
    d = shapes.line_distance(gx, gy, (0.0, 0.0), direction)
    a = gx * math.cos(direction) + gy * math.sin(direction)
    return d, a


def _ends(a: np.ndarray, length: float, shift: float, run: float) -> np.ndarray:
    """Return 1 along the middle ``length`` m of a line, falling to 0 over ``run`` m beyond.

    The middle is centred ``shift`` m off the way.
    """
    return shapes.smoothstep((0.5 * length + run - np.abs(a - shift)) / run)


def _run(height: float, slope_deg: float) -> float:
    """Width of a smoothstep ramp of ``height`` whose steepest slope is ``slope_deg``."""
    return 1.5 * height / math.tan(math.radians(slope_deg))


def _embankment(rng, gx, gy, res):
    angle, height = rng.uniform(30.0, 45.0), rng.uniform(0.8, 2.0)
    run = _run(height, angle)
    turn = rng.uniform(-OBLIQUE_RAD, OBLIQUE_RAD)
    side = rng.choice([-1.0, 1.0])
    along = gx * math.cos(turn) + gy * math.sin(turn)
    v = side * shapes.line_distance(gx, gy, (0.0, 0.0), turn)  # towards the berm
    away = rng.uniform(2.5, 4.0)  # the toe's distance from the way at the course's ends
    # Across the way at its middle: the way runs on the face, part way up it.
    bulge = away + run * rng.uniform(0.3, 0.7)
    span = rng.uniform(4.0, 6.0)
    bell = np.exp(-(along / span) ** 2)
    toe = away - bulge * bell
    # Where the toe runs oblique to the way the ramp is narrowed, so that the face keeps its
    # angle measured across its contours.
    oblique = np.hypot(1.0, 2.0 * bulge * along / span ** 2 * bell)
    return (height * shapes.smoothstep((v - toe) / (run * oblique))
            + shapes.rolling(rng, gx, gy, res, 2.0))


def _steep_ridge(rng, gx, gy, res):
    angle, crest = rng.uniform(35.0, 45.0), rng.uniform(0.8, 2.0)
    height, length = rng.uniform(0.5, 1.2), rng.uniform(8.0, 16.0)
    d, a = _across(rng, gx, gy)
    run = _run(height, angle)
    profile = shapes.smoothstep((0.5 * crest + run - np.abs(d)) / run)
    ends = _ends(a, length, rng.uniform(-0.3, 0.3) * length, run)
    return height * profile * ends + shapes.rolling(rng, gx, gy, res, 2.0)


def _dropoff(rng, gx, gy, res):
    depth, wall = rng.uniform(0.3, 1.0), rng.uniform(60.0, 80.0)
    length = rng.uniform(6.0, 12.0)
    d, a = _across(rng, gx, gy)
    down = shapes.smoothstep(-d / _run(depth, wall) + 0.5)  # the way's far side is below
    ends = _ends(a, length, rng.uniform(-0.3, 0.3) * length, _run(depth, 12.0))
    return -depth * down * ends + shapes.rolling(rng, gx, gy, res, 2.0)


def _trench(rng, gx, gy, res):
    width, wall = rng.uniform(0.5, 1.2), rng.uniform(55.0, 75.0)
    depth = min(rng.uniform(0.3, 0.6), (0.5 * width - 0.05) * math.tan(math.radians(wall)))
    length = rng.uniform(8.0, 16.0)
    d, a = _across(rng, gx, gy)
    run = depth / math.tan(math.radians(wall))
    inside = np.clip((0.5 * width - np.abs(d)) / run, 0.0, 1.0)
    ends = np.clip((0.5 * length - np.abs(a - rng.uniform(-0.3, 0.3) * length)) / run, 0.0, 1.0)
    return -depth * inside * ends + shapes.rolling(rng, gx, gy, res, 2.0)


def _boulders(rng, gx, gy, res):
    ground = shapes.rolling(rng, gx, gy, res, 2.0)
    rocks = np.zeros_like(gx)
    (x_min, x_max), (y_min, y_max) = (gx.min(), gx.max()), (gy.min(), gy.max())
    wanted = int((x_max - x_min) * (y_max - y_min) / 6.0)
    placed = np.zeros((wanted, 3))  # x, y, radius of the boulders placed so far
    count = tries = 0
    while count < wanted and tries < 50 * wanted:
        tries += 1
        if count:
            cx, cy = rng.uniform(x_min, x_max), rng.uniform(y_min, y_max)
        else:  # the first one on the way, midway
            cx, cy = rng.uniform(-2.0, 2.0), rng.uniform(-0.2, 0.2)
        radius = 0.5 * rng.uniform(0.5, 1.2)
        px, py, pr = placed[:count].T
        if np.any(np.hypot(cx - px, cy - py) < radius + pr + 1.2):
            continue
        placed[count] = cx, cy, radius
        count += 1
        rows = np.flatnonzero(np.abs(gy[:, 0] - cy) <= radius)  # the cap's window only
        cols = np.flatnonzero(np.abs(gx[0] - cx) <= radius)
        window = np.ix_(rows, cols)
        cap = 1.0 - ((gx[window] - cx) ** 2 + (gy[window] - cy) ** 2) / radius ** 2
        height = rng.uniform(0.15, 0.4)
        rocks[window] = np.maximum(rocks[window], height * np.sqrt(np.clip(cap, 0.0, None)))
    return ground + rocks


def _moat(rng, gx, gy, res):
    island, width = rng.uniform(1.5, 3.0), rng.uniform(0.8, 1.5)
    depth, wall = rng.uniform(0.5, 1.0), rng.uniform(55.0, 75.0)
    depth = min(depth, (0.5 * width - 0.05) * math.tan(math.radians(wall)))
    run = depth / math.tan(math.radians(wall))
    ring = np.abs(np.hypot(gx, gy) - island - 0.5 * width)
    inside = np.clip((0.5 * width - ring) / run, 0.0, 1.0)
    return -depth * inside + shapes.rolling(rng, gx, gy, res, 2.0)


GENERATORS = {
    'embankment': _embankment,
    'steep_ridge': _steep_ridge,
    'dropoff': _dropoff,
    'trench': _trench,
    'boulders': _boulders,
    'moat': _moat,
}
STEEP_KINDS = tuple(GENERATORS)
