"""The amplifier node (``ros2 run flexlink_sim amplifier``): command voltage -> motor drive.

Answers every ``motor_voltage`` (tick j) with one ``motor_drive`` (tick j) computed by
:class:`flexlink_sim.amplifier.Amplifier` (batch of 1): the Quanser linear current amplifier
(0.5 A/V, peak/continuous current limits; the 28 V compliance is applied by the plant, which knows
the back-EMF) or the voltage-amplifier option (``drive`` parameter, as the plant's; ``mode`` is
its deprecated former name).

Safety, in this order (docs/graph.md):

- disabled (``~/enable`` false, or ``start_enabled`` false): zero output, ``enabled = false``;
- watchdog fault latched: zero output, ``fault = true``, until ``~/enable`` true;
- a command that is NaN/inf or beyond ``+-command_limit_v`` is rejected: that tick's output is
  zero (``fault = true`` with the reason in that message only), it is counted and reported in
  ``/diagnostics``; the next good command is served normally.

The watchdog (:class:`flexlink_sim.amplifier.Watchdog`) is fed by every good command on the node
clock (sim time under ``use_sim_time``, so a paused lockstep graph never trips it) and checked by
a steady wall-clock timer of period ``watchdog_timeout_s`` that every good command resets: the
check comes one timeout after the newest command (no polling while commands flow; every
timeout while they do not). When commands stop for longer than
``watchdog_timeout_s`` (default 10 ms) after the first command since enabling, the output drops
to zero, a fault drive is published and the fault latches.

A repeated tick (same tick and stamp, :class:`flexlink_sim.tick.AnswerCache` of the last 8
normal answers) gets the same drive without stepping the model. A command that starts a new
episode by :func:`flexlink_sim.tick.starts_episode` (the controller's rule: tick 0, unless it is
this episode's tick 0 resent with its stamp, or a tick below the newest command's with a later
stamp) zeroes the thermal state, as :func:`flexlink_control.episode.simulate_episode` does. A
late command (:meth:`flexlink_sim.tick.EpisodeTracker.is_late`: an older stamp than the newest,
reordered in realtime or a resend whose answer left the cache) is answered, counted
(``late_commands``), and neither steps nor zeroes the thermal state nor re-arms the watchdog: the
plant does not apply a drive older than its newest (``stale_drives``).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from typing import Any

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_srvs.srv import SetBool

from flexlink_msgs.msg import MotorCommand, MotorDrive, Setpoint
from flexlink_ros import (
    COMMAND_QOS,
    GRAPH_ID_PARAM,
    LATCHED_QOS,
    ParamSpec,
    declare_parameters,
    diagnostic_status,
    fifo_process,
    run_nodes,
    validate_parameters,
)
from flexlink_sim.tick import AnswerCache, EpisodeTracker, tick_key

#: The fields of one drive: tick, stamp, current [A], voltage [V], saturated, fault reason.
_Answer = tuple[int, TimeMsg, float, float, bool, str]

#: How many recent normal answers are kept for repeated ticks.
_CACHE = 8

__all__ = ["AMPLIFIER_PARAMS", "AmplifierNode", "main"]

#: Parameter schema of the amplifier node.
AMPLIFIER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "preset", "link1", "physical preset with the amplifier data (Table 3.4)", read_only=True
    ),
    ParamSpec(
        "drive",
        "current",
        "what motor_drive carries, as the plant's drive: current (linear current amplifier, "
        "0.5 A/V) or voltage (the voltage-amplifier option); one graph-wide key in graph.yaml",
        choices=("current", "voltage"),
        read_only=True,
    ),
    ParamSpec(
        "mode",
        "",
        "deprecated: the former name of drive (empty: not set); when set it wins, with a warning",
        choices=("", "current", "voltage"),
        read_only=True,
    ),
    ParamSpec(
        "sample_rate_hz",
        1000.0,
        "tick rate of the graph [Hz] (thermal model step)",
        low=10.0,
        high=20000.0,
        read_only=True,
    ),
    ParamSpec(
        "watchdog_timeout_s",
        0.01,
        "drop the output to zero and latch a fault when no command came for this long [s]",
        low=0.001,
        high=10.0,
    ),
    ParamSpec(
        "command_limit_v",
        10.0,
        "commands beyond +-this are rejected [V] (Q8 DAC range)",
        low=0.1,
        high=100.0,
    ),
    ParamSpec(
        "start_enabled",
        True,
        "enable the output at start-up (else wait for ~/enable)",
        read_only=True,
    ),
    ParamSpec(
        "thread_priority",
        0,
        "SCHED_FIFO priority of every thread of this process (0: normal scheduling), so "
        "commands are answered on time on a busy machine; continuous mode sets 40; without "
        "CAP_SYS_NICE or an rtprio limit a warning and no change",
        low=0,
        high=99,
        read_only=True,
    ),
    ParamSpec(
        "diagnostics_period_s",
        1.0,
        "period of /diagnostics [s]",
        low=0.05,
        high=60.0,
        read_only=True,
    ),
    GRAPH_ID_PARAM,
)


class AmplifierNode(Node):
    """The amplifier model between ``motor_voltage`` and ``motor_drive``."""

    def __init__(self, name: str = "amplifier", **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.values = declare_parameters(self, AMPLIFIER_PARAMS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        from flexlink_sim.amplifier import Amplifier, Watchdog, effective_drive  # noqa: PLC0415
        from flexlink_sim.params import load_preset  # noqa: PLC0415

        v = self.values
        self.drive, deprecated = effective_drive(str(v["drive"]), str(v["mode"]))
        if deprecated is not None:
            self.get_logger().warning(deprecated)
        params = load_preset(str(v["preset"]))
        self.amp = Amplifier(
            params.amplifier,
            mode=self.drive,
            batch=1,
            dt_s=1.0 / float(v["sample_rate_hz"]),
        )
        self._watchdog_cls = Watchdog
        self.watchdog = Watchdog(float(v["watchdog_timeout_s"]))
        self.mode_code = (
            MotorDrive.MODE_CURRENT if self.drive == "current" else MotorDrive.MODE_VOLTAGE
        )
        self.command_limit_v = float(v["command_limit_v"])
        self.graph_id = int(v["graph_id"])
        # The last tick of the current episode (from the latched setpoint's duration_s): once it
        # is answered the watchdog is disarmed, so a normal end of a realtime episode (the
        # commands stop) is no fault. None: the episode runs until stopped.
        self.end_tick: int | None = None
        self.sample_rate_hz = float(v["sample_rate_hz"])
        self.enabled = bool(v["start_enabled"])
        self.armed = False  # fed at least once since enabling
        self.fault = ""
        # the tick and stamp of the last command (watchdog message, the drive of a disable)
        self.last_tick = 0
        self.last_stamp = TimeMsg()
        # the newest command and the new-episode rule (flexlink_sim.tick, the controller's too)
        self.episode = EpisodeTracker()
        # the fields of each recent normal answer, by (tick, stamp): a repeated tick gets them again
        self.answers: AnswerCache[_Answer] = AnswerCache(_CACHE)
        # one message, refilled for every drive (cheaper than building one per tick)
        self._m_drive = MotorDrive(mode=self.mode_code, graph_id=self.graph_id)
        self._m_drive.header.frame_id = "hub"
        self.counters = {
            "commands": 0,
            "rejected_nonfinite": 0,
            "rejected_out_of_range": 0,
            "saturated": 0,
            "watchdog_trips": 0,
            "enables": 0,
            "other_graph_commands": 0,
            "episode_ends": 0,
            "late_commands": 0,
        }
        self.pub_drive = self.create_publisher(MotorDrive, "motor_drive", COMMAND_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # setpoint first: ready subscriptions are served in creation order (controller_node)
        self.create_subscription(Setpoint, "setpoint", self._on_setpoint, LATCHED_QOS)
        self.create_subscription(MotorCommand, "motor_voltage", self._on_command, COMMAND_QOS)
        self.create_service(SetBool, "~/enable", self._on_enable)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._wd_timer = self.create_timer(
            float(v["watchdog_timeout_s"]), self._check_watchdog, clock=self._steady
        )
        self.create_timer(
            float(v["diagnostics_period_s"]), self._publish_diagnostics, clock=self._steady
        )
        self.get_logger().info(
            f"amplifier ready: {v['mode']} mode, watchdog {v['watchdog_timeout_s']} s, "
            f"{'enabled' if self.enabled else 'disabled'}"
        )
        refused = fifo_process(int(v["thread_priority"]))
        if refused is not None:
            self.get_logger().warning(refused)

    # ------------------------------------------------------------------ parameters
    def _on_set_parameters(self, params: Sequence[Any]) -> Any:
        return validate_parameters(AMPLIFIER_PARAMS, params)

    def _after_set_parameters(self, params: Sequence[Any]) -> None:
        for p in params:
            if p.name == "watchdog_timeout_s":
                self.watchdog = self._watchdog_cls(float(p.value))
                self.armed = False
                self._wd_timer.cancel()
                self.destroy_timer(self._wd_timer)
                self._wd_timer = self.create_timer(
                    float(p.value), self._check_watchdog, clock=self._steady
                )
            elif p.name == "command_limit_v":
                self.command_limit_v = float(p.value)

    # ------------------------------------------------------------------ callbacks
    def _now_s(self) -> float:
        return float(self.get_clock().now().nanoseconds) * 1e-9

    def _publish(  # noqa: PLR0917 (the fields of one MotorDrive)
        self,
        tick: int,
        stamp: TimeMsg,
        current_a: float,
        voltage_v: float,
        saturated: bool,
        fault: str,
    ) -> None:
        msg = self._m_drive
        msg.header.stamp = stamp
        msg.tick = tick
        msg.current_a = current_a
        msg.voltage_v = voltage_v
        msg.enabled = self.enabled
        msg.saturated = saturated
        msg.fault = bool(fault)
        msg.fault_reason = fault
        self.pub_drive.publish(msg)

    def _on_setpoint(self, msg: Setpoint) -> None:
        duration = float(msg.duration_s)
        ticks = round(duration * self.sample_rate_hz) if math.isfinite(duration) else 0
        self.end_tick = ticks - 1 if ticks > 0 else None

    def _on_command(self, msg: MotorCommand) -> None:
        if msg.graph_id != self.graph_id:
            self.counters["other_graph_commands"] += 1  # another graph's controller: ignored
            return
        key = tick_key(msg)
        tick = key[0]
        cached = self.answers.get(key)
        if cached is not None and not self.fault and self.enabled:
            self._publish(*cached)  # a repeated tick: same drive, model not stepped
            return
        late = self.episode.is_late(*key)
        if self.episode.observe(*key):
            self.amp.reset()  # a new episode: thermal state zeroed, as simulate_episode does
        if late:
            self.counters["late_commands"] += 1
        else:
            self.last_tick = tick
            self.last_stamp = msg.header.stamp
        self.counters["commands"] += 1
        u = float(msg.voltage_v)
        if not self.enabled:
            self._publish(tick, msg.header.stamp, 0.0, 0.0, False, "")
            return
        if self.fault:
            self._publish(tick, msg.header.stamp, 0.0, 0.0, False, self.fault)
            return
        if not math.isfinite(u):
            self.counters["rejected_nonfinite"] += 1
            self._publish(
                tick,
                msg.header.stamp,
                0.0,
                0.0,
                False,
                f"rejected non-finite command {u!r} V at tick {tick}",
            )
            return
        if abs(u) > self.command_limit_v:
            self.counters["rejected_out_of_range"] += 1
            self._publish(
                tick,
                msg.header.stamp,
                0.0,
                0.0,
                False,
                f"rejected command {u!r} V beyond +-{self.command_limit_v} V at tick {tick}",
            )
            return
        self.watchdog.feed(self._now_s())
        self._wd_timer.reset()  # the check comes one timeout after the newest command
        if late:
            pass  # arming follows the newest command: a straggler re-arms nothing
        elif self.end_tick is not None and tick >= self.end_tick:
            if self.armed:
                self.counters["episode_ends"] += 1
            self.armed = False  # the episode's last tick: its commands end here, no fault
        else:
            self.armed = True
        # u is finite and within the limit (checked above): the library's lean path
        # A late command is answered (a plant may wait on it), but the thermal (I^2 t) state
        # is not stepped: the plant has a newer drive and does not apply this one (stale), and
        # a resend whose first answer fell out of the cache was stepped then. simulate_episode
        # steps every tick once; so does the graph.
        value, saturated = self.amp.drive_one(u, advance=not late)
        if saturated:
            self.counters["saturated"] += 1
        current, voltage = (
            (value, 0.0) if self.mode_code == MotorDrive.MODE_CURRENT else (0.0, value)
        )
        answer = (tick, msg.header.stamp, current, voltage, saturated, "")
        self._publish(*answer)
        self.answers.put(key, answer)

    def _check_watchdog(self) -> None:
        if not self.enabled or self.fault or not self.armed:
            return
        if self.watchdog.expired(self._now_s()):
            self.counters["watchdog_trips"] += 1
            self.fault = (
                f"watchdog: no motor_voltage for more than {self.watchdog.timeout_s} s after "
                f"tick {self.last_tick}; re-enable to recover"
            )
            self.get_logger().error(self.fault)
            # Stamped with the time of the trip (node clock), not the last command's stamp.
            now = self.get_clock().now().to_msg()
            self._publish(self.last_tick, now, 0.0, 0.0, False, self.fault)

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        self.counters["enables"] += 1
        self.enabled = bool(request.data)
        cleared = self.fault
        self.fault = ""
        self.armed = False
        self.watchdog.reset()
        if not self.enabled:
            self._publish(self.last_tick, self.last_stamp, 0.0, 0.0, False, "")
        response.success = True
        response.message = ("enabled" if self.enabled else "disabled") + (
            f" (cleared: {cleared})" if cleared else ""
        )
        self.get_logger().info(f"amplifier {response.message}")
        return response

    def _publish_diagnostics(self) -> None:
        values: dict[str, Any] = dict(self.counters)
        values.update(
            {
                "enabled": self.enabled,
                "fault": self.fault or "none",
                "drive": self.drive,
                "mode": self.drive,  # the former name of drive
            }
        )
        rejected = self.counters["rejected_nonfinite"] + self.counters["rejected_out_of_range"]
        if self.fault:
            level, message = DiagnosticStatus.ERROR, self.fault
        elif not self.enabled:
            level, message = DiagnosticStatus.WARN, "disabled"
        elif rejected:
            level, message = DiagnosticStatus.WARN, f"{rejected} bad commands rejected (held 0)"
        else:
            level, message = DiagnosticStatus.OK, "ok"
        status = diagnostic_status(self.get_fully_qualified_name(), level, message, values)
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(arr)


def main(args: list[str] | None = None) -> int:
    """``ros2 run flexlink_sim amplifier``: run the amplifier node until Ctrl-C/SIGTERM."""
    return run_nodes([AmplifierNode], args)


if __name__ == "__main__":
    sys.exit(main())
