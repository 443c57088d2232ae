"""Predicted body clearance against PyBullet's chassis contact (``experiment clearance``).

On the steep and rough kinds with features under the belly (``KINDS``), the Husky is dropped
braked at ``samples`` random poses per kind within ``SPREAD`` m of the hazard and left to
settle; PyBullet says whether any link but a wheel touches the ground (a chassis strike).
At the settled (x, y, yaw) the planner's pose model, on the planner's terrain fit of the
patch, predicts z, roll and pitch; from that pose the underside's clearance
(``core.clearance``) is measured over two grounds: the terrain file itself (what a dense map
shows, the gate's map term) and the fit alone. The settled pose's own clearance over the
file checks the geometry (the URDF box against PyBullet's contact). A drop that rolls the
Husky over (settled beyond 45 deg of roll or pitch, on a steep flank) is counted and left
out: its contact is not the belly's. The report bins the
predicted clearance and gives PyBullet's contact rate per bin, per kind and overall, and
``clearance.png`` the clearance of every sample by contact.
"""

from __future__ import annotations

import os
from typing import Sequence

import numpy as np

from uneven_planner.core import pose as pose_model
from uneven_planner.core.clearance import body_clearance
from uneven_planner.core.patch import fit_patch
from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.horizon_config import RecedingHorizonConfig
from uneven_planner.sim.terrains import make_terrain
from uneven_planner.sim.world import HuskyWorld

KINDS = ('boulders', 'steep_ridge', 'trench', 'dropoff', 'rocks', 'bumpy')
SPREAD = 4.0  # m: poses within this of the origin, where each steep kind's hazard lies
SIZE = 16.0  # m, the terrain's side
BINS = (-np.inf, 0.0, 0.02, 0.05, 0.08, np.inf)  # m, edges of the predicted-clearance bins
GATE = RecedingHorizonConfig().min_body_clearance_m
GROUNDS = ('map', 'fit', 'settled')
TIPPED_RAD = np.radians(45.0)  # settled beyond this roll or pitch: it rolled over, left out


def _one(x: np.ndarray, y: np.ndarray, yaw: float, z: float, roll: float, pitch: float,
         ground, vehicle: Vehicle) -> float:
    return float(body_clearance(np.array([x]), np.array([y]), np.array([yaw]), np.array([z]),
                                np.array([roll]), np.array([pitch]), ground, vehicle)[0])


def sample_kind(kind: str, samples: int, seed: int, vehicle: Vehicle = Vehicle()) -> list[dict]:
    """Settle the Husky at ``samples`` poses on ``kind`` (seed ``seed``); one record each."""
    grid = make_terrain(kind, seed, size=SIZE)
    rng = np.random.default_rng([seed, KINDS.index(kind)])

    def exact(xy: np.ndarray) -> np.ndarray:
        return np.asarray(grid.height_at(xy[:, 0], xy[:, 1]), dtype=float)

    records = []
    with HuskyWorld(grid) as world:
        for _ in range(samples):
            x, y = rng.uniform(-SPREAD, SPREAD, size=2)
            sim = world.settle(float(x), float(y), float(rng.uniform(-np.pi, np.pi)))
            contact = bool(world.chassis_touches_ground())
            fitted = fit_patch(grid, (sim.x, sim.y))
            surface = pose_model.terrain_grid(fitted, table_dtype=np.float32)
            p = pose_model.predict_pose(surface, vehicle, sim.x, sim.y, sim.yaw)
            predicted = (sim.x, sim.y, sim.yaw, float(p.z), float(p.roll), float(p.pitch))

            def fit(xy: np.ndarray) -> np.ndarray:
                return np.asarray(pose_model.surface(surface, xy[:, 0], xy[:, 1])[0])

            tipped = max(abs(sim.roll), abs(sim.pitch)) > TIPPED_RAD
            records.append({
                'kind': kind, 'x': sim.x, 'y': sim.y, 'yaw': sim.yaw, 'contact': contact,
                'tipped': bool(tipped), 'settled_roll_deg': float(np.degrees(sim.roll)),
                'settled_pitch_deg': float(np.degrees(sim.pitch)),
                'map': _one(*predicted, exact, vehicle),
                'fit': _one(*predicted, fit, vehicle),
                'settled': _one(sim.x, sim.y, sim.yaw, sim.z, sim.roll, sim.pitch, exact,
                                vehicle)})
    return records


