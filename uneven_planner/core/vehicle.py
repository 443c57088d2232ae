"""Vehicle geometry and inertia, defaulting to the Husky of ``pybullet_data/husky/husky.urdf``."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

# Wheel / contact order of the paper: 1 front-left, 2 rear-left, 3 rear-right, 4 front-right.
WHEEL_SIGNS = np.array([[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]])
WHEEL_NAMES = ('front_left', 'rear_left', 'rear_right', 'front_right')


@dataclass(frozen=True)
class Vehicle:
    """Rigid four-wheeled vehicle; lengths in metres, in the ``base_link`` frame.

    ``base_link`` is the pose the predictor reports (REP-105): x forward, y left, z up.
    The chassis is the URDF's collision box: its underside spans +-``chassis_half_length``
    by +-``chassis_half_width``, ``chassis_floor`` below base_link (0.136 m above level
    ground).
    """

    half_length: float = 0.256
    half_width: float = 0.2854
    wheel_radius: float = 0.17775
    wheel_center_z: float = 0.03282
    base_link_height: float = 0.14493
    mass: float = 44.0
    com: tuple[float, float, float] = (-0.067, 0.0, 0.08307)
    chassis_half_length: float = 0.5037
    chassis_half_width: float = 0.28545
    chassis_floor: float = 0.00877

    def __post_init__(self) -> None:
        """Reject geometry that cannot describe a vehicle."""
        for name in ('half_length', 'half_width', 'wheel_radius', 'mass', 'chassis_half_length',
                     'chassis_half_width'):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0.0:
                raise ValueError(f'vehicle.{name} must be a positive number, got {value!r}')
        if len(self.com) != 3 or not np.all(np.isfinite(self.com)):
            raise ValueError(f'vehicle.com must be three finite numbers, got {self.com!r}')

    @property
    def leg_length(self) -> float:
        """Paper's l_i: base_link origin to the contact point under the hub on flat ground."""
        return self.wheel_radius - self.wheel_center_z

    def wheel_centers(self) -> np.ndarray:
        """Wheel centres in base_link, shape (4, 3), in the paper's wheel order."""
        xy = WHEEL_SIGNS * np.array([self.half_length, self.half_width])
        return np.column_stack([xy, np.full(4, self.wheel_center_z)])

    def contact_offsets(self) -> np.ndarray:
        """Paper's body-frame contact vectors [delta_i h, r_i w, -l_i], shape (4, 3)."""
        xy = WHEEL_SIGNS * np.array([self.half_length, self.half_width])
        return np.column_stack([xy, np.full(4, -self.leg_length)])

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> 'Vehicle':
        """Build from a mapping such as the ``vehicle`` section of ``config/vehicle.yaml``."""
        known = {f.name for f in fields(cls)}
        unknown = set(values) - known
        if unknown:
            raise ValueError(f'unknown vehicle parameter(s): {", ".join(sorted(unknown))}')
        kwargs = dict(values)
        if 'com' in kwargs:
            kwargs['com'] = tuple(float(c) for c in kwargs['com'])
        return cls(**{k: (float(v) if k != 'com' else v) for k, v in kwargs.items()})
