"""The hardware driver node (``ros2 run flexlink_hardware driver``): the arm through a board.

An :class:`~flexlink_sim.arm_node.ArmNode` (the tick loops, realtime deadlines and lockstep
with resends, drive latching, episode statistics and services) over a
:class:`~flexlink_hardware.board_arm_io.BoardArmIO` (sampling the encoder counts, the
strain-gauge ADC and the limit lines; DAC volts = drive current / 0.5 A/V, then one period of
the emulated arm on the ``sim`` board; a reset moves the hub to the initial angle and waits
until it is still), as a lifecycle node. It publishes ``encoder``, ``strain_gauge`` and
``joint_states`` (no ``ground_truth``) and ``/diagnostics``.

Lifecycle (ros2_control hardware component): ``on_configure`` connects the board and calibrates
the strain-gauge offset (amplifier disabled), ``on_activate`` enables the amplifier and homes the
encoder on the low limit switch, ``on_deactivate``/``on_cleanup``/``on_shutdown``/``on_error``
zero the output and disable. ``autostart`` (default true) configures and activates at start.
Any fault (board error, garbage reading, limit switch, bad drive) zeroes the output, drops the
enable, ends a running episode with ``success=false`` and the reason, reports ERROR on
``/diagnostics`` and takes the node through ErrorProcessing to ``unconfigured``.
"""

from __future__ import annotations

import sys
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from flexlink_sim.arm_io import ArmError
from flexlink_sim.arm_node import ArmNode
from flexlink_sim.model import ModelConfig
from rclpy.exceptions import ParameterException
from rclpy.lifecycle import LifecycleNodeMixin, LifecycleState, TransitionCallbackReturn

from flexlink_hardware.board import BoardBackend, BoardWiring
from flexlink_hardware.board_arm_io import BoardArmIO, FaultPlan
from flexlink_hardware.driver_core import DriverSettings
from flexlink_hardware.motion import MoveSettings
from flexlink_ros import NodeRuntime, ParamSpec, run_nodes

__all__ = ["DRIVER_PARAMS", "DriverNode", "main"]

#: Parameters of the driver on top of an arm node's (flexlink_sim.arm_node.PLANT_PARAMS:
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


