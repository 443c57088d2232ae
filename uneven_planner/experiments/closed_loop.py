"""Closed-loop campaign (``experiment closed-loop``): courses x variants in the sim.

Course i of the default set runs on a generated 40 m terrain of kind ``CAMPAIGN_KINDS[i % 9]``
(the rough kinds, then the smooth ones), seed ``1 + i // 9`` (seed 0 tunes the planner, so the
campaign never uses it), from a start to a goal ``course_length(i)`` metres apart (10 to 28 m)
along a seeded direction through the middle, the robot facing the goal. The ``steep`` set
(``kinds='steep'``) takes ``STEEP_KINDS[i % 6]``, seed ``1 + i // 6``, along the way (the x
axis) across the hazard (``steep_tuning``: the same kinds on seed 0, for tuning thresholds),
and for the closed ``moat`` to the goal on its island at the origin; a steep course's ends
stand on standable ground (``standable``), the start facing a clear way out of the LiDAR's
blind disc: where the way's end lies on a hazard (a boulder under the wheels or just ahead, an
embankment's face), the end moves to the nearest standable point of a 0.5 m grid round it,
and the robot still faces the goal.
Each course is run with every variant (``VARIANTS``: the planner, the planner without the
stability cost, the planner without the body-clearance cost, the paper's models, the costmap
baseline), with the sim's sensing noise on (``noise_seed`` = course index) and/or
off, and with ``localizer`` once more as ``planner/loc``: the sim's localiser stand-in on,
the goal sent in ``map`` and "reached" judged in truth. A run's report goes to
``OUT/runs/KEY.json`` with its picture ``KEY.png`` as soon as it ends; a report already
there is reused, so a stopped campaign resumes. Runs go side by side
in ``jobs`` worker processes, each on its own ROS domain (``domain_base`` + its slot), claimed
machine-wide for each run (``ros.domain_claim``): a second campaign on the same domains stops
at once with a message.
"""

from __future__ import annotations

from concurrent.futures import as_completed, ProcessPoolExecutor
from dataclasses import dataclass
from functools import lru_cache
import json
import math
import multiprocessing
import os
import sys
import time
from typing import Callable, IO, Optional

import numpy as np

from uneven_planner.core.clearance import underside_points
from uneven_planner.core.terrain_file import load_terrain, save_terrain, TerrainGrid
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.errors import UserError
from uneven_planner.nav.stats import percentiles
from uneven_planner.ros.domain_claim import check_free
from uneven_planner.sim.terrains import make_terrain, ROUGH_KINDS, SMOOTH_KINDS, STEEP_KINDS

TERRAIN_SIZE = 40.0
CAMPAIGN_KINDS = ROUGH_KINDS + SMOOTH_KINDS
COURSE_SETS = {'default': CAMPAIGN_KINDS, 'steep': STEEP_KINDS, 'steep_tuning': STEEP_KINDS}
# Sets whose courses run along the way across the hazard (the rest: seeded directions).
ALONG_THE_WAY = ('steep', 'steep_tuning')
# Sets on seed 0, the seed thresholds are tuned on (course i: kind i mod K); the campaign sets
# take seed 1 + i // K and never use it.
TUNING_SETS = ('steep_tuning',)
COURSE_LENGTHS = (10.0, 15.0, 20.0, 12.0, 18.0, 28.0)
DEFAULT_COURSES = 24
DOMAIN_BASE = 60
# A course's end is standable where the Husky rests there, facing along the course, with the
# plane through its wheels' ground no steeper than END_MAX_SLOPE_DEG (the steep kinds' ways
# round), the wheels within END_MAX_TWIST_M of that plane and its underside (the chassis box,
# bumpers included) at least END_MIN_CLEARANCE_M above the ground (the gate's 5 cm).
END_MAX_SLOPE_DEG, END_MAX_TWIST_M, END_MIN_CLEARANCE_M = 15.0, 0.05, 0.05
# A start also faces a clear way out of the LiDAR's blind disc (nothing the robot sees at
# start-up tells it what lies there): over the ground from its rear to START_CLEAR_M ahead,
# the chassis' width and START_CLEAR_SIDE_M either side, no bump stands more than
# START_MAX_BUMP_M (the underside's height less END_MIN_CLEARANCE_M) above a quadratic surface
# fitted to it (which follows an embankment's curved face, not a boulder).
START_CLEAR_M, START_CLEAR_SIDE_M, START_MAX_BUMP_M = 2.5, 0.2, 0.08
END_STEP_M, END_MAX_SHIFT_M = 0.5, 4.0
# name -> (driving node, use_stability, planner parameter overrides)
VARIANTS = {
    'planner': ('planner', True, {}),
    'no_cs': ('planner', False, {}),
    'no_cb': ('planner', True, {'w_clearance': 0.0}),
    'no_route': ('planner', True, {'route': False}),
    'lane': ('planner', True, {'start_lane_half_width': 0.45}),
    'paper': ('planner', True, {'terrain_model': 'fourier', 'num_frequencies': 100,
                                'pose_model': 'paper'}),
    'baseline': ('baseline', True, {}),
    # The baseline given what the planner's route has: the same 12 m of map round the robot
    # and unobserved ground passable (Nav2's default), for hazards longer than its window.
    'baseline_wide': ('baseline', True, {'window_half_size': 12.0, 'allow_unknown': True}),
}
SENSING = ('on', 'off', 'both')
# The sim's sensing noise (husky_sim_node parameters), all zero for a run without noise.
NOISE_OFF = {'lidar_range_noise_m': 0.0, 'lidar_dropout': 0.0, 'odom_scale_error': 0.0,
             'odom_yaw_drift_deg_per_m': 0.0, 'noise_seed': 0}
