"""Bad input never reaches the motor: watchdog, NaN/out-of-range commands, parameter ranges, stops.

Real processes; the test process plays the missing node (publishes commands, readings or drives)
and records what the nodes answer.
"""

from __future__ import annotations

import json
import math
import os
import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from graph_harness import PROBE_QOS, RunningGraph, node_log, start_graph
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from flexlink_msgs.msg import (
    EncoderReading,
    MotorCommand,
    MotorDrive,
    PlantGroundTruth,
    StrainGaugeReading,
)
from flexlink_ros import COMMAND_QOS, SENSOR_QOS

pytestmark = pytest.mark.graph


class Recorder:
    """Keeps every message of a topic with its arrival time (perf_counter)."""

    def __init__(self) -> None:
        self.items: list[tuple[float, Any]] = []

    def __call__(self, msg: Any) -> None:
        self.items.append((time.perf_counter(), msg))

    def msgs(self) -> list[Any]:
        return [m for _, m in self.items]


def _diag_values(arr: DiagnosticArray, suffix: str) -> dict[str, str] | None:
    for status in arr.status:
        if status.name.endswith(suffix):
            return {kv.key: kv.value for kv in status.values}
    return None


def _set(graph: RunningGraph, node: str, **values: Any) -> list[Any]:
    client = AsyncParameterClient(graph.client, f"/flexlink/{node}")
    assert client.wait_for_services(timeout_sec=20.0)
    params = [Parameter(k, value=v) for k, v in values.items()]
    future = client.set_parameters(params)
    graph.spin_until(future.done, 10.0, f"set_parameters on {node}")
    return list(future.result().results)


def _drive_the_plant_from(
    graph: RunningGraph, probe: Any, pub: Any, on_encoder: Callable[[EncoderReading], None]
) -> None:
    """Answer the plant's encoder with ``on_encoder`` (it publishes on ``pub``, motor_drive).

    Returns once the plant and the probe are matched both ways.
    """
    probe.create_subscription(EncoderReading, "encoder", on_encoder, SENSOR_QOS)
    graph.spin_until(
        lambda: (
            pub.get_subscription_count() >= 1 and probe.count_publishers("/flexlink/encoder") >= 1
        ),
        30.0,
        "plant",
    )


# --------------------------------------------------------------------------- watchdog
def test_killing_the_controller_drops_the_drive_to_zero_within_the_watchdog_timeout(
    tmp_path: Path,
) -> None:
    graph = start_graph(tmp_path, mode="realtime")
    try:
        drives = Recorder()
        probe = graph.node("watchdog_probe")
        probe.create_subscription(MotorDrive, "motor_drive", drives, PROBE_QOS)
        graph.spin_until(
            lambda: probe.count_publishers("/flexlink/motor_drive") >= 1,
            20.0,
            "the amplifier's motor_drive",
        )
        killed_at: list[float] = []
        first_check: list[float] = []
        pid = graph.launcher.pids()["controller"]

        def kill_after_half_a_second() -> None:
            # by wall time into the episode (the probe's count of drives lags on a busy machine)
            now = time.perf_counter()
            if drives.items and not first_check:
                first_check.append(now)  # the first drive of the episode is in
            if not killed_at and first_check and now - first_check[0] > 0.5:
                os.kill(pid, signal.SIGKILL)
                killed_at.append(now)

        # 3 s: the probe's first drive came more than 1 s into a 1.5 s episode on a machine
        # loaded by two busy processes besides the test (the kill then never came)
        result = graph.client.episode(
            graph.executor, setpoint_rad=0.3, duration_s=3.0, check=kill_after_half_a_second
        )
        assert result.success, result.message
        assert killed_at, "the episode ended before the controller was killed"
        good = [(t, m) for t, m in drives.items if not m.fault and m.enabled]
        faults = [(t, m) for t, m in drives.items if m.fault]
        assert good and faults, node_log(tmp_path)[-2000:]
        t_last_good = max(t for t, _ in good)
        t_fault, first_fault = min(faults, key=lambda item: item[0])
        assert "watchdog" in first_fault.fault_reason
        assert first_fault.current_a == 0.0 and first_fault.voltage_v == 0.0

        # Zero drive within the 10 ms timeout, measured on the amplifier's side: the fault drive
        # is stamped with the trip time, a good drive with its tick's sample time (both wall
        # clock in realtime); allowed: 2 ms (the check comes one timeout after the newest
        # command, reset on the amplifier's clock), the command's transit and the
        # scheduling slack of a loaded 2-core machine.
        def ns(m: MotorDrive) -> int:
            return int(m.header.stamp.sec) * 1_000_000_000 + int(m.header.stamp.nanosec)

        last_good = max(good, key=lambda item: item[1].tick)[1]
        gap = (ns(first_fault) - ns(last_good)) * 1e-9
        # (typically 17-19 ms here at load average 5; the bare Python loop itself sees 70 ms
        # preemptions at load 8, hence the wide upper slack)
        assert 0.010 <= gap < 0.010 + 0.002 + 0.060, (
            f"fault drive {gap * 1e3:.1f} ms after the last good command's tick"
        )
        assert t_fault >= t_last_good
        # The plant applies it: the armature current decays to zero and stays there.
        assert all(m.current_a == 0.0 for t, m in drives.items if t >= t_fault)
        assert any("watchdog" in f for f in result.faults)
        # Latched until re-enabled.
        message = graph.client.enable_amplifier(graph.executor)
        assert "cleared" in message and "watchdog" in message
    finally:
        graph.close()


