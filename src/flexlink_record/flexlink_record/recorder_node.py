"""The ``recorder`` node: record the graph's topics into a rosbag2 MCAP bag.

``ros2 run flexlink_record recorder [--ros-args -p output_dir:=runs -p scenario:=step]``

Subscribes, with raw (serialized) subscriptions, to every topic that matches ``include`` and no
``exclude`` pattern, also to topics that appear later (a discovery timer), with the type from
``get_topic_names_and_types`` and a QoS compatible with all publishers.

The hot path has no executor: the recording subscriptions sit in a callback group that no
executor runs (:class:`DrainedGroup`), and every ``drain_period_s`` the recorder's loop takes all
waiting messages from each queue (``take_message``, CDR bytes plus the middleware's receive and
source timestamps) and hands them to :class:`~flexlink_record.writer.BagWriter` in receive-time
order. One executor wake-up per period instead of one per message: at 7 topics x 1 kHz this
costs about a third of the CPU of the cheapest rclpy callback (bench/record.py). The queue depth
(``queue_depth``) bounds how long a period may be. Discovery, parameter queries and chunk
deadlines run on a ``SingleThreadedExecutor`` between drains. The run's metadata
(``run_metadata_file`` from ``flexlink up``: preset, gains, model; software versions; the recorder's
own parameters) goes into the MCAP Metadata record ``flexlink_run``, and the parameters of every
node under ``parameter_namespace`` into ``flexlink_parameters``. Ctrl-C / SIGTERM finalize the bag.

Messages the middleware lost before a recording queue (the QoS event "message lost", see
:class:`LostCounter`) are counted per topic, warned about while recording, logged at the end and
written into the bag as the MCAP Metadata record ``flexlink_lost_messages`` (topic -> count, also
0), which ``flexlink bag info`` shows. A bag without that record (a recovered one) was not
counted.
"""

from __future__ import annotations

import gc
import json
import sys
import time
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import rclpy
from flexlink_sim.tick import sec_nanosec
from rcl_interfaces.msg import SetParametersResult
from rcl_interfaces.srv import GetParameters, ListParameters
from rclpy.callback_groups import CallbackGroup
from rclpy.client import Client
from rclpy.event_handler import (
    EventHandler,
    QoSMessageLostInfo,
    SubscriptionEventCallbacks,
    UnsupportedEventTypeError,
)
from rclpy.executors import (
    Executor,
    ShutdownException,
    TimeoutException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from flexlink_record.errors import BagError
from flexlink_record.info import LOST_METADATA_NAME
from flexlink_record.metadata import INFINITE_DURATION
from flexlink_record.recording import (
    DEFAULT_EXCLUDE,
    DEFAULT_INCLUDE,
    TopicFilter,
    bag_name,
    load_run_metadata_file,
    software_versions,
    subscription_policy,
)
from flexlink_record.writer import BagWriter, WriterOptions
from flexlink_ros import (
    NodeRuntime,
    ParamSpec,
    declare_parameters,
    run_nodes,
    validate_parameters,
)

__all__ = [
    "LOST_WARNING_PERIOD_S",
    "RECORDER_PARAMS",
    "DrainedGroup",
    "LostCounter",
    "RecorderNode",
    "main",
    "qos_to_dict",
]

#: The recorder's parameters (one declaration: node, docs and tests read it).
RECORDER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("output_dir", "runs", "Runs directory; the bag is created inside it", read_only=True),
    ParamSpec(
        "bag_name", "", "Bag directory name; empty: <YYYYmmdd_HHMMSS>_<scenario> (UTC)",
        read_only=True,
    ),
    ParamSpec("scenario", "run", "Scenario name used in the bag name and metadata", read_only=True),
    ParamSpec("include", list(DEFAULT_INCLUDE), "Topic patterns to record (fnmatch)",
              read_only=True),
    ParamSpec("exclude", list(DEFAULT_EXCLUDE), "Topic patterns never recorded (fnmatch)",
              read_only=True),
    ParamSpec("discovery_period_s", 0.2, "How often new topics and nodes are looked for [s]",
              0.05, 60.0, read_only=True),
    ParamSpec("chunk_size_bytes", 1 << 20, "Close an MCAP chunk at this uncompressed size [bytes]",
              1024, 1 << 30, read_only=True),
    ParamSpec("chunk_duration_s", 0.5,
              "Close an MCAP chunk when its oldest message is this old [s]: loss bound on a kill",
              0.001, 3600.0, read_only=True),
    ParamSpec("fsync_period_s", 1.0, "fsync the bag at least this often [s]; 0: every chunk",
              0.0, 3600.0, read_only=True),
    ParamSpec("compression", "zstd", "MCAP chunk compression", choices=("zstd", "lz4", "none"),
              read_only=True),
    ParamSpec("min_free_bytes", 64 << 20, "Refuse to start with less free disk space [bytes]",
              0, 1 << 50, read_only=True),
    ParamSpec("reserve_bytes", 1 << 20,
              "Disk space set aside at start and freed when the disk fills, so the bag can "
              "still be finalized [bytes]; 0: none",
              0, 1 << 30, read_only=True),
    ParamSpec("queue_depth", 10000,
              "Depth of each recording subscription's queue [messages]. Fast DDS holds at most "
              "5000 (max_samples) and counts what a full queue refuses as lost; at a depth of "
              "5000 or less a full queue drops its oldest message uncounted",
              1, 100000, read_only=True),
    ParamSpec("run_metadata_file", "",
              "YAML/JSON mapping stored as run metadata (preset, gains, model); empty: none",
              read_only=True),
    ParamSpec("parameter_namespace", "/flexlink",
              "Record the parameters of every node under this namespace; empty: none",
              read_only=True),
    ParamSpec("drain_period_s", 0.02,
              "Take the waiting messages of every recording queue this often [s]",
              0.0005, 0.1, read_only=True),
)  # fmt: skip