ROW_KEYS = ('outcome', 'reached', 'tipped', 'chassis_contact_s', 'time_s', 'mean_speed_mps',
            'path_length_m',
            'min_tipover_angle_deg', 'max_abs_roll_deg', 'max_abs_pitch_deg', 'replans_per_s',
            'final_distance_m', 'true_final_distance_m', 'odom_error_m', 'odom_yaw_error_deg',
            'planner_message',
            'wall_time_s', 'startup_s', 'run_wall_s')
_DOMAIN: Optional[int] = None  # a pool worker's ROS domain, set by _pool_init


@dataclass(frozen=True)
class Course:
    """A start and a goal on a generated terrain."""

    index: int
    kind: str
    seed: int
    start: tuple[float, float, float]
    goal: tuple[float, float]

    @property
    def name(self) -> str:
        """``NN_kind_seed``, the course's name in file names and tables."""
        return f'{self.index:02d}_{self.kind}_{self.seed}'

    @property
    def straight_m(self) -> float:
        """The straight-line distance from the start to the goal."""
        return math.hypot(self.goal[0] - self.start[0], self.goal[1] - self.start[1])


@dataclass(frozen=True)
class Job:
    """One run of the campaign: a course, a variant, with or without sensing noise."""

    course: Course
    variant: str
    sensing: bool
    localizer: bool = False

    @property
    def key(self) -> str:
        """``course__variant[__nonoise][__loc]``, the run's file name."""
        return (f'{self.course.name}__{self.variant}' + ('' if self.sensing else '__nonoise')
                + ('__loc' if self.localizer else ''))

    @property
    def label(self) -> str:
        """The variant as the summary groups it (``planner/nonoise``, ``planner/loc``)."""
        return (self.variant + ('' if self.sensing else '/nonoise')
                + ('/loc' if self.localizer else ''))


def course_length(index: int) -> float:
    """Return the start-goal distance of course ``index``: 10, 15, 20, 12, 18, 28 m repeated."""
    return COURSE_LENGTHS[index % len(COURSE_LENGTHS)]


def course(index: int, kinds: str = 'default') -> Course:
    """Return course ``index`` of a set (``COURSE_SETS``): kind, seed, start and goal."""
    if kinds not in COURSE_SETS:
        raise UserError(f'unknown course set {kinds!r}; choose from {", ".join(COURSE_SETS)}')
    chosen = COURSE_SETS[kinds]
    kind = chosen[index % len(chosen)]
    seed = 0 if kinds in TUNING_SETS else 1 + index // len(chosen)
    half = 0.5 * course_length(index)  # at most 14 m: both ends >= 6 m inside the 40 m terrain
    if kinds in ALONG_THE_WAY:  # across the hazard; a moat's goal is its island
        # The goal faces on along the way (from 1 m before it); the start faces the goal.
        goal = ((0.0, 0.0) if kind == 'moat'
                else _standable_end(kind, seed, (half, 0.0), (half + 1.0, 0.0), False))
        start = _standable_end(kind, seed, (-half, 0.0), goal, True)
        yaw = math.atan2(goal[1] - start[1], goal[0] - start[0])
        return Course(index, kind, seed, (*start, yaw), goal)
    angle = float(np.random.default_rng([index, 9]).uniform(-math.pi, math.pi))
    dx, dy = half * math.cos(angle), half * math.sin(angle)
    return Course(index, kind, seed, (-dx, -dy, angle), (dx, dy))


