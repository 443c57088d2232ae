"""``uneven-planner bench``: medians after compilation of the paper's hot paths, in ms.

Every figure is the median of ``repeats`` timed calls after one untimed call that compiles
(its time is reported as ``*_compile_s``); JAX results are blocked on before the clock stops.
These machines are noisy: compare figures from one run, not across runs.
"""

from __future__ import annotations

import itertools
import math
import os
from pathlib import Path
import platform
import re
import subprocess
import sys
import tempfile
import time
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np

from uneven_planner.core import pose as pose_model
from uneven_planner.core.patch import fit_patch
from uneven_planner.core.planner import PlannerConfig
from uneven_planner.core.terrain_fit import bench_terrain_fit
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.experiments.planning import compiled_planner, plan_query, Query
from uneven_planner.nav.cloud_codec import decode_xyz, encode_xyz
from uneven_planner.nav.local_map import RollingMap
from uneven_planner.nav.route import route_field
from uneven_planner.nav.transforms import transform_points
from uneven_planner.ros.domain_claim import claim_domain
from uneven_planner.sim.terrains import make_terrain

PLAN_QUERY = Query(start=(-3.5, 0.0), goal=(3.5, 0.0), center=(0.0, 0.0))
READY = re.compile(r'planner ready: ([0-9.]+) s after process start')
READY_TIMEOUT_S = 600.0


def _timed(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """(compile seconds of the first call, median ms of the next ``repeats`` calls)."""
    start = time.perf_counter()
    jax.block_until_ready(fn())
    first = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn())
        times.append(1e3 * (time.perf_counter() - start))
    return first, float(np.median(times))