# --------------------------------------------------------------------------- bad commands
def test_nan_and_out_of_range_commands_are_rejected_counted_and_reported(tmp_path: Path) -> None:
    graph = start_graph(tmp_path, nodes=("amplifier", "controller"), wait=False)
    try:
        probe = graph.node("command_probe")
        drives = Recorder()
        commands = Recorder()
        diags = Recorder()
        probe.create_subscription(MotorDrive, "motor_drive", drives, PROBE_QOS)
        probe.create_subscription(MotorCommand, "motor_voltage", commands, PROBE_QOS)
        probe.create_subscription(DiagnosticArray, "/diagnostics", diags, 50)
        pub_cmd = probe.create_publisher(MotorCommand, "motor_voltage", COMMAND_QOS)
        pub_enc = probe.create_publisher(EncoderReading, "encoder", SENSOR_QOS)
        pub_sg = probe.create_publisher(StrainGaugeReading, "strain_gauge", SENSOR_QOS)
        graph.spin_until(
            lambda: (
                pub_cmd.get_subscription_count() >= 2
                and pub_enc.get_subscription_count() >= 1
                and pub_sg.get_subscription_count() >= 1
                and probe.count_publishers("/flexlink/motor_drive") >= 1
            ),
            30.0,
            "amplifier and controller subscriptions",
        )

        def answer(tick: int, volts: float) -> MotorDrive:
            cmd = MotorCommand(tick=tick, voltage_v=volts)
            cmd.header.stamp.sec = 1000 + tick
            deadline = time.monotonic() + 10.0
            while True:
                got = [
                    m for m in drives.msgs() if m.tick == tick and m.header.stamp.sec == 1000 + tick
                ]
                if got:
                    return got[0]
                assert time.monotonic() < deadline, f"no drive for command tick {tick}"
                pub_cmd.publish(cmd)
                t_end = time.monotonic() + 0.05
                while time.monotonic() < t_end:
                    graph.executor.spin_once(timeout_sec=0.01)

        good = answer(1, 2.0)
        assert not good.fault and good.current_a == pytest.approx(1.0)  # 0.5 A/V
        for tick, bad in ((2, math.nan), (3, math.inf), (4, -math.inf), (5, 50.0), (6, -10.5)):
            d = answer(tick, bad)
            assert d.current_a == 0.0 and d.voltage_v == 0.0, (bad, d)
            assert d.fault and "rejected" in d.fault_reason, (bad, d.fault_reason)
        # Not latched: the next good command is served (a rejected command is not a sign of
        # life either, but the watchdog is fed by the good ones).
        after = answer(7, -4.0)
        assert not after.fault and after.current_a == pytest.approx(-2.0)
        # The controller never answers non-finite readings with anything but 0 V.
        enc = EncoderReading(tick=0, counts=0, counts_per_rev=4096, angle_rad=math.nan)
        sg = StrainGaugeReading(tick=0, tip_deflection_m=0.0)
        enc.header.stamp.sec = sg.header.stamp.sec = 5000
        deadline = time.monotonic() + 10.0
        while not any(c.tick == 0 and c.header.stamp.sec == 5000 for c in commands.msgs()):
            assert time.monotonic() < deadline, "controller did not answer the NaN reading"
            pub_enc.publish(enc)
            pub_sg.publish(sg)
            t_end = time.monotonic() + 0.05
            while time.monotonic() < t_end:
                graph.executor.spin_once(timeout_sec=0.01)
        answer_v = next(c.voltage_v for c in commands.msgs() if c.header.stamp.sec == 5000)
        assert answer_v == 0.0

        # Diagnostics count and report both.
        def counted() -> bool:
            amp = ctrl = None
            for _, arr in diags.items:
                amp = _diag_values(arr, "amplifier") or amp
                ctrl = _diag_values(arr, "controller") or ctrl
            return bool(
                amp
                and ctrl
                and int(amp["rejected_nonfinite"]) >= 3
                and int(amp["rejected_out_of_range"]) >= 2
                and int(ctrl["bad_readings"]) >= 1
            )

        graph.spin_until(counted, 5.0, "diagnostics with the rejected-command counts")
    finally:
        graph.close()