def standable(terrain: TerrainGrid, xy: tuple[float, float], yaw: float,
              vehicle: Vehicle = Vehicle()) -> bool:
    """Tell whether the Husky can rest at ``xy`` facing ``yaw`` on the ground (END_*).

    The rest pose is the plane through the ground under the wheels (small angles: the
    underside stands its level-ground height above that plane).
    """
    c, s = math.cos(yaw), math.sin(yaw)
    turn = np.array([[c, -s], [s, c]])
    wheels = np.asarray(xy) + vehicle.wheel_centers()[:, :2] @ turn.T
    design = np.column_stack([wheels - np.asarray(xy), np.ones(len(wheels))])
    ground = terrain.height_at(wheels[:, 0], wheels[:, 1])
    coef = np.linalg.lstsq(design, ground, rcond=None)[0]
    slope_deg = math.degrees(math.atan(math.hypot(coef[0], coef[1])))
    twist = float(np.max(np.abs(design @ coef - ground)))
    under = underside_points(vehicle)[:, :2] @ turn.T
    floor = vehicle.base_link_height - vehicle.chassis_floor  # above level ground
    below = terrain.height_at(xy[0] + under[:, 0], xy[1] + under[:, 1])
    clearance = float(np.min(under @ coef[:2] + coef[2] + floor - below))
    return (slope_deg <= END_MAX_SLOPE_DEG and twist <= END_MAX_TWIST_M
            and clearance >= END_MIN_CLEARANCE_M)


def clear_ahead(terrain: TerrainGrid, xy: tuple[float, float], yaw: float,
                vehicle: Vehicle = Vehicle()) -> bool:
    """Tell whether the way out of the blind disc ahead of a start is free of bumps (START_*)."""
    u, v = (a.ravel() for a in np.meshgrid(
        np.arange(-vehicle.chassis_half_length, START_CLEAR_M + 1e-9, 0.1),
        np.linspace(-1.0, 1.0, 9) * (vehicle.chassis_half_width + START_CLEAR_SIDE_M)))
    c, s = math.cos(yaw), math.sin(yaw)
    ground = terrain.height_at(xy[0] + c * u - s * v, xy[1] + s * u + c * v)
    design = np.column_stack([np.ones(u.size), u, v, u * u, u * v, v * v])
    coef = np.linalg.lstsq(design, ground, rcond=None)[0]
    return float(np.max(ground - design @ coef)) <= START_MAX_BUMP_M


@lru_cache(maxsize=None)
def course_terrain(kind: str, seed: int) -> TerrainGrid:
    """Return the campaign's terrain of ``kind`` and ``seed`` (generated once a process)."""
    return make_terrain(kind, seed, size=TERRAIN_SIZE)


def _standable_end(kind: str, seed: int, xy: tuple[float, float],
                   toward: tuple[float, float], start: bool) -> tuple[float, float]:
    """Return the point nearest ``xy`` on a END_STEP_M grid round it where the Husky can stand.

    ``standable`` facing ``toward`` (the course's other end), and for a ``start`` also
    ``clear_ahead``.
    """
    terrain = course_terrain(kind, seed)
    n = int(END_MAX_SHIFT_M / END_STEP_M)
    offsets = sorted(((i * END_STEP_M, j * END_STEP_M) for i in range(-n, n + 1)
                      for j in range(-n, n + 1)), key=lambda o: (math.hypot(*o), o))
    for dx, dy in offsets:
        point = (xy[0] + dx, xy[1] + dy)
        yaw = math.atan2(toward[1] - point[1], toward[0] - point[0])
        if (math.hypot(dx, dy) <= END_MAX_SHIFT_M and standable(terrain, point, yaw)
                and (not start or clear_ahead(terrain, point, yaw))):
            return point
    raise UserError(f'no standable ground within {END_MAX_SHIFT_M:g} m of {xy} on {kind} '
                    f'seed {seed}')


