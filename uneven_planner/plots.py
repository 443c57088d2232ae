"""Figures of plans: the path over the shaded terrain patch, and roll, pitch, margin in time.

matplotlib runs on its Agg backend (files only, no display), imported inside the functions so
that importing this module stays cheap.
"""

from __future__ import annotations

from typing import Optional, Union

import numpy as np
from uneven_planner.core.planner import PlanResult
from uneven_planner.core.terrain import FourierTerrain, height, PATCH_RADIUS
from uneven_planner.core.terrain_file import TerrainGrid

PLOT_RESOLUTION = 0.05  # metres, sampling of a fitted model for the map


def _patch_heights(source: Union[TerrainGrid, FourierTerrain], center: np.ndarray,
                   radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Axes xs, ys and heights (ny, nx) over the square around the patch, NaN outside data."""
    if isinstance(source, TerrainGrid):
        xs, ys = source.xs, source.ys
        ix = np.flatnonzero(np.abs(xs - center[0]) <= radius)
        iy = np.flatnonzero(np.abs(ys - center[1]) <= radius)
        return xs[ix], ys[iy], source.heights[np.ix_(iy, ix)]
    offsets = np.arange(-radius, radius + 1e-9, PLOT_RESOLUTION)
    xs, ys = center[0] + offsets, center[1] + offsets
    gx, gy = np.meshgrid(xs, ys)
    z = np.array(height(source, gx, gy))
    z[np.hypot(gx - center[0], gy - center[1]) > radius] = np.nan  # the model ends there
    return xs, ys, z


def plot_plan(result: PlanResult, grid_or_terrain: Union[TerrainGrid, FourierTerrain],
              path: str, *, terrain: Optional[FourierTerrain] = None,
              center: Optional[tuple[float, float]] = None,
              radius: Optional[float] = None, title: Optional[str] = None) -> None:
    """Write a PNG: the plan over the hill-shaded patch, then roll / pitch and the margin.

    Args:
        result: the plan.
        grid_or_terrain: heights to shade: the terrain grid (what is there) or the fitted
            model (what the planner saw).
        path: output file.
        terrain: the fitted model, if ``grid_or_terrain`` is a grid: its contours are drawn.
        center: patch centre (default: the fitted model's, else the planning box's centre).
        radius: patch radius (default: the fitted model's, else 7 m).
        title: figure title (default: method, stability and the worst-case margin).
    """
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib.colors import LightSource
    from matplotlib.patches import Circle, Rectangle
    import matplotlib.pyplot as plt

    model = grid_or_terrain if isinstance(grid_or_terrain, FourierTerrain) else terrain
    lower = np.asarray(result.problem.lower_xy)
    upper = np.asarray(result.problem.upper_xy)
    if center is None:
        center = np.asarray(model.center) if model is not None else 0.5 * (lower + upper)
    center = np.asarray(center, dtype=float)
    if radius is None:
        radius = float(model.radius) if model is not None else PATCH_RADIUS
    xs, ys, z = _patch_heights(grid_or_terrain, center, radius)
    fig = plt.figure(figsize=(7.5, 10.5))
    top = fig.add_axes([0.1, 0.43, 0.85, 0.52])
    extent = (xs[0], xs[-1], ys[0], ys[-1])
    step = float(xs[1] - xs[0]) if len(xs) > 1 else PLOT_RESOLUTION
    filled = np.where(np.isfinite(z), z, np.nanmin(z))
    shade = LightSource(azdeg=315, altdeg=45).shade(
        filled, cmap=plt.get_cmap('gist_earth'), vert_exag=1.0, dx=step, dy=step,
        blend_mode='soft')
    shade[~np.isfinite(z)] = 1.0  # white beyond the fitted patch
    top.imshow(shade, origin='lower', extent=extent, interpolation='bilinear')
    if model is not None and not isinstance(grid_or_terrain, FourierTerrain):
        cxs, cys, cz = _patch_heights(model, center, radius)
    else:
        cxs, cys, cz = xs, ys, z
    if np.nanmax(cz) - np.nanmin(cz) > 1e-3:
        lines = top.contour(cxs, cys, cz, levels=12, colors='k', linewidths=0.5, alpha=0.5)
        top.clabel(lines, fontsize=6, fmt='%.1f')
    margin = np.degrees(result.theta.min(axis=1))
    track = top.scatter(result.pos[:, 0], result.pos[:, 1], c=margin, cmap='RdYlGn', s=9,
                        vmin=min(0.0, margin.min()), vmax=max(45.0, margin.max()), zorder=3)
    top.plot(result.pos[:, 0], result.pos[:, 1], 'k-', lw=0.7, zorder=2)
    fig.colorbar(track, ax=top, shrink=0.8, label='tip-over margin min_i theta_i (deg)')
    top.plot(*result.problem.start_pos, 'o', ms=9, mfc='white', mec='k', zorder=4,
             label='start')
    top.plot(*result.problem.goal_pos, '*', ms=14, mfc='gold', mec='k', zorder=4, label='goal')
    top.add_patch(Circle(center, radius, fill=False, ls='--', ec='tab:blue', lw=1.2,
                         label=f'terrain patch ({radius:g} m)'))
    top.add_patch(Rectangle(lower, *(upper - lower), fill=False, ec='tab:red', lw=1.2,
                            label='planning bounds'))
    top.set_xlim(center[0] - radius - 0.3, center[0] + radius + 0.3)
    top.set_ylim(center[1] - radius - 0.3, center[1] + radius + 0.3)
    top.set_aspect('equal')
    top.set_xlabel('x (m)')
    top.set_ylabel('y (m)')
    top.legend(loc='upper right', fontsize=7, framealpha=0.85)
    stability = 'with' if result.use_stability else 'without'
    top.set_title(title or f'{result.method.upper()} plan {stability} stability cost: '
                  f'worst-case tip-over margin {result.min_tipover_angle_deg:.1f} deg')
    angles = fig.add_axes([0.1, 0.24, 0.85, 0.13])
    angles.plot(result.times, np.degrees(result.poses.roll), label='roll')
    angles.plot(result.times, np.degrees(result.poses.pitch), label='pitch')
    angles.set_ylabel('angle (deg)')
    angles.legend(fontsize=7, loc='upper right')
    angles.grid(True, alpha=0.3)
    tips = fig.add_axes([0.1, 0.06, 0.85, 0.13], sharex=angles)
    for i, name in enumerate(('left', 'rear', 'right', 'front')):
        tips.plot(result.times, np.degrees(result.theta[:, i]), lw=0.8, label=name)
    tips.plot(result.times, margin, 'k-', lw=1.6, label='min')
    tips.set_xlabel('t (s)')
    tips.set_ylabel('tip-over angle (deg)')
    tips.legend(fontsize=7, ncol=5, loc='lower right')
    tips.grid(True, alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)