# --------------------------------------------------------------------------- parameters
def test_parameter_updates_outside_their_range_are_refused_and_gains_act_next_tick(
    tmp_path: Path,
) -> None:
    graph = start_graph(tmp_path, nodes=("amplifier", "controller"), wait=False)
    try:
        for node, values in (
            ("controller", {"kp": 500.0}),
            ("controller", {"kd": -1.0}),
            ("controller", {"theta_d": math.nan}),
            ("controller", {"theta_d": 3.0}),
            ("amplifier", {"watchdog_timeout_s": 0.0}),
        ):
            (res,) = _set(graph, node, **values)
            assert not res.successful, (node, values)
            name = next(iter(values))
            assert name in res.reason, res.reason
        (res,) = _set(graph, "controller", derivative_cutoff_hz=10.0)
        assert not res.successful  # read-only
        # A good update takes effect at the next tick: with the filters at rest (first tick of
        # an episode and a repeated angle) u = -kp (theta - theta_d) exactly.
        probe = graph.node("gain_probe")
        commands = Recorder()
        probe.create_subscription(MotorCommand, "motor_voltage", commands, PROBE_QOS)
        pub_enc = probe.create_publisher(EncoderReading, "encoder", SENSOR_QOS)
        pub_sg = probe.create_publisher(StrainGaugeReading, "strain_gauge", SENSOR_QOS)
        graph.spin_until(
            lambda: pub_enc.get_subscription_count() >= 1 and pub_sg.get_subscription_count() >= 1,
            20.0,
            "controller",
        )
        theta = 100 * 2 * math.pi / 4096

        def command_for(tick: int) -> float:
            enc = EncoderReading(tick=tick, counts=100, counts_per_rev=4096, angle_rad=theta)
            sg = StrainGaugeReading(tick=tick, tip_deflection_m=0.0)
            enc.header.stamp.sec = sg.header.stamp.sec = 7000 + tick
            deadline = time.monotonic() + 10.0
            while True:
                got = [c for c in commands.msgs() if c.header.stamp.sec == 7000 + tick]
                if got:
                    return float(got[0].voltage_v)
                assert time.monotonic() < deadline, f"no command for tick {tick}"
                pub_enc.publish(enc)
                pub_sg.publish(sg)
                t_end = time.monotonic() + 0.05
                while time.monotonic() < t_end:
                    graph.executor.spin_once(timeout_sec=0.01)

        (res,) = _set(graph, "controller", theta_d=0.0)
        assert res.successful
        u0 = command_for(0)
        assert u0 == pytest.approx(-17.9569 * theta, rel=1e-12)
        (res,) = _set(graph, "controller", kp=20.0)
        assert res.successful, res.reason
        u1 = command_for(1)
        assert u1 == pytest.approx(-20.0 * theta, rel=1e-12)
        (res,) = _set(graph, "controller", theta_d=0.2)
        assert res.successful
        u2 = command_for(2)
        assert u2 == pytest.approx(-20.0 * (theta - 0.2), rel=1e-12)
    finally:
        graph.close()


