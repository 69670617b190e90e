"""Continuous realtime mode with real processes: the graph streams from start-up, follows theta_d.

Plant, amplifier and controller run as separate processes with ``continuous: true`` (what
``flexlink up --forever`` and ``sim.launch.py`` start); the test process only listens and
commands, as a ROS user would: a ``setpoint`` message, a ``theta_d`` parameter change and the
``move_hub`` action each move the hub; killing the controller drops the drive. Rates and timings
are measured in bench/ (not asserted here).
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from flexlink_bringup.episode import init_context
from graph_harness import PROBE_QOS, ROOT, RunningGraph, node_log, spin_until, start_graph
from rclpy.action import ActionClient
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_srvs.srv import SetBool

from flexlink_msgs.action import MoveHub
from flexlink_msgs.msg import EncoderReading, MotorDrive, Setpoint, StrainGaugeReading
from flexlink_msgs.srv import ResetEpisode
from flexlink_ros import LATCHED_QOS

pytestmark = pytest.mark.graph

#: One encoder count of the presets (4096 counts per revolution) [rad].
COUNT_RAD = 2 * math.pi / 4096


class Stream:
    """Keeps every message of a topic (appended by the subscription callback)."""

    def __init__(self) -> None:
        self.msgs: list[Any] = []

    def __call__(self, msg: Any) -> None:
        self.msgs.append(msg)


@dataclass
class Side:
    """A node for calls (parameters, enable, reset, the action), in a participant of its own.

    In the probes' participant an answer would wait behind the 1 kHz streams they receive: a
    busy test process takes them slower than they come, and the middleware's receive queue
    (8192 messages deep, config/fastdds.xml) delivers in order, so an answer can wait for
    many seconds. A second rclpy context is a second DDS participant with its own queue.
    """

    node: Node
    executor: Executor
    params: AsyncParameterClient
    enable: Any


@dataclass
class Graph:
    """The running continuous graph, its side node and the streams the test listens to.

    The probe's subscriptions run on a ``SingleThreadedExecutor`` of their own: with an
    ``EventsExecutor`` not being spun, the middleware's receive thread waits for the GIL on
    every message (thousands a second) and the side node's service answers queue behind them.
    """

    graph: RunningGraph
    side: Side
    probe: Executor
    enc: Stream
    sg: Stream
    drive: Stream

    def spin_until(self, cond: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Spin the probe's executor until ``cond()`` (failing on a dead node process)."""
        self.graph.check_alive()
        spin_until(self.probe, cond, timeout_s, what)

    def answer(self, call: Callable[[], Any], what: str) -> Any:
        """Call a service from the side node; ask again when no answer came within 2 s.

        A service client that the server has not discovered yet loses its first answer (the
        request reaches the server, the response has no reader yet): under load discovery
        takes seconds. Every call made here is idempotent.
        """
        deadline = time.monotonic() + 30.0
        while True:
            self.graph.check_alive()
            future = call()
            try:
                spin_until(self.side.executor, future.done, 2.0, what)
                return future.result()
            except AssertionError:
                if time.monotonic() > deadline:
                    raise

    def set(self, **values: Any) -> list[Any]:
        params = [Parameter(k, value=v) for k, v in values.items()]
        result = self.answer(lambda: self.side.params.set_parameters(params), "set_parameters")
        return list(result.results)

    def theta_d(self) -> float:
        result = self.answer(lambda: self.side.params.get_parameters(["theta_d"]), "get")
        return float(result.values[0].double_value)

    def enable(self) -> None:
        """Re-enable the amplifier (docs/use-like-a-robot.md, after a trip); wait for drive.

        On a loaded machine a start-up stall of the controller can trip the watchdog before
        the test's subscriptions even match: that is the watchdog doing its job, and the
        documented recovery is ``~/enable``.
        """
        request = SetBool.Request(data=True)
        self.answer(lambda: self.side.enable.call_async(request), "enable")
        n = len(self.drive.msgs)
        self.spin_until(
            lambda: any(m.enabled and not m.fault for m in self.drive.msgs[n:]), 30.0, "drive"
        )

    def tripped_since(self, n: int) -> bool:
        """Whether the amplifier's watchdog tripped in the drives from index ``n`` on."""
        return any(m.fault and "watchdog" in m.fault_reason for m in self.drive.msgs[n:])

    def settles_at(self, target: float, timeout_s: float) -> None:
        """Spin until every encoder reading of the last 0.5 s (500 ticks) is within 2 %.

        At least 10 readings of those ticks must have arrived (a test process on a busy machine
        receives only part of the best-effort 1 kHz stream: ~100 readings/s seen here).

        Raises :class:`TrippedError` when the watchdog trips meanwhile (the drive is gone).
        """
        band = max(0.02 * abs(target), COUNT_RAD)
        start, drives = len(self.enc.msgs), len(self.drive.msgs)

        def inside() -> bool:
            if self.tripped_since(drives):
                raise TrippedError
            readings = self.enc.msgs[start:]
            if not readings:
                return False
            newest = int(readings[-1].tick)
            first = int(readings[0].tick)
            last = [m for m in readings[-500:] if int(m.tick) > newest - 500]
            return (
                newest - first >= 500
                and len(last) >= 10
                and all(abs(m.angle_rad - target) <= band for m in last)
            )

        self.spin_until(inside, timeout_s, f"the hub within 2 % of {target} rad")

    def move(self, command: Callable[[], Any], target: float) -> Any:
        """Enable, ``command()`` and wait until the hub is within 2 % of ``target``.

        A watchdog trip meanwhile is no failure of the move: the whole machine stalled for
        more than the watchdog time (measured here under other developers' load: the plant's
        own SCHED_FIFO loop woke up to 21 ms late, about once in 10-30 s; docs/use-like-a-
        robot.md). Then the documented recovery (re-enable) and the same command again, at
        most three times.
        """
        for attempt in range(3):
            self.enable()
            result = command()
            try:
                self.settles_at(target, 30.0)
                return result
            except TrippedError:
                if attempt == 2:
                    raise AssertionError("the watchdog tripped in each of 3 attempts") from None
        return None


