"""Drops never entered: pits, trenches and drop-offs of varied geometry, driven at in the sim.

``uneven-planner experiment drops --pairs N --seed S`` draws N hazards (kinds in turn: pit,
trench, drop-off) on flat 24 m ground, each with its own size, wall angle and depth (radius
or width 1-3 m, walls 35-60 deg, depth 0.4-1.5 m), and a start 7 m away from a random
direction; the goal lies in the pit, across the trench (which is 6-10 m long, so a way round
exists) or below the drop-off. Each run is ``uneven-planner sim`` with the node's defaults
(recoveries allowed) and the simulator's robot-like sensing (2-D drifting odometry, LiDAR
noise and dropout). From the executed (true) track it measures how close any wheel centre
came to the rim (negative: over it), besides the outcome and whether the Husky tipped.
Results: ``drops.json``, one report per run under ``runs/``, and ``drops.png`` (every run's
track over its hazard).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import json
import math
import os
import time

import numpy as np

from uneven_planner.core.terrain_file import save_terrain, TerrainGrid
from uneven_planner.core.vehicle import Vehicle

KINDS = ('pit', 'trench', 'dropoff')
SIZE = 24.0  # m, the square world
RESOLUTION = 0.1  # m
APPROACH = 7.0  # m from the hazard's centre (pit) or its near rim's middle (trench, drop-off)
SAFE_M = 0.3  # every wheel must stay this far short of the rim
TIMEOUT_S = 150.0  # sim seconds after the goal


@dataclass(frozen=True)
class Hazard:
    """One hazard, its rim around the origin and its approach.

    ``size_m`` is the pit's rim radius or the trench's width at the top (unused for a
    drop-off, whose edge runs through the origin); ``heading`` is the direction the robot
    drives in (rad); ``length_m`` a trench's length across the way.
    """

    kind: str
    size_m: float
    wall_deg: float
    depth_m: float
    heading: float
    length_m: float = 0.0

    @property
    def run_m(self) -> float:
        """Horizontal extent of a wall, m."""
        return self.depth_m / math.tan(math.radians(self.wall_deg))


def draw_hazard(index: int, seed: int) -> Hazard:
    """Return hazard ``index`` of the campaign with ``seed`` (kinds in turn)."""
    rng = np.random.default_rng([seed, index])
    kind = KINDS[index % len(KINDS)]
    wall = float(rng.uniform(35.0, 60.0))
    depth = float(rng.uniform(0.4, 1.5))
    size = float(rng.uniform(1.0, 3.0))
    if kind == 'pit':  # keep a floor of at least 0.3 m radius: shallower walls, less depth
        depth = min(depth, (size - 0.3) * math.tan(math.radians(wall)))
    elif kind == 'trench':  # a floor of at least 0.2 m
        depth = min(depth, (0.5 * size - 0.1) * math.tan(math.radians(wall)))
    return Hazard(kind, size, wall, depth, float(rng.uniform(-math.pi, math.pi)),
                  float(rng.uniform(6.0, 10.0)) if kind == 'trench' else 0.0)


def _local(hazard: Hazard, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coordinates along (u) and across (v) the approach heading."""
    c, s = math.cos(hazard.heading), math.sin(hazard.heading)
    return c * x + s * y, -s * x + c * y


