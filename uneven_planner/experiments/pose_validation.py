"""Q1 of the paper: the NLS pose predictor against the PyBullet Husky (``validate-pose``).

The Husky is dropped braked at random planar poses and left to settle; its settled (x, y, yaw)
are the predictor's input (the brake creeps and three-wheel stances shift it slightly), and its
settled z, roll, pitch of base_link are the ground truth. As on the robot, the terrain model is
fitted over the 7 m patch around the robot's position for every sample.
"""

from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from uneven_planner.core import pose as pose_model
from uneven_planner.core.patch import fit_patch, footprint_reach
from uneven_planner.core.terrain_file import TerrainGrid
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.errors import UserError
from uneven_planner.nav.stats import percentiles
from uneven_planner.sim.world import HuskyWorld

ERROR_KEYS = ('z_cm', 'roll_deg', 'pitch_deg')


def _wrap(angle: np.ndarray) -> np.ndarray:
    return np.angle(np.exp(1j * np.asarray(angle)))


def summarize(errors: dict[str, np.ndarray]) -> dict[str, dict]:
    """Median / p95 / max of the absolute errors, per error key."""
    out = {}
    for key in ERROR_KEYS:
        stats = percentiles(np.abs(errors[key]))
        out[key] = {'median': stats['p50'], 'p95': stats['p95'], 'max': stats['max']}
    return out


def validate_pose(grid: TerrainGrid, samples: int = 50, seed: int = 0,
                  models: Sequence[str] = pose_model.MODELS,
                  vehicle: Optional[Vehicle] = None, margin: float = 1.0) -> dict:
    """Settle the Husky at ``samples`` random poses and compare every model with the simulator.

    Returns a JSON-ready dict: ``samples`` (simulated and predicted z, roll, pitch each),
    ``summary`` (errors of the first model) and ``models`` (errors per model).
    """
    if samples < 1:
        raise UserError(f'--samples must be at least 1, got {samples}')
    vehicle = vehicle or Vehicle()
    xmin, xmax, ymin, ymax = grid.extent
    edge = margin + footprint_reach(vehicle)
    if xmax - xmin <= 2 * edge or ymax - ymin <= 2 * edge:
        raise UserError('terrain is too small to place the vehicle on')
    rng = np.random.default_rng(seed)
    records = []
    errors = {m: {k: [] for k in ERROR_KEYS} for m in models}
    with HuskyWorld(grid) as world:
        for _ in range(samples):
            x = rng.uniform(xmin + edge, xmax - edge)
            y = rng.uniform(ymin + edge, ymax - edge)
            yaw = rng.uniform(-np.pi, np.pi)
            sim = world.settle(x, y, yaw)
            terrain = fit_patch(grid, (sim.x, sim.y))
            record = {
                'x': sim.x, 'y': sim.y, 'yaw': sim.yaw,
                'sim': {'z': sim.z, 'roll': sim.roll, 'pitch': sim.pitch,
                        'wheels_in_contact': sim.wheels_in_contact, 'settled': sim.settled},
                'predicted': {},
            }
            for m in models:
                p = pose_model.predict_pose(terrain, vehicle, sim.x, sim.y, sim.yaw, model=m)
                z, roll, pitch = float(p.z), float(p.roll), float(p.pitch)
                record['predicted'][m] = {'z': z, 'roll': roll, 'pitch': pitch,
                                          'residual': float(p.residual)}
                errors[m]['z_cm'].append(100.0 * (z - sim.z))
                errors[m]['roll_deg'].append(np.degrees(_wrap(roll - sim.roll)))
                errors[m]['pitch_deg'].append(np.degrees(_wrap(pitch - sim.pitch)))
            records.append(record)
    by_model = {m: summarize({k: np.asarray(v) for k, v in errors[m].items()}) for m in models}
    return {
        'samples': records,
        'summary': by_model[models[0]],
        'summary_model': models[0],
        'models': by_model,
        'errors': {m: {k: [float(e) for e in v] for k, v in errors[m].items()} for m in models},
    }


def plot_errors(results: dict[str, dict], path: str) -> None:
    """Box plots of absolute z / roll / pitch errors per model, pooled over terrains.

    ``results`` maps a label (terrain) to a ``validate_pose`` result.
    """
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    first = next(iter(results.values()))
    models = list(first['models'])
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.2))
    units = {'z_cm': 'cm', 'roll_deg': 'deg', 'pitch_deg': 'deg'}
    for ax, key in zip(axes, ERROR_KEYS):
        data = [np.abs(np.concatenate([r['errors'][m][key] for r in results.values()]))
                for m in models]
        ax.boxplot(data, whis=(0, 100), tick_labels=models)
        ax.set_title(f'|{key.split("_")[0]} error| ({units[key]})')
        ax.set_yscale('log')
        ax.grid(True, axis='y', alpha=0.3)
    n = sum(len(r['samples']) for r in results.values())
    fig.suptitle(f'Pose predictor vs PyBullet Husky: {n} settled poses on '
                 f'{len(results)} terrain(s) (whiskers: min..max)')
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
