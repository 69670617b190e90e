"""The driver's read/write cycle on a board: counts and volts in, SI readings out, with every check.

This is the pure half of the ``driver`` node (no rclpy): what ros2_control calls a hardware
component's ``read()`` and ``write()``, plus the safety rules of the plant interface contract
(docs/plant-interface.md, "Plant interface contract"):

- the amplifier command is DAC volts = drive current / amplifier gain (0.5 A/V, Table 3.4);
- a non-finite or out-of-range command, a garbage reading (NaN volts, volts beyond the ADC rails,
  an encoder jump no arm can make in one period), a tripped limit switch or any
  :class:`~flexlink_hardware.board.BoardError` is a fault: the output is zeroed and the amplifier
  disabled before the fault propagates;
- the strain-gauge offset is calibrated at start with the amplifier disabled and the arm still;
- the encoder zero is set by loading the counter once the hub position is known (homing).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from flexlink_sim.params import PlantParams, StrainGaugeParams

from flexlink_hardware.board import (
    Q8_ADC,
    Q8_DAC,
    AnalogFormat,
    BoardBackend,
    BoardError,
    BoardWiring,
    ClockedBoard,
)
from flexlink_sim import sensors

__all__ = ["BoardIO", "DriverError", "DriverSettings", "Reading"]


class DriverError(RuntimeError):
    """A fault that stops the arm (limit switch, bad command, garbage reading, board failure)."""


@dataclass(frozen=True)
class DriverSettings:
    """Everything the read/write cycle needs, in SI units.

    Attributes
    ----------
    dt_s : float
        Control period [s] (1 ms).
    counts_per_rev : int
        Encoder counts per hub revolution: the encoder is on the motor shaft (thesis 3.3.2),
        4096 x N_r (204 800 for N_r = 50).
    amplifier_gain_a_v : float
        Current amplifier gain [A/V] (0.5, Table 3.4): DAC volts = current / gain.
    strain_gauge : StrainGaugeParams
        Bridge constants of the preset (volts per strain).
    gauge_to_tip_m, thickness_m : float
        ``L_b`` and ``T`` of eq. 3.41 [m].
    limit_low_rad, limit_high_rad : float
        Hub angles of the limit switches [rad] (used by homing; the switches are read as lines).
    max_hub_rate_rad_s : float
        Fastest plausible hub rate [rad/s]; a larger encoder jump in one period is garbage.
    wiring : BoardWiring
        Channel map of the terminal board.
    adc, dac : AnalogFormat
        Converter formats (Q8 by default).
    """

    dt_s: float
    counts_per_rev: int
    amplifier_gain_a_v: float
    strain_gauge: StrainGaugeParams
    gauge_to_tip_m: float
    thickness_m: float
    limit_low_rad: float
    limit_high_rad: float
    max_hub_rate_rad_s: float = 50.0
    wiring: BoardWiring = field(default_factory=BoardWiring)
    adc: AnalogFormat = Q8_ADC
    dac: AnalogFormat = Q8_DAC

    @classmethod
    def from_params(cls, params: PlantParams, dt_s: float, **overrides: Any) -> DriverSettings:
        """Build the settings of the arm described by a preset (the same values the sim plant uses).

        ``overrides`` replace any other field (``wiring``, ``max_hub_rate_rad_s``, ...).
        """
        return cls(
            dt_s=dt_s,
            counts_per_rev=params.encoder.counts_per_rev,
            amplifier_gain_a_v=params.amplifier.current_gain_a_v,
            strain_gauge=params.strain_gauge,
            gauge_to_tip_m=params.link.length_m - params.strain_gauge.position_m,
            thickness_m=params.link.thickness_m,
            limit_low_rad=params.limits.low_rad,
            limit_high_rad=params.limits.high_rad,
            **overrides,
        )

    def deflection_m(self, bridge_voltage_v: float) -> float:
        """Calibrated tip deflection of eq. 3.41 from an offset-corrected bridge voltage [m]."""
        strain = sensors.strain_from_bridge(np.array([bridge_voltage_v]), self.strain_gauge)
        return float(
            sensors.deflection_from_strain(strain, self.gauge_to_tip_m, self.thickness_m)[0]
        )

    @property
    def rad_per_count(self) -> float:
        """Hub angle of one encoder count, 2 pi / counts_per_rev [rad]."""
        return 2.0 * math.pi / self.counts_per_rev

    @property
    def max_current_a(self) -> float:
        """Largest current the DAC range can command, gain * DAC rail [A]."""
        return self.amplifier_gain_a_v * min(-self.dac.low_v, self.dac.high_v)


@dataclass(frozen=True)
class Reading:
    """One sample of the arm's sensors, as the board delivered it, in SI units."""

    counts: int
    angle_rad: float
    bridge_voltage_v: float
    tip_deflection_m: float
    limit_low: bool
    limit_high: bool