class TrippedError(Exception):
    """The amplifier's watchdog tripped while the test waited for the hub."""


#: The amplifier's watchdog for the tests of moves [s]: this shared 2-core VM stalls everything,
#: the plant's SCHED_FIFO loop included, for up to ~55 ms (measured under other developers'
#: load, about once in 1-30 s), which trips the default 10 ms watchdog, as it should. The moves
#: are not about the watchdog; the kill test keeps the default.
MOVE_WATCHDOG_S = 0.1

#: The rig preset's gains (config/gains/quanser_stage2_ga.yaml), the launch file's default.
RIG_GAINS = ROOT / "config" / "gains" / "quanser_stage2_ga.yaml"


@contextlib.contextmanager
def open_graph(tmp_path: Path, watchdog_s: float) -> Iterator[Graph]:
    """Run the continuous graph, the amplifier's watchdog at ``watchdog_s``; close it after."""
    graph = start_graph(
        tmp_path,
        mode="realtime",
        continuous=True,
        collect=False,
        # what flexlink up --forever and sim.launch.py run by default: the rig's preset
        # (graph.yaml, quanser_stage2) with its GA gains
        gains=RIG_GAINS,
        params={"amplifier": {"watchdog_timeout_s": watchdog_s}},
    )
    try:
        probe = Node("continuous_probe", namespace="/flexlink", context=graph.context)
        probe_ex = SingleThreadedExecutor(context=graph.context)
        probe_ex.add_node(probe)
        enc, sg, drive = Stream(), Stream(), Stream()
        probe.create_subscription(EncoderReading, "encoder", enc, PROBE_QOS)
        probe.create_subscription(StrainGaugeReading, "strain_gauge", sg, PROBE_QOS)
        probe.create_subscription(MotorDrive, "motor_drive", drive, PROBE_QOS)
        side_context = init_context()
        node = Node("test_user", namespace="/flexlink", context=side_context)
        executor = SingleThreadedExecutor(context=side_context)
        executor.add_node(node)
        params = AsyncParameterClient(node, "/flexlink/controller")
        enable = node.create_client(SetBool, "/flexlink/amplifier/enable")
        assert params.wait_for_services(timeout_sec=30.0)
        assert enable.wait_for_service(timeout_sec=30.0)
        yield Graph(graph, Side(node, executor, params, enable), probe_ex, enc, sg, drive)
        for ex, n in ((executor, node), (probe_ex, probe)):
            ex.remove_node(n)
            n.destroy_node()
            ex.shutdown(timeout_sec=0.5)
        side_context.try_shutdown()
    finally:
        graph.close()


@pytest.fixture
def continuous(tmp_path: Path) -> Iterator[Graph]:
    with open_graph(tmp_path, MOVE_WATCHDOG_S) as graph:
        yield graph


