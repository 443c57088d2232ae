"""Closed-loop campaign (``experiment closed-loop``): ``sim`` runs over courses of 10-30 m.

Course i runs on a generated terrain of kind ``KINDS[i % 5]`` (the smooth kinds: hills,
ditch, ridge, slope, hazard), seed i // 5, 40 m across, from a start to a goal
``course_length(i)`` metres apart (10 to 30 m: several patches) along a seeded direction
through the middle, the robot facing the goal. Each run's report is written to
``OUT/courses/NAME.json`` with its picture (plans over the terrain, speed and margins along
the run) as ``NAME.png``; a report already there is reused, so an interrupted campaign
resumes where it stopped. The summary gives the issue's figures: goals reached, tipped, mean
speed, replans per second and the pooled replan latency.
"""

from __future__ import annotations

import json
import math
import os

import numpy as np

from uneven_planner.core.terrain_file import load_terrain, save_terrain
from uneven_planner.nav.stats import percentiles
from uneven_planner.ros.sim_run import run_sim, SimRun
from uneven_planner.sim.terrains import KINDS, make_terrain

TERRAIN_SIZE = 40.0
ROW_KEYS = ('outcome', 'reached', 'tipped', 'final_distance_m', 'time_s', 'path_length_m',
            'mean_speed_mps', 'replans', 'replans_per_s', 'min_tipover_angle_deg',
            'max_abs_roll_deg', 'max_abs_pitch_deg', 'replan_latency_ms', 'cmd_vel_rate_hz',
            'replan_latencies_ms', 'straight_m')


def course_length(index: int) -> float:
    """Return the start-goal distance of course ``index``: 10, 20, 30, 15, 25 m, repeated."""
    return (10.0, 20.0, 30.0, 15.0, 25.0)[index % 5]


def course(index: int) -> tuple[str, int, tuple[float, float, float], tuple[float, float]]:
    """Return (kind, seed, start x, y, yaw, goal x, y) of course ``index``."""
    kind, seed = KINDS[index % len(KINDS)], index // len(KINDS)
    rng = np.random.default_rng([index, 9])
    angle = float(rng.uniform(-math.pi, math.pi))
    half = 0.5 * course_length(index)
    direction = np.array([math.cos(angle), math.sin(angle)])
    # Keep both ends 2.5 m inside the terrain: clip the course along its direction.
    limit = 0.5 * TERRAIN_SIZE - 2.5
    half = min(half, limit / max(abs(direction[0]), abs(direction[1])))
    start, goal = -half * direction, half * direction
    return kind, seed, (float(start[0]), float(start[1]), angle), (float(goal[0]),
                                                                   float(goal[1]))


def run_campaign(out_dir: str, courses: int = 5, timeout_s: float = 120.0) -> dict:
    """Run (or resume) ``courses`` courses; returns the rows, the summary and a table."""
    folder = os.path.join(out_dir, 'courses')
    os.makedirs(folder, exist_ok=True)
    rows = []
    for index in range(courses):
        kind, seed, start, goal = course(index)
        name = f'{index:02d}_{kind}_{seed}'
        report_path = os.path.join(folder, name + '.json')
        terrain_path = os.path.join(folder, f'{kind}_{seed}.npz')
        if not os.path.exists(terrain_path):
            save_terrain(terrain_path, make_terrain(kind, seed, size=TERRAIN_SIZE))
        if os.path.exists(report_path):
            with open(report_path, encoding='utf-8') as handle:
                report = json.load(handle)
        else:
            report = run_sim(SimRun(terrain_file=terrain_path, start=start, goal=goal,
                                    timeout_s=timeout_s,
                                    log_dir=os.path.join(out_dir, 'logs', name)))
            report['straight_m'] = float(np.hypot(goal[0] - start[0], goal[1] - start[1]))
            with open(report_path, 'w', encoding='utf-8') as handle:
                json.dump(report, handle, allow_nan=False)
            plot_course(report, terrain_path, os.path.join(folder, name + '.png'))
        row = {'course': name, 'terrain': f'{kind} seed {seed}'}
        row.update({k: report.get(k) for k in ROW_KEYS})
        rows.append(row)
    summary = summarize(rows)
    return {'rows': rows, 'summary': summary, 'table': markdown_table(rows, summary)}


def summarize(rows: list[dict]) -> dict:
    """Return the campaign's figures: counts, worst speed / rate, pooled latency."""
    pooled = percentiles(ms for row in rows for ms in row['replan_latencies_ms'])
    return {
        'courses': len(rows),
        'reached': sum(bool(r['reached']) for r in rows),
        'tipped': sum(bool(r['tipped']) for r in rows),
        'min_mean_speed_mps': min((r['mean_speed_mps'] for r in rows), default=None),
        'min_replans_per_s': min((r['replans_per_s'] for r in rows), default=None),
        'max_path_ratio': max((r['path_length_m'] / r['straight_m'] for r in rows
                               if r['straight_m']), default=None),
        'replan_latency_ms': pooled,
    }


def markdown_table(rows: list[dict], summary: dict) -> str:
    """The campaign as a Markdown table, one line per course, then the summary."""
    lines = ['| course | terrain | straight (m) | outcome | time (s) | path (m) | mean speed '
             '(m/s) | replans/s | worst tip-over (deg) | replan p95 (ms) |',
             '|---|---|---|---|---|---|---|---|---|---|']

    def num(value, digits=1):
        return 'n/a' if value is None else f'{value:.{digits}f}'

    for r in rows:
        lines.append(
            f'| {r["course"]} | {r["terrain"]} | {num(r["straight_m"])} | {r["outcome"]} | '
            f'{num(r["time_s"])} | {num(r["path_length_m"])} | {num(r["mean_speed_mps"], 2)} | '
            f'{num(r["replans_per_s"], 2)} | {num(r["min_tipover_angle_deg"])} | '
            f'{num(r["replan_latency_ms"]["p95"], 0)} |')
    lat = summary['replan_latency_ms']
    lines.append('')
    lines.append(f'{summary["reached"]} of {summary["courses"]} goals reached, '
                 f'{summary["tipped"]} tipped; slowest mean speed '
                 f'{num(summary["min_mean_speed_mps"], 2)} m/s, fewest replans '
                 f'{num(summary["min_replans_per_s"], 2)}/s, longest path '
                 f'{num(summary["max_path_ratio"], 2)}x the straight line; all replans: '
                 f'latency p50 {num(lat["p50"], 0)} ms, p95 {num(lat["p95"], 0)} ms, max '
                 f'{num(lat["max"], 0)} ms.')
    return '\n'.join(lines)


def plot_course(report: dict, terrain_path: str, path: str) -> None:
    """Write a course's picture: plans over the terrain, then speed and margin along the run."""
    from uneven_planner.plots import _pyplot, draw_margin, draw_run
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