class DriverNode(LifecycleNodeMixin, ArmNode):
    """The arm through a data-acquisition board, on the plant's topics and services."""

    io: BoardArmIO

    def __init__(self, name: str = "driver", **kwargs: Any) -> None:
        try:
            ArmNode.__init__(self, name, DRIVER_PARAMS, **kwargs)
        except ParameterException as exc:  # out of range / wrong type: message and exit code 2
            raise ValueError(f"driver: {exc}") from exc
        LifecycleNodeMixin.__init__(self, enable_communication_interface=True)
        prefix = str(self.extra["plant_service_prefix"]).rstrip("/")
        if prefix not in ("", "none") and prefix != self.get_fully_qualified_name():
            self.serve_episodes(prefix)

    # ------------------------------------------------------------------ set-up
    def make_io(self) -> BoardArmIO:
        """Build the board of ``board`` (sim: the preset's arm emulated) behind a BoardArmIO."""
        if self.values["drive"] != "current":
            raise ValueError("driver: drive must be 'current' (the Quanser current amplifier)")
        e = self.extra
        if e["board"] != "sim" and self.mode == "lockstep":
            raise ValueError(
                "driver: mode=lockstep needs board=sim (only an emulated arm can wait for the "
                "controller); use mode=realtime on a real board"
            )
        settings = DriverSettings.from_params(
            self.params, self.dt_s, max_hub_rate_rad_s=float(e["max_hub_rate_rad_s"])
        )
        return BoardArmIO(
            self._make_board,
            settings,
            lambda: self.move_settings,
            emulated=e["board"] == "sim",
            paced=self.mode != "lockstep",
            homing=str(e["homing"]),  # type: ignore[arg-type]
            home_angle_rad=float(e["home_angle_rad"]),
            strain_offset_samples=int(e["strain_offset_samples"]),
            fault_plan=self._fault_plan(),
        )

    def _fault_plan(self) -> FaultPlan:
        e = self.extra
        return FaultPlan(str(e["sim_fault"]), int(e["sim_fault_at_tick"]), float(e["sim_hang_s"]))

    @property
    def move_settings(self) -> MoveSettings:
        """Gains and thresholds of the homing/reset moves, from the current parameter values."""
        e = self.extra
        return MoveSettings(
            kp_v_rad=float(e["move_kp_v_rad"]),
            kd_v_s_rad=float(e["move_kd_v_s_rad"]),
            speed_rad_s=float(e["move_speed_rad_s"]),
            timeout_s=float(e["move_timeout_s"]),
            still_deflection_m=float(e["still_deflection_m"]),
            settle_window_s=float(e["settle_window_s"]),
        )

    def _make_board(self) -> BoardBackend:
        e = self.extra
        if e["board"] == "quanser":
            from flexlink_hardware.quanser_backend import QuanserBackend  # noqa: PLC0415

            w = BoardWiring()
            return QuanserBackend(
                str(e["card_type"]),
                str(e["card_id"]),
                digital_inputs=(w.limit_low_line, w.limit_high_line),
                digital_outputs=(w.enable_line,),
                analog_outputs=(w.command_dac_channel,),
            )
        from flexlink_hardware.sim_backend import SimBackend  # noqa: PLC0415

        v = self.values
        seed = int(v["noise_seed"])
        return SimBackend(
            self.params,
            self.dt_s,
            config=ModelConfig(
                model=str(v["model"]),  # type: ignore[arg-type]
                n_modes=int(v["n_modes"]),
                n_elements=int(v["n_elements"]),
                drive="current",
            ),
            initial_hub_angle_rad=float(e["sim_initial_hub_angle_rad"]),
            noise_seed=seed if seed >= 0 else None,
            watchdog_s=float(e["sim_watchdog_s"]),
        )

    def on_extra_parameters(self, params: Any) -> None:
        """Arm a fresh fault plan on a new ``sim_fault``/``sim_fault_at_tick``/``sim_hang_s``."""
        if any(p.name in ("sim_fault", "sim_fault_at_tick", "sim_hang_s") for p in params):
            self.io.fault_plan = self._fault_plan()

    def bind_runtime(self, runtime: NodeRuntime) -> None:
        """Arm node hook (run_nodes, before spinning): also autostart, Ctrl-C aware.

        With ``autostart`` the node configures and activates here, not in ``__init__``, so that
        SIGINT/SIGTERM during the strain calibration or homing ends them at once (the moves
        poll the runtime's stop flag).
        """
        super().bind_runtime(runtime)
        if self.extra["autostart"]:
            self.trigger_configure()
            if self.io.io is None:
                if runtime.stop.is_set():
                    return
                raise ValueError(f"driver: cannot configure the board: {self.fault}")
            self.trigger_activate()

    # ------------------------------------------------------------------ lifecycle
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Connect the board (outputs safe) and calibrate the strain-gauge offset."""
        try:
            self.io.configure(self.stopping)
        except ArmError as exc:
            self.fault = str(exc)
            self.get_logger().error(f"configure failed: {exc}")
            return TransitionCallbackReturn.FAILURE
        self.fault = ""
        board = self.io.last_board
        offset = self.io.io.strain_offset_v if self.io.io is not None else 0.0
        self.get_logger().info(
            f"board {board.name if board else '?'} connected; strain-gauge offset "
            f"{offset * 1e3:.3f} mV"
        )
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the amplifier and home the encoder."""
        if self.io.io is None:
            return TransitionCallbackReturn.FAILURE
        try:
            self.io.activate(self.stopping)
        except ArmError as exc:
            if self.stopping():  # Ctrl-C/SIGTERM during homing: not a fault
                self.get_logger().info("activation stopped (SIGINT/SIGTERM); amplifier disabled")
                return TransitionCallbackReturn.FAILURE
            self._latch(f"activation failed: {exc}")
            return TransitionCallbackReturn.ERROR
        r = self.io.reading
        where = f"{r.angle_rad:.4f} rad" if r is not None else "?"
        self.get_logger().info(f"homed ({self.extra['homing']}): hub at {where}")
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero the output and disable the amplifier; ERROR when a fault is latched."""
        self.io.deactivate()
        if self.fault:
            return TransitionCallbackReturn.ERROR
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero, disable and release the board."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero, disable and release the board."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Zero, disable and release the board; the node returns to ``unconfigured``."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _release(self) -> None:
        for err in self.io.release():
            self.get_logger().error(err)

    def destroy_node(self) -> None:
        """Zero and disable before the node goes away (Ctrl-C, SIGTERM)."""
        self._release()
        super().destroy_node()

    # ------------------------------------------------------------------ faults (arm node hooks)
    def arm_refusal(self) -> str | None:
        """Episodes need the node active: connected, amplifier enabled."""
        if not self.io.active:
            return f"driver is not active (fault: {self.fault or 'none'})"
        return None

    def on_arm_fault(self, reason: str) -> None:
        """Latch the fault, then go through ErrorProcessing (the board released) to unconfigured."""
        self._latch(reason)
        if self._state_machine.current_state[1] == "active":
            self.trigger_deactivate()  # on_deactivate returns ERROR: on_error releases the board
        self._release()

    def _latch(self, reason: str) -> None:
        super().on_arm_fault(reason)

    def extra_diagnostics(self) -> dict[str, Any]:
        """Return the board and the latched fault."""
        return {"board": str(self.extra["board"]), "fault": self.fault}

    def status(self) -> tuple[int, str]:
        """ERROR with a fault, WARN while no board is connected."""
        if self.fault:
            return DiagnosticStatus.ERROR, f"FAULT: {self.fault}"
        if self.io.io is None:
            return DiagnosticStatus.WARN, "board not connected"
        return DiagnosticStatus.OK, "episode running" if self.running else "idle"

    def hardware_id(self) -> str:
        """``board:card_type``."""
        return f"{self.extra['board']}:{self.extra['card_type']}"


def main(args: list[str] | None = None) -> int:
    """``ros2 run flexlink_hardware driver``: run the driver until Ctrl-C/SIGTERM."""
    return run_nodes([DriverNode], args)


if __name__ == "__main__":
    sys.exit(main())
