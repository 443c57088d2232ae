"""The rough kinds: Q1 of the planner's own pipeline, and the fidelity of its plans.

``experiment pose-rough``: ``validate_pose`` on each rough kind (``sim.terrains.ROUGH_KINDS``)
with the planner's pipeline (its terrain model and the one-sided contact model ``wheel3``,
fitted from the terrain grid and from the robot's LiDAR scans) and the paper's configuration
(the N = 100 Fourier model with the paper's four-wheel least squares) beside it; two
diagnostic rows separate the causes: N = 100 Fourier with ``wheel3`` (the terrain model's
share) and ``scan-cells`` (the scans' coverage with exact heights: the map cells' share).

``experiment plan-fidelity``: GD plans between start / goal pairs on each rough kind; at
``POSES_PER_PLAN`` poses evenly along each plan the Husky is settled in PyBullet at the plan's
(x, y, yaw), and the roll and pitch the plan predicted there are compared with the settled ones.
The planner runs with ``wheel3`` and its default terrain model; the paper's planner (N = 100
Fourier, ``paper`` contact model) plans the same pairs as a row beside it.
"""

from __future__ import annotations

from dataclasses import replace
import os
from typing import Optional

import numpy as np

from uneven_planner.core.planner import PlannerConfig
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.experiments.pose_validation import (pipeline_label, plot_errors,
                                                        validate_pose)
from uneven_planner.sim.terrains import make_terrain, ROUGH_KINDS
from uneven_planner.sim.world import HuskyWorld

PLANNER_CONTACT = 'wheel3'
POSE_PIPELINES = (('grid', 'residual', PLANNER_CONTACT), ('scans', 'residual', PLANNER_CONTACT),
                  ('grid', 'fourier', 'paper'), ('scans', 'fourier', 'paper'),
                  ('grid', 'fourier', PLANNER_CONTACT),
                  ('scan-cells', 'residual', PLANNER_CONTACT))
POSES_PER_PLAN = 8
# The goals set for the rough kinds, degrees and centimetres.
POSE_GOALS = {'median_deg': 0.4, 'p95_deg': 1.2, 'z_median_cm': 0.5}
FIDELITY_GOALS = {'median_deg': 0.5, 'p95_deg': 1.5}


def _angles(errors: dict, labels: list[str]) -> dict[str, np.ndarray]:
    """Pooled |roll| and |pitch| errors (degrees) per label."""
    return {label: np.abs(np.concatenate([errors[label]['roll_deg'],
                                          errors[label]['pitch_deg']])) for label in labels}


def rough_pose(out_dir: str, samples: int, seed: int) -> tuple[dict, str]:
    """Q1 on every rough kind (terrain seed = sample seed = ``seed``); JSON, box plots, table."""
    results = {kind: validate_pose(make_terrain(kind, seed), samples=samples, seed=seed,
                                   pipelines=POSE_PIPELINES) for kind in ROUGH_KINDS}
    plot_errors(results, os.path.join(out_dir, 'pose_rough_errors.png'))
    labels = [pipeline_label(*p) for p in POSE_PIPELINES]
    pooled = {label: {key: np.concatenate([r['errors'][label][key] for r in results.values()])
                      for key in ('z_cm', 'roll_deg', 'pitch_deg')} for label in labels}
    lines = [f'pose predictor vs PyBullet on {", ".join(ROUGH_KINDS)} (seed {seed}, {samples} '
             f'poses each), |error| median / p95 / max; goals roll and pitch '
             f'{POSE_GOALS["median_deg"]} / {POSE_GOALS["p95_deg"]} deg, z median '
             f'{POSE_GOALS["z_median_cm"]} cm']
    table = {}
    for label in labels:
        for kind in list(ROUGH_KINDS) + ['all']:
            errs = pooled[label] if kind == 'all' else results[kind]['errors'][label]
            row = {key: _stats(np.abs(np.asarray(errs[key]))) for key in errs}
            table.setdefault(label, {})[kind] = row
            lines.append(f'  {kind:6s} {label:26s} ' + '  '.join(
                f'{key} {s["median"]:.2f}/{s["p95"]:.2f}/{s["max"]:.2f}'
                for key, s in row.items()))
    return {'seed': seed, 'samples': samples, 'table': table, 'results': results}, \
        '\n'.join(lines)


def _stats(values: np.ndarray) -> dict:
    return {'median': float(np.median(values)), 'p95': float(np.percentile(values, 95)),
            'max': float(values.max())}


def plan_fidelity(out_dir: str, pairs: int, seed: int,
                  vehicle: Optional[Vehicle] = None) -> tuple[dict, str]:
    """Predicted against settled roll / pitch along GD plans on every rough kind."""
    from uneven_planner.experiments.planning import compiled_planner, default_queries, plan_query
    vehicle = vehicle or Vehicle()
    base = PlannerConfig(method='gd')
    variants = {'planner': replace(base, pose_model=PLANNER_CONTACT),
                'paper': replace(base, pose_model='paper', terrain_model='fourier')}
    planners = {name: compiled_planner(cfg, vehicle) for name, cfg in variants.items()}
    rows = []
    errors = {name: {'roll_deg': [], 'pitch_deg': []} for name in variants}
    for kind in ROUGH_KINDS:
        grid = make_terrain(kind, seed)
        queries = default_queries(grid, pairs, seed, vehicle)
        with HuskyWorld(grid) as world:
            for i, query in enumerate(queries):
                for name, planner in planners.items():
                    result, _ = plan_query(planner, grid, query)
                    ks = np.linspace(0, len(result.times) - 1, POSES_PER_PLAN).round().astype(int)
                    for k in ks:
                        x, y = (float(v) for v in result.pos[k])
                        yaw = float(result.yaw[k])
                        sim = world.settle(x, y, yaw)
                        roll = float(np.degrees(_wrap(result.poses.roll[k] - sim.roll)))
                        pitch = float(np.degrees(_wrap(result.poses.pitch[k] - sim.pitch)))
                        errors[name]['roll_deg'].append(roll)
                        errors[name]['pitch_deg'].append(pitch)
                        rows.append({'terrain': kind, 'query': i, 'planner': name, 'k': int(k),
                                     'x': x, 'y': y, 'yaw': yaw, 'roll_error_deg': roll,
                                     'pitch_error_deg': pitch,
                                     'wheels_in_contact': sim.wheels_in_contact,
                                     'min_tipover_angle_deg': result.min_tipover_angle_deg})
    summary = {name: {key: _stats(np.abs(np.asarray(v))) for key, v in errs.items()}
               for name, errs in errors.items()}
    lines = [f'plan fidelity on {", ".join(ROUGH_KINDS)} (seed {seed}, {pairs} GD plans each, '
             f'{POSES_PER_PLAN} settled poses per plan): |predicted - settled| median / p95 / '
             f'max; goals {FIDELITY_GOALS["median_deg"]} / {FIDELITY_GOALS["p95_deg"]} deg']
    for name, config in variants.items():
        lines.append(f'  {name:8s} ({config.terrain_model}, {config.pose_model}) ' + '  '.join(
            f'{key} {s["median"]:.2f}/{s["p95"]:.2f}/{s["max"]:.2f}'
            for key, s in summary[name].items()))
    return {'seed': seed, 'pairs': pairs, 'summary': summary, 'rows': rows}, '\n'.join(lines)


def _wrap(angle: float) -> float:
    return float(np.angle(np.exp(1j * angle)))