# --------------------------------------------------------------------------- limit switches
def test_hitting_a_limit_switch_holds_the_hub_at_the_stop_and_is_reported(tmp_path: Path) -> None:
    """The test plays the amplifier: +2 A every tick drives the hub into the high stop."""
    graph = start_graph(tmp_path, nodes=("plant",), mode="lockstep", wait=False)
    try:
        probe = graph.node("limit_probe")
        truth = Recorder()
        diags = Recorder()
        probe.create_subscription(PlantGroundTruth, "ground_truth", truth, PROBE_QOS)
        probe.create_subscription(DiagnosticArray, "/diagnostics", diags, 50)
        pub = probe.create_publisher(MotorDrive, "motor_drive", COMMAND_QOS)

        def on_encoder(msg: EncoderReading) -> None:
            d = MotorDrive(tick=msg.tick, mode=MotorDrive.MODE_CURRENT, current_a=2.0, enabled=True)
            d.header.stamp = msg.header.stamp
            pub.publish(d)

        _drive_the_plant_from(graph, probe, pub, on_encoder)
        graph.client.reset(
            graph.executor, setpoint_rad=0.0, duration_s=1.0, initial_hub_angle_rad=1.2
        )
        result = graph.client.run(graph.executor, duration_s=1.0, check=graph.check_alive)
        assert result.success, result.message
        assert result.stats["limit_hits"] >= 1
        assert result.stats["limit_ticks"] > 10
        msgs = truth.msgs()
        angles = np.array([m.hub_angle_rad for m in msgs])
        high = np.array([m.limit_high for m in msgs])
        assert high.any() and not any(m.limit_low for m in msgs)
        # held at the hard stop (1.57 rad in config/link1.yaml), never beyond it
        assert angles.max() <= 1.57 + 1e-9
        assert np.all(np.abs(angles[high] - 1.57) < 1e-9)
        assert high[-1], "the hub left the stop while still driven into it"

        def reported() -> bool:
            for _, arr in diags.items:
                values = _diag_values(arr, "plant")
                if values and values.get("limit_high") == "True":
                    return True
            return False

        graph.spin_until(reported, 5.0, "plant diagnostics reporting the limit switch")
    finally:
        graph.close()


