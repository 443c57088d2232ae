"""The terrain patch a cycle plans on: its fit, the misfit on the map and the hidden drops.

The patch is fitted around the robot with the planner's terrain model (``core.terrain_fit``)
and re-used while no cloud came and the robot moved at most ``refit_distance``. The fit is
measured on up to 4000 of the patch's map points (about six per coarse coverage cell): their
distance to the surface the planner plans on (the fit as ``Planner.prepare`` tabulates it,
series and residual spline) goes into the coverage grid (``CoverageGrid.add_misfit``); their
height above the Fourier series alone, with the LiDAR's hidden cells (``nav.occlusion``),
finds the hidden drops no plan's footprint may meet (the spline follows the observed ground,
so a drop's far side shows below the series, not below the spline). The local goal
(``nav.local_goal``) is tested against the same hidden ground.

Until 2026-12-22 the misfit too was measured against the series alone: on the steep
campaign's boulder fields it refused nearly every plan (the series misses a boulder by
16-32 cm, the tabulated model by at most 5-11 cm on fully observed patches of every steep
kind), though every pose, margin and clearance was predicted on the tabulated model.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from uneven_planner.core.pose import Terrain
from uneven_planner.core.terrain import FourierTerrain
from uneven_planner.core.terrain_fit import DEFAULT_TERRAIN_MODEL, fit_terrain
from uneven_planner.nav.body_clearance import model_heights
from uneven_planner.nav.coverage import model_residual
from uneven_planner.nav.horizon_config import PlannerLike, RecedingHorizonConfig
from uneven_planner.nav.local_goal import Blocked
from uneven_planner.nav.occlusion import HiddenCells, HiddenDrops

_MISFIT_POINTS = 4000  # map points the misfit is measured on: ~6 per coarse cell


class PatchFits:
    """The last fit of the patch, its centre and the clouds added to the map since."""

    def __init__(self) -> None:
        """Start with no fit."""
        self.clear()

    def clear(self) -> None:
        """Forget the fit (a clock jump)."""
        self.terrain: Optional[FourierTerrain] = None
        self.center: Optional[np.ndarray] = None
        self.clouds = 0

    def reusable(self, center: np.ndarray, refit_distance: float) -> Optional[FourierTerrain]:
        """Return the last fit if no cloud came and ``center`` is within ``refit_distance``."""
        if (self.terrain is not None and self.clouds == 0
                and np.hypot(*(center - self.center)) <= refit_distance):
            return self.terrain
        return None

    def keep(self, terrain: FourierTerrain, center: np.ndarray) -> None:
        """Remember a new fit around ``center``."""
        self.terrain, self.center = terrain, center.copy()


def fit_patch(planner: PlannerLike, points: np.ndarray, center: np.ndarray,
              config: RecedingHorizonConfig) -> FourierTerrain:
    """Fit the patch around ``center`` to the map ``points`` with the planner's terrain model.

    Raises:
        ValueError: the terrain fit failed.
    """
    # The planner facade's terrain model (a stand-in planner without one: the default).
    model = getattr(getattr(planner, 'config', None), 'terrain_model', DEFAULT_TERRAIN_MODEL)
    return fit_terrain(points, tuple(center), radius=config.patch_radius, model=model,
                       num_frequencies=config.num_frequencies)


def _spread(points: np.ndarray, count: int) -> np.ndarray:
    """Return ``count`` rows spread evenly over ``points`` (repeats when fewer): one shape."""
    return points[np.linspace(0, len(points) - 1, count).round().astype(np.int64)]


def measure_fit(terrain: FourierTerrain, surface: Terrain, snap: dict,
                config: RecedingHorizonConfig, footprint: float) -> Optional[HiddenDrops]:
    """Add the fit's misfit to ``snap['coverage']``; return the hidden drops or None.

    ``surface`` is the fit as the planner plans on it (``Planner.prepare``), which the
    misfit is measured against; the drops are found against ``terrain``'s Fourier series.
    ``snap`` is the cycle's snapshot (its map ``points``, ``coverage``, ``hidden`` cells and
    tracking ``slack``); each drop is dilated by the ``footprint``'s reach, the clearance and
    the slack.
    """
    sample = _spread(snap['points'], _MISFIT_POINTS)
    misfit = np.abs(sample[:, 2] - model_heights(surface, sample[:, :2]))
    snap['coverage'].add_misfit(sample, misfit)
    if snap['hidden'] is None:
        return None
    residual = model_residual(terrain, sample)
    return snap['hidden'].drops(sample, residual, config.hidden_drop_m,
                                config.hidden_drop_radius,
                                footprint + config.hidden_drop_clearance + snap['slack'],
                                viewpoint=snap['robot'])


def blocked_test(hidden: Optional[HiddenCells], drops: Optional[HiddenDrops],
                 wheel_points: Callable[[np.ndarray, np.ndarray], np.ndarray]
                 ) -> Optional[Blocked]:
    """Return the ``nav.local_goal.Blocked`` test of the LiDAR's hidden ground, or None.

    For each pose (x, y, yaw): whether its footprint meets a hidden drop, and whether one of
    its wheels (``wheel_points`` of the poses) stands on a hidden cell.
    """
    if hidden is None or drops is None:
        return None

    def blocked(xy: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return drops.at(xy), hidden.at(wheel_points(xy, yaw)).reshape(len(xy), -1).any(axis=1)

    return blocked
