"""Shared rclpy plumbing for every flexlink node: QoS profiles, parameter schemas, ``main()``.

This is node-layer code (it imports rclpy); the pure libraries never import it.

Parameter schemas follow the ros2_control ``generate_parameter_library`` idea in plain Python: a
node declares its parameters once from a tuple of :class:`ParamSpec`, which carry the default, the
description, the range and ``read_only``; updates at run time are validated against the same specs
and refused with a reason.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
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
    "GRAPH_ID_PARAM",
    "LATCHED_QOS",
    "SENSOR_QOS",
    "NodeRuntime",
    "ParamSpec",
    "StopFlag",
    "declare_parameters",
    "diagnostic_status",
    "fifo_permitted",
    "fifo_process",
    "fifo_scheduling",
    "percentiles_us",
    "ros_session",
    "run_nodes",
    "set_thread_priority",
    "validate_parameters",
]

#: Sensor streams (REP 2003 sensor data): best effort, keep last 5, volatile.
SENSOR_QOS: QoSProfile = qos_profile_sensor_data

#: Per-tick commands: best effort, keep last 4, volatile, so a late or dead publisher can never
#: stall a subscriber with retransmissions or a backlog. Depth 4 (not 1): the lockstep plant keeps
#: two ticks in flight, so two commands may wait in a queue at once; every message carries its
#: tick, so a receiver always knows which is the newest.
COMMAND_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=4,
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


def diagnostic_status(
    name: str,
    level: int | bytes,
    message: str,
    values: dict[str, Any],
    hardware_id: str = "flexlink",
) -> DiagnosticStatus:
    """Return a ``diagnostic_msgs/DiagnosticStatus`` with ``values`` as key/value strings.

    ``level`` is ``DiagnosticStatus.OK``/``WARN``/``ERROR`` (bytes) or the same as an int.
    """
    return DiagnosticStatus(
        level=level if isinstance(level, bytes) else bytes([level]),
        name=name,
        message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
    )


def set_thread_priority(priority: int) -> str | None:
    """Schedule the calling thread SCHED_FIFO at ``priority`` (1-99), or normally for 0.

    The real-time set-up of ros2_control's controller manager (``thread_priority``, 50 by
    default): a FIFO thread is woken at its deadline even while the other nodes of the graph keep
    both cores busy. Needs CAP_SYS_NICE or an rtprio limit (``ulimit -r``, limits.conf); without
    them the thread stays as it was.

    Returns
    -------
    str or None
        None when applied, else why not (for the caller to log, then carry on).
    """
    if not hasattr(os, "sched_setscheduler"):
        return "this platform has no sched_setscheduler"
    try:
        if priority <= 0:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        else:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
    except (PermissionError, OSError) as exc:
        return (
            f"cannot set SCHED_FIFO priority {priority} ({exc.strerror}): needs CAP_SYS_NICE or "
            "an rtprio limit (ulimit -r); running with normal scheduling"
        )
    return None


@contextmanager
def fifo_scheduling(priority: int) -> Iterator[str | None]:
    """Run the block with the calling thread SCHED_FIFO at ``priority``; then restore it.

    ``priority`` 0 leaves the thread as it is. Yields None when the priority is in effect (or 0
    was asked), else why it could not be set (see :func:`set_thread_priority`). On the way out
    the thread gets back the policy and priority it had before.
    """
    if priority <= 0 or not hasattr(os, "sched_getscheduler"):
        yield None if priority <= 0 else "this platform has no sched_setscheduler"
        return
    policy, param = os.sched_getscheduler(0), os.sched_getparam(0)
    refused = set_thread_priority(priority)
    try:
        yield refused
    finally:
        if refused is None:
            os.sched_setscheduler(0, policy, param)


def fifo_process(priority: int) -> str | None:
    """Schedule every thread of this process SCHED_FIFO at ``priority`` (0: leave them as they are).

    For an event-driven node (controller, amplifier) whose answers must not wait behind the
    machine's other work: its executor thread and the middleware's receive threads, which
    exist once the node is created (threads started later inherit the policy from their
    creator). The threads sleep while no message comes, so this costs no CPU. Needs the same
    permission as :func:`set_thread_priority`.

    Returns
    -------
    str or None
        None when applied to every thread (or 0 was asked), else why not.
    """
    if priority <= 0:
        return None
    if not hasattr(os, "sched_setscheduler"):
        return "this platform has no sched_setscheduler"
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError as exc:
        return f"cannot list this process's threads ({exc.strerror})"
    for tid in tids:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(int(priority)))
        except ProcessLookupError:
            continue  # the thread ended meanwhile
        except (PermissionError, OSError) as exc:
            return (
                f"cannot set SCHED_FIFO priority {priority} ({exc.strerror}): needs CAP_SYS_NICE "
                "or an rtprio limit (ulimit -r); running with normal scheduling"
            )
    return None


def fifo_permitted() -> bool:
    """Whether this process may run a thread SCHED_FIFO (tried on a short-lived thread)."""
    refused: list[str | None] = []

    def probe() -> None:
        refused.append(set_thread_priority(1))
        set_thread_priority(0)

    thread = threading.Thread(target=probe, name="fifo_probe")
    thread.start()
    thread.join()
    return refused[0] is None


def percentiles_us(samples_s: Sequence[float] | np.ndarray) -> dict[str, float]:
    """Return ``{"p50", "p99", "max", "n"}`` of ``samples_s`` [s] in microseconds (NaN ignored).

    An empty sample gives NaN statistics and ``n = 0``.
    """
    arr = np.asarray(samples_s, dtype=float)
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return {"p50": math.nan, "p99": math.nan, "max": math.nan, "n": 0}
    p50, p99 = np.percentile(arr, [50.0, 99.0])
    return {
        "p50": float(p50) * 1e6,
        "p99": float(p99) * 1e6,
        "max": float(arr.max()) * 1e6,
        "n": int(arr.size),
    }


@dataclass
class NodeRuntime:
    """What :func:`run_nodes` hands to a node that runs blocking work (a plant's episode).

    Attributes
    ----------
    executor : Executor
        The executor that holds every node's topics, timers and parameter services; blocking work
        spins it (``spin_once``) to process callbacks. Nobody else spins it meanwhile.
    stop : threading.Event
        Set on SIGINT/SIGTERM; blocking work must return promptly (within ~0.1 s) once it is set.
    side_executor : Executor or None
        The executor of the nodes' ``side_nodes`` (blocking services); a ``run_forever`` loop
        spins it too, since nobody else does while that loop runs.
    """

    executor: Executor
    stop: threading.Event
    side_executor: Executor | None = None


def _make_executor(kind: str) -> Executor:
    """Return the executor of the nodes' topics: ``events`` (default) or ``single``."""
    if kind == "single":
        return SingleThreadedExecutor()
    from rclpy.experimental import EventsExecutor  # noqa: PLC0415 (experimental in Jazzy)

    return EventsExecutor()


class StopFlag(threading.Event):
    """The flag SIGINT/SIGTERM set (:func:`ros_session`).

    While :attr:`raising` is true (a node process building its nodes: loading presets, building
    the model, which takes seconds on a loaded machine) the signal also raises
    ``KeyboardInterrupt``, so that the process stops at once instead of after its start-up.
    """

    def __init__(self) -> None:
        super().__init__()
        self.raising = False


@contextmanager
def ros_session(args: Sequence[str] | None = None) -> Iterator[StopFlag]:
    """``rclpy.init`` with SIGINT/SIGTERM turned into a flag; shut down and restore on exit.

    Yields the flag (a :class:`threading.Event`) that a spin loop checks, so that every node
    process stops within one spin period even on executors that ignore signals. Shared by
    :func:`run_nodes` and the nodes with a loop of their own (recorder, replay).
    """
    rclpy.init(
        args=list(args) if args is not None else None,
        signal_handler_options=SignalHandlerOptions.NO,
    )
    stop = StopFlag()

    def _request_stop(signum: int, _frame: object) -> None:
        stop.set()
        if stop.raising:  # building the nodes: no spin loop checks the flag yet
            raise KeyboardInterrupt

    previous = {s: signal.signal(s, _request_stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def run_nodes(
    factories: Sequence[Callable[[], Node]],
    args: Sequence[str] | None = None,
    *,
    spin_period_s: float = 0.05,
    on_spin: Callable[[], None] | None = None,
    executor_kind: str | None = None,
) -> int:
    """Run nodes on one executor until Ctrl-C, SIGTERM or ``rclpy`` shutdown; return an exit code.

    The shape of every flexlink ``main()``: init, build the nodes, spin, and on the way out destroy
    the nodes and shut down, whatever happened. SIGINT and SIGTERM set a flag that the spin loop
    checks (``spin_once`` with a timeout), so shutdown takes at most ``spin_period_s`` even for
    executors that ignore signals. ``on_spin`` runs between spins.

    Two executors: every node's topics, timers and parameter services run on an ``EventsExecutor``
    (about half the CPU of ``SingleThreadedExecutor``; ``FLEXLINK_EXECUTOR=single`` or
    ``executor_kind="single"`` selects the latter). A node may also expose ``side_nodes`` (a list
    of helper nodes whose services block, e.g. the plant's ``run_episode``, which the
    ``EventsExecutor`` cannot defer): those run on a ``SingleThreadedExecutor`` spun in the same
    thread, and a node with ``bind_runtime(runtime)`` gets a :class:`NodeRuntime` so its blocking
    callbacks can spin the first executor themselves.

    A node whose ``run_forever`` attribute is a callable (the continuous plant) runs its own
    loop instead: run_nodes calls it once, it spins both executors (``runtime.executor``,
    ``runtime.side_executor``) and returns when ``runtime.stop`` is set.
    """
    with ros_session(args) as stop:
        return _run(factories, stop, spin_period_s, on_spin, executor_kind)


def _run(
    factories: Sequence[Callable[[], Node]],
    stop: StopFlag,
    spin_period_s: float,
    on_spin: Callable[[], None] | None,
    executor_kind: str | None,
) -> int:
    kind = executor_kind or os.environ.get("FLEXLINK_EXECUTOR", "events")
    executor = _make_executor(kind)
    side_executor = SingleThreadedExecutor()
    nodes: list[Node] = []
    side_nodes: list[Node] = []
    code = 0
    try:
        stop.raising = True  # a signal while the nodes are built stops at once
        for factory in factories:
            node = factory()
            nodes.append(node)
            executor.add_node(node)
            for side in getattr(node, "side_nodes", ()):
                side_nodes.append(side)
                side_executor.add_node(side)
        runtime = NodeRuntime(executor=executor, stop=stop, side_executor=side_executor)
        # from here the nodes check the flag: bind_runtime may run long, stoppable work (the
        # driver's homing, which must end by disabling the amplifier), then the spin loop
        stop.raising = False
        for node in nodes:
            bind = getattr(node, "bind_runtime", None)
            if bind is not None:
                bind(runtime)
        for node in nodes:
            forever = getattr(node, "run_forever", None)
            if callable(forever) and not stop.is_set():
                forever()
        period = spin_period_s / 2 if side_nodes else spin_period_s
        while not stop.is_set() and rclpy.ok():
            executor.spin_once(timeout_sec=period)
            if side_nodes and not stop.is_set():
                side_executor.spin_once(timeout_sec=period)
            if on_spin is not None:
                on_spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as exc:
        if not stop.is_set():  # (after a signal: a consequence of the interrupted start-up)
            # bad parameters at start-up (our checks, or rclpy's range check of a -p/params-file
            # value): one line that names the value, no traceback
            print(f"error: {exc}", file=sys.stderr)
            code = 2
    except Exception:
        if not stop.is_set():
            raise
        # a signal interrupted the start-up inside rclpy (it re-raises it as another error)
    finally:
        stop.raising = False
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        for side in side_nodes:
            side_executor.remove_node(side)
            side.destroy_node()
        executor.shutdown(timeout_sec=0.5)
        side_executor.shutdown(timeout_sec=0.5)
    return code
