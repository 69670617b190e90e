"""The arm through a data-acquisition board, behind the :class:`flexlink_sim.arm_io.ArmIO` contract.

What the driver node does to the arm today, as a pure library (no rclpy) that an ``ArmNode``
drives (docs/architecture.md, section 3): a :class:`~flexlink_hardware.driver_core.BoardIO`
(the read/write cycle and its safety checks) plus the moves of ros2_control's hardware
lifecycle:

- ``configure``: open the board (outputs safe) and calibrate the strain-gauge offset with the
  amplifier disabled and the arm still;
- ``activate``: enable the amplifier and home the encoder (on the low limit switch, or "the hub
  is at 0 now");
- ``reset``: move the hub to the episode's initial angle and wait until the arm is still;
- ``sample`` / ``apply``: one tick (a limit switch is a fault on the real arm);
- ``deactivate`` / ``cleanup`` / ``safe_stop``: zero the output, drop the enable, release.

Every failure (a :class:`~flexlink_hardware.board.BoardError`, a
:class:`~flexlink_hardware.driver_core.DriverError`) leaves as an
:class:`~flexlink_sim.arm_io.ArmError` with the same message, after the output was zeroed and
the amplifier disabled.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Literal

from flexlink_sim.arm_io import ArmError, ArmSample, StopFlag
from flexlink_sim.plant import GroundTruth

from flexlink_hardware.board import BoardBackend, BoardError
from flexlink_hardware.driver_core import BoardIO, DriverError, DriverSettings, Reading
from flexlink_hardware.motion import HubMove, LimitHoming, MoveSettings

__all__ = ["BoardArmIO", "FaultPlan"]

#: Homing at activation: on the low limit switch, or none (the hub is at 0 rad now).
Homing = Literal["limit_switch", "none"]


class FaultPlan:
    """A sim-board fault to inject from a tick on (``sim_fault``, for tests of the fault path).

    Parameters
    ----------
    kind : str
        One of :data:`flexlink_hardware.sim_backend.FAULTS` (``"none"`` plans nothing).
    at_tick : int
        First tick of the fault (< 0: the first tick sampled).
    hang_s : float
        How long a ``hang`` blocks [s].
    """

    def __init__(self, kind: str = "none", at_tick: int = -1, hang_s: float = 0.05) -> None:
        self.kind = kind
        self.at_tick = int(at_tick)
        self.hang_s = float(hang_s)
        self.armed = kind != "none"

    def due(self, tick: int) -> bool:
        """Tell whether tick ``tick`` is the fault's (True once: the first tick due)."""
        if self.armed and (self.at_tick < 0 or tick >= self.at_tick):
            self.armed = False
            return True
        return False