def campaign_jobs(courses: int, variants: tuple[str, ...], sensing: str,
                  localizer: bool = False, kinds: str = 'default',
                  only: Optional[tuple[int, ...]] = None) -> list[Job]:
    """The runs in order, course by course; ``both``: noise on, plus ``planner`` without.

    ``localizer``: plus ``planner`` with the localiser stand-in (sensing as the first runs);
    ``kinds``: the course set (``COURSE_SETS``); ``only``: these course indices (None: all).
    """
    if courses < 1:
        raise UserError('--pairs (courses) must be at least 1')
    if only is not None and (not only or not all(0 <= i < courses for i in only)):
        raise UserError(f'--courses must name courses 0..{courses - 1}, got '
                        f'{",".join(map(str, only)) or "none"}')
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown or not variants:
        raise UserError(f'unknown variant(s) {", ".join(unknown) or "(none given)"}; '
                        f'choose from {", ".join(VARIANTS)}')
    if sensing not in SENSING:
        raise UserError(f'--sensing must be one of {", ".join(SENSING)}, not {sensing!r}')
    jobs = []
    for index in range(courses):
        if only is not None and index not in only:
            continue
        c = course(index, kinds)
        jobs += [Job(c, v, sensing != 'off') for v in variants]
        if sensing == 'both' and 'planner' in variants:
            jobs.append(Job(c, 'planner', False))
        if localizer and 'planner' in variants:
            jobs.append(Job(c, 'planner', sensing != 'off', True))
    return jobs


def sim_run_for(job: Job, terrain_path: str, timeout_s: float, log_dir: str,
                domain_id: int):
    """The ``SimRun`` of ``job`` on ROS domain ``domain_id``."""
    from uneven_planner.ros.sim_run import SimRun
    planner, use_stability, overrides = VARIANTS[job.variant]
    noise = {'noise_seed': job.course.index} if job.sensing else NOISE_OFF
    return SimRun(terrain_file=terrain_path, start=job.course.start, goal=job.course.goal,
                  timeout_s=timeout_s, use_stability=use_stability,
                  planner_overrides=dict(overrides), sim_overrides=dict(noise),
                  log_dir=log_dir, planner=planner, ros_domain_id=domain_id,
                  localizer=job.localizer)


def run_job(job: Job, out_dir: str, timeout_s: float, domain_id: int) -> dict:
    """Run one job in the sim (this process) and return its report."""
    from uneven_planner.ros.sim_run import run_sim
    return run_sim(sim_run_for(job, _terrain_path(out_dir, job.course), timeout_s,
                               os.path.join(out_dir, 'logs', job.key), domain_id))


Runner = Callable[[Job, str, float, int], dict]


def _terrain_path(out_dir: str, c: Course) -> str:
    return os.path.join(out_dir, 'terrains', f'{c.kind}_{c.seed}.npz')


def _report_path(out_dir: str, job: Job) -> str:
    return os.path.join(out_dir, 'runs', job.key + '.json')


def execute(job: Job, out_dir: str, timeout_s: float, domain_id: int,
            runner: Runner = run_job) -> tuple[dict, float]:
    """Run ``job`` and write its report and picture; returns (row, wall seconds).

    A run that raises (the nodes did not come up, say) gives a row with outcome ``error`` and
    writes no report, so that a resumed campaign tries it again.
    """
    wall0 = time.monotonic()
    try:
        report = runner(job, out_dir, timeout_s, domain_id)
    except (UserError, OSError, RuntimeError) as exc:
        return row_of(job, {'outcome': 'error', 'planner_message': str(exc)}), \
            time.monotonic() - wall0
    report['straight_m'] = job.course.straight_m
    report['run_wall_s'] = time.monotonic() - wall0
    with open(_report_path(out_dir, job), 'w', encoding='utf-8') as handle:
        json.dump(report, handle, allow_nan=False)
    if report.get('executed', {}).get('t'):
        plot_course(report, _terrain_path(out_dir, job.course),
                    os.path.join(out_dir, 'runs', job.key + '.png'))
    return row_of(job, report), report['run_wall_s']


