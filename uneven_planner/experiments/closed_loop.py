"""Closed-loop campaign (``experiment closed-loop``): ``sim`` runs on generated hazard terrains.

Each terrain (``hazard`` with seeds 0..N-1: a hill or a pit midway between start (-5, 0) and
goal (5, 0), 10 m apart, beyond one 7 m patch) is run with and without the stability cost.
"""

from __future__ import annotations

import os

from uneven_planner.core.terrain_file import save_terrain
from uneven_planner.nav.stats import percentiles
from uneven_planner.ros.sim_run import run_sim, SimRun
from uneven_planner.sim.terrains import HAZARD_GOAL, HAZARD_START, make_terrain

ROW_KEYS = ('reached', 'tipped', 'final_distance_m', 'time_s', 'min_tipover_angle_deg',
            'max_abs_roll_deg', 'max_abs_pitch_deg', 'replan_latency_ms', 'cmd_vel_rate_hz',
            'replans', 'replan_latencies_ms')


def run_campaign(out_dir: str, terrains: int = 6, timeout_s: float = 180.0) -> dict:
    """Run every terrain with and without c_s; returns the rows and a Markdown table."""
    rows = []
    for seed in range(terrains):
        path = os.path.join(out_dir, f'hazard_{seed}.npz')
        save_terrain(path, make_terrain('hazard', seed))
        for use_stability in (True, False):
            label = f'hazard_{seed}_{"stability" if use_stability else "no_stability"}'
            report = run_sim(SimRun(terrain_file=path, start=(*HAZARD_START, 0.0),
                                    goal=HAZARD_GOAL, timeout_s=timeout_s,
                                    use_stability=use_stability,
                                    log_dir=os.path.join(out_dir, 'logs', label)))
            row = {'terrain': f'hazard seed {seed}', 'use_stability': use_stability}
            row.update({k: report[k] for k in ROW_KEYS})
            rows.append(row)
    pooled = percentiles(ms for row in rows for ms in row['replan_latencies_ms'])
    count = sum(len(row['replan_latencies_ms']) for row in rows)
    table = markdown_table(rows) + (
        f'\n\nAll {count} replans of the campaign: latency p50 {pooled["p50"]:.0f} ms, '
        f'p95 {pooled["p95"]:.0f} ms, max {pooled["max"]:.0f} ms.' if count else '')
    return {'rows': rows, 'replan_latency_ms': pooled, 'table': table}


def markdown_table(rows: list[dict]) -> str:
    """The campaign as a Markdown table, one line per run."""
    lines = ['| terrain | c_s | reached | tipped | final dist (m) | time (s) | worst tip-over '
             '(deg) | max roll (deg) | max pitch (deg) | replan p95 (ms) | cmd_vel (Hz) |',
             '|---|---|---|---|---|---|---|---|---|---|---|']

    def num(value, digits=1):
        return 'n/a' if value is None else f'{value:.{digits}f}'

    for r in rows:
        lines.append(
            f'| {r["terrain"]} | {"yes" if r["use_stability"] else "no"} | {r["reached"]} | '
            f'{r["tipped"]} | {num(r["final_distance_m"], 2)} | {num(r["time_s"])} | '
            f'{num(r["min_tipover_angle_deg"])} | {num(r["max_abs_roll_deg"])} | '
            f'{num(r["max_abs_pitch_deg"])} | {num(r["replan_latency_ms"]["p95"], 0)} | '
            f'{num(r["cmd_vel_rate_hz"])} |')
    return '\n'.join(lines)
