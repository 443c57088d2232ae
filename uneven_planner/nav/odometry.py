"""Odometry as plain numbers: what the ROS shell hands the receding-horizon planner."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class OdomState:
    """An Odometry message as plain numbers: the base pose in the odom frame and its velocity.

    Attributes
    ----------
    x, y, z
        base origin in the odom frame, metres.
    roll, pitch, yaw
        radians, R = Rz(yaw) Ry(pitch) Rx(roll).
    vx, vy
        velocity of the base origin along the odom frame's x and y axes (not the body's), m/s.
    yaw_rate
        d(yaw)/dt, rad/s, from the body angular velocity (the gyro's z rate on level ground).
    stamp
        header time, seconds.

    """

    x: float
    y: float
    z: float
    roll: float
    pitch: float
    yaw: float
    vx: float
    vy: float
    yaw_rate: float
    stamp: float