def row_of(job: Job, report: dict) -> dict:
    """The campaign's row of one run's report."""
    row = {'key': job.key, 'course': job.course.name, 'kind': job.course.kind,
           'seed': job.course.seed, 'variant': job.variant, 'label': job.label,
           'sensing': 'on' if job.sensing else 'off', 'straight_m': job.course.straight_m,
           'picture': f'runs/{job.key}.png'}
    row.update({k: report.get(k) for k in ROW_KEYS})
    row['reached'] = bool(row['reached'])
    row['tipped'] = bool(row['tipped'])
    row['struck'] = bool((row['chassis_contact_s'] or 0.0) > 0.0)
    latency = report.get('replan_latency_ms') or {}
    row['replan_latency_p50_ms'] = latency.get('p50')
    row['replan_latency_p95_ms'] = latency.get('p95')
    row['replan_latencies_ms'] = list(report.get('replan_latencies_ms', []))
    return row


def _pool_init(domains) -> None:
    global _DOMAIN
    _DOMAIN = domains.get()


def _pool_execute(job: Job, out_dir: str, timeout_s: float, runner: Runner):
    return execute(job, out_dir, timeout_s, _DOMAIN, runner)


def _duration(seconds: float) -> str:
    minutes = int(round(seconds / 60.0))
    if seconds < 60.0:
        return f'{seconds:.0f} s'
    return f'{minutes // 60} h {minutes % 60} min' if minutes >= 60 else f'{minutes} min'


def progress_line(done: int, total: int, row: dict, wall_s: Optional[float],
                  left_s: Optional[float]) -> str:
    """One line per finished run: outcome, sim and wall time, estimated time left."""
    head = f'[{done}/{total}] {row["course"]} {row["label"]}: {row["outcome"]}'
    if wall_s is None:
        return head + ' (reused)'
    sim = f'{row["time_s"]:.1f} s sim, ' if row.get('time_s') is not None else ''
    left = 'done' if done == total else (f'~{_duration(left_s)} left' if left_s is not None
                                         else 'time left unknown')
    return f'{head} {sim}{wall_s:.0f} s wall; {left}'


def run_campaign(out_dir: str, courses: int = DEFAULT_COURSES,
                 variants: tuple[str, ...] = tuple(VARIANTS), sensing: str = 'both',
                 jobs: int = 1, timeout_s: float = 120.0, domain_base: int = DOMAIN_BASE,
                 runner: Runner = run_job, stream: IO[str] = sys.stdout,
                 command: str = '', localizer: bool = False, kinds: str = 'default',
                 only: Optional[tuple[int, ...]] = None) -> dict:
    """Run (or resume) the campaign; returns rows, summaries, tables (and writes the files).

    ``only``: the course indices to run (None: all ``courses``).
    """
    plan = campaign_jobs(courses, variants, sensing, localizer, kinds, only)
    if jobs < 1:
        raise UserError('--jobs must be at least 1')
    if not 0 <= domain_base <= 232 - jobs:
        raise UserError(f'ROS domains {domain_base}..{domain_base + jobs - 1} are not all '
                        'in 0..232')
    check_free(range(domain_base, domain_base + jobs))  # another campaign there: say so now
    for sub in ('runs', 'terrains', 'logs'):
        os.makedirs(os.path.join(out_dir, sub), exist_ok=True)
    for c in {job.course for job in plan}:
        if not os.path.exists(_terrain_path(out_dir, c)):
            save_terrain(_terrain_path(out_dir, c), course_terrain(c.kind, c.seed))
    rows: dict[str, dict] = {}
    todo = []
    for job in plan:
        if os.path.exists(_report_path(out_dir, job)):
            with open(_report_path(out_dir, job), encoding='utf-8') as handle:
                rows[job.key] = row_of(job, json.load(handle))
            print(progress_line(len(rows), len(plan), rows[job.key], None, None), file=stream,
                  flush=True)
        else:
            todo.append(job)
    start = time.monotonic()

    def finished(job: Job, row: dict, wall_s: float) -> None:
        rows[job.key] = row
        ran = len(rows) - (len(plan) - len(todo))
        left = (time.monotonic() - start) / ran * (len(plan) - len(rows))
        print(progress_line(len(rows), len(plan), row, wall_s, left), file=stream, flush=True)

    if jobs == 1:
        for job in todo:
            finished(job, *execute(job, out_dir, timeout_s, domain_base, runner))
    elif todo:
        context = multiprocessing.get_context('spawn')
        domains = context.Queue()
        for slot in range(jobs):
            domains.put(domain_base + slot)
        with ProcessPoolExecutor(jobs, mp_context=context, initializer=_pool_init,
                                 initargs=(domains,)) as pool:
            futures = {pool.submit(_pool_execute, job, out_dir, timeout_s, runner): job
                       for job in todo}
            for future in as_completed(futures):
                finished(futures[future], *future.result())
    ordered = [rows[job.key] for job in plan]
    return write_results(out_dir, ordered, command)


