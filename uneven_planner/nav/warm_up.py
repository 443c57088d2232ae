"""Compile every JAX function a planning cycle runs before the robot needs it."""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional

import numpy as np

from uneven_planner.core.vehicle import Vehicle
from uneven_planner.nav.cycle_report import CycleReport
from uneven_planner.nav.horizon_config import PlannerLike, RecedingHorizonConfig
from uneven_planner.nav.odometry import OdomState
from uneven_planner.nav.receding_horizon import RecedingHorizonPlanner


def warm_up(planner: PlannerLike, vehicle: Vehicle = Vehicle(),
            config: RecedingHorizonConfig = RecedingHorizonConfig(),
            tracking: Optional[Mapping[str, float]] = None) -> CycleReport:
    """Compile every JAX function a planning cycle runs, for the shapes it runs them at.

    Drives a throwaway :class:`RecedingHorizonPlanner` on ``planner`` over gently rolling
    synthetic ground through the kinds of replan a run makes: to a local goal from rest facing
    away from it (so the turn in place onto the plan is swept, as after every stop), from the
    plan's reference state warm-started from it (re-checking the followed plan), and to a goal
    inside the patch. Otherwise compilation falls on the first real replan of that kind, on
    the planning thread: seconds to a minute on a cold cache, and the tracing holds the GIL
    that the command timer needs (1 cmd_vel a second seen after a stale-odometry stop).
    Returns the last cycle's report (its ``terrain`` is a fitted patch); raises RuntimeError
    if a cycle does not plan, since then neither would the robot.
    """
    planner.compile_ahead()  # the planner's programs compile beside the first terrain fit
    # A stopped clock: the compiling replans' latencies would otherwise set the lead.
    rh = RecedingHorizonPlanner(planner, vehicle, config, tracking, clock=lambda: 0.0)
    axis = np.arange(-config.map_keep_radius, config.map_keep_radius + 1e-9,
                     config.map_cell_size)
    gx, gy = (g.ravel() for g in np.meshgrid(axis, axis))
    heights = 0.1 * np.sin(0.5 * gx) * np.cos(0.4 * gy)
    ground = np.column_stack([gx, gy, heights])

    def arrive(x: float, y: float, vx: float, vy: float, stamp: float,
               yaw: float = 0.0) -> None:
        if math.hypot(vx, vy) > 1e-3:
            yaw = math.atan2(vy, vx)
        z = 0.1 * math.sin(0.5 * x) * math.cos(0.4 * y) + vehicle.base_link_height
        rh.on_odom(OdomState(x=x, y=y, z=z, roll=0.0, pitch=0.0, yaw=yaw, vx=vx, vy=vy,
                             yaw_rate=0.0, stamp=stamp), stamp)
        rh.on_cloud(ground, stamp)

    def planned(now: float) -> CycleReport:
        report = rh.cycle(now)
        if not report.planned:
            raise RuntimeError(f'warm-up: no plan on synthetic ground at t = {now:g} s: '
                               f'{report.status.message}')
        rh.command(now)  # installs the plan
        return report

    arrive(0.0, 0.0, 0.0, 0.0, 0.0, yaw=math.pi / 2)  # a quarter turn onto the plan
    rh.set_goal((3.0 * config.patch_radius, 0.0), 0.0)
    first = planned(0.0)
    later = first.start_time + 1.0
    tau = later - first.start_time
    result: Any = first.result
    pos = [float(np.interp(tau, result.times, result.pos[:, i])) for i in (0, 1)]
    vel = [float(np.interp(tau, result.times, result.vel[:, i])) for i in (0, 1)]
    arrive(pos[0], pos[1], vel[0], vel[1], later)
    rh.command(later)
    planned(later)
    rh.set_goal((pos[0] + 2.0, pos[1]), later)
    return planned(later)
