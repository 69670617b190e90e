"""The lockstep controller answers ticks in sequence, whatever order the readings come in.

``strict_tick_order`` (lockstep): a tick whose predecessor is not answered yet waits for the
plant's resend of the predecessor, and an episode's ticks wait for its setpoint (the plant's
reset stamps it with the episode's tick-0 stamp; it travels on another topic and may come after
the first readings). A real controller node and a real subscription of its
``motor_voltage`` in this process; the readings go straight into the node's callbacks, in the
orders a lossy best-effort link can produce, and the test reads the ticks of the commands that
come out. A regression test: a fresh controller that got tick 1 before tick 0 answered tick 1,
then tick 0, and then deferred ticks 2 and 3 forever (the lockstep episode stalled).
"""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest
import rclpy
from flexlink_control.controller_node import ControllerNode
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy

from flexlink_msgs.msg import EncoderReading, MotorCommand, Setpoint, StrainGaugeReading

pytestmark = pytest.mark.graph


class Loop:
    """A strict-order controller, and the ticks of every command it publishes."""

    def __init__(self, context: rclpy.Context, setpoint_wait_s: float = 2.0) -> None:
        self.controller = ControllerNode(
            context=context,
            parameter_overrides=[
                Parameter("strict_tick_order", value=True),
                Parameter("setpoint_wait_s", value=setpoint_wait_s),
            ],
        )
        self.listener = rclpy.create_node("tick_order_listener", context=context)
        self.answered: list[int] = []
        self.volts: list[float] = []
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.listener.create_subscription(MotorCommand, "/motor_voltage", self._on_command, qos)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.listener)
        until = time.monotonic() + 10.0
        while self.controller.pub_cmd.get_subscription_count() < 1:
            assert time.monotonic() < until, "the listener never matched motor_voltage"
            self.executor.spin_once(timeout_sec=0.02)

    def _on_command(self, msg: MotorCommand) -> None:
        self.answered.append(int(msg.tick))
        self.volts.append(float(msg.voltage_v))

    def setpoint(self, origin_ms: int = 0, theta_d: float = 0.0) -> None:
        """The reset's setpoint of the episode whose tick 0 is stamped ``origin_ms``."""
        msg = Setpoint(hub_angle_rad=theta_d)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(origin_ms * 1_000_000, 10**9)
        self.controller._on_setpoint(msg)

    def feed(self, tick: int, origin_ms: int = 0, strain: bool = True) -> None:
        """Both readings of ``tick`` (stamp = origin + tick ms), or the encoder only."""
        ns = (origin_ms + tick) * 1_000_000
        enc = EncoderReading(tick=tick, angle_rad=0.01 * tick)
        enc.header.stamp.sec, enc.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        self.controller._on_encoder(enc)
        if strain:
            sg = StrainGaugeReading(tick=tick, tip_deflection_m=0.0)
            sg.header.stamp = enc.header.stamp
            self.controller._on_strain(sg)

    def ticks(self, expected: int) -> list[int]:
        """The answered ticks once ``expected`` commands came (or after 2 s)."""
        until = time.monotonic() + 2.0
        while len(self.answered) < expected and time.monotonic() < until:
            self.executor.spin_once(timeout_sec=0.02)
        self.executor.spin_once(timeout_sec=0.05)  # nothing more should come
        return list(self.answered)


@pytest.fixture
def loop() -> Iterator[Loop]:
    context = rclpy.Context()
    rclpy.init(context=context)
    made = Loop(context)
    made.setpoint(0)  # the first episode's setpoint (each test's episode at origin 0)
    try:
        yield made
    finally:
        made.executor.shutdown()
        made.controller.destroy_node()
        made.listener.destroy_node()
        context.try_shutdown()


def test_tick_1_before_tick_0_waits_for_tick_0(loop: Loop) -> None:
    loop.feed(1)  # tick 0 lost or late
    loop.feed(0)  # the plant's resend of tick 0
    loop.feed(2)
    loop.feed(3)
    assert loop.ticks(4) == [0, 1, 2, 3]
    assert loop.controller.counters["deferred"] == 1


def test_a_late_tick_0_of_the_next_episode(loop: Loop) -> None:
    for j in range(4):
        loop.feed(j)
    loop.setpoint(10)
    loop.feed(1, origin_ms=10)  # episode 2 (sim time carries on): tick 1 before tick 0
    loop.feed(0, origin_ms=10)
    loop.feed(2, origin_ms=10)
    assert loop.ticks(7) == [0, 1, 2, 3, 0, 1, 2]
    assert loop.controller.counters["episodes"] == 2


def test_a_lost_strain_reading_holds_the_next_tick(loop: Loop) -> None:
    for j in range(5):
        loop.feed(j)
    loop.feed(5, strain=False)  # the strain gauge of tick 5 lost
    loop.feed(6)  # waits
    loop.feed(5)  # resend of tick 5: then 5 and the waiting 6
    assert loop.ticks(7) == [0, 1, 2, 3, 4, 5, 6]


def test_a_controller_joining_a_running_episode(loop: Loop) -> None:
    loop.feed(500)
    loop.feed(501)
    assert loop.ticks(2) == [500, 501]


def test_a_restarted_plant_starts_again_at_tick_0(loop: Loop) -> None:
    loop.setpoint(1000)
    for j in range(3):
        loop.feed(j, origin_ms=1000)
    loop.setpoint(0)
    loop.feed(0)  # a new plant process: sim time from 0 again (older stamps)
    loop.feed(1)
    assert loop.ticks(5) == [0, 1, 2, 0, 1]


def test_readings_before_their_episodes_setpoint_wait_for_it(loop: Loop) -> None:
    for j in range(3):
        loop.feed(j)
    assert loop.ticks(3) == [0, 1, 2]
    # episode 2 starts at 10 ms with theta_d = 0.3 rad; its first readings come first
    loop.feed(0, origin_ms=10)
    loop.feed(1, origin_ms=10)
    assert loop.ticks(4) == [0, 1, 2]  # held: answered with the old setpoint they'd be wrong
    assert loop.controller.counters["awaiting_setpoint"] >= 1
    loop.setpoint(10, theta_d=0.3)
    loop.feed(2, origin_ms=10)
    assert loop.ticks(6) == [0, 1, 2, 0, 1, 2]
    assert loop.controller.theta_d == 0.3
    # PD on theta_d - theta: the held tick 0 (theta 0) is answered towards the new setpoint
    assert loop.volts[3] > 0.0 and loop.volts[0] == 0.0


def test_without_a_setpoint_an_episode_starts_after_setpoint_wait_s() -> None:
    """A plant that publishes no setpoint at its resets: held, then answered, counted."""
    context = rclpy.Context()
    rclpy.init(context=context)
    loop = Loop(context, setpoint_wait_s=0.2)
    try:
        loop.feed(0, origin_ms=50)
        assert loop.ticks(1) == []  # held (ticks() waited 2 s; the wait is re-checked on input)
        loop.feed(0, origin_ms=50)  # the plant's resend of the unanswered tick
        loop.feed(1, origin_ms=50)
        assert loop.ticks(2) == [0, 1]
        assert loop.controller.counters["setpoint_timeouts"] == 1
    finally:
        loop.executor.shutdown()
        loop.controller.destroy_node()
        loop.listener.destroy_node()
        context.try_shutdown()
