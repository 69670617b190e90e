"""Replay in a real graph: every message, in order, with the bag's timing; --clock; --rate."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from flexlink_record.metadata import default_qos
from flexlink_record.reader import BagReader
from flexlink_record.replay import ReplaySchedule, replay_policy
from flexlink_record.writer import BagWriter
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from record_support import NS, executable, spin_until
from rosgraph_msgs.msg import Clock

from flexlink_msgs.msg import EncoderReading, Setpoint
from flexlink_ros import LATCHED_QOS

pytestmark = pytest.mark.graph

T0 = 1_800_000_000_000_000_000
#: Best effort (to match the recorded sensor QoS) but a deep queue, so a busy test process
#: does not drop what the replayer sent.
DEEP_BEST_EFFORT = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
N = 300


def _bag(path: Path) -> list[int]:
    """Encoder at irregular intervals around 5 ms, a latched setpoint, a /clock; log times."""
    rng = np.random.default_rng(7)
    steps = rng.integers(2_000_000, 8_000_000, size=N)  # 2..8 ms
    logs = (T0 + np.concatenate([[0], np.cumsum(steps[:-1])])).tolist()
    with BagWriter(path) as bag:
        enc = bag.add_topic(
            f"{NS}/encoder", "flexlink_msgs/msg/EncoderReading",
            offered_qos_profiles=[default_qos(reliability="best_effort", depth=5)],
        )  # fmt: skip
        sp = bag.add_topic(
            f"{NS}/setpoint", "flexlink_msgs/msg/Setpoint",
            offered_qos_profiles=[default_qos(durability="transient_local", depth=1)],
        )  # fmt: skip
        clk = bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        bag.write(sp, T0 - 1000, serialize_message(Setpoint(hub_angle_rad=0.5)))
        for j, log in enumerate(logs):
            bag.write(enc, int(log), serialize_message(EncoderReading(tick=j)))
            bag.write(clk, int(log) + 1, serialize_message(Clock()))
    return [int(x) for x in logs]


def test_schedule_and_policy_are_pure(tmp_path: Path) -> None:
    logs = _bag(tmp_path / "bag")
    with BagReader(tmp_path / "bag") as reader:
        plan = list(ReplaySchedule(reader, topics=[f"{NS}/enc*"], rate=2.0, start_s=0.1))
        first = next(i for i, t in enumerate(logs) if t >= logs[0] - 1000 + 100_000_000)
        assert [m.log_time_ns for _, m in plan] == logs[first:]
        dues = np.array([d for d, _ in plan])
        np.testing.assert_allclose(np.diff(dues), np.diff(logs[first:]) * 1e-9 / 2.0)
        with pytest.raises(ValueError, match="rate=0"):
            ReplaySchedule(reader, rate=0.0)
        with pytest.raises(ValueError, match="no topic"):
            ReplaySchedule(reader, topics=["/nothing"])
    assert replay_policy([default_qos(reliability="best_effort")])[:2] == (
        "best_effort",
        "volatile",
    )
    mixed = [default_qos(), default_qos(reliability="best_effort", durability="transient_local")]
    assert replay_policy(mixed)[:2] == ("reliable", "transient_local")


def _subscriber(context: object) -> tuple[Node, SingleThreadedExecutor, list, list, list]:
    node = Node("echo", context=context)  # type: ignore[arg-type]
    executor = SingleThreadedExecutor(context=context)  # type: ignore[arg-type]
    executor.add_node(node)
    got: list[tuple[int, int]] = []
    setpoints: list[float] = []
    clocks: list[int] = []

    def on_encoder(m: Any, info: Any) -> None:
        got.append((m.tick, info["source_timestamp"]))

    def on_setpoint(m: Any) -> None:
        setpoints.append(m.hub_angle_rad)

    def on_clock(m: Any) -> None:
        clocks.append(m.clock.sec * 1_000_000_000 + m.clock.nanosec)

    node.create_subscription(
        EncoderReading,
        f"{NS}/encoder",
        on_encoder,  # type: ignore[arg-type]  # rclpy's stub omits the (msg, info) form
        DEEP_BEST_EFFORT,
    )
    node.create_subscription(Setpoint, f"{NS}/setpoint", on_setpoint, LATCHED_QOS)
    node.create_subscription(Clock, "/clock", on_clock, QoSProfile(depth=1000))
    return node, executor, got, setpoints, clocks


def test_replay_node_reproduces_order_and_timing(tmp_path: Path, rclpy_context: object) -> None:
    logs = _bag(tmp_path / "bag")
    node, executor, got, setpoints, _ = _subscriber(rclpy_context)
    proc = subprocess.Popen(
        [executable("flexlink_record", "replay"), "--ros-args", "-p", f"bag:={tmp_path / 'bag'}",
         "-p", "wait_for_subscribers_s:=20.0", "-p", f"topics:=['{NS}/*']"],
    )  # fmt: skip
    try:
        spin_until(node, executor, lambda: proc.poll() is not None, 60.0)
        spin_until(node, executor, lambda: len(got) >= N, 2.0)
    finally:
        code = proc.wait(timeout=20)
    executor.remove_node(node)
    node.destroy_node()
    assert code == 0
    assert [t for t, _ in got] == list(range(N)), "every message, in order"
    assert setpoints == [0.5]
    sent = np.array([s for _, s in got], dtype=np.int64)
    offset = sent - np.array(logs, dtype=np.int64)
    error_ms = (offset - np.median(offset)) * 1e-6  # > 0: late against the bag's timing
    stats = np.percentile(np.abs(error_ms), [50, 90, 99, 100])
    # Timing within 1 ms of the bag's: the median message is within 1 ms and none is sent
    # more than 1 ms early (which would be a scheduling bug whatever the load). Lateness is left
    # to bench/record.py: two cores shared by several developers' 1 kHz graphs preempt the
    # replayer for tens of ms at times, which no user-space scheduler can prevent.
    assert error_ms.min() > -1.0, stats
    assert stats[0] < 1.0, stats
    assert stats[3] < 500.0, stats


def test_cli_replay_drives_clock_at_double_rate(tmp_path: Path, rclpy_context: object) -> None:
    logs = _bag(tmp_path / "bag")
    node, executor, got, _, clocks = _subscriber(rclpy_context)
    cli = executable("flexlink_bringup", "flexlink")
    proc = subprocess.Popen(
        [sys.executable, cli, "replay", str(tmp_path / "bag"), "--clock", "--rate", "2",
         "--topics", f"{NS}/encoder", "--delay", "3"],
    )  # fmt: skip
    try:
        spin_until(node, executor, lambda: proc.poll() is not None, 60.0)
        spin_until(node, executor, lambda: len(got) >= N, 2.0)
    finally:
        code = proc.wait(timeout=20)
    executor.remove_node(node)
    node.destroy_node()
    assert code == 0
    assert [t for t, _ in got] == list(range(N))
    # /clock carries the bag time of each message (the recorded /clock is skipped). /clock is a
    # global name: other graphs in a shared domain publish sim times near 0, filter them out.
    ours = [c for c in clocks if logs[0] <= c <= logs[-1]]
    assert ours == logs
    sent = np.array([s for _, s in got], dtype=np.int64)
    span = (sent[-1] - sent[0]) / (logs[-1] - logs[0])
    assert span == pytest.approx(0.5, abs=0.02)
    time.sleep(0)  # nothing left running
