"""The amplifier node's thermal (I^2 t) state follows the episode as the offline amplifier does.

A real :class:`AmplifierNode` in this process; the commands go straight into its callback, in
orders a loaded machine produces (a resend whose answer left the 8-entry cache, a straggler after
the episode's last tick), and the node's thermal state is compared with the library's
:class:`flexlink_sim.amplifier.Amplifier` fed each tick once, as
:func:`flexlink_control.episode.simulate_episode` does. Both run ``Amplifier.drive_one`` on the
same values in the same order in one process, so they must agree bit for bit. A regression
test: a late command (a lower tick, an older stamp) zeroed the node's thermal state in the middle
of an episode, and a graph episode folded back later than the offline one (a CI failure of
tests/tuning/test_graph_backend.py under load).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
import rclpy
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.amplifier_node import AmplifierNode
from flexlink_sim.params import load_preset
from flexlink_sim.tick import AnswerCache
from rclpy.parameter import Parameter

from flexlink_msgs.msg import MotorCommand, Setpoint

pytestmark = pytest.mark.graph

MS = 1_000_000  # [ns]
ORIGIN_MS = 5000  # the episode's tick-0 stamp (sim time carries on across episodes)
VOLTS = 10.0  # 5 A at 0.5 A/V: the peak current, the thermal state climbs past 3^2 A^2


@pytest.fixture
def node() -> Iterator[AmplifierNode]:
    context = rclpy.Context()
    rclpy.init(context=context)
    made = AmplifierNode(
        context=context,
        parameter_overrides=[
            Parameter("preset", value="quanser_stage2"),
            Parameter("watchdog_timeout_s", value=10.0),  # never spun: its timers do not run
        ],
    )
    try:
        yield made
    finally:
        made.destroy_node()
        context.try_shutdown()


def offline() -> Amplifier:
    """The library amplifier of the node's preset (batch 1, 1 ms)."""
    return Amplifier(load_preset("quanser_stage2").amplifier, mode="current", batch=1, dt_s=1e-3)


def command(tick: int, origin_ms: int = ORIGIN_MS, volts: float = VOLTS) -> MotorCommand:
    msg = MotorCommand(tick=tick, voltage_v=volts)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod((origin_ms + tick) * MS, 10**9)
    return msg


def test_a_late_resend_neither_zeroes_nor_steps_the_thermal_state(node: AmplifierNode) -> None:
    ref = offline()
    for j in range(600):
        node._on_command(command(j))
        ref.drive_one(VOLTS)
        if j == 300:
            node._on_command(command(100))  # a resend of tick 100: its answer left the cache
        if j == 400:
            node._on_command(command(390))  # reordered past the cache (realtime, a loaded machine)
    assert node.counters["late_commands"] == 2
    assert node.amp.thermal_a2[0] > node.amp.params.max_continuous_current_a**2  # folded back
    np.testing.assert_array_equal(node.amp.thermal_a2, ref.thermal_a2)


def test_tick_0_resent_within_the_window_is_the_same_episode(node: AmplifierNode) -> None:
    ref = offline()
    for j in range(3):
        node._on_command(command(j))
        ref.drive_one(VOLTS)
    node.answers = AnswerCache(node.answers.bound)  # as if the answers had left the cache
    node._on_command(command(0))
    node._on_command(command(1))
    for j in range(3, 10):
        node._on_command(command(j))
        ref.drive_one(VOLTS)
    np.testing.assert_array_equal(node.amp.thermal_a2, ref.thermal_a2)


def test_the_next_episode_starts_from_a_cold_motor(node: AmplifierNode) -> None:
    for j in range(500):
        node._on_command(command(j))
    assert node.amp.thermal_a2[0] > 0.0
    ref = offline()
    for j in range(5):
        node._on_command(command(j, origin_ms=ORIGIN_MS + 1000))  # tick 0 with a later stamp
        ref.drive_one(VOLTS)
    np.testing.assert_array_equal(node.amp.thermal_a2, ref.thermal_a2)
    assert node.counters["late_commands"] == 0


def test_a_straggler_after_the_last_tick_does_not_arm_the_watchdog(node: AmplifierNode) -> None:
    node._on_setpoint(Setpoint(duration_s=0.05))  # ticks 0..49
    for j in range(50):
        node._on_command(command(j))
    assert not node.armed and node.counters["episode_ends"] == 1
    node._on_command(command(40))  # a late command (its answer left the cache)
    assert not node.armed, "a straggler re-armed the watchdog: it would trip after the episode"
    assert node.counters["late_commands"] == 1
