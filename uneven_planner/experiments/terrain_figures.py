"""Pictures of generated terrains (``make-terrain --plot``, ``experiment terrains``).

Each picture has the hill-shaded map of the whole grid with height contours, a close-up of the
central 6 m x 6 m (the robot's scale: the Husky's footprint is 0.87 m x 0.57 m plus its wheels)
and the height profile along y = 0.
"""

from __future__ import annotations

import os

import numpy as np

from uneven_planner.core.terrain_file import TerrainGrid
from uneven_planner.experiments.plots import draw_terrain
from uneven_planner.sim.terrains import make_terrain, max_slope_deg, ROUGH_KINDS, STEEP_KINDS

CLOSE_UP = 3.0  # metres, half side of the close-up


def plot_terrain(grid: TerrainGrid, path: str, title: str) -> None:
    """Write the picture of ``grid`` to ``path`` (PNG)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    xmin, xmax, ymin, ymax = grid.extent
    center = np.array([0.5 * (xmin + xmax), 0.5 * (ymin + ymax)])
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6),
                             gridspec_kw={'width_ratios': [1.0, 1.0, 1.3]})
    draw_terrain(axes[0], grid, center, 0.5 * max(xmax - xmin, ymax - ymin))
    axes[0].set_title('whole terrain (m)')
    draw_terrain(axes[1], grid, center, CLOSE_UP)
    axes[1].set_title(f'central {2 * CLOSE_UP:g} m x {2 * CLOSE_UP:g} m')
    xs = np.linspace(xmin, xmax, 4 * grid.shape[1])
    axes[2].plot(xs, grid.height_at(xs, np.full_like(xs, center[1])), 'k-', lw=1)
    axes[2].set_xlabel('x (m)')
    axes[2].set_ylabel('height (m)')
    axes[2].set_title(f'profile along y = {center[1]:g}')
    axes[2].grid(True, alpha=0.3)
    for ax in axes[:2]:
        ax.set_xlabel('x (m)')
        ax.set_ylabel('y (m)')
    fig.suptitle(f'{title}: relief {np.ptp(grid.heights):.2f} m, max slope '
                 f'{max_slope_deg(grid):.1f} deg, {grid.resolution:g} m cells')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_kinds(out_dir: str, seed: int = 0) -> list[str]:
    """One picture per rough and steep kind, ``terrain_<kind>.png`` in ``out_dir``; the paths."""
    paths = []
    for kind in ROUGH_KINDS + STEEP_KINDS:
        path = os.path.join(out_dir, f'terrain_{kind}.png')
        plot_terrain(make_terrain(kind, seed), path, f'{kind} (seed {seed})')
        paths.append(path)
    return paths
