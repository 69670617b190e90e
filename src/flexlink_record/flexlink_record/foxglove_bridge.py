"""The Foxglove side of the live-view bridge: channels with ``ros2msg`` schemas, parameters, server.

Pure library (no rclpy): the node in :mod:`flexlink_record.foxglove_bridge_node` maps ROS topics
and parameter services onto the pieces here.

* :class:`TopicChannels` keeps one Foxglove channel per ROS topic, with message encoding ``cdr``
  and the topic's ``ros2msg`` schema (the ``.msg`` text plus its dependencies, from
  :func:`flexlink_record.msgdefs.message_definition`), and forwards serialized CDR messages
  unchanged.
* :class:`BridgeListener` is the :class:`foxglove.websocket.ServerListener`: it wakes the node on
  (un)subscribe and answers parameter requests through a callback the node supplies.
* :func:`to_foxglove_parameter` maps one ROS parameter value onto a :class:`foxglove.Parameter`.
* :func:`start_bridge_server` starts the WebSocket server (``localhost:8765`` by default) with a
  bounded per-client backlog: a slow client loses its oldest messages, nothing queues without bound.

The server speaks the Foxglove WebSocket protocol; foxglove-sdk >= 0.9 names its subprotocol
``foxglove.sdk.v1`` (identical framing to the older ``foxglove.websocket.v1``).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, cast

import foxglove
from foxglove import Capability, Channel, Context, Parameter, ParameterType, Schema
from foxglove.websocket import ChannelView, Client, ServerListener, WebSocketServer

from flexlink_record.msgdefs import message_definition

__all__ = [
    "DEFAULT_PORT",
    "BridgeError",
    "BridgeListener",
    "FoxgloveWatcher",
    "TopicChannels",
    "foxglove_layout",
    "from_foxglove_value",
    "parameter_name",
    "split_parameter_name",
    "start_bridge_server",
    "to_foxglove_parameter",
]

#: Default TCP port of the Foxglove WebSocket server (the Foxglove app's default).
DEFAULT_PORT = 8765


class BridgeError(ValueError):
    """A bad bridge argument (port, topic type, parameter value); the message names the value."""


@dataclass(frozen=True)
class _Topic:
    name: str
    msgtype: str
    channel: Channel


class TopicChannels:
    """One Foxglove channel per ROS topic, advertised with the topic's ``ros2msg`` schema.

    Parameters
    ----------
    context : foxglove.Context
        The context the WebSocket server was started with; channels are created in it.

    Notes
    -----
    Thread safety: :meth:`log` may run in any thread; :meth:`sync` and :meth:`close` are meant
    for the node's executor thread.
    """

    def __init__(self, context: Context) -> None:
        self._context = context
        self._topics: dict[str, _Topic] = {}
        self._skipped: dict[str, tuple[str, str]] = {}  # topic -> (msgtype, reason)

    def sync(self, topics: Sequence[tuple[str, str]]) -> tuple[list[str], list[str]]:
        """Advertise new topics, unadvertise vanished ones; return ``(added, removed)`` names.

        Parameters
        ----------
        topics : sequence of (str, str)
            ``(topic, msgtype)`` pairs, ``msgtype`` as ``pkg/msg/Type``. A topic whose type has no
            installed ``.msg`` file is skipped (see :attr:`skipped`), never fatal.
        """
        wanted = dict(topics)
        removed = [t for t, entry in self._topics.items() if wanted.get(t) != entry.msgtype]
        for name in removed:
            self._topics.pop(name).channel.close()
        added: list[str] = []
        for name, msgtype in wanted.items():
            if name in self._topics or self._skipped.get(name, ("",))[0] == msgtype:
                continue
            try:
                schema = message_definition(msgtype)
            except (LookupError, ValueError, OSError) as exc:
                self._skipped[name] = (msgtype, str(exc))
                continue
            channel = Channel(
                name,
                schema=Schema(name=msgtype, encoding="ros2msg", data=schema.encode("utf-8")),
                message_encoding="cdr",
                context=self._context,
                metadata={"ros_type": msgtype},
            )
            self._topics[name] = _Topic(name, msgtype, channel)
            added.append(name)
        return added, removed

    @property
    def skipped(self) -> dict[str, str]:
        """Topics not advertised, by name, with the reason (missing ``.msg`` definition)."""
        return {name: reason for name, (_, reason) in self._skipped.items()}

    def topics(self) -> dict[str, str]:
        """Return the advertised topics: ``{topic: msgtype}``."""
        return {name: entry.msgtype for name, entry in self._topics.items()}

    def channel(self, topic: str) -> Channel | None:
        """Return the channel of ``topic`` or None when it is not advertised."""
        entry = self._topics.get(topic)
        return entry.channel if entry is not None else None

    def wanted(self) -> set[str]:
        """Return the topics at least one client is subscribed to (their ROS data is needed)."""
        return {name for name, entry in self._topics.items() if entry.channel.has_sinks()}

    def log(self, topic: str, data: bytes, log_time_ns: int) -> bool:
        """Forward one serialized CDR message of ``topic`` unchanged; False when not advertised.

        Parameters
        ----------
        topic : str
            ROS topic name.
        data : bytes
            The message as rclpy's ``raw=True`` subscription delivers it (CDR with its 4-byte
            encapsulation header), which is exactly Foxglove's ``cdr`` encoding.
        log_time_ns : int
            Receive time [ns] (the bridge node's clock).
        """
        entry = self._topics.get(topic)
        if entry is None:
            return False
        entry.channel.log(data, log_time=log_time_ns)
        return True

    def close(self) -> None:
        """Unadvertise every channel."""
        for entry in self._topics.values():
            entry.channel.close()
        self._topics.clear()


def parameter_name(node: str, name: str) -> str:
    """Return the Foxglove name of ROS parameter ``name`` of node ``node``: ``/ns/node.name``.

    The same convention as ``foxglove_bridge``: the fully qualified node name, a dot, the
    parameter name (which may itself contain dots).
    """
    return f"{node}.{name}"


def split_parameter_name(full: str) -> tuple[str, str]:
    """Inverse of :func:`parameter_name`: ``/ns/node.a.b`` -> ``("/ns/node", "a.b")``.

    Raises
    ------
    BridgeError
        When ``full`` has no node part or no parameter part.
    """
    slash = full.rfind("/")
    dot = full.find(".", slash + 1)
    if not full.startswith("/") or dot <= slash + 1 or dot == len(full) - 1:
        raise BridgeError(f"parameter name {full!r} is not '/namespace/node.parameter'")
    return full[:dot], full[dot + 1 :]


def to_foxglove_parameter(name: str, value: Any) -> Parameter:
    """Map a ROS parameter value (as ``rclpy`` gives it in Python) onto a Foxglove parameter.

    Parameters
    ----------
    name : str
        Foxglove parameter name (see :func:`parameter_name`).
    value : bool, int, float, str, bytes, list or None
        The value; ``None`` is an unset parameter. Floats keep their type on the wire
        (``ParameterType.Float64``), so ``kp = 2.0`` is not shown as the integer 2.

    Raises
    ------
    BridgeError
        When ``value`` is of a type ROS parameters do not have.
    """
    if value is None:
        return Parameter(name)
    if isinstance(value, bool | int | str):
        return Parameter(name, value=value)
    if isinstance(value, float):
        return Parameter(name, value=value, type=ParameterType.Float64)
    if isinstance(value, bytes | bytearray):
        return Parameter(name, value=bytes(value), type=ParameterType.ByteArray)
    if isinstance(value, Sequence) or hasattr(value, "tolist"):
        items = list(value.tolist() if hasattr(value, "tolist") else value)
        if items and all(isinstance(v, float) for v in items):
            return Parameter(name, value=items, type=ParameterType.Float64Array)
        if all(isinstance(v, bool | int | str | float) for v in items):
            return Parameter(name, value=items)
    kind = type(value).__name__
    raise BridgeError(
        f"parameter {name}: value {value!r} of type {kind} is not a ROS parameter value"
    )


def from_foxglove_value(parameter: Parameter) -> Any:
    """Return the Python value of a Foxglove parameter as ROS expects it (floats stay floats)."""
    value = parameter.get_value()
    if parameter.type == ParameterType.Float64 and isinstance(value, int | float | bool):
        return float(value)
    if parameter.type == ParameterType.Float64Array and isinstance(value, list):
        return [float(cast(float, v)) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        raise BridgeError(f"parameter {parameter.name}={value!r} is not a finite number")
    return value


#: ``(names) -> parameters`` with an empty ``names`` meaning all; called in a server thread.
GetParameters = Callable[[list[str]], list[Parameter]]
#: ``(parameters) -> parameters after the update``; called in a server thread.
SetParameters = Callable[[list[Parameter]], list[Parameter]]


class BridgeListener:
    """The server listener: wakes the node on (un)subscribe and serves parameter requests.

    Parameters
    ----------
    on_subscriptions_changed : callable
        Called (in a server thread) after a client subscribed or unsubscribed a channel; the node
        passes a guard-condition trigger so its executor thread updates the ROS subscriptions.
    get_parameters, set_parameters : callable, optional
        Parameter access (see :data:`GetParameters`, :data:`SetParameters`); without them the
        server offers no parameters.
    """

    def __init__(
        self,
        on_subscriptions_changed: Callable[[], None],
        get_parameters: GetParameters | None = None,
        set_parameters: SetParameters | None = None,
    ) -> None:
        self._changed = on_subscriptions_changed
        self._get = get_parameters
        self._set = set_parameters
        self._lock = threading.Lock()
        self.subscription_events = 0

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        """Wake the node: a client subscribed ``channel``."""
        with self._lock:
            self.subscription_events += 1
        self._changed()

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        """Wake the node: a client unsubscribed ``channel`` (or disconnected)."""
        with self._lock:
            self.subscription_events += 1
        self._changed()

    def on_get_parameters(
        self, client: Client, param_names: list[str], request_id: str | None = None
    ) -> list[Parameter]:
        """Return the requested parameters of the graph's nodes (all for empty ``param_names``)."""
        if self._get is None:
            return []
        return self._get(list(param_names))

    def on_set_parameters(
        self, client: Client, parameters: list[Parameter], request_id: str | None = None
    ) -> list[Parameter]:
        """Forward a parameter update to the owning nodes; return the values they now hold."""
        if self._set is None:
            return []
        return self._set(list(parameters))


def start_bridge_server(
    listener: BridgeListener,
    *,
    context: Context,
    host: str = "127.0.0.1",
    port: int = DEFAULT_PORT,
    message_backlog: int = 256,
    name: str = "flexlink",
    parameters: bool = True,
) -> WebSocketServer:
    """Start the Foxglove WebSocket server for ``context``'s channels.

    Parameters
    ----------
    listener : BridgeListener
        Subscription and parameter callbacks.
    context : foxglove.Context
        The context holding the bridge's channels.
    host : str
        Address to bind; ``127.0.0.1`` (this machine only) by default.
    port : int
        TCP port, 0..65535 (0 picks a free port; read it back from ``server.port``).
    message_backlog : int
        Messages buffered per client; when a slow client's buffer is full the oldest message is
        dropped (bounded memory, the 1 kHz graph never waits for a client).
    name : str
        Server name shown in the Foxglove app.
    parameters : bool
        Offer the nodes' parameters (``Capability.Parameters``).

    Raises
    ------
    BridgeError
        For an out-of-range port or backlog.
    OSError
        When the port cannot be bound.
    """
    if not 0 <= int(port) <= 65535:
        raise BridgeError(f"port={port!r} is not in 0..65535")
    if int(message_backlog) < 1:
        raise BridgeError(f"message_backlog={message_backlog!r} must be at least 1")
    capabilities = [Capability.Parameters] if parameters else []
    try:
        return foxglove.start_server(
            name=name,
            host=host,
            port=int(port),
            capabilities=capabilities,
            server_listener=cast(ServerListener, listener),
            supported_encodings=["cdr"],
            context=context,
            message_backlog_size=int(message_backlog),
        )
    except RuntimeError as exc:
        raise OSError(f"cannot start the Foxglove server on {host}:{port}: {exc}") from exc


def foxglove_layout(namespace: str = "/flexlink") -> dict[str, Any]:
    """Return the Foxglove app layout of the arm (the content of ``config/foxglove_layout.json``).

    Five Plot panels, the same signals and panels as ``flexlink plot``
    (:data:`flexlink_record.plot.SIGNALS`, :data:`flexlink_record.plot.PANELS`), next to a
    Parameters panel (the nodes' parameters through the bridge) and a diagnostics summary. The
    series use the receive time (``receiveTime``: the bridge's clock live, the recorder's in a
    bag), which is defined in every mode; ``header.stamp`` (the plant's clock) is sim time in
    lockstep and would fall outside a live window whose bridge runs on wall time. The classic
    layout-file form (``configById`` + mosaic ``layout``) that the Foxglove app's "Import from
    file..." (and Lichtblick) read.

    Parameters
    ----------
    namespace : str
        Namespace of the graph's topics.
    """
    from flexlink_record.plot import PANELS, SIGNALS  # noqa: PLC0415 (matplotlib-free import)

    ns = namespace.rstrip("/")
    colors = ("#4e98e2", "#f5774d", "#61cbff", "#b493ff")
    config: dict[str, Any] = {}
    plot_ids = []
    for k, title in enumerate(PANELS):
        panel_id = f"Plot!flexlink{k}"
        plot_ids.append(panel_id)
        paths = [
            {
                "value": f"{ns}/{s.topic}.{s.field}",
                "enabled": True,
                "timestampMethod": "receiveTime",
                "label": s.label,
                "color": colors[i % len(colors)],
                **({"lineInterpolation": "step", "lineStyle": "dashed"} if s.step else {}),
            }
            for i, s in enumerate(x for x in SIGNALS if x.panel == k)
        ]
        config[panel_id] = {
            "paths": paths,
            "foxglovePanelTitle": title,
            "showXAxisLabels": k == len(PANELS) - 1,
            "showYAxisLabels": True,
            "showLegend": True,
            "legendDisplay": "floating",
            "showPlotValuesInLegend": True,
            "isSynced": True,
            "xAxisVal": "timestamp",
            "sidebarDimension": 240,
        }
    config["Parameters!flexlink"] = {"title": "node parameters"}
    config["DiagnosticSummary!flexlink"] = {
        "minLevel": 0, "pinnedIds": [], "hardwareIdFilter": "", "topicToRender": "/diagnostics",
    }  # fmt: skip

    def column(ids: list[str]) -> Any:
        if len(ids) == 1:
            return ids[0]
        return {
            "first": ids[0],
            "second": column(ids[1:]),
            "direction": "column",
            "splitPercentage": round(100 / len(ids), 3),
        }

    return {
        "configById": config,
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {
            "first": column(plot_ids),
            "second": {
                "first": "Parameters!flexlink",
                "second": "DiagnosticSummary!flexlink",
                "direction": "column",
                "splitPercentage": 60,
            },
            "direction": "row",
            "splitPercentage": 70,
        },
    }


#: Quiet time after the last advertisement before the watcher subscribes [s].
_SETTLE_S = 0.2

#: Subprotocols a client offers: the SDK's name first, then the original ws-protocol name.
CLIENT_SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")


class FoxgloveWatcher:
    """A Foxglove WebSocket client in a background thread that subscribes channels as they appear.

    It stands in for the Foxglove app with a layout open (benchmarks, smoke checks): it subscribes
    every advertised channel whose topic starts with one of ``topic_prefixes`` and counts what
    arrives, without decoding. A context manager.

    Parameters
    ----------
    port : int
        The bridge's port.
    host : str
        The bridge's address.
    topic_prefixes : sequence of str
        Subscribe channels whose topic starts with one of these (all: ``("/",)``).
    connect_timeout_s : float
        How long :meth:`__enter__` waits for the connection and a first subscription [s].

    Attributes
    ----------
    messages, payload_bytes : int
        Message-data frames and their payload bytes received so far.
    per_topic : dict of str to int
        Messages per topic.
    """

    def __init__(
        self,
        port: int = DEFAULT_PORT,
        *,
        host: str = "127.0.0.1",
        topic_prefixes: Sequence[str] = ("/",),
        connect_timeout_s: float = 30.0,
    ) -> None:
        self.url = f"ws://{host}:{int(port)}"
        self.topic_prefixes = tuple(topic_prefixes)
        self.connect_timeout_s = float(connect_timeout_s)
        self.messages = 0
        self.payload_bytes = 0
        self.per_topic: dict[str, int] = {}
        self._subscribed = threading.Event()
        self._stop = threading.Event()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="foxglove-watcher", daemon=True)

    def __enter__(self) -> FoxgloveWatcher:
        self._thread.start()
        if not self._subscribed.wait(self.connect_timeout_s):
            self.close()
            why = f": {self._error}" if self._error else ""
            raise TimeoutError(
                f"no channel under {self.topic_prefixes} subscribed at {self.url} "
                f"within {self.connect_timeout_s:g} s{why}"
            )
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect and stop the thread."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)

    def _run(self) -> None:
        import asyncio  # noqa: PLC0415 (only the watcher needs it)

        try:
            asyncio.run(self._client())
        except Exception as exc:  # reported by __enter__ (connect) or ignored at shutdown
            self._error = exc

    async def _client(self) -> None:
        import asyncio  # noqa: PLC0415
        import json  # noqa: PLC0415

        import websockets  # noqa: PLC0415
        from websockets.typing import Subprotocol  # noqa: PLC0415

        deadline = time.monotonic() + self.connect_timeout_s
        while True:
            try:
                protocols = [Subprotocol(p) for p in CLIENT_SUBPROTOCOLS]
                ws = await websockets.connect(self.url, subprotocols=protocols)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.1)
        topics: dict[int, str] = {}  # subscription id (= channel id) -> topic
        pending: list[dict[str, Any]] = []
        last_advertise = 0.0
        async with ws:
            while not self._stop.is_set():
                # Subscribe once advertisements pause for _SETTLE_S: the SDK server can refuse
                # a subscription that arrives the instant a channel is advertised.
                if pending and time.monotonic() - last_advertise >= _SETTLE_S:
                    subs = [{"id": ch["id"], "channelId": ch["id"]} for ch in pending]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                    pending = []
                    self._subscribed.set()
                try:
                    frame = await asyncio.wait_for(ws.recv(), timeout=0.05)
                except TimeoutError:
                    continue
                if isinstance(frame, bytes):
                    if frame and frame[0] == 0x01 and len(frame) >= 13:
                        sub_id = int.from_bytes(frame[1:5], "little")
                        topic = topics.get(sub_id, "?")
                        self.messages += 1
                        self.payload_bytes += len(frame) - 13
                        self.per_topic[topic] = self.per_topic.get(topic, 0) + 1
                    continue
                op = json.loads(frame)
                if op.get("op") != "advertise":
                    continue
                for ch in op.get("channels", []):
                    if ch["id"] not in topics and ch["topic"].startswith(self.topic_prefixes):
                        topics[ch["id"]] = ch["topic"]
                        pending.append(ch)
                        last_advertise = time.monotonic()
