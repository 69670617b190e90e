"""``foxglove_bridge`` node: the running graph, live in the Foxglove app.

``ros2 run flexlink_record foxglove_bridge [--ros-args -p port:=8765]`` (``flexlink up --view``
starts it). It advertises every topic of the graph on a Foxglove WebSocket server with the topic's
``ros2msg`` schema and forwards the serialized CDR messages unchanged, and it shows the nodes'
parameters (fetched through their parameter services; edits are forwarded to them).

Cost control, so the 1 kHz loop is not slowed down:

* a ROS subscription exists only while a Foxglove client is subscribed to that topic's channel;
* subscriptions are ``raw=True`` (no deserialization in Python) and best effort unless every
  publisher is reliable and transient local (latched topics such as ``setpoint``);
* every thread of the bridge runs at niceness ``nice`` (10): under CPU load the plant, amplifier
  and controller get the processor first;
* each client has a bounded backlog (``message_backlog``): a slow client loses its oldest
  messages, nothing queues without bound and no publisher ever waits for the bridge.
"""

from __future__ import annotations

import importlib
import os
import threading
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import foxglove
from foxglove import Parameter as FoxParameter
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import GetParameters, ListParameters, SetParameters
from rclpy.client import Client
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.task import Future

from flexlink_record.foxglove_bridge import (
    DEFAULT_PORT,
    BridgeError,
    BridgeListener,
    TopicChannels,
    from_foxglove_value,
    parameter_name,
    split_parameter_name,
    start_bridge_server,
    to_foxglove_parameter,
)
from flexlink_ros import ParamSpec, declare_parameters, run_nodes, validate_parameters

__all__ = ["PARAMS", "FoxgloveBridgeNode", "lower_priority", "main", "subscription_qos"]

PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "port", DEFAULT_PORT, "TCP port of the Foxglove WebSocket server (0 = any free port)",
        low=0, high=65535, read_only=True,
    ),
    ParamSpec(
        "host", "127.0.0.1", "address the server binds (127.0.0.1 = this machine only)",
        read_only=True,
    ),
    ParamSpec(
        "message_backlog", 256,
        "messages buffered per client; when full the oldest is dropped [messages]",
        low=1, high=100000, read_only=True,
    ),
    ParamSpec(
        "discovery_period_s", 0.5, "period of topic discovery and parameter refresh [s]",
        low=0.05, high=60.0, read_only=True,
    ),
    ParamSpec(
        "parameter_timeout_s", 1.0, "timeout of one parameter request to the nodes [s]",
        low=0.05, high=10.0,
    ),
    ParamSpec(
        "topic_prefix", "", "bridge only topics whose name starts with this (empty = all)",
    ),
    ParamSpec(
        "nice", 10, "niceness of every bridge thread: under CPU load the 1 kHz graph goes first",
        low=0, high=19, read_only=True,
    ),
)  # fmt: skip


def lower_priority(nice: int) -> int:
    """Set the niceness of every thread of this process to at least ``nice``; return how many.

    Linux keeps a niceness per thread (the DDS, executor and WebSocket server threads were
    created before this call), so each task in ``/proc/self/task`` is set. Elsewhere only the
    calling thread changes. Never raises: a refused change leaves the thread as it was.
    """
    if nice <= 0:
        return 0
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        tids = [0]
    changed = 0
    for tid in tids:
        try:
            if os.getpriority(os.PRIO_PROCESS, tid) < nice:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
            changed += 1
        except OSError:
            continue
    return changed