def labels_of(rows: list[dict]) -> list[str]:
    """The variants (labels) in the order they first appear."""
    return list(dict.fromkeys(r['label'] for r in rows))


def _mean(values) -> Optional[float]:
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def summarize(rows: list[dict]) -> dict:
    """Per variant: goals reached, success rate, tipped, struck, worst margins, speed, latency.

    ``mean_true_final_distance_m``: the mean distance from the true final pose to the goal
    (the runs that report one), where drifting odometry shows against a localiser.

    ``struck``: runs with the chassis (belly or bumper) on the ground at any time.

    ``mean_min_tipover_common_deg`` averages the worst-case margin over the courses every
    variant completed (reached), the fair comparison; ``mean_min_tipover_deg`` over all runs.
    """
    labels = labels_of(rows)
    by_course: dict[str, dict] = {}
    for r in rows:
        by_course.setdefault(r['course'], {})[r['label']] = r
    common = {c for c, runs in by_course.items()
              if all(lab in runs and runs[lab]['reached'] for lab in labels)}
    summary = {}
    for lab in labels:
        mine = [r for r in rows if r['label'] == lab]
        reached = sum(r['reached'] for r in mine)
        summary[lab] = {
            'runs': len(mine),
            'reached': reached,
            'success_rate': reached / len(mine),
            'tipped': sum(r['tipped'] for r in mine),
            'struck': sum(r['struck'] for r in mine),
            'errors': sum(r['outcome'] == 'error' for r in mine),
            'mean_min_tipover_deg': _mean(r['min_tipover_angle_deg'] for r in mine),
            'mean_min_tipover_common_deg': _mean(r['min_tipover_angle_deg'] for r in mine
                                                 if r['course'] in common),
            'common_courses': len(common),
            'mean_speed_mps': _mean(r['mean_speed_mps'] for r in mine),
            'mean_true_final_distance_m': _mean(
                d for d in (r.get('true_final_distance_m') for r in mine)
                if d is not None and math.isfinite(d)),
            'replan_latency_ms': percentiles(ms for r in mine for ms in r['replan_latencies_ms']),
        }
    return summary


def kind_table(rows: list[dict]) -> dict:
    """Per terrain kind and variant: runs, goals reached, tipped, struck, mean worst margin."""
    table: dict[str, dict] = {}
    for kind in dict.fromkeys(r['kind'] for r in rows):
        table[kind] = {}
        for lab in labels_of(rows):
            mine = [r for r in rows if r['kind'] == kind and r['label'] == lab]
            if mine:
                table[kind][lab] = {
                    'runs': len(mine), 'reached': sum(r['reached'] for r in mine),
                    'tipped': sum(r['tipped'] for r in mine),
                    'struck': sum(r['struck'] for r in mine),
                    'mean_min_tipover_deg': _mean(r['min_tipover_angle_deg'] for r in mine)}
    return table


def _num(value, digits: int = 1) -> str:
    return 'n/a' if value is None else f'{value:.{digits}f}'