class BoardArmIO:
    """The arm on a board: :class:`~flexlink_sim.arm_io.ArmIO` over a :class:`BoardIO`.

    Parameters
    ----------
    make_board : callable
        Builds a fresh, unopened board at every ``configure`` (``sim`` or ``quanser``).
    settings : DriverSettings
        Calibration, limits and the control period.
    moves : callable returning MoveSettings
        The gains and thresholds of the homing and reset moves, read when a move starts (the
        node's parameters may change between moves).
    emulated : bool
        The board emulates the arm (``sim``): it can wait for the controller (lockstep).
    paced : bool
        Blocking loops (calibration, moves) wait one control period per step (a real arm, or
        realtime); False runs them as fast as the emulation goes (lockstep).
    homing : {"limit_switch", "none"}
        Homing at activation.
    home_angle_rad : float
        Where the hub goes after it found the low switch [rad].
    strain_offset_samples : int
        Readings averaged for the strain-gauge offset.
    fault_plan : FaultPlan, optional
        A sim-board fault to inject (tests of the fault path).
    """

    n_joints = 1
    drive_kind: Literal["current", "voltage"] = "current"  # the Quanser current amplifier
    has_truth = False

    def __init__(
        self,
        make_board: Callable[[], BoardBackend],
        settings: DriverSettings,
        moves: Callable[[], MoveSettings],
        *,
        emulated: bool,
        paced: bool = True,
        homing: Homing = "limit_switch",
        home_angle_rad: float = 0.0,
        strain_offset_samples: int = 200,
        fault_plan: FaultPlan | None = None,
    ) -> None:
        self.make_board = make_board
        self.settings = settings
        self.moves = moves
        self.lockstep_ok = bool(emulated)
        self.paced = bool(paced)
        self.homing: Homing = homing
        self.home_angle_rad = float(home_angle_rad)
        self.strain_offset_samples = int(strain_offset_samples)
        self.fault_plan = fault_plan or FaultPlan()
        self.counts_per_rev = int(settings.counts_per_rev)
        self.io: BoardIO | None = None
        self.last_board: BoardBackend | None = None  # kept for diagnostics after a fault
        self.reading: Reading | None = None  # the newest reading (of a tick or a move)

    @property
    def active(self) -> bool:
        """Connected with the amplifier enabled."""
        return self.io is not None and self.io.enabled

    # ------------------------------------------------------------------ lifecycle
    def configure(self, stop: StopFlag) -> None:
        """Open a fresh board (outputs safe) and calibrate the strain-gauge offset."""
        try:
            board = self.make_board()
            io = BoardIO(board, self.settings)
            self.last_board = board
            io.connect()
            deadline = [time.perf_counter()]
            io.calibrate_strain_offset(
                self.strain_offset_samples, lambda: self._wait_period(deadline, stop)
            )
        except (BoardError, DriverError, ValueError) as exc:
            raise ArmError(str(exc)) from exc
        self.io = io

    def activate(self, stop: StopFlag) -> None:
        """Enable the amplifier and home the encoder; on failure zero and disable first."""
        io = self._connected()
        try:
            io.enable()
            if self.homing == "none":
                io.set_angle(0.0)
            else:
                s = self.settings
                self._run_move(
                    LimitHoming(
                        io.read().angle_rad,
                        limit_low_rad=s.limit_low_rad,
                        limit_high_rad=s.limit_high_rad,
                        home_rad=self.home_angle_rad,
                        settings=self.moves(),
                        dt_s=s.dt_s,
                        rad_per_count=s.rad_per_count,
                    ),
                    stop,
                )
        except (BoardError, DriverError) as exc:
            io.safe_stop()
            raise ArmError(str(exc)) from exc

    def deactivate(self) -> None:
        """Zero the output and disable the amplifier."""
        self.safe_stop()

    def cleanup(self) -> None:
        """Zero, disable and release the board (never raises; errors are dropped)."""
        self.release()

    def release(self) -> list[str]:
        """Zero, disable and close the board; return the errors met (never raises)."""
        errors = self.io.disconnect() if self.io is not None else []
        self.io = None
        return errors

    def idle(self) -> None:
        """Write 0 V between episodes: a real board's DAC holds its last value."""
        if self.io is not None:
            try:
                self.io.write_volts(0.0)
            except BoardError as exc:
                self.io.safe_stop()
                raise ArmError(str(exc)) from exc

    def safe_stop(self) -> list[str]:
        """Zero the output and drop the enable line; the errors met as text (never raises)."""
        return self.io.safe_stop() if self.io is not None else []

    # ------------------------------------------------------------------ the tick
    def reset(self, theta0_rad: Sequence[float], stop: StopFlag) -> tuple[float, ...]:
        """Move the hub to ``theta0_rad`` and wait until the arm is still; 0 V after it."""
        (theta0,) = theta0_rad
        io = self._connected()
        if not io.enabled:
            raise ArmError("the amplifier is not enabled (activate first)")
        s = self.settings
        try:
            start = io.read().angle_rad
            self._run_move(
                HubMove(start, float(theta0), self.moves(), s.dt_s, s.rad_per_count), stop
            )
            io.write_volts(0.0)
        except (BoardError, DriverError) as exc:
            io.safe_stop()
            raise ArmError(str(exc)) from exc
        assert self.reading is not None  # set by the move
        return (self.reading.angle_rad,)

    def sample(self, tick: int) -> ArmSample:
        """Read encoder, strain gauge and limit lines; a tripped switch is a fault."""
        io = self._connected()
        if self.fault_plan.due(tick) and hasattr(io.board, "inject"):
            io.board.inject(self.fault_plan.kind, self.fault_plan.hang_s)
        try:
            r = io.read()
        except BoardError as exc:
            io.safe_stop()
            raise ArmError(str(exc)) from exc
        if r.limit_low or r.limit_high:
            io.safe_stop()
            side = "low" if r.limit_low else "high"
            raise ArmError(f"{side} limit switch tripped at {r.angle_rad:.4f} rad")
        prev = self.reading
        rate = (r.angle_rad - prev.angle_rad) / self.settings.dt_s if prev and tick > 0 else 0.0
        self.reading = r
        return ArmSample(
            counts=(r.counts,),
            angle_rad=(r.angle_rad,),
            bridge_voltage_v=(r.bridge_voltage_v,),
            tip_deflection_m=(r.tip_deflection_m,),
            limit_low=(False,),
            limit_high=(False,),
            state=rate,
        )

    def apply(self, drive: Sequence[float]) -> None:
        """DAC volts = drive current / gain, then one period of the (emulated) arm."""
        (current_a,) = drive
        io = self._connected()
        try:
            io.write_current(float(current_a))
            io.advance()
        except (BoardError, DriverError) as exc:
            io.safe_stop()
            raise ArmError(str(exc)) from exc

    def joint_rates(self, sample: ArmSample) -> tuple[float, ...]:
        """Return the encoder's backward difference at the sample's tick [rad/s] (0 at tick 0)."""
        if not isinstance(sample.state, float):
            raise TypeError("this sample was not returned by a BoardArmIO")
        return (sample.state,)

    def truth(self, sample: ArmSample) -> GroundTruth | None:
        """None: a board reports no ground truth (the sim board's is in :meth:`diagnostics`)."""
        return None

    def diagnostics(self) -> dict[str, str | float | int | bool]:
        """Return connection, amplifier, offset, and a sim board's emulated truth as ``sim.*``."""
        io = self.io
        values: dict[str, str | float | int | bool] = {
            "connected": io is not None,
            "amplifier_enabled": bool(io and io.enabled),
            "command_v": io.command_v if io else 0.0,
            "strain_offset_v": io.strain_offset_v if io else 0.0,
        }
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
        return values

    # ------------------------------------------------------------------ helpers
    def _connected(self) -> BoardIO:
        if self.io is None:
            raise ArmError("no board connected (configure first)")
        return self.io

    def _wait_period(self, deadline: list[float], stop: StopFlag) -> None:
        """One step of a blocking loop: stop on request, then wait for the period (if paced)."""
        if stop():
            raise DriverError("stopped (SIGINT/SIGTERM)")
        if not self.paced:
            return
        deadline[0] += self.settings.dt_s
        remaining = deadline[0] - time.perf_counter()
        if remaining > 0:
            time.sleep(remaining)

    def _run_move(self, move: HubMove | LimitHoming, stop: StopFlag) -> None:
        """Run a homing or reset move to its end, one period per step."""
        io = self._connected()
        deadline = [time.perf_counter()]
        loaded = False
        while not move.done:
            if stop():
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
            self._wait_period(deadline, stop)
        self.reading = io.read()
