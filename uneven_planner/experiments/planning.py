"""Planning on a terrain file (``plan``) and the paper's Q2 / Q3 experiments.

Q2 (``experiment stability``): worst-case tip-over angle of plans with the stability cost at
w_theta = 0.2 and 0.05 and without it, over start/goal pairs on generated terrains.
Q3 (``experiment cem``): the gradient planner against CEM with batches of 100 and 20: the
worst-case tip-over angle and the solve time after compilation.

As on the robot, each query's terrain model is fitted over the 7 m patch around ``center``
(the start unless given) and the positions are bounded by the region of
``goal_aligned_problem``: a rectangle aligned with the start-goal line inside that patch less
the vehicle's reach, so any goal up to ~6.4 m from the centre can be planned to; a start or
goal outside it is a one-line error.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Optional, Sequence

import numpy as np

from uneven_planner.core.patch import fit_patch, footprint_reach, require_in_patch
from uneven_planner.core.planner import (Frame, goal_aligned_problem, Planner, PlannerConfig,
                                         PlanResult)
from uneven_planner.core.planning_problem import PlanningProblem
from uneven_planner.core.terrain import FourierTerrain, PATCH_RADIUS
from uneven_planner.core.terrain_file import TerrainGrid
from uneven_planner.core.vehicle import Vehicle


@dataclass(frozen=True)
class Query:
    """One planning query on a terrain grid: start and goal (x, y), patch centre."""

    start: tuple[float, float]
    goal: tuple[float, float]
    center: tuple[float, float]


def make_problem(grid: TerrainGrid, query: Query,
                 vehicle: Vehicle) -> tuple[PlanningProblem, Frame]:
    """The query (at rest at the start) in its goal-aligned frame, checked against the patch."""
    reach = footprint_reach(vehicle)
    require_in_patch(np.array([query.start, query.goal]), query.center, PATCH_RADIUS, grid,
                     'point (start, goal)', reach=reach)
    return goal_aligned_problem(query.center, query.start, (0.0, 0.0), (0.0, 0.0),
                                query.goal, PATCH_RADIUS, margin=reach)


def plan_query(planner: Planner, grid: TerrainGrid,
               query: Query) -> tuple[PlanResult, FourierTerrain]:
    """Fit the patch around the query's centre and plan it."""
    problem, frame = make_problem(grid, query, planner.vehicle)
    terrain = fit_patch(grid, query.center, model=planner.config.terrain_model)
    return planner.plan(terrain, problem, frame=frame), terrain


def compiled_planner(config: PlannerConfig, vehicle: Optional[Vehicle] = None) -> Planner:
    """A planner whose JAX functions are compiled (``compile_time_s`` set)."""
    planner = Planner(config, vehicle or Vehicle())
    planner.warmup()
    return planner


def default_queries(grid: TerrainGrid, count: int, seed: int,
                    vehicle: Optional[Vehicle] = None) -> list[Query]:
    """``count`` start/goal pairs across random patches of the grid, 6 to 8.5 m apart.

    Each pair is symmetric about its patch centre, along a random direction, so both ends lie
    inside the planning box; centres keep the whole patch on the grid.
    """
    vehicle = vehicle or Vehicle()
    rng = np.random.default_rng(seed)
    xmin, xmax, ymin, ymax = grid.extent
    half = (PATCH_RADIUS - footprint_reach(vehicle)) / math.sqrt(2.0) - 0.05
    queries = []
    while len(queries) < count:
        center = (rng.uniform(xmin + PATCH_RADIUS, xmax - PATCH_RADIUS),
                  rng.uniform(ymin + PATCH_RADIUS, ymax - PATCH_RADIUS))
        angle = rng.uniform(-math.pi, math.pi)
        reach = rng.uniform(3.0, 4.25)
        dx, dy = reach * math.cos(angle), reach * math.sin(angle)
        scale = min(1.0, half / max(abs(dx), abs(dy)))
        dx, dy = dx * scale, dy * scale
        if math.hypot(dx, dy) < 3.0:
            continue
        queries.append(Query(start=(center[0] - dx, center[1] - dy),
                             goal=(center[0] + dx, center[1] + dy), center=center))
    return queries


def run_variants(grids: dict[str, TerrainGrid], queries: dict[str, Sequence[Query]],
                 variants: dict[str, PlannerConfig],
                 vehicle: Optional[Vehicle] = None) -> dict:
    """Plan every query with every variant; JSON-ready per-query rows and per-variant summary.

    One compiled planner per variant, so solve times exclude compilation.
    """
    vehicle = vehicle or Vehicle()
    planners = {name: compiled_planner(cfg, vehicle) for name, cfg in variants.items()}
    rows = []
    keep: dict[str, dict[str, PlanResult]] = {}
    for terrain_name, grid in grids.items():
        for i, query in enumerate(queries[terrain_name]):
            row = {'terrain': terrain_name, 'query': i, 'start': list(query.start),
                   'goal': list(query.goal), 'center': list(query.center)}
            for name, planner in planners.items():
                result, _ = plan_query(planner, grid, query)
                row[name] = {
                    'min_tipover_angle_deg': result.min_tipover_angle_deg,
                    'max_abs_roll_deg': float(np.degrees(np.abs(result.poses.roll).max())),
                    'max_abs_pitch_deg': float(np.degrees(np.abs(result.poses.pitch).max())),
                    'solve_time_s': result.solve_time_s, 'iterations': result.iterations,
                    'ok': result.ok, 'kinematic_cost': result.kinematic_cost,
                }
                keep.setdefault(f'{terrain_name}#{i}', {})[name] = result
            rows.append(row)
    summary = {}
    for name, planner in planners.items():
        angles = np.array([r[name]['min_tipover_angle_deg'] for r in rows])
        times = np.array([r[name]['solve_time_s'] for r in rows])
        summary[name] = {
            'mean_worst_tipover_deg': float(angles.mean()),
            'median_worst_tipover_deg': float(np.median(angles)),
            'min_worst_tipover_deg': float(angles.min()),
            'median_solve_time_s': float(np.median(times)),
            'compile_time_s': planner.compile_time_s,
            'all_ok': bool(all(r[name]['ok'] for r in rows)),
        }
    return {'rows': rows, 'summary': summary, 'results': keep}


def stability_variants(base: PlannerConfig) -> dict[str, PlannerConfig]:
    """Q2's three planners: c_s with w_theta 0.2, with 0.05, and without c_s."""
    return {'w_theta_0.2': replace(base, w_theta=0.2, use_stability=True),
            'w_theta_0.05': replace(base, w_theta=0.05, use_stability=True),
            'no_stability': replace(base, use_stability=False)}


def cem_variants(base: PlannerConfig) -> dict[str, PlannerConfig]:
    """Q3's three planners: GD, CEM with batch 100 and with batch 20 (same cost)."""
    return {'gd': replace(base, method='gd'),
            'cem100': replace(base, method='cem', batch=100),
            'cem20': replace(base, method='cem', batch=20)}
