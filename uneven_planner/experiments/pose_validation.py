"""Q1 of the paper: the NLS pose predictor against the PyBullet Husky (``validate-pose``).

The Husky is dropped braked at random planar poses and left to settle; its settled (x, y, yaw)
are the predictor's input (the brake creeps and three-wheel stances shift it slightly), and its
settled z, roll, pitch of base_link are the ground truth.

What is predicted is the planner's own pipeline: the terrain model (``terrain_fit.fit_terrain``)
fitted over the 7 m patch, tabulated as the planner tabulates it (``pose.terrain_grid`` built
in float32), and a contact model on that grid. A pipeline is (source, terrain model, contact
model), labelled ``source:terrain/contact``:

- source ``grid``: the patch is fitted to the terrain file's points around the settled pose.
- source ``scans``: the patch is fitted to what the simulated robot saw driving up to the pose:
  LiDAR scans (``sim.lidar.Lidar`` as in config/sim.yaml: 16 rings -15..15 deg, 2 deg azimuth
  steps, 0.495 m above base_link) from ``SCAN_FROM`` m to ``SCAN_TO`` m before the pose along its
  heading, every ``SCAN_STEP`` m, merged in the planner's rolling map (0.1 m cells, mean height)
  together with the ground under the robot at each scan pose, as the planner adds it. The patch
  is centred on the last scan pose, the robot's position. So occlusion behind crests, the gaps
  between rings and the sensor's height all count, as on the robot.
- source ``scan-cells`` (a diagnostic): the map cells the scans observed, each with the terrain
  file's exact height at its centre instead of the mean of its LiDAR hits. Against ``scans`` it
  separates what the coverage (rings, occlusion) costs from what the map's 0.1 m cells cost.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from uneven_planner.core import pose as pose_model
from uneven_planner.core.patch import fit_patch, fit_points, footprint_reach
from uneven_planner.core.terrain_file import TerrainGrid
from uneven_planner.core.terrain_fit import DEFAULT_TERRAIN_MODEL
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.errors import UserError
from uneven_planner.nav.local_map import RollingMap
from uneven_planner.nav.odometry import OdomState
from uneven_planner.nav.pose_history import footprint_points
from uneven_planner.nav.stats import percentiles
from uneven_planner.sim.world import HuskyWorld

ERROR_KEYS = ('z_cm', 'roll_deg', 'pitch_deg')
SOURCES = ('grid', 'scans', 'scan-cells')
# The approach the scans are taken on: metres before the pose, along its heading.
SCAN_FROM = 6.0
SCAN_TO = 1.0
SCAN_STEP = 0.25
MAP_CELL = 0.1  # metres, the planner's rolling map (config/planner.yaml map_cell_size)
# The simulated robot's LiDAR (config/sim.yaml).
LIDAR = {'channels': 16, 'azimuth_steps': 180, 'min_elevation_deg': -15.0,
         'max_elevation_deg': 15.0, 'min_range': 0.5, 'max_range': 20.0}


def _wrap(angle: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * np.asarray(angle)))


def summarize(errors: dict[str, np.ndarray]) -> dict[str, dict]:
    """Median / p95 / max of the absolute errors, per error key."""
    out = {}
    for key in ERROR_KEYS:
        stats = percentiles(np.abs(errors[key]))
        out[key] = {'median': stats['p50'], 'p95': stats['p95'], 'max': stats['max']}
    return out


def pipeline_label(source: str, terrain_model: str, contact_model: str) -> str:
    """The name of a pipeline in the results: ``source:terrain/contact``."""
    return f'{source}:{terrain_model}/{contact_model}'


def scanned_points(world: HuskyWorld, lidar, vehicle: Vehicle, x: float, y: float,
                   yaw: float) -> tuple[np.ndarray, tuple[float, float]]:
    """The rolling map's points after driving up to (x, y) along ``yaw``, and the last position.

    At each scan pose the Husky is placed (``HuskyWorld.reset``, not settled) and scans; the
    scan goes into the map through the sensor's true pose (the simulator's odometry is exact),
    and so does the ground under the robot there. Scan poses off the terrain are skipped.
    """
    local_map = RollingMap(cell_size=MAP_CELL, keep_radius=12.0)
    last = None
    for back in np.arange(SCAN_FROM, SCAN_TO - 1e-9, -SCAN_STEP):
        sx, sy = x - back * np.cos(yaw), y - back * np.sin(yaw)
        try:
            world.reset(sx, sy, yaw)
        except ValueError:
            continue
        origin, rotation = lidar.sensor_pose(world)
        hits = lidar.scan(world).astype(np.float64)
        local_map.add(hits @ rotation.T + origin, 0.0)
        bx, by, bz, roll, pitch, byaw = world.base_link_pose()
        odom = OdomState(x=bx, y=by, z=bz, roll=roll, pitch=pitch, yaw=byaw, vx=0.0, vy=0.0,
                         yaw_rate=0.0, stamp=0.0)
        local_map.add(footprint_points(odom, vehicle, MAP_CELL), 0.0)
        last = (bx, by)
    if last is None:
        raise UserError(f'no scan pose before ({x:.2f}, {y:.2f}) lies on the terrain')
    return local_map.points(last, 7.0), last


def validate_pose(grid: TerrainGrid, samples: int = 50, seed: int = 0,
                  models: Sequence[str] = (pose_model.DEFAULT_MODEL,),
                  vehicle: Optional[Vehicle] = None, margin: float = 1.0,
                  terrain_models: Sequence[str] = (DEFAULT_TERRAIN_MODEL,),
                  sources: Sequence[str] = ('grid',),
                  pipelines: Optional[Sequence[tuple[str, str, str]]] = None) -> dict:
    """Settle the Husky at ``samples`` random poses and compare each pipeline with the simulator.

    The pipelines are ``pipelines`` ((source, terrain model, contact model) triples) if given,
    else every combination of ``sources``, ``terrain_models`` and ``models``, in that order.
    With a scan source the poses keep ``SCAN_FROM`` m from the terrain's edge.

    Returns a JSON-ready dict: ``samples`` (simulated and predicted z, roll, pitch each),
    ``summary`` (errors of the first pipeline, named in ``summary_model``), ``models`` (errors
    per pipeline label) and ``errors`` (the signed errors).
    """
    if samples < 1:
        raise UserError(f'--samples must be at least 1, got {samples}')
    if pipelines is None:
        pipelines = [(s, t, m) for s in sources for t in terrain_models for m in models]
    pipelines = list(dict.fromkeys(tuple(p) for p in pipelines))
    for source, _, _ in pipelines:
        if source not in SOURCES:
            raise UserError(f'unknown fit source {source!r}; choose one of {", ".join(SOURCES)}')
    vehicle = vehicle or Vehicle()
    xmin, xmax, ymin, ymax = grid.extent
    edge = margin + footprint_reach(vehicle)
    scanning = any(source != 'grid' for source, _, _ in pipelines)
    if scanning:
        edge += SCAN_FROM
    if xmax - xmin <= 2 * edge or ymax - ymin <= 2 * edge:
        raise UserError('terrain is too small to place the vehicle on')
    labels = [pipeline_label(*p) for p in pipelines]
    rng = np.random.default_rng(seed)
    records = []
    errors = {label: {k: [] for k in ERROR_KEYS} for label in labels}
    lidar = None
    if scanning:
        from uneven_planner.sim.lidar import Lidar
        lidar = Lidar(**LIDAR)
    with HuskyWorld(grid) as world:
        for _ in range(samples):
            x = rng.uniform(xmin + edge, xmax - edge)
            y = rng.uniform(ymin + edge, ymax - edge)
            yaw = rng.uniform(-np.pi, np.pi)
            sim = world.settle(x, y, yaw)
            record = {
                'x': sim.x, 'y': sim.y, 'yaw': sim.yaw,
                'sim': {'z': sim.z, 'roll': sim.roll, 'pitch': sim.pitch,
                        'wheels_in_contact': sim.wheels_in_contact, 'settled': sim.settled},
                'predicted': {},
            }
            scans = None
            if lidar is not None:
                scans = scanned_points(world, lidar, vehicle, sim.x, sim.y, sim.yaw)
                record['scan_points'] = int(len(scans[0]))
            surfaces = {}
            for (source, terrain_model, model), label in zip(pipelines, labels):
                key = (source, terrain_model)
                if key not in surfaces:
                    if source == 'grid':
                        fitted = fit_patch(grid, (sim.x, sim.y), model=terrain_model)
                    elif source == 'scans':
                        fitted = fit_points(scans[0], scans[1], model=terrain_model)
                    else:
                        cells = scans[0].copy()
                        cells[:, 2] = grid.height_at(cells[:, 0], cells[:, 1])
                        fitted = fit_points(cells, scans[1], model=terrain_model)
                    surfaces[key] = pose_model.terrain_grid(fitted, table_dtype=np.float32)
                p = pose_model.predict_pose(surfaces[key], vehicle, sim.x, sim.y, sim.yaw,
                                            model=model)
                z, roll, pitch = float(p.z), float(p.roll), float(p.pitch)
                record['predicted'][label] = {'z': z, 'roll': roll, 'pitch': pitch,
                                              'residual': float(p.residual)}
                errors[label]['z_cm'].append(100.0 * (z - sim.z))
                errors[label]['roll_deg'].append(np.degrees(_wrap(roll - sim.roll)))
                errors[label]['pitch_deg'].append(np.degrees(_wrap(pitch - sim.pitch)))
            records.append(record)
    by_label = {label: summarize({k: np.asarray(v) for k, v in errors[label].items()})
                for label in labels}
    return {
        'samples': records,
        'summary': by_label[labels[0]],
        'summary_model': labels[0],
        'models': by_label,
        'errors': {label: {k: [float(e) for e in v] for k, v in errors[label].items()}
                   for label in labels},
    }


def plot_errors(results: dict[str, dict], path: str) -> None:
    """Box plots of absolute z / roll / pitch errors per pipeline, pooled over terrains.

    ``results`` maps a label (terrain) to a ``validate_pose`` result.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    first = next(iter(results.values()))
    models = list(first['models'])
    fig, axes = plt.subplots(1, 3, figsize=(min(20.0, 4.0 + 0.9 * len(models) * 3), 5.0))
    units = {'z_cm': 'cm', 'roll_deg': 'deg', 'pitch_deg': 'deg'}
    for ax, key in zip(axes, ERROR_KEYS):
        data = [np.abs(np.concatenate([r['errors'][m][key] for r in results.values()]))
                for m in models]
        ax.boxplot(data, whis=(0, 100), tick_labels=[m.replace(':', ':\n') for m in models])
        ax.set_title(f'|{key.split("_")[0]} error| ({units[key]})')
        ax.set_yscale('log')
        ax.grid(True, axis='y', alpha=0.3)
        ax.tick_params(axis='x', labelsize=7)
    n = sum(len(r['samples']) for r in results.values())
    fig.suptitle(f'Pose predictor vs PyBullet Husky: {n} settled poses on '
                 f'{len(results)} terrain(s) (whiskers: min..max)')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