def bench_pose(repeats: int = 20, model: str = PlannerConfig().pose_model) -> dict:
    """Pose prediction: 100 poses (a trajectory), 100 x 100 (a CEM batch), the VJP of 100."""
    vehicle = Vehicle()
    grid = make_terrain('hills', seed=0)
    terrain = fit_patch(grid, (0.0, 0.0))
    surface = pose_model.terrain_grid(terrain)
    rng = np.random.default_rng(0)
    s = np.linspace(0.0, 1.0, 100)
    x, y = jnp.asarray(-4.0 + 8.0 * s), jnp.asarray(2.0 * np.sin(3.0 * s))
    yaw = jnp.asarray(np.arctan2(6.0 * np.cos(3.0 * s), 8.0))
    bx = x + jnp.asarray(rng.normal(0.0, 0.5, (100, 100)))
    by = y + jnp.asarray(rng.normal(0.0, 0.5, (100, 100)))
    byaw = jnp.broadcast_to(yaw, (100, 100))

    def poses(t, px, py, pyaw):
        return pose_model.predict_poses(t, vehicle, px, py, pyaw, model=model).z

    def scalar(px, py, pyaw):
        p = pose_model.predict_poses(surface, vehicle, px, py, pyaw, model=model)
        return jnp.sum(p.z) + jnp.sum(p.roll ** 2) + jnp.sum(p.pitch ** 2)

    vjp = jax.jit(jax.grad(scalar, argnums=(0, 1, 2)))
    out = {'pose_model': model, 'num_frequencies': terrain.num_frequencies}
    out['pose_100_compile_s'], out['pose_100_ms'] = _timed(
        lambda: poses(surface, x, y, yaw), repeats)
    out['pose_10000_compile_s'], out['pose_10000_ms'] = _timed(
        lambda: poses(surface, bx, by, byaw), max(3, repeats // 4))
    out['pose_vjp_100_compile_s'], out['pose_vjp_100_ms'] = _timed(
        lambda: vjp(x, y, yaw), repeats)
    out['pose_100_fourier_compile_s'], out['pose_100_fourier_ms'] = _timed(
        lambda: poses(terrain, x, y, yaw), repeats)
    out['terrain_grid_compile_s'], out['terrain_grid_ms'] = _timed(
        lambda: pose_model.terrain_grid(terrain).table, repeats)
    return out


def bench_plans(repeats: int = 5) -> dict:
    """Plans on the hazard terrain (start (-3.5, 0), goal (3.5, 0)): GD, CEM-100, CEM-20."""
    grid = make_terrain('hazard', seed=0)
    out = {}
    for key, config in (('gd', PlannerConfig(method='gd')),
                        ('cem100', PlannerConfig(method='cem', batch=100)),
                        ('cem20', PlannerConfig(method='cem', batch=20))):
        planner = compiled_planner(config)
        times, angles, iterations = [], [], []
        for _ in range(repeats):
            result, _ = plan_query(planner, grid, PLAN_QUERY)
            times.append(1e3 * result.solve_time_s)
            angles.append(result.min_tipover_angle_deg)
            iterations.append(result.iterations)
        out[f'plan_{key}_ms'] = float(np.median(times))
        out[f'plan_{key}_compile_s'] = planner.compile_time_s
        out[f'plan_{key}_min_tipover_deg'] = float(np.median(angles))
        out[f'plan_{key}_iterations'] = int(np.median(iterations))
    out['cem100_over_gd'] = out['plan_cem100_ms'] / out['plan_gd_ms']
    out['cem20_over_gd'] = out['plan_cem20_ms'] / out['plan_gd_ms']
    return out


def _wall_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median wall ms of ``repeats`` calls of a NumPy function, after one untimed call."""
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(1e3 * (time.perf_counter() - start))
    return float(np.median(times))


def bench_sensing(repeats: int = 20) -> dict:
    """The node's per-scan work on 100k points: decode, transform, map insert, patch query.

    Also the cycle's route over the map (``nav.route``: its 24 m window, to a goal 30 m off).

    Also one simulated LiDAR scan (the sim's 16 x 180 rays on flat ground), whose cost the
    simulator pays on the same cores in closed-loop runs.
    """
    from uneven_planner.core.terrain_file import TerrainGrid
    from uneven_planner.sim.lidar import Lidar
    from uneven_planner.sim.world import HuskyWorld
    rng = np.random.default_rng(0)
    r, a = 6.0 * np.sqrt(rng.random(100_000)), rng.uniform(-np.pi, np.pi, 100_000)
    points = np.c_[r * np.cos(a), r * np.sin(a), 0.3 * np.sin(r * np.cos(a))]
    fields, step, row, data = encode_xyz(points.astype(np.float32))
    grid = RollingMap()
    steps = itertools.count()
    robot = [0.0, 0.0]  # where the last insert left the robot

    def insert() -> None:
        robot[0] = 0.2 * next(steps)  # a robot driving on: every scan lands partly on new cells
        grid.add(points + (robot[0], 0.0, 0.0), robot[0])
        grid.prune(robot)

    out = {
        'cloud_decode_100k_ms': _wall_ms(
            lambda: decode_xyz(fields, step, row, 100_000, 1, False, data), repeats),
        'transform_100k_ms': _wall_ms(
            lambda: transform_points(points, (1.0, 2.0, 0.5), (0.1, -0.2, 1.0)), repeats),
        'map_insert_100k_ms': _wall_ms(insert, repeats),
    }
    out['map_patch_query_ms'] = _wall_ms(lambda: grid.points(robot, 7.0), repeats)
    route_points = grid.points(robot, 12.0 * math.sqrt(2.0))
    out['route_ms'] = _wall_ms(lambda: route_field(route_points, (robot[0], 0.0),
                                                   (robot[0] + 30.0, 0.0)).path(), repeats)
    with HuskyWorld(TerrainGrid.centered(np.zeros((201, 201)), 0.1)) as world:
        world.settle(0.0, 0.0, 0.4)
        lidar = Lidar()
        out['lidar_scan_ms'] = _wall_ms(lambda: lidar.scan(world), max(3, repeats // 4))
    return out


def _ready_s(cache: Path, log_path: Path, domain_id: int) -> float:
    """Seconds from planner_node's exec to active, as its own 'planner ready' line says."""
    from uneven_planner.tools.soak import PlannerProcess
    with open(log_path, 'wb') as log:
        node = PlannerProcess(domain_id, log, [f'jax_cache_dir:={cache}'])
        try:
            deadline = time.monotonic() + READY_TIMEOUT_S
            while node.alive() and time.monotonic() < deadline:
                match = READY.search(log_path.read_text(errors='replace'))
                if match:
                    return float(match.group(1))
                time.sleep(0.2)
        finally:
            node.stop()
    return math.nan


def _plan_command_s(cache: Path, terrain: Path, out: Path) -> float:
    """Wall seconds of one ``uneven-planner plan`` process (``PLAN_QUERY``), end to end."""
    def xy(point: tuple[float, ...]) -> str:
        return ','.join(f'{v:g}' for v in point)

    started = time.perf_counter()
    done = subprocess.run([sys.executable, '-m', 'uneven_planner', 'plan', '--terrain',
                           str(terrain), '--start', xy(PLAN_QUERY.start) + ',0', '--goal',
                           xy(PLAN_QUERY.goal), '--center', xy(PLAN_QUERY.center), '--out',
                           str(out), '--jax-cache', str(cache)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f'bench: the plan command failed: {done.stderr.strip()[-500:]}')
    return time.perf_counter() - started


def bench_startup() -> dict:
    """Start-up: planner_node ready cold and from the cache, a repeated ``plan`` end to end.

    Each on a fresh cache directory of its own: the first start fills it, the second loads.
    """
    from uneven_planner.core.terrain_file import save_terrain
    out = {}
    with claim_domain() as domain_id, tempfile.TemporaryDirectory(prefix='uneven_bench_') as work:
        work = Path(work)
        out['ready_cold_s'] = _ready_s(work / 'node', work / 'cold.log', domain_id)
        out['ready_from_cache_s'] = _ready_s(work / 'node', work / 'cached.log', domain_id)
        terrain = work / 'hazard.npz'
        save_terrain(terrain, make_terrain('hazard', seed=0))
        out['plan_command_cold_s'] = _plan_command_s(work / 'plan', terrain, work / 'p.json')
        out['plan_command_total_s'] = _plan_command_s(work / 'plan', terrain, work / 'p.json')
    return out


def run_bench(repeats: int = 20, plan_repeats: int = 5) -> dict:
    """All figures of DESIGN.md's ``bench`` plus the machine they were measured on.

    The pose figures without a model in their key are the planner's pose model's (named in
    ``planner_pose_model``; ``num_frequencies`` is the terrain model's N); every model's follow
    as ``pose_100_<model>_ms``, ``pose_10000_<model>_ms`` and ``pose_vjp_100_<model>_ms``.
    """
    planner_model = PlannerConfig().pose_model
    result = {
        'machine': {'platform': platform.platform(), 'python': platform.python_version(),
                    'cpu_count': os.cpu_count(), 'jax': jax.__version__,
                    'devices': [str(d) for d in jax.devices()],
                    'x64': bool(jax.config.read('jax_enable_x64'))},
        'repeats': repeats,
    }
    fit = bench_terrain_fit(repeats=repeats, model=PlannerConfig().terrain_model)
    result['terrain_fit_ms'] = fit['terrain_fit_ms']
    result['terrain_fit_compile_s'] = fit['terrain_fit_compile_ms'] / 1e3
    result['terrain_fit_points'] = fit['terrain_fit_points']
    result['terrain_model'] = fit['terrain_model']
    result['num_frequencies'] = fit['num_frequencies']
    # The paper's configuration beside it: N = 100 Fourier alone, with its grid.
    result['terrain_fit_fourier_ms'] = bench_terrain_fit(repeats=repeats,
                                                         model='fourier')['terrain_fit_ms']
    result['planner_pose_model'] = planner_model
    result.update(bench_pose(repeats, model=planner_model))
    # Every contact model's headline figures, as pose_100_<model>_ms etc.
    for model in pose_model.MODELS:
        figures = result if model == planner_model else bench_pose(repeats, model=model)
        for key in ('pose_100_ms', 'pose_10000_ms', 'pose_vjp_100_ms'):
            result[f'{key[:-3]}_{model}_ms'] = figures[key]
    result.update(bench_sensing(repeats))
    result.update(bench_plans(plan_repeats))
    result.update(bench_startup())
    return result
