"""Shared rclpy plumbing for every flexlink node: QoS profiles, parameter schemas, ``main()``.

This is node-layer code (it imports rclpy); the pure libraries never import it.

Parameter schemas follow the ros2_control ``generate_parameter_library`` idea in plain Python: a
node declares its parameters once from a tuple of :class:`ParamSpec`, which carry the default, the
description, the range and ``read_only``; updates at run time are validated against the same specs
and refused with a reason.
"""

from __future__ import annotations

import math
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.signals import SignalHandlerOptions

__all__ = [
    "COMMAND_QOS",
    "LATCHED_QOS",
    "SENSOR_QOS",
    "ParamSpec",
    "declare_parameters",
    "run_nodes",
    "validate_parameters",
]

#: Sensor streams (REP 2003 sensor data): best effort, keep last 5, volatile.
SENSOR_QOS: QoSProfile = qos_profile_sensor_data

#: Per-tick commands: best effort, keep last 1, volatile, so a late or dead publisher can never
#: stall a subscriber with retransmissions or a backlog; only the newest command matters.
COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

#: Values a late joiner must still get (setpoint, run metadata): reliable, transient local, depth 1.
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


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


def run_nodes(
    factories: Sequence[Callable[[], Node]],
    args: Sequence[str] | None = None,
    *,
    spin_period_s: float = 0.05,
    on_spin: Callable[[], None] | None = None,
) -> int:
    """Run nodes on one executor until Ctrl-C, SIGTERM or ``rclpy`` shutdown; return an exit code.

    The shape of every flexlink ``main()``: init, build the nodes, spin, and on the way out destroy
    the nodes and shut down, whatever happened. SIGINT and SIGTERM set a flag that the spin loop
    checks (``spin_once`` with a timeout), so shutdown takes at most ``spin_period_s`` even for
    executors that ignore signals. ``on_spin`` runs between spins (e.g. a node's deadline loop).
    """
    rclpy.init(
        args=list(args) if args is not None else None,
        signal_handler_options=SignalHandlerOptions.NO,
    )
    stop = threading.Event()

    def _request_stop(signum: int, _frame: object) -> None:
        stop.set()

    previous = {s: signal.signal(s, _request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    executor = SingleThreadedExecutor()
    nodes: list[Node] = []
    code = 0
    try:
        for factory in factories:
            node = factory()
            nodes.append(node)
            executor.add_node(node)
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=spin_period_s)
            if on_spin is not None:
                on_spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:  # bad parameters at start-up: a clear message, no traceback
        print(f"error: {exc}", file=sys.stderr)
        code = 2
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown(timeout_sec=0.5)
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code
