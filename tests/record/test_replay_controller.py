"""A replayed episode drives the real controller node as if it were live."""

from __future__ import annotations

import subprocess
from pathlib import Path
from typing import Any

import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile, ReliabilityPolicy
from record_support import NS, executable, make_episode, spin_until, write_episode_bag

from flexlink_msgs.msg import MotorCommand

pytestmark = pytest.mark.graph


def test_controller_answers_a_replayed_episode(
    tmp_path: Path, rclpy_context: object, start_node: Any
) -> None:
    episode = make_episode(n=1000)
    write_episode_bag(tmp_path / "bag", episode, prefix=NS)
    controller = start_node("flexlink_control", "controller", "-r", f"__ns:={NS}")
    node = Node("watch", context=rclpy_context)  # type: ignore[arg-type]
    executor = SingleThreadedExecutor(context=rclpy_context)  # type: ignore[arg-type]
    executor.add_node(node)
    answers: dict[int, float] = {}

    def on_command(msg: Any) -> None:
        answers.setdefault(int(msg.tick), float(msg.voltage_v))

    deep = QoSProfile(depth=5000, reliability=ReliabilityPolicy.BEST_EFFORT)
    sub = node.create_subscription(MotorCommand, f"{NS}/motor_voltage", on_command, deep)
    # The controller is up and its commands reach this test before the replay starts.
    assert spin_until(node, executor, lambda: sub.get_publisher_count() > 0, 30.0)
    params = AsyncParameterClient(node, f"{NS}/controller")
    replay = subprocess.Popen(
        [executable("flexlink_record", "replay"), "--ros-args", "-p", f"bag:={tmp_path / 'bag'}",
         "-p", "wait_for_subscribers_s:=30.0", "-p", "delay_s:=1.0"],
    )  # fmt: skip
    try:
        spin_until(node, executor, lambda: replay.poll() is not None, 60.0)
        spin_until(node, executor, lambda: len(answers) >= episode.tick.size, 2.0)
        assert params.wait_for_services(timeout_sec=10.0)
        future = params.get_parameters(["theta_d"])
        spin_until(node, executor, future.done, 10.0)
        theta_d = future.result().values[0].double_value
    finally:
        code = replay.wait(timeout=20)
        executor.remove_node(node)
        node.destroy_node()
    assert code == 0
    assert controller.stop() == 0, controller.output()
    # The controller answered the replayed ticks as live readings. In realtime mode it answers
    # the newest reading and skips what it could not keep up with (by design), and best effort
    # at 1 kHz drops some on a loaded 2-core machine: most ticks, not all, are answered.
    assert len(answers) >= 0.5 * episode.tick.size, len(answers)
    assert set(answers) <= set(episode.tick.tolist())
    # It took the replayed (latched) setpoint as its theta_d.
    assert theta_d == episode.theta_d_rad