#: How often the housekeeping executor (the recorder's parameter services, replies to its
#: parameter queries) gets a pass [s]; a SingleThreadedExecutor pass costs ~1 ms of CPU here.
HOUSEKEEPING_PERIOD_S = 0.1

#: At most one "messages lost" warning per topic in this many seconds [s]; the next one gives
#: the messages lost since the last, and :meth:`RecorderNode.close` logs every topic's total.
LOST_WARNING_PERIOD_S = 1.0

_POLICY = {
    "reliable": ReliabilityPolicy.RELIABLE,
    "best_effort": ReliabilityPolicy.BEST_EFFORT,
    "volatile": DurabilityPolicy.VOLATILE,
    "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
}


def _duration(value: Any) -> dict[str, int]:
    ns = int(getattr(value, "nanoseconds", 0))
    if ns >= 2**63 - 1 or ns < 0:
        return dict(INFINITE_DURATION)
    sec, nsec = sec_nanosec(ns)
    return {"sec": sec, "nsec": nsec}


def qos_to_dict(qos: QoSProfile) -> dict[str, Any]:
    """Return an rclpy QoS profile in rosbag2 metadata-v9 form (lower-case policy names)."""
    return {
        "history": qos.history.name.lower(),
        "depth": int(qos.depth),
        "reliability": qos.reliability.name.lower(),
        "durability": qos.durability.name.lower(),
        "deadline": _duration(qos.deadline),
        "lifespan": _duration(qos.lifespan),
        "liveliness": qos.liveliness.name.lower(),
        "liveliness_lease_duration": _duration(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def _never_called(_data: bytes) -> None:  # a DrainedGroup subscription's callback
    raise AssertionError("a drained subscription was run by an executor")


def _import_type(msgtype: str) -> Any:
    pkg, kind, name = msgtype.split("/")
    module = __import__(f"{pkg}.{kind}", fromlist=[name])
    return getattr(module, name)


class DrainedGroup(CallbackGroup):
    """A callback group whose subscriptions no executor runs: they are drained by their owner.

    Executors only wait on entities whose group ``can_execute`` them, so a subscription here
    never wakes an executor; its messages wait in the middleware queue until taken.

    rclpy puts a subscription's QoS event handlers (:class:`~rclpy.event_handler.EventHandler`:
    message lost, incompatible QoS, incompatible type, ...) in the subscription's group. Those
    this group lets the executor that has the node run, as a reentrant group would: they are
    rare, cheap, and the only way the middleware reports a lost message or a publisher that
    cannot match. (When this group refused every entity, rclpy's default "offering incompatible
    QoS" warning never ran for a recorded topic either.)
    """

    def can_execute(self, entity: Any) -> bool:
        """Only the group's event handlers; never a subscription."""
        return isinstance(entity, EventHandler)

    def beginning_execution(self, entity: Any) -> bool:
        """As :meth:`can_execute` (event handlers may run concurrently: no state is shared)."""
        return isinstance(entity, EventHandler)

    def ending_execution(self, entity: Any) -> None:
        """Nothing to release."""
        return None


class LostCounter:
    """Messages of one recorded topic that the middleware reported lost (its message-lost event).

    Called by the topic's ``message_lost`` event handler with rmw's ``rmw_message_lost_status_t``;
    :attr:`total` is the middleware's running total (``total_count``) for this subscription.
    With Fast DDS (rmw_fastrtps_cpp, 2.14) a message counts as lost when a later message of the
    same publisher arrives and the sequence numbers between them never did: dropped in the
    shared-memory transport (a full port queue or segment while the recorder is descheduled),
    lost on the network, refused by a full reader history (its ``max_samples`` resource limit,
    5000 by default, which caps ``queue_depth``), or, on a reliable topic, no longer kept by
    the publisher when the recorder asked for it. Not counted: messages that a full
    ``KEEP_LAST`` queue replaced (``queue_depth`` <= 5000: the oldest waiting message is dropped
    silently), a publisher's last messages when none follows them, its first ones when none
    had arrived before them, messages sent before the recorder's subscription matched, and the
    messages of a publisher that never matched (incompatible QoS: rclpy's warning says so).

    A warning is logged when the total grows, at most once per ``LOST_WARNING_PERIOD_S``; losses
    that come sooner are warned about by a later :meth:`warn_if_due` (the recorder's loop calls
    it every housekeeping pass).
    """

    def __init__(self, topic: str, warn: Callable[[str], Any]) -> None:
        self.topic = topic
        self.total = 0
        self._warn = warn
        self._warned_total = 0
        self._warned_at = -float("inf")

    def __call__(self, status: QoSMessageLostInfo) -> None:
        """Take the middleware's status; warn when messages were lost since the last warning."""
        self.total = max(self.total, int(status.total_count))
        self.warn_if_due()

    def warn_if_due(self) -> None:
        """Warn of the messages lost since the last warning, unless it was too recent."""
        now = time.monotonic()
        if self.total > self._warned_total and now - self._warned_at >= LOST_WARNING_PERIOD_S:
            new = self.total - self._warned_total
            self._warn(
                f"{self.topic}: the middleware lost {new} message(s) before the recording queue "
                f"({self.total} on this topic so far); they are not in the bag "
                '(docs/recording.md, "Known limits")'
            )
            self._warned_total = self.total
            self._warned_at = now


class RecorderNode(Node):
    """Record matching topics, raw, into one bag; see the module docstring."""

    def __init__(self, *, node_name: str = "recorder", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.runtime: NodeRuntime | None = None
        self.values = declare_parameters(self, RECORDER_PARAMS)
        self.add_on_set_parameters_callback(self._on_set)
        p = self.values
        self.filter = TopicFilter.from_lists(p["include"], p["exclude"])
        options = WriterOptions(
            chunk_size_bytes=p["chunk_size_bytes"],
            chunk_duration_s=p["chunk_duration_s"],
            fsync_period_s=p["fsync_period_s"],
            compression=p["compression"],
            min_free_bytes=p["min_free_bytes"],
            reserve_bytes=p["reserve_bytes"],
        )
        run_file = p["run_metadata_file"]
        extra = load_run_metadata_file(run_file) if run_file else {}
        name = p["bag_name"] or bag_name(p["scenario"])
        self.bag_path = Path(p["output_dir"]).expanduser() / name
        self.writer = BagWriter(self.bag_path, options)
        self.failed: str | None = None
        self._subs: dict[str, Any] = {}
        self._drained = DrainedGroup()
        # messages lost in the middleware, per recorded topic (None: the rmw cannot count them)
        self._lost: dict[str, LostCounter | None] = {}
        # (subscription handle, message type, channel id) of every recorded topic
        self._queues: list[tuple[Any, Any, int]] = []
        # messages taken in the last drain but received after it began: written next time, so
        # the bag's log times never go backwards across drains
        self._held: list[tuple[int, int, int, bytes]] = []
        self._param_clients: dict[str, tuple[Client, Client]] = {}
        self._param_done: set[str] = set()
        self._node_params: dict[str, dict[str, Any]] = {}
        run: dict[str, Any] = {
            "scenario": p["scenario"],
            "started_utc": datetime.now(UTC).isoformat(),
            "software": software_versions(
                ["flexlink_record", "flexlink_sim", "flexlink_control", "flexlink_tuning",
                 "flexlink_bringup", "flexlink_msgs", "rclpy"]
            ),
            "recorder": {k: v for k, v in p.items()},
        }  # fmt: skip
        for key, value in extra.items():
            run[str(key)] = value
        self.writer.add_run_metadata(run)
        self.discover()  # then every discovery_period_s from the recorder's loop (_record)
        self.get_logger().info(f"recording to {self.bag_path}")

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        return validate_parameters(RECORDER_PARAMS, params)

    # -- hot path --------------------------------------------------------------------------
    def drain(self) -> int:
        """Take every waiting message of every recorded topic into the bag; return the count.

        Messages are written in order of the middleware's receive time (``log_time``; the
        source time is the ``publish_time``). Those received after this drain began are held
        back to the next one, so log times are non-decreasing across the whole bag.
        """
        if self.failed is not None or self.writer.closed:
            return 0
        cutoff = time.time_ns()
        batch = self._held
        self._held = []
        for handle, msg_type, channel_id in self._queues:
            take = handle.take_message
            while True:
                taken = take(msg_type, True)
                if taken is None:
                    break
                data, info = taken
                received = info["received_timestamp"] or time.time_ns()
                batch.append((received, channel_id, info["source_timestamp"] or received, data))
        batch.sort()  # by receive time (the tuples' first field)
        write = self.writer.write
        held = self._held
        written = 0
        try:
            for item in batch:
                received, channel_id, source, data = item
                if received > cutoff:
                    held.append(item)
                    continue
                write(channel_id, received, data, source)
                written += 1
            self.writer.tick()  # also when nothing came: the open chunk still ages
        except BagError as exc:
            self._fail(str(exc))
        return written

    def flush_held(self) -> None:
        """Write the messages held back by the last drain (at shutdown)."""
        held, self._held = self._held, []
        try:
            for received, channel_id, source, data in held:
                self.writer.write(channel_id, received, data, source)
        except BagError as exc:
            self._fail(str(exc))

    def _fail(self, reason: str) -> None:
        if self.failed is None:
            self.failed = reason
            self.get_logger().error(f"recording stopped: {reason}")

    # -- discovery -------------------------------------------------------------------------
    def discover(self) -> None:
        """Subscribe to new matching topics; query the parameters of new nodes."""
        if self.failed is not None or self.writer.closed:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or not types or not self.filter.matches(topic):
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # only subscribers so far: wait for a publisher to copy its QoS
            msgtype = types[0]
            if len(types) > 1:
                self.get_logger().warning(f"{topic} has several types {types}; recording {msgtype}")
            try:
                msg_class = _import_type(msgtype)
                profiles = [qos_to_dict(i.qos_profile) for i in infos]
                channel_id = self.writer.add_topic(topic, msgtype, offered_qos_profiles=profiles)
            except (ImportError, AttributeError, ValueError, LookupError) as exc:
                self.get_logger().error(f"cannot record {topic} ({msgtype}): {exc}")
                self._subs[topic] = None
                continue
            reliability, durability = subscription_policy(profiles)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=self.values["queue_depth"],
                reliability=_POLICY[reliability],
                durability=_POLICY[durability],
            )
            sub = self._subscribe(topic, msg_class, qos)
            self._subs[topic] = sub
            self._queues.append((sub.handle, sub.msg_type, channel_id))
            self.get_logger().debug(f"recording {topic} [{msgtype}] {reliability}/{durability}")
        self._query_parameters()

    def _subscribe(self, topic: str, msg_class: Any, qos: QoSProfile) -> Any:
        """Create the raw, drained subscription of ``topic`` with a message-lost counter."""
        counter = LostCounter(topic, self.get_logger().warning)
        try:
            sub = self.create_subscription(
                msg_class, topic, _never_called, qos, callback_group=self._drained, raw=True,
                event_callbacks=SubscriptionEventCallbacks(message_lost=counter),
            )  # fmt: skip
        except UnsupportedEventTypeError:  # an rmw without the message-lost event
            self.get_logger().warning(f"{topic}: the middleware cannot count lost messages")
            self._lost[topic] = None
            return self.create_subscription(
                msg_class, topic, _never_called, qos, callback_group=self._drained, raw=True
            )
        self._lost[topic] = counter
        return sub

    def warn_lost(self) -> None:
        """Warn of losses held back by the rate limit (see :meth:`LostCounter.warn_if_due`)."""
        for counter in self._lost.values():
            if counter is not None:
                counter.warn_if_due()

    def lost_counts(self) -> dict[str, int]:
        """Return the messages lost in the middleware so far per counted topic (see LostCounter)."""
        return {t: c.total for t, c in self._lost.items() if c is not None}

    def _query_parameters(self) -> None:
        space = self.values["parameter_namespace"].rstrip("/")
        if not self.values["parameter_namespace"]:
            return
        me = self.get_fully_qualified_name()
        for name, namespace in self.get_node_names_and_namespaces():
            fqn = (namespace.rstrip("/") + "/" + name) if namespace != "/" else "/" + name
            if fqn == me or fqn in self._param_done:
                continue
            if not (fqn.startswith(space + "/") or namespace == space):
                continue
            clients = self._param_clients.get(fqn)
            if clients is None:
                clients = (
                    self.create_client(ListParameters, f"{fqn}/list_parameters"),
                    self.create_client(GetParameters, f"{fqn}/get_parameters"),
                )
                self._param_clients[fqn] = clients
            if not (clients[0].service_is_ready() and clients[1].service_is_ready()):
                continue
            self._param_done.add(fqn)
            future = clients[0].call_async(ListParameters.Request())
            future.add_done_callback(lambda f, n=fqn: self._on_list(n, f))

    def _on_list(self, fqn: str, future: Any) -> None:
        result = future.result()
        if result is None:
            return
        names = list(result.result.names)
        request = GetParameters.Request(names=names)
        get_future = self._param_clients[fqn][1].call_async(request)
        get_future.add_done_callback(lambda f: self._on_get(fqn, names, f))

    def _on_get(self, fqn: str, names: list[str], future: Any) -> None:
        result = future.result()
        if result is None or self.writer.closed:
            return
        values = {
            n: parameter_value_to_python(v) for n, v in zip(names, result.values, strict=False)
        }
        self._node_params[fqn] = values
        try:
            self.writer.add_metadata(
                "flexlink_parameters", {fqn: json.dumps(values, sort_keys=True, default=str)}
            )
        except BagError as exc:
            self._fail(str(exc))

    # -- shutdown --------------------------------------------------------------------------
    def close(self, executor: Executor | None = None) -> None:
        """Finalize the bag (idempotent); logs the per-topic counts and the messages lost.

        ``executor`` (the housekeeping executor, with this node still in it) gets one more pass
        without waiting after the last drain, so message-lost events already signalled are
        counted. The lost counts go into the MCAP Metadata record ``flexlink_lost_messages``
        (topic -> count, every counted topic, 0 included) and ``metadata.yaml`` ``custom_data``.
        """
        if self.writer.closed:
            return
        if self.failed is None:
            self.drain()
            self.flush_held()
        if executor is not None:
            try:  # each counted topic has 3 event handlers; the rest are parameter replies
                _run_ready_callbacks(executor, limit=16 + 4 * len(self._lost))
            except Exception as exc:  # the bag is finalized whatever a callback did
                self.get_logger().warning(f"last message-lost events not taken: {exc!r}")
        lost = self.lost_counts()
        if not self.writer.closed:
            try:
                self.writer.add_metadata(LOST_METADATA_NAME, {t: str(n) for t, n in lost.items()})
            except BagError as exc:
                self._fail(str(exc))
            self.writer.custom_data[LOST_METADATA_NAME] = json.dumps(lost, sort_keys=True)
        if self._node_params:
            self.writer.custom_data["flexlink_parameters"] = json.dumps(
                self._node_params, sort_keys=True, default=str
            )
        counts = self.writer.topic_counts()
        stopped_early = self.failed is not None
        finalized = True
        try:
            self.writer.close()
        except BagError as exc:
            finalized = False
            self._fail(str(exc))
        if not stopped_early and finalized:
            self.get_logger().info(
                f"bag {self.bag_path} closed: {sum(counts.values())} messages on "
                f"{len(counts)} topics"
            )
        else:
            self.get_logger().error(self._early_end(counts, finalized))
        self._log_lost(lost)

    def _early_end(self, counts: dict[str, int], finalized: bool) -> str:
        """Return the line of a recording that stopped early (disk full): what the bag keeps.

        A finalized bag is read back (``bag info``): what the file holds, not what was handed
        to the writer (the chunk whose write failed may be lost).
        """
        if finalized:
            from flexlink_record.info import bag_info  # noqa: PLC0415

            try:
                info = bag_info(self.bag_path)
            except (BagError, OSError) as exc:
                return f"bag {self.bag_path} finalized but not readable back: {exc}"
            ticks = sum(e.received for e in info.episodes)
            spans = ", ".join(f"{e.first_tick}-{e.last_tick}" for e in info.episodes) or "none"
            return (
                f"bag {self.bag_path} finalized after the recording stopped: it keeps "
                f"{info.message_count} messages on {len(info.topics)} topics, {ticks} encoder "
                f"ticks (ticks {spans})"
            )
        ticks = max((n for t, n in counts.items() if t.endswith("/encoder")), default=0)
        kept = f"{sum(counts.values())} messages on {len(counts)} topics, {ticks} encoder ticks"
        return (
            f"bag {self.bag_path} not finalized ({self.failed}): up to {kept} were written; "
            f"when there is space again run: flexlink bag recover {self.bag_path}"
        )

    def _log_lost(self, lost: dict[str, int]) -> None:
        """Log the per-topic lost totals: a warning when any, else one info line."""
        if not lost:
            return
        listed = ", ".join(f"{t} {n}" for t, n in sorted(lost.items()))
        total = sum(lost.values())
        if total:
            self.get_logger().warning(
                f"{total} message(s) lost in the middleware, not in the bag: {listed} "
                '(docs/recording.md, "Known limits")'
            )
        else:
            self.get_logger().info(f"messages lost in the middleware: none ({listed})")

    def destroy_node(self) -> None:
        """Finalize the bag, then destroy the node."""
        self.close()
        super().destroy_node()

    def bind_runtime(self, runtime: NodeRuntime) -> None:
        """Get the executor and stop flag from run_nodes (:meth:`run_forever` uses them)."""
        self.runtime = runtime

    def run_forever(self) -> int:
        """Drain until the stop flag is set or the recording fails; finalize; return the code.

        The loop of ``ros2 run flexlink_record recorder`` (flexlink_ros.run_nodes): every
        ``drain_period_s`` the queued messages are written, every ``discovery_period_s`` new
        topics are looked for, and the housekeeping callbacks (parameters, message-lost events)
        run without waiting. Returns 0, or 1 when the recording failed.
        """
        if self.runtime is None:
            raise RuntimeError("the recorder's loop needs the runtime of run_nodes")
        executor, stop = self.runtime.executor, self.runtime.stop
        try:
            # The hot path allocates no reference cycles: keep the start-up objects out of the
            # cyclic collector and make its passes rare, so no collection pauses the drain.
            gc.freeze()
            gc.set_threshold(100_000, 50, 100)
            period = float(self.values["drain_period_s"])
            next_drain = time.monotonic() + period
            next_housekeeping = 0.0
            discovery_period = float(self.values["discovery_period_s"])
            next_discovery = time.monotonic() + discovery_period
            while not stop.is_set() and self.failed is None and rclpy.ok():
                now = time.monotonic()
                if now >= next_discovery:
                    self.discover()
                    next_discovery = now + discovery_period
                if now >= next_housekeeping:
                    _run_ready_callbacks(executor)
                    self.warn_lost()
                    next_housekeeping = now + HOUSEKEEPING_PERIOD_S
                delay = next_drain - time.monotonic()
                if delay > 0.0:
                    time.sleep(delay)
                self.drain()
                next_drain += period
                if next_drain < time.monotonic():  # fell behind (descheduled): no burst
                    next_drain = time.monotonic() + period
        finally:
            self.close(executor)  # with the node still in it: the last message-lost events
        return 0 if self.failed is None else 1


def main(args: Sequence[str] | None = None) -> int:
    """Run the recorder until Ctrl-C / SIGTERM; the bag is finalized on the way out.

    Exit codes: 0 stopped by a signal with the bag finalized, 1 the recording failed (the bag
    keeps what was written: the log says how to recover it), 2 a bad parameter or path.
    """
    # single: the drain loop runs the ready housekeeping callbacks itself, without waiting
    return run_nodes([RecorderNode], args, executor_kind="single")


def _run_ready_callbacks(executor: Executor, limit: int = 16) -> None:
    """Run the callbacks that are ready now (at most ``limit``), without waiting."""
    for _ in range(limit):
        try:
            handler = executor.wait_for_ready_callbacks(timeout_sec=0.0)[0]
        except (TimeoutException, ShutdownException):
            return
        handler()
        error = handler.exception()
        if error is not None:
            raise error


if __name__ == "__main__":
    sys.exit(main())
