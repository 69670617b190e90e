"""The ``replay`` node: republish a bag with its original timing and QoS.

``ros2 run flexlink_record replay --ros-args -p bag:=runs/<bag> [-p rate:=1.0 -p loop:=true
-p clock:=true -p topics:="['/flexlink/*']" -p start_s:=2.0]``

Raw publishers of each recorded type publish the recorded CDR bytes, so ``ros2 topic echo`` and
the controller see the messages as live. With ``clock`` the node publishes ``/clock`` (the bag's
log time, at most every ``1/clock_rate_hz``) so that ``use_sim_time`` nodes follow the bag; the
recorded ``/clock`` is then not replayed.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Sequence
from typing import Any

from flexlink_sim.tick import sec_nanosec
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from flexlink_record.errors import BagError
from flexlink_record.reader import BagReader
from flexlink_record.replay import ReplaySchedule, replay_policy, wait_until
from flexlink_ros import (
    NodeRuntime,
    ParamSpec,
    declare_parameters,
    run_nodes,
    validate_parameters,
)

__all__ = ["REPLAY_PARAMS", "ReplayNode", "main"]

#: The replay node's parameters (one declaration: node, ``flexlink replay`` and docs read it).
REPLAY_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("bag", "", "Bag directory (or .mcap file) to replay", read_only=True),
    ParamSpec("rate", 1.0, "Playback speed factor (2: twice as fast)", 0.01, 100.0,
              read_only=True),
    ParamSpec("loop", False, "Start over at the end of the bag", read_only=True),
    ParamSpec("clock", False, "Publish /clock from the bag's time (for use_sim_time nodes)",
              read_only=True),
    ParamSpec("clock_rate_hz", 1000.0, "Most /clock messages per second of bag time [Hz]",
              1.0, 100000.0, read_only=True),
    ParamSpec("topics", ["*"], "Topic patterns to replay (fnmatch)", read_only=True),
    ParamSpec("start_s", 0.0, "Skip this much of the bag's beginning [s]", 0.0, 1.0e9,
              read_only=True),
    ParamSpec("delay_s", 0.5, "Wait before the first message, for discovery [s]", 0.0, 3600.0,
              read_only=True),
    ParamSpec("wait_for_subscribers_s", 0.0,
              "Wait up to this long until every replayed topic has a subscriber [s]",
              0.0, 3600.0, read_only=True),
)  # fmt: skip

#: Busy-wait this long before each message [s]: absorbs the sleep wake-up latency of a loaded
#: machine (a shorter spin measured p99 ~1.1 ms late here with other processes running).
_SPIN_S = 1.5e-3

_RELIABILITY = {
    "reliable": ReliabilityPolicy.RELIABLE,
    "best_effort": ReliabilityPolicy.BEST_EFFORT,
}
_DURABILITY = {
    "volatile": DurabilityPolicy.VOLATILE,
    "transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
}


def _import_type(msgtype: str) -> Any:
    pkg, kind, name = msgtype.split("/")
    module = __import__(f"{pkg}.{kind}", fromlist=[name])
    return getattr(module, name)


class ReplayNode(Node):
    """Republish one bag; :meth:`play` runs the playback loop (see the module docstring)."""

    def __init__(self, *, node_name: str = "replay", **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self.runtime: NodeRuntime | None = None
        self.values = declare_parameters(self, REPLAY_PARAMS)
        self.add_on_set_parameters_callback(self._on_set)
        p = self.values
        if not p["bag"]:
            raise BagError("parameter bag is empty: give the bag to replay (-p bag:=runs/<bag>)")
        self.reader = BagReader(p["bag"])
        exclude = ["/clock"] if p["clock"] else []
        self.schedule = ReplaySchedule(
            self.reader,
            topics=p["topics"],
            exclude=exclude,
            start_s=p["start_s"],
            rate=p["rate"],
        )
        self.publishers_by_topic: dict[str, Publisher] = {}
        for name, info in self.schedule.topics.items():
            reliability, durability, depth = replay_policy(info.offered_qos_profiles)
            qos = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=depth,
                reliability=_RELIABILITY[reliability],
                durability=_DURABILITY[durability],
            )
            self.publishers_by_topic[name] = self.create_publisher(
                _import_type(info.msgtype), name, qos
            )
        self.clock_pub = self.create_publisher(Clock, "/clock", 10) if p["clock"] else None
        self.published = 0
        self.passes = 0

    def _on_set(self, params: list[Parameter]) -> SetParametersResult:
        return validate_parameters(REPLAY_PARAMS, params)

    def wait_for_subscribers(self, stop: threading.Event, executor: Any) -> None:
        """Wait (spinning) until each replayed topic has a subscriber, at most the timeout."""
        deadline = time.monotonic() + self.values["wait_for_subscribers_s"]
        while not stop.is_set() and time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in self.publishers_by_topic.values()):
                return
            executor.spin_once(timeout_sec=0.02)

    def play(self, stop: threading.Event, executor: Any) -> None:
        """Replay the bag (and again while ``loop``) until done or ``stop`` is set."""
        period_ns = round(1e9 / self.values["clock_rate_hz"])
        # Read the whole window first: decompressing a chunk mid-playback would stall the
        # timing by milliseconds (and a reader thread would take the GIL for as long).
        plan = list(self.schedule)
        while not stop.is_set():
            t0 = time.perf_counter()
            last_clock = -(2**62)
            for due, message in plan:
                deadline = t0 + due
                while deadline - time.perf_counter() > 0.005 and not stop.is_set():
                    executor.spin_once(
                        timeout_sec=min(0.05, deadline - time.perf_counter() - 0.003)
                    )
                if stop.is_set():
                    return
                wait_until(deadline, spin_s=_SPIN_S)
                if self.clock_pub is not None and message.log_time_ns - last_clock >= period_ns:
                    clock = Clock()
                    clock.clock.sec, clock.clock.nanosec = sec_nanosec(message.log_time_ns)
                    self.clock_pub.publish(clock)
                    last_clock = message.log_time_ns
                self.publishers_by_topic[message.topic].publish(message.data)
                self.published += 1
            self.passes += 1
            if not self.values["loop"]:
                return

    def destroy_node(self) -> None:
        """Close the bag, then destroy the node."""
        self.reader.close()
        super().destroy_node()

    def bind_runtime(self, runtime: NodeRuntime) -> None:
        """Get the executor and stop flag from run_nodes (:meth:`run_forever` uses them)."""
        self.runtime = runtime

    def run_forever(self) -> int:
        """Wait for subscribers and ``delay_s``, replay, give the last messages a moment; 0.

        The loop of ``ros2 run flexlink_record replay`` (flexlink_ros.run_nodes); a signal ends
        it early.
        """
        if self.runtime is None:
            raise RuntimeError("the replay needs the runtime of run_nodes")
        executor, stop = self.runtime.executor, self.runtime.stop
        self.wait_for_subscribers(stop, executor)
        end = time.monotonic() + self.values["delay_s"]
        while not stop.is_set() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        self.play(stop, executor)
        # Give reliable / transient-local subscribers a moment to take the last messages.
        end = time.monotonic() + 0.2
        while not stop.is_set() and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.02)
        self.get_logger().info(f"replayed {self.published} messages")
        return 0


def main(args: Sequence[str] | None = None) -> int:
    """Replay until the bag ends (or, with ``loop``, until Ctrl-C / SIGTERM)."""
    # single: the replay paces itself between spin_once calls (a spin budget per message)
    return run_nodes([ReplayNode], args, executor_kind="single")


if __name__ == "__main__":
    sys.exit(main())
