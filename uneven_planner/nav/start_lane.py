"""The lane a robot was put down facing: the only never-seen ground it may drive onto.

A mast-mounted LiDAR sees no ground within its blind disc (~2.6 m for the Husky's). Where the
robot has driven, the ground of every blind disc was seen earlier, from farther away; round
the point where it was put down (or where its map was last cleared) nothing was ever seen,
and the terrain fit bridges that disc with whatever the ground beyond it suggests: a boulder
a metre to the side of the start is not in it (seen: the campaign's strikes on turns off the
way within a metre of the start, 2026-12-21). The ground straight ahead is the one part the
robot can be trusted to have a way over: the person who put it down faced it along one
(``docs/safety.md``). So ground never in view (``nav.occlusion.HiddenCells.never``) may carry
the body only within ``half_width`` of the line ahead of the start pose, from just behind
the chassis on; a plan that needs more first creeps straight along the lane to
:meth:`StartLane.exit_point`, where the ground round it has been in view, planned within a
band (:meth:`StartLane.creep_band`) that keeps the body in the lane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from uneven_planner.core.patch import footprint_reach
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.occlusion import HiddenCells

REAR_ROOM_M = 0.1  # the lane begins this far behind the chassis at the start
CREEP_ROOM_M = 0.05  # of the lane's width, left for the corners' swing as the heading wanders
MIN_CREEP_BAND_M = 0.02  # the narrowest planning band of a creep (GD's box needs a width)


@dataclass(frozen=True)
class StartLane:
    """The lane ahead of a start pose (odom x, y, heading), ``half_width`` m either side."""

    x: float
    y: float
    heading: float
    half_width: float
    rear: float  # m behind the start where the lane begins
    exit_distance: float  # m ahead: the ground round a robot standing here was in view
    reach: float  # m from base_link to the farthest wheel edge or chassis corner

    @classmethod
    def ahead_of(cls, start: np.ndarray, half_width: float, vehicle: Vehicle,
                 blind_radius: float, cell: float) -> 'StartLane':
        """Return the lane ahead of ``start`` (x, y, heading) out of a ``blind_radius`` disc.

        Its exit lies beyond the disc by the body's reach (wheels and chassis corners) and
        half a diagonal of the view's ``cell``: a robot standing there, turning included,
        has only ground in view round it.
        """
        reach = max(footprint_reach(vehicle),
                    float(np.hypot(vehicle.chassis_half_length, vehicle.chassis_half_width)))
        return cls(float(start[0]), float(start[1]), float(start[2]), float(half_width),
                   vehicle.chassis_half_length + REAR_ROOM_M,
                   blind_radius + reach + cell * np.sqrt(0.5), reach)

    def _local(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the (M,) distances of (M, 2+) odom points along the lane and across it."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        dx, dy = xy[:, 0] - self.x, xy[:, 1] - self.y
        c, s = np.cos(self.heading), np.sin(self.heading)
        return c * dx + s * dy, -s * dx + c * dy

    def contains(self, xy: np.ndarray, slack: float = 0.0) -> np.ndarray:
        """Tell which (M, 2+) odom points lie in the lane narrowed by ``slack`` m each side."""
        along, across = self._local(xy)
        return (along >= -self.rear) & (np.abs(across) <= self.half_width - slack)

    def short_of_exit(self, xy: np.ndarray) -> bool:
        """Tell whether the point (x, y) stands in the lane before its exit."""
        point = np.asarray(xy, dtype=float).reshape(1, -1)
        along, _ = self._local(point)
        return bool(self.contains(point)[0] and along[0] < self.exit_distance)

    def keep_out(self, hidden: HiddenCells, robot: np.ndarray) -> np.ndarray:
        """Return the (N, 2) odom centres of the cells a robot's centre must keep off.

        Those within the body's reach of ``hidden``'s never-seen cells, less the lane's ahead
        of the ``robot`` (x, y): what a route keeps off so that a plan along it keeps the body
        off that ground (not back down the lane, where a plan has no room to swerve).
        """
        if not hidden.never.any():
            return np.zeros((0, 2))
        near = ndimage.distance_transform_edt(~hidden.never) * hidden.cell <= self.reach
        centres = (np.argwhere(near) + hidden.origin + 0.5) * hidden.cell
        along, _ = self._local(centres)
        ahead = self.contains(centres) & (along >= self._local(robot)[0][0] - hidden.cell)
        return centres[~ahead].reshape(-1, 2)

    def creep_band(self, xy: np.ndarray, body_half_width: float) -> float:
        """Return the half width of the planning band of a creep from (x, y) to the exit.

        The plan's positions kept within it of the line to the exit keep a body
        ``body_half_width`` wide (the tracking error included) inside the lane: a creep
        planned freely bends wherever the cost asks (seen: on a hills course, the 0.45 m
        lane's creep bent out of it and every plan was refused for 20 s, 2026-12-21).
        """
        _, across = self._local(np.asarray(xy, dtype=float).reshape(1, -1))
        return max(self.half_width - body_half_width - abs(float(across[0])) - CREEP_ROOM_M,
                   MIN_CREEP_BAND_M)

    def centred(self, xy: np.ndarray) -> np.ndarray:
        """Return the odom (x, y) on the lane's centre line as far along as ``xy``."""
        along, _ = self._local(np.asarray(xy, dtype=float).reshape(1, -1))
        return np.array([self.x + along[0] * np.cos(self.heading),
                         self.y + along[0] * np.sin(self.heading)])

    def exit_point(self) -> np.ndarray:
        """Return the odom (x, y) on the lane's centre line at its exit."""
        return np.array([self.x + self.exit_distance * np.cos(self.heading),
                         self.y + self.exit_distance * np.sin(self.heading)])