def bin_table(records: Sequence[dict], ground: str) -> list[dict]:
    """Per bin of clearance over ``ground``: samples, of them in contact, the contact rate.

    An open end of a bin is None (JSON has no infinity).
    """
    rows = []
    for lo, hi in zip(BINS[:-1], BINS[1:]):
        mine = [r for r in records if lo <= r[ground] < hi]
        hits = sum(r['contact'] for r in mine)
        rows.append({'from_m': lo if np.isfinite(lo) else None,
                     'to_m': hi if np.isfinite(hi) else None, 'samples': len(mine),
                     'contact': hits,
                     'rate': hits / len(mine) if mine else None})
    return rows


def _edge(value: float) -> str:
    return '-inf' if value == -np.inf else 'inf' if value == np.inf else f'{100 * value:g}'


def run_clearance(out_dir: str, samples: int, seed: int) -> tuple[dict, str]:
    """Sample every kind; return the JSON payload and the printable tables."""
    every = [r for kind in KINDS for r in sample_kind(kind, samples, seed)]
    records = [r for r in every if not r['tipped']]
    missed = {ground: {f'{100 * limit:g}_cm': sum(r['contact'] and r[ground] >= limit
                                                  for r in records)
                       for limit in (0.0, 0.02, GATE)} for ground in GROUNDS}
    refused = {ground: sum(not r['contact'] and r[ground] < GATE for r in records)
               for ground in GROUNDS}
    payload = {'seed': seed, 'samples_per_kind': samples, 'kinds': list(KINDS),
               'records': every, 'rolled_over': len(every) - len(records), 'gate_m': GATE,
               'bins': {ground: bin_table(records, ground) for ground in GROUNDS},
               'contact': sum(r['contact'] for r in records), 'missed': missed,
               'refused_without_contact': refused}
    lines = [f'body clearance vs PyBullet chassis contact: {len(records)} settled poses, '
             f'{payload["contact"]} in contact (seed {seed}; {payload["rolled_over"]} more '
             'rolled over while settling, left out)', '',
             '| clearance (cm) | ' + ' | '.join(f'{g}: contact / samples' for g in GROUNDS)
             + ' |', '|---|' + '---|' * len(GROUNDS)]
    for i, (lo, hi) in enumerate(zip(BINS[:-1], BINS[1:])):
        cells = [payload['bins'][g][i] for g in GROUNDS]
        lines.append(f'| [{_edge(lo)}, {_edge(hi)}) | '
                     + ' | '.join(f'{c["contact"]} / {c["samples"]}' for c in cells) + ' |')
    lines += ['', 'contact with clearance at or above the limit (missed by a gate there), '
              f'and no contact below the {100 * GATE:g} cm gate (refused for nothing):']
    for ground in GROUNDS:
        limits = ', '.join(f'{k.replace("_", " ")}: {v}' for k, v in missed[ground].items())
        lines.append(f'  {ground}: {limits}; refused without contact: {refused[ground]}')
    payload['plot'] = _plot(records, os.path.join(out_dir, 'clearance.png'))
    return payload, '\n'.join(lines)


def _plot(records: Sequence[dict], path: str) -> str:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(GROUNDS), figsize=(5 * len(GROUNDS), 4.2), sharey=True)
    rng = np.random.default_rng(0)
    for ax, ground in zip(axes, GROUNDS):
        for i, kind in enumerate(KINDS):
            mine = [r for r in records if r['kind'] == kind]
            for contact, colour in ((False, 'tab:blue'), (True, 'tab:red')):
                ys = [100 * r[ground] for r in mine if r['contact'] == contact]
                ax.scatter(i + 0.25 * (contact - 0.5) + rng.uniform(-0.08, 0.08, len(ys)), ys,
                           s=9, c=colour, alpha=0.7,
                           label=('contact' if contact else 'no contact') if i == 0 else None)
        ax.axhline(0.0, color='k', lw=0.8)
        ax.axhline(100 * GATE, color='tab:orange', lw=0.8, ls='--',
                   label=f'gate ({100 * GATE:g} cm)')
        ax.set_xticks(range(len(KINDS)), KINDS, rotation=30)
        ax.set_title({'map': 'predicted pose over the terrain', 'fit': 'predicted pose over '
                      'the fit', 'settled': "PyBullet's pose over the terrain"}[ground])
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel('underside clearance (cm)')
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