def markdown(rows: list[dict], summary: dict, kinds: dict, command: str = '') -> str:
    """The campaign report: totals per variant, per kind and variant, every failure."""
    lines = ['# Closed-loop campaign', '']
    if command:
        lines += ['Command:', '', f'    {command}', '']
    courses = len({r['course'] for r in rows})
    lines += [f'{courses} courses, {len(rows)} runs.', '', '## Per variant', '',
              '| variant | reached / runs | success | tipped | chassis struck | mean worst '
              'margin, all runs (deg) | same, courses all reached (deg) | mean speed (m/s) | '
              'replan p50 / p95 (ms) | mean true final distance (m) |',
              '|---|---|---|---|---|---|---|---|---|---|']
    for lab, s in summary.items():
        lat = s['replan_latency_ms']
        lines.append(f'| {lab} | {s["reached"]} / {s["runs"]} | {100 * s["success_rate"]:.0f} % '
                     f'| {s["tipped"]} | {s["struck"]} | {_num(s["mean_min_tipover_deg"])} | '
                     f'{_num(s["mean_min_tipover_common_deg"])} ({s["common_courses"]}) | '
                     f'{_num(s["mean_speed_mps"], 2)} | {_num(lat["p50"], 0)} / '
                     f'{_num(lat["p95"], 0)} | {_num(s["mean_true_final_distance_m"], 2)} |')
    labels = list(summary)
    lines += ['', '## Per terrain kind (reached / runs, mean worst margin in deg)', '',
              '| kind | ' + ' | '.join(labels) + ' |', '|---|' + '---|' * len(labels)]
    for kind, cells in kinds.items():
        lines.append(f'| {kind} | ' + ' | '.join(
            f'{cells[lab]["reached"]} / {cells[lab]["runs"]}, '
            f'{_num(cells[lab]["mean_min_tipover_deg"])}' if lab in cells else '-'
            for lab in labels) + ' |')
    failures = [r for r in rows if not r['reached']]
    lines += ['', f'## Failures ({len(failures)})', '']
    for r in failures:
        message = (r.get('planner_message') or '').replace('\n', ' ').replace('|', '/')
        lines.append(f'- {r["course"]} {r["label"]}: **{r["outcome"]}**'
                     + (f' ({message})' if message else '')
                     + ('' if r['outcome'] == 'error' else f' [picture]({r["picture"]})'))
    if not failures:
        lines.append('None.')
    return '\n'.join(lines) + '\n'


def write_results(out_dir: str, rows: list[dict], command: str = '') -> dict:
    """Write closed_loop.json, closed_loop.md, kind_*.png and margins.png; returns the json."""
    summary = summarize(rows)
    kinds = kind_table(rows)
    text = markdown(rows, summary, kinds, command)
    payload = {'command': command, 'rows': rows, 'summary': summary, 'by_kind': kinds,
               'table': text}
    with open(os.path.join(out_dir, 'closed_loop.json'), 'w', encoding='utf-8') as handle:
        json.dump(payload, handle, indent=1, allow_nan=False)
    with open(os.path.join(out_dir, 'closed_loop.md'), 'w', encoding='utf-8') as handle:
        handle.write(text)
    plot_margins(rows, os.path.join(out_dir, 'margins.png'))
    for kind in kinds:
        first = min((r for r in rows if r['kind'] == kind), key=lambda r: r['course'])['course']
        plot_kind(out_dir, [r for r in rows if r['course'] == first],
                  os.path.join(out_dir, f'kind_{kind}.png'))
    return payload