def test_streams_from_start_up_and_follows_setpoint_and_parameter(
    continuous: Graph, tmp_path: Path
) -> None:
    g = continuous
    # No service call: the readings come by themselves, ticks advancing.
    g.spin_until(lambda: len(g.enc.msgs) >= 500 and len(g.sg.msgs) >= 500, 60.0, "readings")
    for stream in (g.enc, g.sg):
        ticks = [int(m.tick) for m in stream.msgs]
        assert all(b > a for a, b in itertools.pairwise(ticks)), "ticks go backwards"
        assert ticks[-1] - ticks[0] >= 499
    # The controller holds the hub where it found it (0 rad) and answers every tick.
    g.spin_until(lambda: len(g.drive.msgs) >= 100, 30.0, "the amplifier's drives")
    assert g.theta_d() == pytest.approx(0.0, abs=COUNT_RAD)

    pub = g.side.node.create_publisher(Setpoint, "setpoint", LATCHED_QOS)
    spin_until(g.side.executor, lambda: pub.get_subscription_count() >= 1, 30.0, "controller")
    g.move(lambda: pub.publish(Setpoint(hub_angle_rad=0.3, tip_position_m=0.3 * 0.22)), 0.3)
    assert g.theta_d() == 0.3

    results = g.move(lambda: g.set(theta_d=-0.2), -0.2)
    assert results[0].successful, results[0].reason

    # Beyond the limit switches: refused with the reason, by parameter and by topic.
    refused = g.set(theta_d=1.6)
    assert not refused[0].successful
    assert "1.6" in refused[0].reason
    pub.publish(Setpoint(hub_angle_rad=1.6, tip_position_m=1.6 * 0.22))
    spin_until(
        g.side.executor, lambda: "refused: theta_d=1.6" in node_log(tmp_path), 10.0, "refusal"
    )
    assert g.theta_d() == -0.2
    # Episodes are refused with the reason while the plant runs continuously.
    reset = g.side.node.create_client(ResetEpisode, "/flexlink/plant/reset_episode")
    assert reset.wait_for_service(timeout_sec=30.0)
    request = ResetEpisode.Request(initial_hub_angle_rad=0.0, setpoint_rad=0.1, duration_s=1.0)
    answer = g.answer(lambda: reset.call_async(request), "reset_episode")
    assert not answer.success
    assert "continuous" in answer.message
    g.graph.check_alive()


def test_move_hub_action_settles_with_metrics(continuous: Graph) -> None:
    g = continuous
    g.spin_until(lambda: len(g.enc.msgs) >= 100, 60.0, "readings")
    client = ActionClient(g.side.node, MoveHub, "/flexlink/controller/move_hub")
    assert client.wait_for_server(timeout_sec=30.0)
    feedback: list[Any] = []

    def send(goal: MoveHub.Goal) -> Any:
        sent = client.send_goal_async(goal, feedback_callback=feedback.append)
        spin_until(g.side.executor, sent.done, 20.0, "goal acceptance")
        handle = sent.result()
        assert handle.accepted
        result = handle.get_result_async()
        spin_until(g.side.executor, result.done, 40.0, "the move's result")
        return result.result().result

    results = []
    for _ in range(3):  # again after a watchdog trip, as in Graph.move
        g.enable()
        drives = len(g.drive.msgs)
        results.append(send(MoveHub.Goal(target_angle_rad=0.4, tolerance_rad=0.0, timeout_s=20.0)))
        if results[-1].settled or not g.tripped_since(drives):
            break
    print("move_hub:", [m.message for m in results])
    r = results[-1]
    # the hub reaches the target and the move settles; a goal retried after a watchdog trip
    # starts at the target and gets the default tolerance's floor, not 2 % of a zero step (one
    # count, which the arm does not hold: such moves timed out "still moving"; issue 20)
    assert abs(r.final_hub_angle_rad - 0.4) <= 0.02 * 0.4, r.message
    assert r.settled, r
    # the step's metrics come from a move that made a step (a retried one may start at the
    # target: no step, no metrics)
    step = next((m for m in results if math.isfinite(m.rise_time_s)), results[0])
    for value in (step.rise_time_s, step.elapsed_s):
        assert math.isfinite(value) and value > 0, step
    assert step.overshoot_pct >= 0
    if step.settled:
        assert math.isfinite(step.hub_settling_time_s) and step.hub_settling_time_s > 0, step
        # settled = hub and tip position in the band for 0.1 s: with a step of 0.15 rad or more
        # the band is Table 4.1's 2 %, so the tip's settling time is in the record (NaN only
        # when a smaller step's band is the 3 mrad floor)
        assert math.isnan(step.settling_time_s) or 0 < step.settling_time_s <= step.elapsed_s
    assert feedback, "no feedback during the move"
    assert all(math.isfinite(f.feedback.hub_angle_rad) for f in feedback)

    beyond = send(MoveHub.Goal(target_angle_rad=2.0, tolerance_rad=0.01, timeout_s=5.0))
    assert not beyond.settled
    assert "2.0" in beyond.message and "refused" in beyond.message
    assert g.theta_d() == 0.4
    client.destroy()