def _message_class(msgtype: str) -> Any:
    """Return the Python message class of ``pkg/msg/Type``."""
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def subscription_qos(reliable: Sequence[bool], transient_local: Sequence[bool]) -> QoSProfile:
    """Return the QoS that matches every publisher of a topic at the least cost.

    Parameters
    ----------
    reliable, transient_local : sequence of bool
        One entry per publisher: whether it is reliable, whether it is transient local.

    Returns
    -------
    QoSProfile
        Keep last 100 (rides out a ~100 ms stall of the bridge at 1 kHz; bounded). Reliable +
        transient local only when every publisher is both (latched topics, so a late-joining
        viewer still gets the last value); best effort otherwise, which matches every
        publisher and never makes one retransmit to the bridge.
    """
    latched = bool(reliable) and all(reliable) and all(transient_local)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=100,
        reliability=ReliabilityPolicy.RELIABLE if latched else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class _ParamClients:
    """The parameter service clients of one remote node."""

    def __init__(self, node: Node, target: str) -> None:
        self.list = node.create_client(ListParameters, f"{target}/list_parameters")
        self.get = node.create_client(GetParameters, f"{target}/get_parameters")
        self.set = node.create_client(SetParameters, f"{target}/set_parameters")

    def clients(self) -> tuple[Client, ...]:
        return (self.list, self.get, self.set)


class _Fetch:
    """One pending parameter request over several nodes; completes once every node answered."""

    def __init__(self, on_done: Callable[[list[FoxParameter]], None]) -> None:
        self._on_done = on_done
        self._pending = 0
        self._started = False
        self._done = False
        self.result: list[FoxParameter] = []

    def add(self) -> None:
        self._pending += 1

    def finish_one(self, params: list[FoxParameter]) -> None:
        self.result.extend(params)
        self._pending -= 1
        self._maybe_done()

    def start(self) -> None:
        self._started = True
        self._maybe_done()

    def _maybe_done(self) -> None:
        if self._started and self._pending <= 0 and not self._done:
            self._done = True
            self._on_done(self.result)


