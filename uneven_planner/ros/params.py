"""Declared ROS parameters of the nodes: default, description, range, read-only."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Optional

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: default, description and (for numbers) the allowed range."""

    name: str
    default: Any
    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    dynamic_typing: bool = False  # accept any type (e.g. true as well as 'true')

    def descriptor(self) -> ParameterDescriptor:
        """Return the read-only ParameterDescriptor, with a range where one is given."""
        descriptor = ParameterDescriptor(name=self.name, description=self.description,
                                         read_only=True, dynamic_typing=self.dynamic_typing)
        if self.low is not None and isinstance(self.default, int) \
                and not isinstance(self.default, bool):
            descriptor.integer_range = [IntegerRange(
                from_value=int(self.low), to_value=int(self.high), step=1)]
        elif self.low is not None:
            descriptor.floating_point_range = [FloatingPointRange(
                from_value=float(self.low), to_value=float(self.high), step=0.0)]
        return descriptor
