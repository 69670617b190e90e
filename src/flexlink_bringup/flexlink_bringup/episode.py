"""The client side of an episode: wait for the graph, reset and run the plant, collect the result.

Used by ``flexlink up``, the node tests and ``bench/graph.py``. One :class:`EpisodeClient` node
(``/flexlink/episode_client`` by default) on its own ``EventsExecutor``; it subscribes to
``ground_truth`` (tick, hub angle, tip position) and ``setpoint`` so that the step metrics can be
computed from what the graph published, and to ``motor_drive`` to see faults.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import rclpy
from flexlink_ros.graph_client import GraphClient, TickRecorder
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

from flexlink_msgs.msg import MotorDrive, PlantGroundTruth, Setpoint
from flexlink_ros import LATCHED_QOS

__all__ = [
    "EpisodeClient",
    "EpisodeError",
    "EpisodeResult",
    "FaultBounds",
    "episode_faults",
    "running_graph_nodes",
    "saturation_runs",
]

_GT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)


class EpisodeError(RuntimeError):
    """The graph did not come up, a service failed or timed out (says which)."""


@dataclass
class EpisodeResult:
    """One episode as the client saw it.

    Attributes
    ----------
    success : bool
        The plant's ``run_episode`` answer.
    message : str
        The plant's message (a JSON object, see docs/graph.md).
    stats : dict
        ``message`` parsed (empty when not JSON).
    ticks, late_ticks : int
        From the response.
    wall_time_s : float
        From the response [s].
    tick : ndarray, shape (n,)
        Tick index of every ``ground_truth`` sample received, sorted, unique.
    time_s : ndarray, shape (n,)
        ``tick * dt`` [s].
    hub_angle_rad, tip_position_m, tip_deflection_m : ndarray, shape (n,)
        Ground truth at those ticks [rad, m, m].
    setpoint_rad, tip_target_m : float
        From the plant's ``setpoint`` message [rad, m].
    faults : list of str
        Distinct ``motor_drive`` fault reasons seen.
    saturated_ticks : int
        ``motor_drive`` messages of the episode with ``saturated`` set (the amplifier clipped).
    longest_saturation_s : float
        The longest run of consecutive saturated ticks [s].
    """

    success: bool
    message: str
    stats: dict[str, Any]
    ticks: int
    late_ticks: int
    wall_time_s: float
    tick: np.ndarray
    time_s: np.ndarray
    hub_angle_rad: np.ndarray
    tip_position_m: np.ndarray
    tip_deflection_m: np.ndarray
    setpoint_rad: float
    tip_target_m: float
    faults: list[str] = field(default_factory=list)
    saturated_ticks: int = 0
    longest_saturation_s: float = 0.0


@dataclass(frozen=True)
class FaultBounds:
    """What an episode may show and still count as a success (``flexlink up`` flags).

    Attributes
    ----------
    max_late_fraction : float
        Realtime: at most this fraction of the ticks may be late (their drive not the answer to
        the previous tick; a graph that cannot keep up, or another graph's cross-talk).
    max_saturation_s : float
        The amplifier may clip the command for at most this long in a row [s].
    """

    max_late_fraction: float = 0.25
    max_saturation_s: float = 0.5


def episode_faults(result: EpisodeResult, bounds: FaultBounds | None = None) -> list[str]:
    """Return every fault of an episode, each named (empty: a clean episode).

    A fault is: the plant's own failure (its reason), an amplifier fault seen on ``motor_drive``
    (watchdog trip, rejected command), a limit switch hit, the amplifier saturated longer than
    ``max_saturation_s``, more late ticks than ``max_late_fraction`` of a realtime episode,
    drives from another graph's amplifier.
    """
    b = bounds or FaultBounds()
    stats = result.stats
    out: list[str] = []
    if not result.success:
        out.append(str(stats.get("reason") or result.message or "the plant reported a failure"))
    out += [f"amplifier: {reason}" for reason in result.faults]
    hits = int(stats.get("limit_hits", 0) or 0)
    if hits:
        out.append(
            f"limit switch hit {hits} time(s), {int(stats.get('limit_ticks', 0) or 0)} ticks "
            "at the hard stop"
        )
    if result.longest_saturation_s > b.max_saturation_s:
        out.append(
            f"amplifier saturated for {result.longest_saturation_s:.3f} s in a row (bound "
            f"{b.max_saturation_s:g} s; {result.saturated_ticks} saturated ticks)"
        )
    if stats.get("mode", "realtime") == "realtime" and result.ticks > 0:
        late = result.late_ticks / result.ticks
        if late > b.max_late_fraction:
            out.append(
                f"{result.late_ticks} of {result.ticks} ticks late ({100 * late:.1f} %, bound "
                f"{100 * b.max_late_fraction:g} %)"
            )
    other = int(stats.get("other_graph_drives", 0) or 0)
    if other:
        out.append(f"{other} drive(s) from another graph's amplifier on this ROS domain (ignored)")
    return out


class EpisodeClient(Node):
    """A node that drives episodes on the plant's services and collects ``ground_truth``.

    The services, parameters and waits are :class:`flexlink_ros.graph_client.GraphClient`'s (the
    one graph client; the tuner's graph backend uses it too); this node adds what ``flexlink up``
    reports: the ground truth by tick, the amplifier's faults and saturation, the step metrics'
    setpoint. Every method takes the executor the node is added to and spins it.
    """

    def __init__(
        self,
        *,
        namespace: str = "/flexlink",
        name: str = "episode_client",
        context: Context | None = None,
        plant_prefix: str | None = None,
        collect: bool = True,
    ) -> None:
        super().__init__(name, namespace=namespace, context=context)
        ns = namespace.rstrip("/")
        self.topic = {
            t: f"{ns}/{t}"
            for t in (
                "encoder",
                "strain_gauge",
                "motor_voltage",
                "motor_drive",
                "ground_truth",
                "joint_states",
                "setpoint",
            )
        }
        self.graph = GraphClient(
            self, None, namespace=ns, plant_prefix=plant_prefix, error=EpisodeError
        )
        self.setpoint: Setpoint | None = None
        self.faults: list[str] = []
        self.create_subscription(Setpoint, self.topic["setpoint"], self._on_setpoint, LATCHED_QOS)
        self.collect = collect
        self._recorders: list[TickRecorder] = []
        if collect:  # off for benchmarks: no extra 1 kHz subscriber on the graph
            self._truth = TickRecorder(
                self,
                PlantGroundTruth,
                self.topic["ground_truth"],
                ("hub_angle_rad", "tip_position_m", "tip_deflection_m"),
                _GT_QOS,
            )
            self._drive = TickRecorder(
                self,
                MotorDrive,
                self.topic["motor_drive"],
                ("saturated",),
                qos_profile_sensor_data,
                on_message=self._on_drive,
            )
            self._recorders = [self._truth, self._drive]

    @property
    def stop_check(self) -> Callable[[], None] | None:
        """Return the check called in every wait (it raises to abandon the wait).

        E.g. :meth:`flexlink_bringup.interrupt.Interrupt.check`.
        """
        return self.graph.stop_check

    @stop_check.setter
    def stop_check(self, check: Callable[[], None] | None) -> None:
        self.graph.stop_check = check

    def _on_setpoint(self, msg: Setpoint) -> None:
        self.setpoint = msg

    def _on_drive(self, msg: MotorDrive) -> None:
        if msg.fault and msg.fault_reason not in self.faults:
            self.faults.append(msg.fault_reason)

    def _client(self, executor: Executor) -> GraphClient:
        """Return the graph client, spinning ``executor``."""
        self.graph.executor = executor
        return self.graph

    # ------------------------------------------------------------------ waiting
    def wait_for_graph(
        self,
        executor: Executor,
        timeout_s: float = 30.0,
        need_controller: bool = True,
        need_truth: bool = True,
        need_recorder: bool = False,
    ) -> None:
        """Spin until the plant's services exist and every per-tick topic has both ends.

        ``need_truth``: also wait for a ``ground_truth`` publisher (a simulated plant; a hardware
        driver has none). ``need_recorder``: also wait until a node named ``recorder`` subscribes
        to every per-tick topic, so that a recorded episode starts at tick 0.

        Raises
        ------
        EpisodeError
            After ``timeout_s`` [s], naming what is missing.
        """
        graph = self._client(executor)
        missing: list[str] = []

        def up() -> bool:
            missing[:] = self._missing(need_controller, need_truth, need_recorder)
            return not missing

        if not graph.spin_until(up, timeout_s):
            raise EpisodeError(
                f"graph not up after {timeout_s:.0f} s: missing {', '.join(missing)}"
            )

    def _missing(self, need_controller: bool, need_truth: bool, need_recorder: bool) -> list[str]:
        """Return what :meth:`wait_for_graph` still waits for, each named."""
        missing = self.graph.missing_services()
        ends = [("encoder", 1, 1), ("strain_gauge", 1, 1), ("motor_drive", 1, 1)]
        if need_controller:
            ends.append(("motor_voltage", 1, 1))
        for topic, pubs, subs in ends:
            name = self.topic[topic]
            if self.count_publishers(name) < pubs:
                missing.append(f"a publisher of {name}")
            # our own motor_drive subscription counts: ask for one more
            extra = 1 if topic == "motor_drive" and self.collect else 0
            if self.count_subscribers(name) < subs + extra:
                missing.append(f"a subscriber of {name}")
        if need_truth and self.count_publishers(self.topic["ground_truth"]) < 1:
            missing.append(f"a publisher of {self.topic['ground_truth']}")
        if need_recorder:
            recorded = [self.topic[topic] for topic, _, _ in ends]
            recorded += [self.topic["ground_truth"]] if need_truth else []
            # published from tick 0 too: joint_states, and /clock in lockstep (a topic
            # nobody publishes yet cannot be subscribed by the recorder: not waited for)
            recorded += [
                name
                for name in (self.topic["joint_states"], "/clock")
                if self.count_publishers(name) > 0
            ]
            for name in recorded:
                subscribers = self.get_subscriptions_info_by_topic(name)
                if not any(info.node_name == "recorder" for info in subscribers):
                    missing.append(f"the recorder's subscription of {name}")
        return missing

    # ------------------------------------------------------------------ episode
    def reset(
        self,
        executor: Executor,
        *,
        setpoint_rad: float,
        duration_s: float,
        initial_hub_angle_rad: float = 0.0,
        timeout_s: float = 10.0,
    ) -> str:
        """Call ``reset_episode``; return its message.

        Raises
        ------
        EpisodeError
            When the plant refuses (its message says why) or does not answer.
        """
        return self._client(executor).reset(
            setpoint_rad=setpoint_rad,
            duration_s=duration_s,
            initial_hub_angle_rad=initial_hub_angle_rad,
            timeout_s=timeout_s,
        )

    def set_controller(self, executor: Executor, timeout_s: float = 30.0, **values: float) -> None:
        """Set controller parameters (``theta_d``, ``kp``, ``kd``, ``kf``) and wait for the answer.

        Done before each episode so that tick 0 already uses them: the latched ``setpoint``
        topic alone could reach the controller after the first readings.

        Raises
        ------
        EpisodeError
            When the controller refuses a value (its reason) or does not answer.
        """
        self._client(executor).set_controller(timeout_s, **values)

    def enable_amplifier(
        self, executor: Executor, enable: bool = True, timeout_s: float = 10.0
    ) -> str:
        """Call ``<ns>/amplifier/enable`` (clears a latched watchdog fault); return its message.

        Raises
        ------
        EpisodeError
            When the service does not answer.
        """
        return self._client(executor).enable_amplifier(enable, timeout_s)

    def episode(
        self,
        executor: Executor,
        *,
        setpoint_rad: float,
        duration_s: float,
        initial_hub_angle_rad: float = 0.0,
        enable: bool = True,
        check: Callable[[], None] | None = None,
    ) -> EpisodeResult:
        """Reset, set the controller's ``theta_d``, (re-)enable the amplifier, run (:meth:`run`)."""
        self.reset(
            executor,
            setpoint_rad=setpoint_rad,
            duration_s=duration_s,
            initial_hub_angle_rad=initial_hub_angle_rad,
        )
        self.set_controller(executor, theta_d=setpoint_rad)
        if enable:
            self.enable_amplifier(executor)
        return self.run(executor, duration_s=duration_s, check=check)

    def run(
        self,
        executor: Executor,
        *,
        duration_s: float = 0.0,
        timeout_s: float | None = None,
        drain_s: float = 0.3,
        check: Callable[[], None] | None = None,
    ) -> EpisodeResult:
        """Call ``run_episode``, collect ``ground_truth`` meanwhile and return the result.

        ``timeout_s`` defaults to 60 s plus 20 times the duration (a slow lockstep graph).
        """
        graph = self._client(executor)
        self.faults = []
        limit = timeout_s if timeout_s is not None else 60.0 + 20.0 * max(duration_s, 1.0)
        resp = graph.run(
            duration_s=duration_s, timeout_s=limit, recorders=self._recorders, check=check
        )
        faults = list(self.faults)  # during the episode (a realtime watchdog trips after it)
        graph.drain(self._recorders, drain_s)  # late ground_truth samples still in flight
        try:
            stats = json.loads(resp.message)
            if not isinstance(stats, dict):
                stats = {}
        except ValueError:
            stats = {}
        dt = float(stats.get("dt_s", 1e-3))
        if self.collect:
            tick = self._truth.ticks()
            columns = [self._truth.column(f, tick) for f in self._truth.fields]
            saturated, longest = saturation_runs(
                {t: bool(row[0]) for t, row in self._drive.rows.items()}
            )
        else:
            tick = np.zeros(0, dtype=np.int64)
            columns = [np.zeros(0) for _ in range(3)]
            saturated, longest = 0, 0
        sp = self.setpoint
        return EpisodeResult(
            success=bool(resp.success),
            message=str(resp.message),
            stats=stats,
            ticks=int(resp.ticks),
            late_ticks=int(resp.late_ticks),
            wall_time_s=float(resp.wall_time_s),
            tick=tick,
            time_s=tick * dt,
            hub_angle_rad=columns[0].astype(float),
            tip_position_m=columns[1].astype(float),
            tip_deflection_m=columns[2].astype(float),
            setpoint_rad=float(sp.hub_angle_rad) if sp is not None else math.nan,
            tip_target_m=float(sp.tip_position_m) if sp is not None else math.nan,
            faults=faults,
            saturated_ticks=saturated,
            longest_saturation_s=longest * dt,
        )


def saturation_runs(saturated: Mapping[int, bool]) -> tuple[int, int]:
    """Return (saturated ticks, longest run of consecutive saturated ticks).

    ``saturated`` maps each tick to whether its ``motor_drive`` had ``saturated`` set (the first
    copy of a tick, as :class:`flexlink_ros.graph_client.TickRecorder` keeps it).
    """
    total = longest = run = 0
    previous = None
    for tick in sorted(saturated):
        if saturated[tick]:
            total += 1
            run = run + 1 if previous is not None and tick == previous + 1 and run else 1
            longest = max(longest, run)
        else:
            run = 0
        previous = tick
    return total, longest


def make_executor(context: Context | None = None) -> Executor:
    """Return an ``EventsExecutor`` for a client (cheap at 1 kHz of ``ground_truth``)."""
    from rclpy.experimental import EventsExecutor  # noqa: PLC0415

    return EventsExecutor(context=context) if context is not None else EventsExecutor()


def init_context(args: list[str] | None = None, domain_id: int | None = None) -> Context:
    """Return a fresh initialised rclpy context (optionally on ``domain_id``)."""
    context = Context()
    kwargs: dict[str, Any] = {"context": context, "args": args}
    if domain_id is not None:
        kwargs["domain_id"] = domain_id
    from rclpy.signals import SignalHandlerOptions  # noqa: PLC0415

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO, **kwargs)
    return context


