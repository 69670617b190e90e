"""Parameter schemas: a node declares its parameters once from a tuple of :class:`ParamSpec`.

The ros2_control ``generate_parameter_library`` idea in plain Python: a spec carries the default,
the description with its unit, the range and ``read_only``; updates at run time are validated
against the same specs and refused with a reason.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.node import Node
from rclpy.parameter import Parameter


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: name, default, description with unit, optional range.

    ``low``/``high`` bound numbers (inclusive); ``choices`` bounds strings; ``read_only`` marks
    structural values that cannot change after start-up.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] = field(default_factory=tuple)
    read_only: bool = False

    def descriptor(self) -> ParameterDescriptor:
        """Return the ROS descriptor with the range, as ``ros2 param describe`` shows it."""
        text = self.description
        if self.choices:
            text += f" (one of: {', '.join(self.choices)})"
        desc = ParameterDescriptor(description=text, read_only=self.read_only)
        if self.low is not None and self.high is not None:
            if isinstance(self.default, bool):
                pass
            elif isinstance(self.default, int):
                desc.integer_range = [
                    IntegerRange(from_value=int(self.low), to_value=int(self.high), step=0)
                ]
            elif isinstance(self.default, float):
                desc.floating_point_range = [
                    FloatingPointRange(
                        from_value=float(self.low), to_value=float(self.high), step=0.0
                    )
                ]
        return desc

    def check(self, value: Any) -> str | None:
        """Return why ``value`` is not acceptable, or None when it is."""
        if isinstance(value, float) and not math.isfinite(value):
            return f"{self.name}={value!r} is not a finite number"
        if isinstance(value, int | float) and not isinstance(value, bool):
            if self.low is not None and value < self.low:
                return f"{self.name}={value!r} is below the minimum {self.low}"
            if self.high is not None and value > self.high:
                return f"{self.name}={value!r} is above the maximum {self.high}"
        if self.choices and value not in self.choices:
            return f"{self.name}={value!r} is not one of {', '.join(self.choices)}"
        return None


#: The graph a node belongs to: the controller puts it into every ``MotorCommand``, the amplifier
#: answers only commands of its own graph and puts it into every ``MotorDrive``, and the plant
#: applies only drives of its own graph, so two graphs that share a ROS domain by mistake never
#: drive each other's arm. ``flexlink up`` and ``sim.launch.py`` give each graph a random id; the
#: default 0 is the id of nodes started by hand.
GRAPH_ID_PARAM = ParamSpec(
    "graph_id",
    0,
    "id of this node's graph: motor_voltage/motor_drive of another graph id are ignored and "
    "counted (flexlink up sets a random one; 0 for nodes started by hand)",
    low=0,
    high=2**31 - 1,
    read_only=True,
)


def declare_parameters(node: Node, specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Declare ``specs`` on ``node``, validate the start-up values and return them by name.

    Raises
    ------
    ValueError
        When a value given on the command line or in a parameter file is out of range.
    """
    values: dict[str, Any] = {}
    for spec in specs:
        param = node.declare_parameter(spec.name, spec.default, spec.descriptor())
        value = param.value
        reason = spec.check(value)
        if reason is not None:
            raise ValueError(f"parameter {reason}")
        values[spec.name] = value
    return values


def validate_parameters(
    specs: Sequence[ParamSpec], params: Sequence[Parameter]
) -> SetParametersResult:
    """Validate a parameter update against ``specs``: the body of an on-set callback."""
    by_name = {s.name: s for s in specs}
    for param in params:
        spec = by_name.get(param.name)
        if spec is None:
            continue
        reason = spec.check(param.value)
        if reason is not None:
            return SetParametersResult(successful=False, reason=reason)
    return SetParametersResult(successful=True)