def _ns(m: MotorDrive | DiagnosticArray) -> int:
    return int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)


#: The amplifier's default watchdog [s], which the kill test keeps.
DEFAULT_WATCHDOG_S = 0.01


def test_killing_the_controller_drops_the_drive(tmp_path: Path) -> None:
    """SIGKILL the controller: the watchdog drops the drive within its timeout (+ load slack).

    A stall of the machine may trip the 10 ms watchdog before the kill (the watchdog doing its
    job; measured here: stalls of up to ~55 ms under the issue's load, once in 1-30 s). Then the
    trip that follows the kill cannot be seen (the fault latches; a dead controller sends
    nothing to trip it again), so the scenario runs again on a fresh graph, at most 3 times.
    This failed CI once when the test took such an earlier trip for the kill's: its last good
    drive was 1.07 s before the latched fault's answers.
    """
    for attempt in range(3):
        with open_graph(tmp_path / f"attempt{attempt}", DEFAULT_WATCHDOG_S) as g:
            if _kill_and_check(g):
                return
    raise AssertionError("the watchdog tripped before the kill in each of 3 attempts")


def _kill_and_check(g: Graph) -> bool:
    """Kill the controller and check the drive drops; False when a trip came before the kill."""
    g.spin_until(lambda: len(g.enc.msgs) >= 100, 60.0, "readings")
    assert g.set(theta_d=0.3)[0].successful
    g.enable()  # a stall of the machine may have tripped the 10 ms watchdog already
    n = len(g.drive.msgs)
    g.spin_until(
        lambda: any(abs(m.current_a) > 0.01 and not m.fault for m in g.drive.msgs[n:]),
        30.0,
        "a drive with current",
    )
    # The amplifier's /diagnostics (reliable, from a participant of its own: the probe may lag
    # the graph by seconds when the machine is busy) tell when the watchdog has tripped.
    diagnostics: list[DiagnosticArray] = []
    g.side.node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 50)
    killed_ns = time.time_ns()
    os.killpg(g.graph.launcher.pids()["controller"], signal.SIGKILL)

    def tripped() -> bool:
        return any(
            st.name.endswith("amplifier") and st.level == DiagnosticStatus.ERROR
            and "watchdog" in st.message and _ns(arr) >= killed_ns
            for arr in diagnostics
            for st in arr.status
        )  # fmt: skip

    spin_until(g.side.executor, tripped, 30.0, "the amplifier's watchdog fault")
    # Drives are told apart by their stamps (the plant's wall clock, also the amplifier's: one
    # host), not by when the probe took them. A command on its way when the controller died
    # may still be answered; nothing answers a reading taken 50 ms after the kill.
    end = time.monotonic() + 1.0  # take what reached the probe meanwhile
    while time.monotonic() < end:
        g.probe.spin_once(timeout_sec=0.01)
    drives = g.drive.msgs[n:]
    late_good = [m for m in drives if not m.fault and _ns(m) > killed_ns + 50_000_000]
    assert not late_good, f"{len(late_good)} drives answer readings after the kill"
    # The first watchdog fault since the enable: the trip's own drive (stamped at the trip) or,
    # when that one (best effort) was lost, the latched fault's answer to the next command.
    faults = [m for m in drives if m.fault and "watchdog" in m.fault_reason]
    if faults and _ns(faults[0]) < killed_ns:
        print(f"the watchdog tripped {(killed_ns - _ns(faults[0])) * 1e-6:.1f} ms before the kill")
        return False
    if faults:
        trip_ns = _ns(faults[0])
        assert all(m.current_a == 0.0 for m in drives if _ns(m) >= trip_ns)
        # within the watchdog timeout (10 ms) of the last good drive, plus the scheduling
        # slack of a loaded machine
        last_good_ns = max(_ns(m) for m in drives if not m.fault and _ns(m) <= trip_ns)
        assert 0 < trip_ns - last_good_ns < 200_000_000
    return True