def test_a_drive_for_a_tick_not_yet_published_is_ignored(tmp_path: Path) -> None:
    """A drive left over from an earlier episode (a tick ahead of the plant) never acts.

    The test plays the amplifier in realtime: 0 A for every tick, except that on ten ticks from
    tick 200 on (after the start-up, when a late first deadline can make the plant publish a burst
    of ticks whose answers overflow its keep-last queue) it answers with a drive of 2 A stamped
    with a tick far ahead (readings and drives are best effort: one alone may be lost). Were one
    taken as the newest drive, it would be latched for the drive timeout and every later
    (correct) drive would look stale.
    """
    graph = start_graph(tmp_path, nodes=("plant",), mode="realtime", wait=False)
    try:
        probe = graph.node("foreign_probe")
        truth = Recorder()
        probe.create_subscription(PlantGroundTruth, "ground_truth", truth, PROBE_QOS)
        pub = probe.create_publisher(MotorDrive, "motor_drive", COMMAND_QOS)

        foreign_sent = [0]

        def on_encoder(msg: EncoderReading) -> None:
            if msg.tick >= 200 and foreign_sent[0] < 10:  # in place of that tick's answer
                foreign_sent[0] += 1
                pub.publish(
                    MotorDrive(
                        header=msg.header,
                        tick=msg.tick + 100_000,
                        mode=MotorDrive.MODE_CURRENT,
                        current_a=2.0,
                        enabled=True,
                    )
                )
                return
            d = MotorDrive(tick=msg.tick, mode=MotorDrive.MODE_CURRENT, current_a=0.0, enabled=True)
            d.header.stamp = msg.header.stamp
            pub.publish(d)

        _drive_the_plant_from(graph, probe, pub, on_encoder)
        graph.client.reset(graph.executor, setpoint_rad=0.0, duration_s=0.5)
        result = graph.client.run(graph.executor, duration_s=0.5, check=graph.check_alive)
        assert result.success, result.message
        angles = np.array([m.hub_angle_rad for m in truth.msgs()])
        assert angles.size > 0
        assert np.abs(angles).max() < 1e-9, "the foreign 2 A drive moved the hub"
        assert foreign_sent[0] == 10
        assert 1 <= result.stats["foreign_drives"] <= 10, json.dumps(result.stats)
    finally:
        graph.close()


def test_a_drive_of_an_earlier_episode_is_ignored_even_for_a_tick_already_published(
    tmp_path: Path,
) -> None:
    """A drive stamped in the previous episode never acts, whatever its tick (lockstep).

    The test plays the amplifier: episode 1 is answered with 0 A; in episode 2, ticks 5..24
    are first answered by a 2 A drive that carries the same tick and episode 1's stamp of that
    tick (a copy still queued from before the reset, e.g. a cached answer to a resend), then
    by the right 0 A answer. The lockstep plant applies the first drive it takes for a tick:
    taking the copy would move the hub. Every reading of an episode is stamped after the last
    of the previous one (sim time never runs backwards), so the copy answers no reading of
    episode 2 and is counted as ``foreign_drives``.
    """
    graph = start_graph(tmp_path, nodes=("plant",), mode="lockstep", wait=False)
    try:
        probe = graph.node("old_stamp_probe")
        pub = probe.create_publisher(MotorDrive, "motor_drive", COMMAND_QOS)
        first_stamps: dict[int, Any] = {}
        episode = [1]

        def on_encoder(msg: EncoderReading) -> None:
            if episode[0] == 1:
                first_stamps.setdefault(msg.tick, msg.header.stamp)
            elif 5 <= msg.tick < 25 and msg.tick in first_stamps:
                old = MotorDrive(tick=msg.tick, mode=MotorDrive.MODE_CURRENT, current_a=2.0)
                old.enabled = True
                old.header.stamp = first_stamps[msg.tick]
                pub.publish(old)
            d = MotorDrive(tick=msg.tick, mode=MotorDrive.MODE_CURRENT, current_a=0.0, enabled=True)
            d.header.stamp = msg.header.stamp
            pub.publish(d)

        _drive_the_plant_from(graph, probe, pub, on_encoder)
        for n in (1, 2):
            episode[0] = n
            graph.client.reset(graph.executor, setpoint_rad=0.0, duration_s=0.1)
            result = graph.client.run(graph.executor, duration_s=0.1, check=graph.check_alive)
            assert result.success, result.message
        assert len(first_stamps) >= 25
        assert result.tick.size > 0 and np.abs(result.hub_angle_rad).max() < 1e-9, (
            "a drive of the previous episode moved the hub"
        )
        assert result.stats["foreign_drives"] >= 1, json.dumps(result.stats)
    finally:
        graph.close()