class BoardIO:
    """Read/write cycle and safety rules of the arm on one board.

    Parameters
    ----------
    board : BoardBackend
        The board; ``open`` is called by :meth:`connect`.
    settings : DriverSettings
        Calibration and limits.
    """

    def __init__(self, board: BoardBackend, settings: DriverSettings) -> None:
        self.board = board
        self.settings = settings
        self.strain_offset_v = 0.0
        self.enabled = False
        self.command_v = 0.0
        self.connected = False
        self._last_counts: int | None = None
        self._clocked = isinstance(board, ClockedBoard)  # runtime Protocol checks are slow
        # eq. 3.41 through flexlink_sim.sensors is linear in the volts: evaluate it once
        self._m_per_v = settings.deflection_m(1.0)

    # ------------------------------------------------------------------ connection, power
    def connect(self) -> None:
        """Open the board (outputs safe) and forget the previous encoder sample."""
        self.board.open()
        self.connected = True
        self._last_counts = None
        self.enabled = False
        self.command_v = 0.0

    def disconnect(self) -> list[str]:
        """Zero, disable and close the board; return the errors met (best effort, never raises)."""
        errors = self.safe_stop()
        try:
            self.board.close()
        except BoardError as exc:
            errors.append(str(exc))
        self.connected = False
        return errors

    def enable(self) -> None:
        """Command 0 V, then raise the amplifier enable line."""
        w = self.settings.wiring
        self.board.write_analog_v([w.command_dac_channel], [0.0])
        self.command_v = 0.0
        self.board.write_digital([w.enable_line], [w.enable_active_high])
        self.enabled = True

    def safe_stop(self) -> list[str]:
        """Zero the output and drop the enable line; return the errors met (never raises).

        Both writes are attempted even when the first fails, so a half-working board still
        loses its enable.
        """
        w = self.settings.wiring
        errors: list[str] = []
        self.enabled = False
        self.command_v = 0.0
        if not self.connected:
            return errors
        try:
            self.board.write_analog_v([w.command_dac_channel], [0.0])
        except BoardError as exc:
            errors.append(f"zeroing the amplifier command failed: {exc}")
        try:
            self.board.write_digital([w.enable_line], [not w.enable_active_high])
        except BoardError as exc:
            errors.append(f"disabling the amplifier failed: {exc}")
        return errors

    # ------------------------------------------------------------------ read / write
    def read(self) -> Reading:
        """Sample encoder, strain gauge and limit switches; validate and convert to SI.

        Raises
        ------
        BoardError
            On a board failure or a garbage value (names the value).
        """
        s = self.settings
        w = s.wiring
        counts_raw = self.board.read_encoder_counts([w.encoder_channel])
        volts_raw = self.board.read_analog_v([w.strain_gauge_adc_channel])
        lines = self.board.read_digital([w.limit_low_line, w.limit_high_line])
        if len(counts_raw) != 1 or len(volts_raw) != 1 or len(lines) != 2:
            raise BoardError(
                f"board returned {len(counts_raw)} counts, {len(volts_raw)} voltages and "
                f"{len(lines)} lines for 1, 1 and 2 channels"
            )
        volts = float(volts_raw[0])
        if not math.isfinite(volts):
            raise BoardError(f"strain-gauge input returned {volts!r} V (not a number)")
        if not s.adc.low_v - s.adc.lsb_v <= volts <= s.adc.high_v + s.adc.lsb_v:
            raise BoardError(
                f"strain-gauge input returned {volts!r} V, outside the ADC range "
                f"[{s.adc.low_v}, {s.adc.high_v}] V"
            )
        counts = int(counts_raw[0])
        if self._last_counts is not None:
            jump = abs(counts - self._last_counts)
            max_jump = s.max_hub_rate_rad_s * s.dt_s / s.rad_per_count
            if jump > max(max_jump, 2.0):
                raise BoardError(
                    f"encoder jumped {jump} counts in one period ({counts} after "
                    f"{self._last_counts}), more than the {max_jump:.0f} counts a hub at "
                    f"{s.max_hub_rate_rad_s} rad/s can turn"
                )
        self._last_counts = counts
        active = w.limit_active_high
        bridge = volts - self.strain_offset_v
        return Reading(
            counts=counts,
            angle_rad=counts * s.rad_per_count,
            bridge_voltage_v=bridge,
            tip_deflection_m=bridge * self._m_per_v,
            limit_low=bool(lines[0]) == active,
            limit_high=bool(lines[1]) == active,
        )

    def command_volts(self, current_a: float) -> float:
        """DAC volts for an armature current reference: ``current / gain`` [V].

        A current beyond what the DAC range can command is clipped at the rails (the amplifier
        saturates there as well).

        Raises
        ------
        DriverError
            When the current is not finite.
        """
        s = self.settings
        if not math.isfinite(current_a):
            raise DriverError(f"drive current {current_a!r} A is not a finite number")
        limit = s.max_current_a
        return max(-limit, min(limit, current_a)) / s.amplifier_gain_a_v

    def write_current(self, current_a: float) -> float:
        """Write the amplifier command for ``current_a`` [A]; return the DAC volts written.

        Writes 0 V when the amplifier is disabled. Raises :class:`DriverError` for a bad value
        (after zeroing and disabling) and :class:`BoardError` for a board failure.
        """
        try:
            volts = self.command_volts(current_a) if self.enabled else 0.0
        except DriverError:
            self.safe_stop()
            raise
        self.write_volts(volts)
        return volts

    def write_volts(self, volts: float) -> None:
        """Write ``volts`` [V] to the amplifier command (clipped to the DAC rails)."""
        s = self.settings
        v = min(max(float(volts), s.dac.low_v), s.dac.high_v)
        self.board.write_analog_v([s.wiring.command_dac_channel], [v])
        self.command_v = v

    def advance(self) -> None:
        """Let an emulated arm run one period (no-op on a real board)."""
        if self._clocked:
            self.board.advance(self.settings.dt_s)  # type: ignore[attr-defined]

    # ------------------------------------------------------------------ calibration
    def calibrate_strain_offset(
        self, samples: int, wait: Callable[[], None] | None = None
    ) -> float:
        """Average ``samples`` strain-gauge readings as the offset [V] (amplifier off, arm still).

        ``wait`` is called between samples (one control period on a real board).
        """
        if samples < 1:
            raise ValueError(f"samples={samples} must be >= 1")
        w = self.settings.wiring
        total = 0.0
        for _ in range(samples):
            v = float(self.board.read_analog_v([w.strain_gauge_adc_channel])[0])
            if not math.isfinite(v):
                raise BoardError(f"strain-gauge input returned {v!r} V during calibration")
            total += v
            self.advance()
            if wait is not None:
                wait()
        self.strain_offset_v = total / samples
        return self.strain_offset_v

    def set_angle(self, angle_rad: float) -> int:
        """Load the encoder counter so that the hub now reads ``angle_rad``; return the counts."""
        counts = round(angle_rad / self.settings.rad_per_count)
        self.board.set_encoder_counts([self.settings.wiring.encoder_channel], [counts])
        self._last_counts = counts
        return counts
