"""Roll and pitch of 2-D odometry from an IMU while accelerating and turning, in PyBullet.

The simulated Husky drives a scripted sequence over a hilly terrain: starts at 1 m/s^2 (the
driver's 1.5 m/s^2 limit), cruises, turns at speed, brakes hard, turns in place. At 48 Hz the
simulated IMU (``sim.imu``) and 2-D odometry (x, y, yaw and the planar velocity of the truth,
z, roll, pitch zero) feed ``nav.attitude.AttitudeEstimator`` three ways, each against the
true roll and pitch of base_link:

- ``orientation``: the IMU publishes its orientation (as the simulator does by default);
- ``filter``: no orientation (a raw IMU): the complementary filter on gyro and accelerometer
  less the acceleration the odometry shows (the estimator's path for such an IMU);
- ``accelerometer``: the direction of the low-passed specific force alone, time constant
  0.5 s (what the estimator did before the filter), for comparison.

Errors are reported over the whole run and over the samples where the robot accelerates or
turns (|dv/dt| > 0.3 m/s^2 or |v * yaw rate| > 0.3 m/s^2).
"""

from __future__ import annotations

import math
import os

import numpy as np

from uneven_planner.nav.attitude import AttitudeEstimator, ImuSample, roll_pitch_from_gravity
from uneven_planner.nav.odometry import OdomState
from uneven_planner.nav.stats import percentiles
from uneven_planner.nav.transforms import rpy_to_quat
from uneven_planner.sim.drive import SkidSteerDriver
from uneven_planner.sim.imu import ImuModel
from uneven_planner.sim.terrains import make_terrain
from uneven_planner.sim.world import HuskyWorld

# (seconds, v m/s, omega rad/s): the commanded sequence.
SCRIPT = ((1.0, 0.0, 0.0), (2.0, 1.0, 0.0), (3.0, 0.8, 0.8), (1.5, 0.0, 0.0),
          (2.0, 0.0, 1.2), (2.0, 1.0, -0.6), (1.5, 0.0, 0.0), (2.0, 0.7, 1.0),
          (1.5, 0.0, 0.0))
STEPS_PER_SAMPLE = 5  # 240 Hz physics: 48 Hz IMU and odometry
ACCEL_TIME_CONSTANT_S = 0.5  # the accelerometer-only low-pass
MOVING_ACCEL = 0.3  # m/s^2: a sample "accelerates or turns" above this


def run_imu_attitude(out_dir: str, seed: int = 0) -> tuple[dict, str]:
    """Drive the script once; return the JSON payload and a printable table; write a PNG."""
    grid = make_terrain('hills', seed=seed, size=30.0, resolution=0.05)
    estimators = {'orientation': AttitudeEstimator(mode='true'),
                  'filter': AttitudeEstimator(mode='true')}
    rows = []
    with HuskyWorld(grid) as world:
        world.settle(0.0, 0.0, 0.3)
        driver = SkidSteerDriver(world)
        imu = ImuModel()
        gravity, speed_prev = None, None
        for duration, v, omega in SCRIPT:
            for _ in range(int(round(duration * 240 / STEPS_PER_SAMPLE))):
                driver.command(v, omega)
                driver.step(STEPS_PER_SAMPLE)
                t = world.time
                (roll, pitch, yaw), rates, force = imu.read(world)
                x, y, _, _, _, _ = world.base_link_pose()
                linear, _ = world.base_velocity()
                odom = OdomState(x=x, y=y, z=0.0, roll=0.0, pitch=0.0, yaw=yaw,
                                 vx=float(linear[0]), vy=float(linear[1]),
                                 yaw_rate=float(rates[2]), stamp=t)
                samples = {'orientation': ImuSample(t, tuple(rpy_to_quat(roll, pitch, yaw)),
                                                    tuple(force), tuple(rates)),
                           'filter': ImuSample(t, None, tuple(force), tuple(rates))}
                row = {'t': t, 'roll': roll, 'pitch': pitch}
                for name, estimator in estimators.items():
                    estimator.on_imu(samples[name])
                    state = estimator.complete(odom)
                    row[name] = (state.roll, state.pitch)
                dt = STEPS_PER_SAMPLE / 240.0
                gain = 1.0 - math.exp(-dt / ACCEL_TIME_CONSTANT_S)
                gravity = force if gravity is None else gravity + gain * (force - gravity)
                row['accelerometer'] = roll_pitch_from_gravity(gravity)
                speed = math.cos(yaw) * linear[0] + math.sin(yaw) * linear[1]
                accel = 0.0 if speed_prev is None else (speed - speed_prev) / dt
                speed_prev = speed
                row['moving'] = abs(accel) > MOVING_ACCEL or \
                    abs(speed * rates[2]) > MOVING_ACCEL
                rows.append(row)
    payload = _summary(rows)
    payload['plot'] = _plot(rows, os.path.join(out_dir, 'imu_attitude.png'))
    return payload, _table(payload)


