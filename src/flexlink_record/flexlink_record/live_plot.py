"""Live side of ``flexlink plot --live``: subscribe the plotted topics of a running graph.

:class:`LivePlotNode` feeds every message of the plotted topics (:data:`plot.TOPIC_TYPES`) into a
:class:`flexlink_record.plot.SignalCollector`; :func:`collect_live` records N seconds of them
(for a PNG), :func:`show_live` keeps a matplotlib window updated with the last seconds.
"""

from __future__ import annotations

import importlib
import os
import time
from collections.abc import Sequence
from functools import partial
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from flexlink_record.plot import TOPIC_TYPES, PlotError, SignalCollector, finite_duration, render
from flexlink_ros import LATCHED_QOS

__all__ = ["LivePlotNode", "collect_live", "show_live"]

#: Per-tick topics: best effort (matches every publisher, never slows one down), a deep enough
#: queue that a busy Python subscriber does not lose 1 kHz samples in bursts.
STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=200,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)


def _message_class(msgtype: str) -> Any:
    pkg, kind, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _check_namespace(namespace: str) -> str:
    if (
        not namespace.startswith("/")
        or "//" in namespace
        or (namespace.endswith("/") and namespace != "/")
    ):
        raise PlotError(f"namespace {namespace!r} must be absolute, e.g. /flexlink")
    return namespace.rstrip("/")


class LivePlotNode(Node):
    """Subscribes ``<namespace>/<topic>`` for every plotted topic and feeds a collector.

    Parameters
    ----------
    collector : SignalCollector
        Receives ``(msgtype, msg, receive time [ns])`` for each message.
    namespace : str
        Namespace of the graph, ``/flexlink`` by default.
    context : rclpy.context.Context, optional
        The rclpy context.
    """

    def __init__(
        self,
        collector: SignalCollector,
        namespace: str = "/flexlink",
        context: Context | None = None,
    ) -> None:
        super().__init__(f"flexlink_plot_{os.getpid()}", context=context)
        ns = _check_namespace(namespace)
        self.collector = collector
        self.first_message_s: float | None = None
        for topic, msgtype in TOPIC_TYPES.items():
            qos = LATCHED_QOS if topic == "setpoint" else STREAM_QOS  # a late viewer gets the last
            self.create_subscription(
                _message_class(msgtype), f"{ns}/{topic}", partial(self._on_msg, msgtype), qos
            )

    def _on_msg(self, msgtype: str, msg: Any) -> None:
        if self.first_message_s is None:
            self.first_message_s = time.monotonic()
        self.collector.add(msgtype, msg, time.time_ns())


def collect_live(
    duration_s: float,
    *,
    namespace: str = "/flexlink",
    time_source: str = "stamp",
    wait_s: float = 10.0,
    args: Sequence[str] | None = None,
) -> SignalCollector:
    """Record ``duration_s`` seconds of the plotted topics of a running graph.

    Parameters
    ----------
    duration_s : float
        Wall-clock seconds to record, counted from the first message [s].
    namespace : str
        Namespace of the graph.
    time_source : {"stamp", "log"}
        See :class:`flexlink_record.plot.SignalCollector`.
    wait_s : float
        How long to wait for the first message [s].
    args : sequence of str, optional
        ROS arguments for ``rclpy.init``.

    Raises
    ------
    PlotError
        When no message arrives within ``wait_s`` (names the namespace), or on a bad duration.
    """
    duration_s = finite_duration(duration_s)
    wait_s = finite_duration(wait_s, "wait_s")
    collector = SignalCollector(time_source)
    context = Context()
    rclpy.init(args=list(args) if args else None, context=context,
               signal_handler_options=SignalHandlerOptions.NO)  # fmt: skip
    executor = SingleThreadedExecutor(context=context)
    node = LivePlotNode(collector, namespace, context=context)
    executor.add_node(node)
    try:
        start = time.monotonic()
        while True:
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if node.first_message_s is None:
                if now - start > wait_s:
                    topics = ", ".join(f"{namespace.rstrip('/')}/{t}" for t in TOPIC_TYPES)
                    raise PlotError(f"no message on {topics} within {wait_s:g} s")
            elif now - node.first_message_s >= duration_s:
                break
    except KeyboardInterrupt:
        pass  # plot what arrived so far
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown(timeout_sec=0.5)
        rclpy.try_shutdown(context=context)
    return collector


def show_live(
    *,
    namespace: str = "/flexlink",
    window_s: float = 10.0,
    time_source: str = "stamp",
    refresh_s: float = 0.25,
    until_s: float | None = None,
    args: Sequence[str] | None = None,
) -> SignalCollector:
    """Open a matplotlib window with the last ``window_s`` seconds, until it is closed or Ctrl-C.

    Needs a display (an interactive matplotlib backend) to be seen. ``until_s`` closes the window
    after that many seconds [s] (None: only the user closes it). Returns the collected signals.
    """
    import matplotlib.pyplot as plt  # noqa: PLC0415 (GUI only here)

    window_s = finite_duration(window_s, "window")
    refresh_s = finite_duration(refresh_s, "refresh")
    # 1 kHz topics: a window of window_s seconds holds about 1000 * window_s samples per signal.
    collector = SignalCollector(time_source, max_samples=max(10, int(1000 * window_s)))
    context = Context()
    rclpy.init(args=list(args) if args else None, context=context,
               signal_handler_options=SignalHandlerOptions.NO)  # fmt: skip
    executor = SingleThreadedExecutor(context=context)
    node = LivePlotNode(collector, namespace, context=context)
    executor.add_node(node)
    fig = plt.figure(figsize=(10, 11), layout="constrained")
    stop_at = None if until_s is None else time.monotonic() + finite_duration(until_s, "until_s")
    try:
        while plt.fignum_exists(fig.number):
            if stop_at is not None and time.monotonic() >= stop_at:
                break
            end = time.monotonic() + refresh_s
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.02)
            if collector.present():
                render(collector, title=f"flexlink live ({namespace})", figure=fig)
            fig.canvas.draw_idle()
            plt.pause(0.001)
    except KeyboardInterrupt:
        pass
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown(timeout_sec=0.5)
        rclpy.try_shutdown(context=context)
        plt.close(fig)
    return collector
