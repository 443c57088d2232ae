"""Declared ROS parameters of the nodes: default, description, range, choices, read-only."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: default, description, allowed range or values, mutability.

    ``dynamic`` parameters may be changed on a running node (``ros2 param set``); the others
    are read-only after start-up, and their descriptor says so.
    """

    name: str
    default: Any
    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    dynamic: bool = False
    choices: tuple[str, ...] = ()
    dynamic_typing: bool = False  # accept any type (e.g. true as well as 'true')

    def descriptor(self) -> ParameterDescriptor:
        """Return the ParameterDescriptor: range or choices, read-only unless dynamic."""
        when = 'changeable at run time' if self.dynamic else 'read-only: set at start-up'
        descriptor = ParameterDescriptor(name=self.name, read_only=not self.dynamic,
                                         description=f'{self.description} ({when})',
                                         dynamic_typing=self.dynamic_typing)
        if self.choices:
            descriptor.additional_constraints = 'one of: ' + ', '.join(self.choices)
        if self.low is not None and isinstance(self.default, int) \
                and not isinstance(self.default, bool):
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.low), to_value=int(self.high), step=1)]
        elif self.low is not None:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.low), to_value=float(self.high), step=0.0)]
        return descriptor

    def check_choice(self, value: Any) -> None:
        """Raise ValueError naming the parameter unless ``value`` is one of the choices."""
        if self.choices and value not in self.choices:
            raise ValueError(f'parameter {self.name} must be one of {", ".join(self.choices)}, '
                             f'got {value!r}')