def plot_margins(rows: list[dict], path: str) -> None:
    """Box plot of the worst-case tip-over margin of every run, one box per variant."""
    from uneven_planner.experiments.plots import _pyplot
    plt = _pyplot()
    labels = labels_of(rows)
    values = [[r['min_tipover_angle_deg'] for r in rows
               if r['label'] == lab and r['min_tipover_angle_deg'] is not None]
              for lab in labels]
    fig, ax = plt.subplots(figsize=(1.6 * len(labels) + 2.5, 4.2))
    ax.boxplot([v or [np.nan] for v in values], whis=(0, 100), tick_labels=labels)
    ax.plot(range(1, len(labels) + 1), [np.mean(v) if v else np.nan for v in values], 'D',
            color='tab:red', label='mean')
    ax.set_ylabel('worst-case tip-over margin of a run (deg)')
    ax.set_title(f'{len({r["course"] for r in rows})} courses (higher is safer)')
    ax.legend(fontsize=8)
    ax.grid(True, axis='y', alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run_events(report: dict) -> tuple[np.ndarray, np.ndarray]:
    """Return where a run's chassis struck and where it tipped over: (K, 2) and (0 or 1, 2).

    A strike is drawn where each spell of chassis contact began (``chassis_strikes_s``, the
    executed sample nearest in time; reports written before 2026-12-22 carry no such key and
    show none), a tip-over at the last executed pose (the simulator ends the run there).
    """
    ex = report['executed']
    t = np.asarray(ex['t'], dtype=float)
    xy = np.column_stack([ex['x'], ex['y']]).astype(float).reshape(-1, 2)
    begins = np.asarray(report.get('chassis_strikes_s', []), dtype=float)
    if not len(t) or not len(begins):
        strikes = np.zeros((0, 2))
    else:
        strikes = xy[np.abs(t[None, :] - begins[:, None]).argmin(axis=1)]
    return strikes, xy[-1:] if report['outcome'] == 'tipped' and len(t) else np.zeros((0, 2))


def plot_kind(out_dir: str, rows: list[dict], path: str) -> None:
    """One course, every variant: paths, strikes and tip-overs on the terrain; margins."""
    from uneven_planner.experiments.plots import _pyplot, draw_terrain
    plt = _pyplot()
    reports = {}
    for r in rows:
        report_path = os.path.join(out_dir, 'runs', r['key'] + '.json')
        if os.path.exists(report_path):
            with open(report_path, encoding='utf-8') as handle:
                reports[r['label']] = json.load(handle)
    if not reports:
        return
    first = next(iter(reports.values()))
    ends = np.array([first['start'][:2], first['goal']])
    center = ends.mean(axis=0)
    radius = 0.5 * float(np.ptp(ends, axis=0).max()) + 4.0
    fig = plt.figure(figsize=(7.5, 9.5))
    top = fig.add_axes([0.1, 0.33, 0.85, 0.62])
    terrain = os.path.join(out_dir, 'terrains', f'{rows[0]["kind"]}_{rows[0]["seed"]}.npz')
    draw_terrain(top, load_terrain(terrain), center, radius)
    bottom = fig.add_axes([0.1, 0.06, 0.85, 0.2])
    marked = set()
    for i, (lab, report) in enumerate(reports.items()):
        ex = report['executed']
        color = f'C{i}'
        top.plot(ex['x'], ex['y'], '-', color=color, lw=1.8, label=f'{lab}: {report["outcome"]}')
        strikes, tip = run_events(report)
        for points, marker, what in ((strikes, 'v', 'chassis strike'),
                                     (tip, 'X', 'tipped over')):
            if len(points):
                top.plot(points[:, 0], points[:, 1], marker, ms=10, color=color, mec='k',
                         ls='none', label=None if what in marked else what)
                marked.add(what)
        t = np.asarray(ex['t'], dtype=float)
        bottom.plot(t - (t[0] if len(t) else 0.0), ex['tipover_min_deg'], '-', color=color,
                    lw=1.0, label=lab)
    top.plot(*first['start'][:2], 'o', ms=9, mfc='white', mec='k', label='start')
    top.plot(*first['goal'], '*', ms=14, mfc='gold', mec='k', label='goal')
    top.set_xlim(center[0] - radius, center[0] + radius)
    top.set_ylim(center[1] - radius, center[1] + radius)
    top.set_aspect('equal')
    top.legend(loc='upper right', fontsize=7, framealpha=0.85)
    top.set_title(f'{rows[0]["course"]}: executed paths of every variant')
    bottom.set_xlabel('t since the goal was sent (s, sim time)')
    bottom.set_ylabel('tip-over margin (deg)')
    bottom.grid(True, alpha=0.3)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_course(report: dict, terrain_path: str, path: str) -> None:
    """Write a course's picture: plans over the terrain, then speed and margin along the run."""
    from uneven_planner.experiments.plots import _pyplot, draw_margin, draw_run
    plt = _pyplot()
    grid = load_terrain(terrain_path)
    ex = report['executed']
    t = np.asarray(ex['t'], dtype=float)
    x, y = np.asarray(ex['x']), np.asarray(ex['y'])
    ends = np.array([report['start'][:2], report['goal']])
    center = ends.mean(axis=0)
    radius = 0.5 * float(np.ptp(ends, axis=0).max()) + 4.0
    fig = plt.figure(figsize=(7.5, 10.0))
    top = fig.add_axes([0.1, 0.42, 0.85, 0.53])
    draw_run(top, grid, report, center, radius)
    top.legend(loc='upper right', fontsize=7, framealpha=0.85)
    top.set_title(f'{os.path.basename(path)[:-4]}: {report["outcome"]} in '
                  f'{report["time_s"]:.0f} s, {report["mean_speed_mps"]:.2f} m/s mean, '
                  f'{report["replans_per_s"]:.1f} replans/s')
    since = t - (t[0] if len(t) else 0.0)
    speed = fig.add_axes([0.1, 0.24, 0.85, 0.13])
    if len(t) > 1:
        vx = np.gradient(x, t)
        vy = np.gradient(y, t)
        speed.plot(since, np.hypot(vx, vy), 'b-', lw=1.0)
    speed.set_ylabel('speed (m/s)')
    speed.grid(True, alpha=0.3)
    draw_margin(fig.add_axes([0.1, 0.06, 0.85, 0.13], sharex=speed), since, ex)
    fig.savefig(path, dpi=100)
    plt.close(fig)