def _summary(rows: list[dict]) -> dict:
    """Median / p95 / max absolute roll and pitch errors per estimator, deg."""
    out = {'samples': len(rows), 'moving_samples': int(sum(r['moving'] for r in rows)),
           'max_abs_roll_deg': float(np.degrees(max(abs(r['roll']) for r in rows))),
           'max_abs_pitch_deg': float(np.degrees(max(abs(r['pitch']) for r in rows))),
           'estimators': {}}
    for name in ('orientation', 'filter', 'accelerometer'):
        result = {}
        for subset, keep in (('all', lambda r: True), ('moving', lambda r: r['moving'])):
            chosen = [r for r in rows if keep(r)]
            for axis, index in (('roll', 0), ('pitch', 1)):
                errors = [math.degrees(abs(r[name][index] - r[axis])) for r in chosen]
                result[f'{subset}_{axis}_deg'] = percentiles(errors)
        out['estimators'][name] = result
    return out


def _table(payload: dict) -> str:
    """Return the printable table of the summary."""
    lines = [f'IMU attitude in PyBullet, {payload["samples"]} samples at 48 Hz '
             f'({payload["moving_samples"]} accelerating or turning; |roll| up to '
             f'{payload["max_abs_roll_deg"]:.1f} deg, |pitch| up to '
             f'{payload["max_abs_pitch_deg"]:.1f} deg): error median / p95 / max, deg',
             f'  {"estimator":14s} {"roll (all)":>18s} {"pitch (all)":>18s} '
             f'{"roll (moving)":>18s} {"pitch (moving)":>18s}']
    for name, result in payload['estimators'].items():
        cells = []
        for key in ('all_roll_deg', 'all_pitch_deg', 'moving_roll_deg', 'moving_pitch_deg'):
            s = result[key]
            cells.append(f'{s["p50"]:.2f}/{s["p95"]:.2f}/{s["max"]:.2f}')
        lines.append(f'  {name:14s} ' + ' '.join(f'{c:>18s}' for c in cells))
    lines.append(f'  plot: {payload["plot"]}')
    return '\n'.join(lines)


def _plot(rows: list[dict], path: str) -> str:
    """Roll and pitch along the run: truth and each estimator."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    t = [r['t'] for r in rows]
    fig, axes = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for axis, (key, index) in zip(axes, (('roll', 0), ('pitch', 1))):
        axis.plot(t, [math.degrees(r[key]) for r in rows], 'k', lw=2, label='truth')
        for name, style in (('orientation', 'g--'), ('filter', 'b'),
                            ('accelerometer', 'r:')):
            axis.plot(t, [math.degrees(r[name][index]) for r in rows], style, lw=1.2,
                      label=name)
        axis.set_ylabel(f'{key}, deg')
        axis.grid(alpha=0.3)
    axes[0].legend(loc='upper right', fontsize=8, ncol=4)
    axes[1].set_xlabel('sim time, s')
    fig.suptitle('Husky roll/pitch from the IMU while accelerating and turning (PyBullet)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
