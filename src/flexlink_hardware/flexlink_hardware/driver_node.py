"""The hardware driver node (``ros2 run flexlink_hardware driver``): the arm through a board.

It is the simulated plant node with the physics swapped for a board: it subclasses
:class:`flexlink_sim.plant_node.PlantNode` and reuses its tick loops (realtime deadlines,
lockstep with resends), drive latching, episode statistics and services, and replaces only the
three places where the plant touches the arm: sampling (encoder counts, strain-gauge ADC, limit
lines through :class:`~flexlink_hardware.driver_core.BoardIO`), advancing (DAC volts = drive current
/ 0.5 A/V, then one period of the emulated arm on the ``sim`` board) and reset (on the arm: move
the hub to the initial angle and wait until it is still). It publishes ``encoder``,
``strain_gauge`` and ``joint_states`` (no ``ground_truth``) and ``/diagnostics``.

Lifecycle (ros2_control hardware component): ``on_configure`` connects the board and calibrates
the strain-gauge offset (amplifier disabled), ``on_activate`` enables the amplifier and homes the
encoder on the low limit switch, ``on_deactivate``/``on_cleanup``/``on_shutdown``/``on_error``
zero the output and disable. ``autostart`` (default true) configures and activates at start.
Any fault (board error, garbage reading, limit switch, bad drive) zeroes the output, drops the
enable, ends a running episode with ``success=false`` and the reason, reports ERROR on
``/diagnostics`` and takes the node through ErrorProcessing to ``unconfigured``.
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from flexlink_sim.node_support import (
    NodeRuntime,
    ParamSpec,
    declare_parameters,
    diagnostic_status,
    run_nodes,
    validate_parameters,
)
from flexlink_sim.plant_node import CONTINUOUS_REFUSAL, PlantNode
from flexlink_sim.tick import to_stamp
from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from flexlink_hardware.board import BoardBackend, BoardError, BoardWiring
from flexlink_hardware.driver_core import BoardIO, DriverError, DriverSettings, Reading
from flexlink_hardware.motion import HubMove, LimitHoming, MoveSettings
from flexlink_msgs.msg import EncoderReading, Setpoint, StrainGaugeReading
from flexlink_msgs.srv import ResetEpisode, RunEpisode

__all__ = ["DRIVER_PARAMS", "DriverNode", "main"]

#: Parameters of the driver on top of the plant node's (flexlink_sim.plant_node.PLANT_PARAMS:
#: preset, mode, sample_rate_hz, timeouts; model/n_modes/noise_seed shape the sim board's arm).
DRIVER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "board", "sim", "data-acquisition board backend", choices=("sim", "quanser"), read_only=True
    ),
    ParamSpec("card_type", "q8", "quanser: HIL board type", read_only=True),
    ParamSpec("card_id", "0", "quanser: HIL board identifier", read_only=True),
    ParamSpec(
        "autostart",
        True,
        "configure and activate at start (like a ros2_control "
        "hardware component brought up by the manager)",
        read_only=True,
    ),
    ParamSpec(
        "homing",
        "limit_switch",
        "encoder zero: limit_switch (creep to the low switch, "
        "load its angle) or none (zero where the hub rests at start)",
        choices=("limit_switch", "none"),
        read_only=True,
    ),
    ParamSpec(
        "home_angle_rad",
        0.0,
        "hub angle to leave the arm at after homing [rad]",
        low=-1.5,
        high=1.5,
    ),
    ParamSpec(
        "strain_offset_samples",
        200,
        "strain-gauge offset calibration samples (one per period, amplifier off)",
        low=1,
        high=100000,
    ),
    ParamSpec(
        "move_kp_v_rad",
        10.0,
        "homing/reset hub servo: proportional gain [V/rad]",
        low=0.0,
        high=100.0,
    ),
    ParamSpec(
        "move_kd_v_s_rad", 2.0, "homing/reset hub servo: rate gain [V s/rad]", low=0.0, high=50.0
    ),
    ParamSpec("move_speed_rad_s", 0.5, "homing/reset ramp speed [rad/s]", low=0.01, high=5.0),
    ParamSpec(
        "move_timeout_s", 30.0, "homing/reset moves fail after this long [s]", low=0.1, high=600.0
    ),
    ParamSpec(
        "still_deflection_m",
        5e-4,
        "reset ends when |tip deflection| stays below this for settle_window_s [m]",
        low=1e-6,
        high=0.05,
    ),
    ParamSpec(
        "settle_window_s", 0.3, "stillness window of the reset move [s]", low=0.01, high=10.0
    ),
    ParamSpec(
        "max_hub_rate_rad_s",
        50.0,
        "encoder jumps faster than this are garbage [rad/s]",
        low=1.0,
        high=1000.0,
        read_only=True,
    ),
    ParamSpec(
        "plant_service_prefix",
        "/flexlink/plant",
        "also offer reset_episode/run_episode "
        "under this prefix (none: only under the driver's own name)",
        read_only=True,
    ),
    ParamSpec(
        "sim_initial_hub_angle_rad",
        0.0,
        "sim board: where the arm rests at power-up [rad]",
        low=-1.5,
        high=1.5,
        read_only=True,
    ),
    ParamSpec(
        "sim_watchdog_s",
        0.1,
        "sim board: board watchdog timeout [s]",
        low=0.002,
        high=10.0,
        read_only=True,
    ),
    ParamSpec(
        "sim_fault",
        "none",
        "sim board fault injection (none, hang, nan, out_of_range, counts_jump)",
        choices=("none", "hang", "nan", "out_of_range", "counts_jump"),
    ),
    ParamSpec(
        "sim_fault_at_tick",
        -1,
        "sim board: inject sim_fault when the episode reaches "
        "this tick (-1: at once when sim_fault is set)",
        low=-1,
        high=2**31 - 1,
    ),
    ParamSpec(
        "sim_hang_s",
        0.05,
        "sim board: how long a hung call blocks before failing [s]",
        low=0.001,
        high=10.0,
    ),
)


class DriverNode(LifecycleNodeMixin, PlantNode):
    """The arm through a data-acquisition board, on the plant's topics and services."""

    def __init__(self, name: str = "driver", **kwargs: Any) -> None:
        self.io: BoardIO | None = None
        self.last_board: BoardBackend | None = None  # kept for diagnostics after a fault
        self.fault = ""
        self.reading: Reading | None = None
        self._fault_armed = False
        try:
            PlantNode.__init__(self, name, **kwargs)
        except ParameterException as exc:  # out of range / wrong type: message and exit code 2
            raise ValueError(f"driver: {exc}") from exc
        LifecycleNodeMixin.__init__(self, enable_communication_interface=True)
        self.destroy_publisher(self.pub_truth)  # a real arm has no ground truth
        prefix = str(self.dv["plant_service_prefix"]).rstrip("/")
        if prefix not in ("", "none") and prefix != self.get_fully_qualified_name():
            self.service_node.create_service(
                ResetEpisode, f"{prefix}/reset_episode", self._on_reset
            )
            self.service_node.create_service(RunEpisode, f"{prefix}/run_episode", self._on_run)

    def bind_runtime(self, runtime: NodeRuntime) -> None:
        """Plant node hook (run_nodes, before spinning): also autostart, Ctrl-C aware.

        With ``autostart`` the node configures and activates here, not in ``__init__``, so that
        SIGINT/SIGTERM during the strain calibration or homing ends them at once (the moves
        poll the runtime's stop flag).
        """
        super().bind_runtime(runtime)
        if self.dv["autostart"]:
            self.trigger_configure()
            if self.io is None:
                if runtime.stop.is_set():
                    return
                raise ValueError(f"driver: cannot configure the board: {self.fault}")
            self.trigger_activate()

    def _drain_topics(self, budget_s: float = 0.02) -> None:
        """Process what queued on the topics while a move blocked them, before the next episode.

        E.g. a drive answering a tick of the previous episode: handled now, while no episode runs,
        it is ignored; handled after ``run_episode`` started, it would make every new drive look
        stale (its tick is higher).
        """
        rt = self.runtime
        if rt is None:
            return
        end = time.perf_counter() + budget_s
        while time.perf_counter() < end:
            rt.executor.spin_once(timeout_sec=0.002)

    def _stopping(self) -> bool:
        return self.runtime is not None and self.runtime.stop.is_set()

    # ------------------------------------------------------------------ set-up
    def _build_physics(self) -> None:
        """Plant node hook: the preset and model as the plant has them, plus the board."""
        super()._build_physics()
        self.dv = declare_parameters(self, DRIVER_PARAMS)  # ParameterException: see __init__
        self._fault_armed = self.dv["sim_fault"] != "none"
        self.add_on_set_parameters_callback(self._on_set_driver_parameters)
        if self.values["drive"] != "current":
            raise ValueError("driver: drive must be 'current' (the Quanser current amplifier)")
        if self.dv["board"] != "sim" and self.mode == "lockstep":
            raise ValueError(
                "driver: mode=lockstep needs board=sim (only an emulated arm can wait for the "
                "controller); use mode=realtime on a real board"
            )
        self.settings = DriverSettings.from_params(
            self.params, self.dt_s, max_hub_rate_rad_s=float(self.dv["max_hub_rate_rad_s"])
        )

    @property
    def move_settings(self) -> MoveSettings:
        """Gains and thresholds of the homing/reset moves, from the current parameter values."""
        return MoveSettings(
            kp_v_rad=float(self.dv["move_kp_v_rad"]),
            kd_v_s_rad=float(self.dv["move_kd_v_s_rad"]),
            speed_rad_s=float(self.dv["move_speed_rad_s"]),
            timeout_s=float(self.dv["move_timeout_s"]),
            still_deflection_m=float(self.dv["still_deflection_m"]),
            settle_window_s=float(self.dv["settle_window_s"]),
        )

    def _make_board(self) -> BoardBackend:
        if self.dv["board"] == "quanser":
            from flexlink_hardware.quanser_backend import QuanserBackend  # noqa: PLC0415

            w = BoardWiring()
            return QuanserBackend(
                str(self.dv["card_type"]),
                str(self.dv["card_id"]),
                digital_inputs=(w.limit_low_line, w.limit_high_line),
                digital_outputs=(w.enable_line,),
                analog_outputs=(w.command_dac_channel,),
            )
        from flexlink_hardware.sim_backend import SimBackend  # noqa: PLC0415

        return SimBackend(
            self.params,
            self.dt_s,
            config=self.config,
            initial_hub_angle_rad=float(self.dv["sim_initial_hub_angle_rad"]),
            noise_seed=self.noise_seed,
            watchdog_s=float(self.dv["sim_watchdog_s"]),
        )

    def _on_set_driver_parameters(self, params: Any) -> Any:
        result = validate_parameters(DRIVER_PARAMS, params)
        if result.successful:
            for p in params:
                if p.name in self.dv:
                    self.dv[p.name] = p.value
                if p.name in ("sim_fault", "sim_fault_at_tick", "sim_hang_s"):
                    self._fault_armed = True
        return result

    def _wait_period(self, deadline: list[float]) -> None:
        """Pace a blocking loop at the control period (no wait on the sim board in lockstep)."""
        if self._stopping():
            raise DriverError("stopped (SIGINT/SIGTERM)")
        if self.mode == "lockstep":
            return
        deadline[0] += self.dt_s
        remaining = deadline[0] - time.perf_counter()
        if remaining > 0:
            time.sleep(remaining)

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Connect the board (outputs safe) and calibrate the strain-gauge offset."""
        try:
            board = self._make_board()
            io = BoardIO(board, self.settings)
            io.connect()
            deadline = [time.perf_counter()]
            offset = io.calibrate_strain_offset(
                int(self.dv["strain_offset_samples"]), lambda: self._wait_period(deadline)
            )
        except (BoardError, DriverError, ValueError) as exc:
            self.fault = str(exc)
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.io = io
        self.last_board = board
        self.fault = ""
        self.get_logger().info(
            f"board {board.name} connected; strain-gauge offset {offset * 1e3:.3f} mV"
        )
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the amplifier and home the encoder."""
        if self.io is None:
            return TransitionCallbackReturn.FAILURE
        try:
            self.io.enable()
            self._home()
        except (BoardError, DriverError) as exc:
            if self._stopping():  # Ctrl-C/SIGTERM during homing: not a fault
                self.io.safe_stop()
                self.get_logger().info("activation stopped (SIGINT/SIGTERM); amplifier disabled")
                return TransitionCallbackReturn.FAILURE
            self._latch_fault(f"activation failed: {exc}")
            return TransitionCallbackReturn.ERROR
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero the output and disable the amplifier; ERROR when a fault is latched."""
        if self.io is not None:
            self.io.safe_stop()
        if self.fault:
            return TransitionCallbackReturn.ERROR
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero, disable and release the board."""
        self._disconnect()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero, disable and release the board."""
        self._disconnect()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero, disable and release the board; the node returns to ``unconfigured``."""
        self._disconnect()
        return TransitionCallbackReturn.SUCCESS

    def _disconnect(self) -> None:
        if self.io is not None:
            for err in self.io.disconnect():
                self.get_logger().error(err)
            self.io = None

    def destroy_node(self) -> None:
        """Zero and disable before the node goes away (Ctrl-C, SIGTERM)."""
        self._disconnect()
        super().destroy_node()

    # ------------------------------------------------------------------ faults
    def _latch_fault(self, reason: str) -> None:
        errors = self.io.safe_stop() if self.io is not None else []
        self.fault = reason + (f" ({'; '.join(errors)})" if errors else "")
        self.get_logger().error(f"FAULT: {self.fault}; amplifier disabled, output zero")
        self._publish_diagnostics()

    def _fault_to_error_state(self) -> None:
        """Go through ErrorProcessing (on_error releases the board) to ``unconfigured``."""
        if self._state_machine.current_state[1] == "active":
            self.trigger_deactivate()  # on_deactivate returns ERROR: on_error releases the board
        self._disconnect()

    def _maybe_inject(self, tick: int) -> None:
        board = self.io.board if self.io is not None else None
        if board is None or not hasattr(board, "inject"):
            return
        at = int(self.dv["sim_fault_at_tick"])
        if self._fault_armed and (at < 0 or tick >= at):
            board.inject(str(self.dv["sim_fault"]), float(self.dv["sim_hang_s"]))
            self._fault_armed = False

    # ------------------------------------------------------------------ moves
    def _run_move(self, move: HubMove | LimitHoming) -> None:
        io = self.io
        if io is None:
            raise DriverError("no board connected")
        deadline = [time.perf_counter()]
        loaded = False
        while not move.done:
            if self._stopping():
                raise DriverError("move stopped (SIGINT/SIGTERM)")
            r = io.read()
            if isinstance(move, HubMove) and (r.limit_low or r.limit_high):
                raise DriverError(f"limit switch tripped during a move at {r.angle_rad:.4f} rad")
            u = move.step(r)
            if isinstance(move, LimitHoming) and move.found and not loaded:
                io.set_angle(self.settings.limit_low_rad)
                loaded = True
            io.write_volts(u)
            io.advance()
            self._wait_period(deadline)
        self.reading = io.read()

    def _home(self) -> None:
        io = self.io
        if io is None:
            raise DriverError("no board connected")
        if self.dv["homing"] == "none":
            io.set_angle(0.0)
        else:
            start = io.read().angle_rad
            self._run_move(
                LimitHoming(
                    start,
                    limit_low_rad=self.settings.limit_low_rad,
                    limit_high_rad=self.settings.limit_high_rad,
                    home_rad=float(self.dv["home_angle_rad"]),
                    settings=self.move_settings,
                    dt_s=self.dt_s,
                    rad_per_count=self.settings.rad_per_count,
                )
            )
        self.get_logger().info(f"homed ({self.dv['homing']}): hub at {io.read().angle_rad:.4f} rad")

    # ------------------------------------------------------------------ plant node hooks
    def _on_reset(
        self, request: ResetEpisode.Request, response: ResetEpisode.Response
    ) -> ResetEpisode.Response:
        theta0 = float(request.initial_hub_angle_rad)
        setpoint = float(request.setpoint_rad)
        duration = float(request.duration_s)
        lim = self.params.limits
        bad = [
            f"{k}={v!r}"
            for k, v in (
                ("initial_hub_angle_rad", theta0),
                ("setpoint_rad", setpoint),
                ("duration_s", duration),
            )
            if not math.isfinite(v)
        ]
        if bad:
            response.message = f"not finite: {', '.join(bad)}"
        elif duration < 0.0:
            response.message = f"duration_s={duration!r} is negative"
        elif (outside := lim.refusal("initial_hub_angle_rad", theta0)) is not None:
            response.message = outside
        elif self.continuous:
            response.message = CONTINUOUS_REFUSAL
        elif self.running:
            response.message = "an episode is running"
        elif self.io is None or not self.io.enabled:
            response.message = f"driver is not active (fault: {self.fault or 'none'})"
        else:
            try:
                start = self.io.read().angle_rad
                self._run_move(
                    HubMove(
                        start, theta0, self.move_settings, self.dt_s, self.settings.rad_per_count
                    )
                )
            except (BoardError, DriverError) as exc:
                self._latch_fault(f"reset move failed: {exc}")
                self._fault_to_error_state()
                response.message = self.fault
                return response
            self.io.write_volts(0.0)
            self._drain_topics()
            self.tick = 0
            self.duration_s = duration
            self.setpoint_rad = setpoint
            self.ready = True
            self.reset_time = time.monotonic()  # run_episode waits setpoint_settle_s after it
            self.pub_setpoint.publish(
                Setpoint(
                    header=self._header_stamp(self._next_episode_start_ns()),
                    hub_angle_rad=setpoint,
                    tip_position_m=self.link_length_m * setpoint,
                    duration_s=duration,
                )
            )
            response.success = True
            response.message = (
                f"reset: hub moved to {self.reading.angle_rad if self.reading else theta0:.4f} "
                f"rad and still; setpoint={setpoint} rad, duration={duration} s"
            )
        if not response.success:
            self.get_logger().warning(f"reset_episode refused: {response.message}")
        return response

    def _run_continuous(self) -> None:
        """Plant node hook (``continuous``): the realtime loop from where homing left the hub.

        Needs the node active (``autostart``); a fault ends the loop with the output zeroed and
        the amplifier disabled, and the node stays up, unconfigured, until reconfigured.
        """
        if self.io is None or not self.io.enabled:
            self.get_logger().error(
                f"continuous: the driver is not active (fault: {self.fault or 'none'}); no loop"
            )
            return
        self.tick = 0
        self.get_logger().info("continuous: the 1 kHz loop runs from now until shutdown")
        stats = self.run_episode(sys.maxsize, wait_for_drive=False)
        self.get_logger().info(
            f"continuous loop ended after {stats['ticks']} ticks ({stats['reason'] or 'ok'})"
        )

    def run_episode(self, n_ticks: int, *, wait_for_drive: bool = True) -> dict[str, Any]:
        """Plant node episode loop; a fault ends it with ``success=false`` and the reason.

        The output is zeroed when the episode ends: a real board's DAC holds its last value, and
        between episodes nothing else writes it.
        """
        t0 = time.perf_counter()
        try:
            stats = super().run_episode(n_ticks, wait_for_drive=wait_for_drive)
            if self.io is not None:
                self.io.write_volts(0.0)
            return stats
        except (BoardError, DriverError) as exc:
            self._latch_fault(f"tick {self.tick}: {exc}")
            self._fault_to_error_state()
            return {
                "success": False,
                "reason": self.fault,
                "mode": self.mode,
                "dt_s": self.dt_s,
                "ticks": self.tick,
                "late_ticks": 0,
                "wall_time_s": time.perf_counter() - t0,
            }

    def _sample_and_publish(self, j: int) -> None:
        """Read the board at tick j and publish encoder, strain_gauge, joint_states."""
        io = self.io
        if io is None:
            raise DriverError("no board connected")
        self._maybe_inject(j)
        r = io.read()
        if r.limit_low or r.limit_high:
            side = "low" if r.limit_low else "high"
            raise DriverError(f"{side} limit switch tripped at {r.angle_rad:.4f} rad")
        prev = self.reading
        rate = (r.angle_rad - prev.angle_rad) / self.dt_s if prev is not None and j > 0 else 0.0
        self.reading = r
        ns = self._now_ns_for_tick(j)
        stamp = to_stamp(ns, TimeMsg)
        self.last_stamp_ns = ns
        enc = EncoderReading(
            tick=j,
            counts=r.counts,
            counts_per_rev=self.settings.counts_per_rev,
            angle_rad=r.angle_rad,
        )
        sg = StrainGaugeReading(
            tick=j, bridge_voltage_v=r.bridge_voltage_v, tip_deflection_m=r.tip_deflection_m
        )
        js = JointState(name=["hub"], position=[r.angle_rad], velocity=[rate], effort=[])
        for msg in (enc, sg, js):
            msg.header.stamp = stamp
            msg.header.frame_id = "hub"
        clock = Clock(clock=stamp) if self.pub_clock is not None else None
        msgs = (clock, enc, sg, js, None)
        if self.mode == "lockstep":  # the plant node's resend cache (lockstep_resend_s)
            self._resend_cache[j] = msgs
            self._resend_cache.pop(j - 4, None)
        self._publish(j, msgs)

    def _publish(self, j: int, msgs: tuple[Any, ...], resend: bool = False) -> None:
        """Publish tick j's readings (the plant's layout, without ground truth)."""
        clock, enc, sg, js, _ = msgs
        if clock is not None and self.pub_clock is not None:
            self.pub_clock.publish(clock)
        if j < self.pub_time.size and not resend:
            self.pub_time[j] = time.perf_counter()
        self.pub_encoder.publish(enc)
        self.pub_strain.publish(sg)
        self.pub_joint.publish(js)

    def _advance(self, drive_value: float) -> None:
        """Write the drive answering tick j-1 to the DAC, let the (emulated) arm run a period."""
        if self.io is None:
            raise DriverError("no board connected")
        self.io.write_current(drive_value)
        self.io.advance()

    def _publish_diagnostics(self) -> None:
        io = self.io
        values: dict[str, Any] = dict(self.counters)
        values.update(
            {
                "board": str(self.dv["board"]),
                "mode": self.mode,
                "running": self.running,
                "tick": self.tick,
                "connected": io is not None,
                "amplifier_enabled": bool(io and io.enabled),
                "command_v": io.command_v if io else 0.0,
                "strain_offset_v": io.strain_offset_v if io else 0.0,
                "fault": self.fault,
            }
        )
        board = self.last_board
        if board is not None and hasattr(board, "state"):
            st = board.state()
            values.update(
                {
                    "sim.enable_line": st.enable_line,
                    "sim.dac_v": st.dac_v,
                    "sim.hub_angle_rad": st.hub_angle_rad,
                    "sim.watchdog_tripped": st.watchdog_tripped,
                    "sim.fault": st.fault,
                }
            )
        if self.fault:
            level, message = DiagnosticStatus.ERROR, f"FAULT: {self.fault}"
        elif io is None:
            level, message = DiagnosticStatus.WARN, "board not connected"
        else:
            level = DiagnosticStatus.OK
            message = "episode running" if self.running else "idle"
        status = diagnostic_status(
            self.get_fully_qualified_name(),
            level,
            message,
            values,
            hardware_id=f"{self.dv['board']}:{self.dv['card_type']}",
        )
        self.pub_diag.publish(
            DiagnosticArray(
                header=self._header_stamp(self.get_clock().now().nanoseconds), status=[status]
            )
        )


def main(args: list[str] | None = None) -> int:
    """``ros2 run flexlink_hardware driver``: run the driver until Ctrl-C/SIGTERM."""
    return run_nodes([DriverNode], args)


if __name__ == "__main__":
    sys.exit(main())