class FoxgloveBridgeNode(Node):
    """Foxglove WebSocket server over the running graph (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("foxglove_bridge", **kwargs)
        self.values = declare_parameters(self, PARAMS)
        self.add_on_set_parameters_callback(partial(validate_parameters, PARAMS))
        self._fox_context = foxglove.Context()
        self._channels = TopicChannels(self._fox_context)
        self._subs: dict[str, Subscription] = {}
        self._param_clients: dict[str, _ParamClients] = {}
        self._requests: list[Callable[[], None]] = []
        self._requests_lock = threading.Lock()
        self._param_subscribed: set[str] = set()
        self._last_published: dict[str, Any] = {}
        # Server threads post work here; a short timer runs it in the executor thread (the
        # EventsExecutor that run_nodes uses has no guard conditions).
        self._wake_flag = threading.Event()
        self._wake_timer = self.create_timer(0.02, self._on_wake)
        self.forwarded = 0
        self._listener = _Listener(self)
        self._server = start_bridge_server(
            self._listener,
            context=self._fox_context,
            host=str(self.values["host"]),
            port=int(self.values["port"]),
            message_backlog=int(self.values["message_backlog"]),
        )
        self._timer = self.create_timer(float(self.values["discovery_period_s"]), self._on_timer)
        lower_priority(int(self.values["nice"]))
        self.get_logger().info(
            f"Foxglove WebSocket server on ws://{self.values['host']}:{self._server.port}"
        )
        self._on_timer()

    @property
    def port(self) -> int:
        """The TCP port the server listens on (useful with ``port:=0``)."""
        return int(self._server.port)

    def bridged_topics(self) -> dict[str, str]:
        """Return the advertised topics: ``{topic: pkg/msg/Type}``."""
        return self._channels.topics()

    # -- topics ------------------------------------------------------------------------------

    def _on_timer(self) -> None:
        prefix = str(self.get_parameter("topic_prefix").value)
        topics = [
            (name, types[0])
            for name, types in self.get_topic_names_and_types()
            if name.startswith(prefix) and len(types) == 1 and types[0].count("/") == 2
        ]
        added, removed = self._channels.sync(topics)
        for name in removed:
            self._unsubscribe(name)
        if added:
            self.get_logger().debug(f"advertised {added}")
        self._sync_subscriptions()
        if self._param_subscribed:
            self._start_fetch(sorted(self._param_subscribed), self._publish_changes)

    def _on_wake(self) -> None:
        if not self._wake_flag.is_set():
            return
        self._wake_flag.clear()
        with self._requests_lock:
            requests, self._requests = self._requests, []
        for request in requests:
            request()
        self._sync_subscriptions()

    def wake(self, request: Callable[[], None] | None = None) -> None:
        """Run ``request`` (if any) and a subscription update in the executor thread; any thread."""
        if request is not None:
            with self._requests_lock:
                self._requests.append(request)
        self._wake_flag.set()

    def _sync_subscriptions(self) -> None:
        wanted = self._channels.wanted()
        for name in set(self._subs) - wanted:
            self._unsubscribe(name)
        for name in wanted - set(self._subs):
            msgtype = self._channels.topics()[name]
            infos = self.get_publishers_info_by_topic(name)
            if not infos:
                continue  # no publisher yet: nothing to match; retried on the next discovery
            qos = subscription_qos(
                [i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos],
                [i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos],
            )
            try:
                msg_class = _message_class(msgtype)
            except (ImportError, AttributeError, ValueError) as exc:
                self.get_logger().warning(f"cannot subscribe {name} ({msgtype}): {exc}")
                continue
            self._subs[name] = self.create_subscription(
                msg_class, name, partial(self._forward, name), qos, raw=True
            )

    def _unsubscribe(self, name: str) -> None:
        sub = self._subs.pop(name, None)
        if sub is not None:
            self.destroy_subscription(sub)

    def _forward(self, topic: str, data: bytes) -> None:
        self._channels.log(topic, data, self.get_clock().now().nanoseconds)
        self.forwarded += 1

    # -- parameters --------------------------------------------------------------------------

    def _clients_of(self, target: str) -> _ParamClients:
        clients = self._param_clients.get(target)
        if clients is None:
            clients = self._param_clients[target] = _ParamClients(self, target)
        return clients

    def _remote_nodes(self) -> list[str]:
        me = self.get_fully_qualified_name()
        found = []
        for name, ns in self.get_node_names_and_namespaces():
            fqn = f"{ns.rstrip('/')}/{name}"
            if fqn != me and not name.startswith("_"):
                found.append(fqn)
        return sorted(found)

    def _start_fetch(
        self, names: list[str], on_done: Callable[[list[FoxParameter]], None]
    ) -> _Fetch:
        """Fetch parameters (all of every node when ``names`` is empty); executor thread only.

        Returns the fetch, whose ``result`` grows as the nodes answer.
        """
        fetch = _Fetch(on_done)
        wanted: dict[str, list[str]] = {}
        if names:
            for full in names:
                try:
                    node, param = split_parameter_name(full)
                except BridgeError:
                    continue
                wanted.setdefault(node, []).append(param)
        else:
            wanted = {node: [] for node in self._remote_nodes()}
        for node, params in wanted.items():
            clients = self._clients_of(node)
            if not clients.get.service_is_ready():
                continue
            fetch.add()
            if params:
                self._get_values(clients, node, params, fetch)
            else:
                future = clients.list.call_async(ListParameters.Request(depth=0))
                future.add_done_callback(partial(self._on_listed, clients, node, fetch))
        fetch.start()
        return fetch

    def _on_listed(self, clients: _ParamClients, node: str, fetch: _Fetch, future: Future) -> None:
        response = future.result()
        names = list(response.result.names) if response is not None else []
        if not names:
            fetch.finish_one([])
            return
        self._get_values(clients, node, sorted(names), fetch)

    def _get_values(
        self, clients: _ParamClients, node: str, names: list[str], fetch: _Fetch
    ) -> None:
        future = clients.get.call_async(GetParameters.Request(names=names))

        def done(fut: Future) -> None:
            response = fut.result()
            params: list[FoxParameter] = []
            if response is not None:
                for name, value in zip(names, response.values, strict=False):
                    try:
                        python_value = parameter_value_to_python(value)
                        params.append(
                            to_foxglove_parameter(parameter_name(node, name), python_value)
                        )
                    except (BridgeError, RuntimeError, ValueError):
                        continue
            fetch.finish_one(params)

        future.add_done_callback(done)

    def get_parameters_blocking(self, names: list[str]) -> list[FoxParameter]:
        """Fetch parameters of the graph's nodes (any thread but the executor's).

        Waits at most ``parameter_timeout_s`` and returns what arrived by then.
        """
        event = threading.Event()
        fetches: list[_Fetch] = []

        def on_done(_params: list[FoxParameter]) -> None:
            event.set()

        self.wake(lambda: fetches.append(self._start_fetch(names, on_done)))
        event.wait(float(self.get_parameter("parameter_timeout_s").value))
        # what arrived by then: a node that never answers (a process killed without leaving the
        # graph) must not hide the others' parameters
        return list(fetches[0].result) if fetches else []

    def set_parameters_blocking(self, params: list[FoxParameter]) -> list[FoxParameter]:
        """Forward a Foxglove parameter update to the owning nodes; return their new values."""
        by_node: dict[str, list[ParameterMsg]] = {}
        names: list[str] = []
        for param in params:
            try:
                node, name = split_parameter_name(param.name)
                msg = Parameter(name, value=from_foxglove_value(param)).to_parameter_msg()
            except (BridgeError, TypeError, ValueError) as exc:
                self.get_logger().warning(f"refused parameter update {param.name}: {exc}")
                continue
            by_node.setdefault(node, []).append(msg)
            names.append(param.name)
        event = threading.Event()
        timeout = float(self.get_parameter("parameter_timeout_s").value)

        def send() -> None:
            pending = [len(by_node)]

            def one_done(node: str, fut: Future) -> None:
                response = fut.result()
                if response is not None:
                    for result in response.results:
                        if not result.successful:
                            self.get_logger().warning(f"{node} refused: {result.reason}")
                pending[0] -= 1
                if pending[0] <= 0:
                    event.set()

            if not by_node:
                event.set()
            for node, msgs in by_node.items():
                future = self._clients_of(node).set.call_async(
                    SetParameters.Request(parameters=msgs)
                )
                future.add_done_callback(partial(one_done, node))

        self.wake(send)
        event.wait(timeout)
        return self.get_parameters_blocking(names) if names else []

    def parameters_subscribed(self, names: list[str], subscribed: bool) -> None:
        """Track the parameters clients watch; they are refreshed every discovery period."""

        def update() -> None:
            if subscribed:
                self._param_subscribed.update(names)
            else:
                self._param_subscribed.difference_update(names)
                for name in names:
                    self._last_published.pop(name, None)

        self.wake(update)

    def _publish_changes(self, params: list[FoxParameter]) -> None:
        changed = []
        for param in params:
            value = param.get_value()
            if self._last_published.get(param.name, object()) != value:
                self._last_published[param.name] = value
                changed.append(param)
        if changed:
            self._server.publish_parameter_values(changed)

    def destroy_node(self) -> None:
        """Stop the server and unadvertise the channels, then destroy the node."""
        self._server.stop()
        self._channels.close()
        super().destroy_node()


class _Listener(BridgeListener):
    """:class:`BridgeListener` wired to a :class:`FoxgloveBridgeNode`."""

    def __init__(self, node: FoxgloveBridgeNode) -> None:
        super().__init__(node.wake, node.get_parameters_blocking, node.set_parameters_blocking)
        self._node = node

    def on_parameters_subscribe(self, param_names: list[str]) -> None:
        """Start refreshing ``param_names`` (Foxglove parameter subscription)."""
        self._node.parameters_subscribed(list(param_names), True)

    def on_parameters_unsubscribe(self, param_names: list[str]) -> None:
        """Stop refreshing ``param_names``."""
        self._node.parameters_subscribed(list(param_names), False)


def main(args: Sequence[str] | None = None) -> int:
    """Run the bridge until Ctrl-C or SIGTERM; ``ros2 run flexlink_record foxglove_bridge``.

    Returns 2 with a one-line message when the port is taken or a parameter is out of range.
    """
    return run_nodes([FoxgloveBridgeNode], args)


if __name__ == "__main__":
    raise SystemExit(main())
