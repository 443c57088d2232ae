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


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def draw_terrain(ax, grid_or_terrain: Union[TerrainGrid, FourierTerrain], center: np.ndarray,
                 radius: float, model: Optional[FourierTerrain] = None) -> None:
    """Hill-shade the heights around ``center`` on ``ax``, with contours of the fitted model."""
    from matplotlib.colors import LightSource
    plt = _pyplot()
    xs, ys, z = _patch_heights(grid_or_terrain, center, radius)
    extent = (xs[0], xs[-1], ys[0], ys[-1])
    step = float(xs[1] - xs[0]) if len(xs) > 1 else PLOT_RESOLUTION
    filled = np.where(np.isfinite(z), z, np.nanmin(z))
    shade = LightSource(azdeg=315, altdeg=45).shade(
        filled, cmap=plt.get_cmap('gist_earth'), vert_exag=1.0, dx=step, dy=step,
        blend_mode='soft')
    shade[~np.isfinite(z)] = 1.0  # white beyond the fitted patch
    ax.imshow(shade, origin='lower', extent=extent, interpolation='bilinear')
    if model is not None and not isinstance(grid_or_terrain, FourierTerrain):
        cxs, cys, cz = _patch_heights(model, center, radius)
    else:
        cxs, cys, cz = xs, ys, z
    if np.nanmax(cz) - np.nanmin(cz) > 1e-3:
        lines = ax.contour(cxs, cys, cz, levels=12, colors='k', linewidths=0.5, alpha=0.5)
        ax.clabel(lines, fontsize=6, fmt='%.1f')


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
        center: patch centre (default: the fitted model's, else the planning frame's origin).
        radius: patch radius (default: the fitted model's, else 7 m).
        title: figure title (default: method, stability and the worst-case margin).
    """
    from matplotlib.patches import Circle, Polygon
    plt = _pyplot()

    model = grid_or_terrain if isinstance(grid_or_terrain, FourierTerrain) else terrain
    lower = np.asarray(result.problem.lower_xy)
    upper = np.asarray(result.problem.upper_xy)
    if center is None:
        center = np.asarray(model.center) if model is not None else result.frame[:2]
    center = np.asarray(center, dtype=float)
    if radius is None:
        radius = float(model.radius) if model is not None else PATCH_RADIUS
    fig = plt.figure(figsize=(7.5, 10.5))
    top = fig.add_axes([0.1, 0.43, 0.85, 0.52])
    draw_terrain(top, grid_or_terrain, center, radius, model=model)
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
    c, s = np.cos(result.frame[2]), np.sin(result.frame[2])
    corners = np.array([lower, (upper[0], lower[1]), upper, (lower[0], upper[1])])
    corners = np.asarray(result.frame[:2]) + corners @ np.array([[c, s], [-s, c]])
    top.add_patch(Polygon(corners, closed=True, fill=False, ec='tab:red', lw=1.2,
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


def plot_plans(results: dict[str, PlanResult], grid: TerrainGrid,
               center: tuple[float, float], path: str, title: str = '') -> None:
    """Write a PNG comparing plans of one query: paths over the terrain, roll and pitch."""
    from matplotlib.patches import Circle
    plt = _pyplot()
    center = np.asarray(center, dtype=float)
    fig = plt.figure(figsize=(7.5, 10.0))
    top = fig.add_axes([0.1, 0.42, 0.85, 0.53])
    draw_terrain(top, grid, center, PATCH_RADIUS)
    colors = ('black', 'tab:blue', 'deeppink', 'tab:orange')
    for color, (name, result) in zip(colors, results.items()):
        top.plot(result.pos[:, 0], result.pos[:, 1], '-', color=color, lw=2.0,
                 label=f'{name}: worst-case margin {result.min_tipover_angle_deg:.1f} deg')
    first = next(iter(results.values()))
    top.plot(*first.pos[0], 'o', ms=9, mfc='white', mec='k', zorder=4)
    top.plot(*first.pos[-1], '*', ms=14, mfc='gold', mec='k', zorder=4)
    top.add_patch(Circle(center, PATCH_RADIUS, fill=False, ls='--', ec='tab:blue', lw=1.0))
    top.set_aspect('equal')
    top.set_xlabel('x (m)')
    top.set_ylabel('y (m)')
    top.legend(loc='upper right', fontsize=7, framealpha=0.85)
    top.set_title(title)
    roll = fig.add_axes([0.1, 0.24, 0.85, 0.13])
    pitch = fig.add_axes([0.1, 0.06, 0.85, 0.13], sharex=roll)
    for color, (name, result) in zip(colors, results.items()):
        roll.plot(result.times, np.degrees(result.poses.roll), color=color, label=name)
        pitch.plot(result.times, np.degrees(result.poses.pitch), color=color, label=name)
    roll.set_ylabel('roll (deg)')
    pitch.set_ylabel('pitch (deg)')
    pitch.set_xlabel('t (s)')
    for ax in (roll, pitch):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc='upper right')
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_variant_summary(rows: list[dict], names: list[str], path: str,
                         with_time: bool = False) -> None:
    """Write a PNG: worst-case tip-over angle per planner variant (and solve time)."""
    plt = _pyplot()
    panels = 2 if with_time else 1
    fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 4.2), squeeze=False)
    angles = [[r[n]['min_tipover_angle_deg'] for r in rows] for n in names]
    ax = axes[0, 0]
    ax.boxplot(angles, whis=(0, 100), tick_labels=names)
    ax.plot(range(1, len(names) + 1), [np.mean(a) for a in angles], 'D', color='tab:red',
            label='mean')
    ax.set_ylabel('worst-case tip-over angle (deg)')
    ax.set_title(f'{len(rows)} start/goal pairs (higher is safer)')
    ax.legend(fontsize=8)
    ax.grid(True, axis='y', alpha=0.3)
    if with_time:
        times = [[1e3 * r[n]['solve_time_s'] for r in rows] for n in names]
        ax = axes[0, 1]
        ax.boxplot(times, whis=(0, 100), tick_labels=names)
        ax.set_yscale('log')
        ax.set_ylabel('solve time after compilation (ms)')
        ax.set_title('computation time')
        ax.grid(True, axis='y', alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def draw_run(ax, grid: TerrainGrid, report: dict, center: np.ndarray, radius: float) -> None:
    """Draw a closed-loop run on ``ax``: the terrain, every plan, the executed path, the ends."""
    draw_terrain(ax, grid, center, radius)
    for i, plan in enumerate(report['plans']):
        ax.plot(plan['x'], plan['y'], '-', color='deeppink', lw=0.7, alpha=0.5,
                label='plans' if i == 0 else None)
    ex = report['executed']
    ax.plot(np.asarray(ex['x']), np.asarray(ex['y']), 'k-', lw=2.0, label='executed')
    ax.plot(*report['start'][:2], 'o', ms=9, mfc='white', mec='k', label='start')
    ax.plot(*report['goal'], '*', ms=14, mfc='gold', mec='k', label='goal')
    ax.set_xlim(center[0] - radius, center[0] + radius)
    ax.set_ylim(center[1] - radius, center[1] + radius)
    ax.set_aspect('equal')


def draw_margin(ax, t: np.ndarray, executed: dict) -> None:
    """Draw the executed run's smallest tip-over margin against time on ``ax``."""
    ax.plot(t, executed['tipover_min_deg'], 'k-', lw=1.2)
    ax.set_xlabel('t since the goal was sent (s, sim time)')
    ax.set_ylabel('tip-over margin (deg)')
    ax.grid(True, alpha=0.3)


def plot_sim_report(report: dict, grid: TerrainGrid, path: str) -> None:
    """Write a PNG of a closed-loop run: executed and planned paths, roll / pitch / margin."""
    plt = _pyplot()
    ex = report['executed']
    x, y = np.asarray(ex['x']), np.asarray(ex['y'])
    points = np.array([report['start'][:2], report['goal']] + ([[x.min(), y.min()],
                                                                [x.max(), y.max()]]
                                                               if len(x) else []))
    center = 0.5 * (points.min(axis=0) + points.max(axis=0))
    radius = 0.5 * float(np.max(points.max(axis=0) - points.min(axis=0))) + 2.0
    fig = plt.figure(figsize=(7.5, 10.5))
    top = fig.add_axes([0.1, 0.45, 0.85, 0.5])
    draw_run(top, grid, report, center, radius)
    top.set_xlabel('x (m)')
    top.set_ylabel('y (m)')
    top.legend(loc='upper right', fontsize=7, framealpha=0.85)
    stability = 'with' if report['use_stability'] else 'without'
    top.set_title(f'closed loop {stability} stability cost: {report["outcome"]}, '
                  f'final distance {report["final_distance_m"]:.2f} m')
    t = np.asarray(ex['t']) - (ex['t'][0] if ex['t'] else 0.0)
    angles = fig.add_axes([0.1, 0.25, 0.85, 0.14])
    angles.plot(t, np.degrees(ex['roll']), label='roll')
    angles.plot(t, np.degrees(ex['pitch']), label='pitch')
    angles.set_ylabel('angle (deg)')
    angles.legend(fontsize=7, loc='upper right')
    angles.grid(True, alpha=0.3)
    draw_margin(fig.add_axes([0.1, 0.06, 0.85, 0.14], sharex=angles), t, ex)
    fig.savefig(path, dpi=110)
    plt.close(fig)