def running_graph_nodes(
    namespace: str = "/flexlink",
    domain_id: int | None = None,
    wait_s: float = 1.5,
    names: tuple[str, ...] = ("plant", "driver", "amplifier", "controller"),
    stop_check: Callable[[], None] | None = None,
) -> list[str]:
    """Return the graph nodes (``<namespace>/<name>``) already running on the ROS domain.

    Listens for ``wait_s`` [s] (discovery of running participants takes a moment; see
    ``flexlink up --discovery-wait``) and returns as soon as one is seen. Used by ``flexlink
    up`` and ``sim.launch.py`` to refuse starting a second graph on the same topics.
    ``stop_check`` is called every 50 ms (it may raise to abandon the wait).
    """
    context = init_context(domain_id=domain_id)
    node = Node("graph_probe", namespace=namespace, context=context)
    executor = make_executor(context)
    executor.add_node(node)
    found: set[str] = set()
    try:
        deadline = time.monotonic() + wait_s
        while time.monotonic() < deadline:
            if stop_check is not None:
                stop_check()
            executor.spin_once(timeout_sec=0.05)
            for name, ns in node.get_node_names_and_namespaces():
                if ns == namespace and name in names:
                    if not found:  # one is enough; a moment more to name the others
                        deadline = min(deadline, time.monotonic() + 0.3)
                    found.add(f"{ns}/{name}")
    finally:

        def _cleanup() -> None:
            executor.remove_node(node)
            node.destroy_node()
            executor.shutdown(timeout_sec=0.5)
            context.try_shutdown()

        from flexlink_bringup.interrupt import bounded  # noqa: PLC0415

        # seconds on a loaded machine: bounded, so a signal during the probe ends quickly
        bounded(_cleanup, 0.3 if stop_check is not None else 5.0, "the graph probe", lambda _: None)
    return sorted(found)