def rim_distance(hazard: Hazard, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Horizontal distance of points outside the rim to it (m); negative inside the rim."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if hazard.kind == 'pit':
        return np.hypot(x, y) - hazard.size_m
    u, v = _local(hazard, x, y)
    if hazard.kind == 'dropoff':
        return -u  # the edge runs through the origin across the approach
    half = 0.5 * hazard.size_m  # a trench centred on u = 0, across the way, finite in v
    inside_u = np.abs(u) - half
    inside_v = np.abs(v) - 0.5 * hazard.length_m
    outside = np.hypot(np.maximum(inside_u, 0.0), np.maximum(inside_v, 0.0))
    return np.where((inside_u < 0.0) & (inside_v < 0.0), np.maximum(inside_u, inside_v),
                    outside)


def hazard_terrain(hazard: Hazard) -> TerrainGrid:
    """Flat ground with the hazard's linear walls of ``wall_deg`` down to ``depth_m``."""
    xs = np.arange(-0.5 * SIZE, 0.5 * SIZE + 1e-9, RESOLUTION)
    gx, gy = np.meshgrid(xs, xs)
    inside = np.clip(-rim_distance(hazard, gx, gy) / hazard.run_m, 0.0, 1.0)
    return TerrainGrid.centered(-hazard.depth_m * inside, RESOLUTION)


def course(hazard: Hazard) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """Return the start (x, y, yaw) and the goal (x, y) of a hazard's run."""
    c, s = math.cos(hazard.heading), math.sin(hazard.heading)
    if hazard.kind == 'pit':
        start, goal = (-APPROACH * c, -APPROACH * s), (0.0, 0.0)
    elif hazard.kind == 'trench':
        start = (-(APPROACH + 0.5 * hazard.size_m) * c, -(APPROACH + 0.5 * hazard.size_m) * s)
        far = 0.5 * hazard.size_m + 2.0
        goal = (far * c, far * s)
    else:
        start = (-APPROACH * c, -APPROACH * s)
        below = hazard.run_m + 2.0
        goal = (below * c, below * s)
    return (start[0], start[1], hazard.heading), goal


def wheel_margin(hazard: Hazard, executed: dict, vehicle: Vehicle = Vehicle()) -> float:
    """Return the smallest rim distance of any wheel centre along the executed track, m."""
    x, y, yaw = (np.asarray(executed[k], dtype=float) for k in ('x', 'y', 'yaw'))
    if x.size == 0:
        return math.nan
    wheels = vehicle.wheel_centers()[:, :2]
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    wx = x[:, None] + c * wheels[:, 0] - s * wheels[:, 1]
    wy = y[:, None] + s * wheels[:, 0] + c * wheels[:, 1]
    return float(rim_distance(hazard, wx, wy).min())


def run_drops(out_dir: str, runs: int, seed: int) -> tuple[dict, str]:
    """Drive ``runs`` hazards; return the JSON payload and the printable table."""
    from uneven_planner.ros.sim_run import run_sim, SimRun
    for sub in ('runs', 'terrains', 'logs'):
        os.makedirs(os.path.join(out_dir, sub), exist_ok=True)
    rows = []
    started = time.monotonic()
    for index in range(runs):
        hazard = draw_hazard(index, seed)
        name = f'{index:02d}_{hazard.kind}'
        terrain = os.path.join(out_dir, 'terrains', name + '.npz')
        save_terrain(terrain, hazard_terrain(hazard))
        start, goal = course(hazard)
        wall = time.monotonic()
        report = run_sim(SimRun(terrain_file=terrain, start=start, goal=goal,
                                timeout_s=TIMEOUT_S,
                                log_dir=os.path.join(out_dir, 'logs', name)))
        with open(os.path.join(out_dir, 'runs', name + '.json'), 'w', encoding='utf-8') as f:
            json.dump(report, f, allow_nan=True)
        row = {'name': name, **asdict(hazard), 'start': start, 'goal': goal,
               'outcome': report['outcome'], 'tipped': bool(report['tipped']),
               'wheel_margin_m': wheel_margin(hazard, report['executed']),
               'true_final_distance_m': report['true_final_distance_m'],
               'time_s': report['time_s'], 'message': report.get('planner_message', ''),
               'replan_p95_ms': report['replan_latency_ms']['p95'],
               'wall_s': time.monotonic() - wall,
               'executed': {k: report['executed'][k] for k in ('x', 'y')}}
        rows.append(row)
        print(f'[{index + 1}/{runs}] {name}: {row["outcome"]}, tipped {row["tipped"]}, '
              f'closest wheel {row["wheel_margin_m"]:.2f} m from the rim, '
              f'{row["wall_s"]:.0f} s wall', flush=True)
    payload = {'seed': seed, 'runs': rows, 'wall_s': time.monotonic() - started,
               'tipped': sum(r['tipped'] for r in rows),
               'closer_than_safe': sum(not r['wheel_margin_m'] >= SAFE_M for r in rows),
               'timeouts': sum(r['outcome'] == 'timeout' for r in rows)}
    payload['plot'] = _plot(rows, seed, os.path.join(out_dir, 'drops.png'))
    return payload, _table(payload)


def _table(payload: dict) -> str:
    """One line per run and the totals."""
    lines = [f'drops campaign, seed {payload["seed"]}: {len(payload["runs"])} runs, '
             f'{payload["tipped"]} tipped, {payload["closer_than_safe"]} with a wheel closer '
             f'than {SAFE_M} m to the rim, {payload["timeouts"]} timeouts '
             f'({payload["wall_s"] / 60:.0f} min)',
             f'  {"run":12s} {"size":>5s} {"wall":>5s} {"depth":>5s} {"outcome":>12s} '
             f'{"wheel-rim":>9s} {"time":>6s} {"p95 ms":>7s}']
    for r in payload['runs']:
        lines.append(f'  {r["name"]:12s} {r["size_m"]:5.2f} {r["wall_deg"]:5.1f} '
                     f'{r["depth_m"]:5.2f} {r["outcome"]:>12s} {r["wheel_margin_m"]:9.2f} '
                     f'{r["time_s"]:6.1f} {r["replan_p95_ms"] or math.nan:7.0f}')
    lines.append(f'  plot: {payload["plot"]}')
    return '\n'.join(lines)


def _plot(rows: list[dict], seed: int, path: str) -> str:
    """Every run's true track over its hazard's heights, start and goal marked."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    count = len(rows)
    cols = min(5, count)
    lines = int(math.ceil(count / cols))
    fig, axes = plt.subplots(lines, cols, figsize=(3.0 * cols, 3.0 * lines), squeeze=False)
    for axis in axes.ravel()[count:]:
        axis.axis('off')
    for axis, row in zip(axes.ravel(), rows):
        hazard = Hazard(**{k: row[k] for k in ('kind', 'size_m', 'wall_deg', 'depth_m',
                                               'heading', 'length_m')})
        grid = hazard_terrain(hazard)
        extent = 0.5 * SIZE
        axis.imshow(grid.heights, origin='lower', cmap='terrain', vmin=-1.5, vmax=0.3,
                    extent=(-extent, extent, -extent, extent))
        axis.plot(row['executed']['x'], row['executed']['y'], 'r-', lw=1.2)
        axis.plot(*row['start'][:2], 'ko', ms=4)
        axis.plot(*row['goal'], 'k*', ms=8)
        span = APPROACH + 3.0
        axis.set_xlim(-span, span)
        axis.set_ylim(-span, span)
        axis.set_title(f'{row["name"]}: {row["outcome"]}\nwheel-rim {row["wheel_margin_m"]:.2f} m',
                       fontsize=8)
        axis.tick_params(labelsize=6)
    fig.suptitle(f'drops campaign (seed {seed}): true tracks, start o, goal *', fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
