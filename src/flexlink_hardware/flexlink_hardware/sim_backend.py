"""The ``sim`` board: a register-level emulation of the Q8 wired to an emulated arm.

What the driver sees is what it would see on the real board: encoder counter registers (24 bit,
zero at power-up, loadable), analog inputs and outputs in volts with the Q8's resolution and
range (:data:`~flexlink_hardware.board.Q8_ADC`, :data:`~flexlink_hardware.board.Q8_DAC`) and
digital lines. Behind the terminals sit the physical current amplifier and the arm, emulated with
the same flexlink_sim code the simulated plant node runs (:class:`flexlink_sim.amplifier.Amplifier`
in current mode, :class:`flexlink_sim.plant.Plant`, batch of 1):

    DAC volts --(enable line)--> Amplifier (0.5 A/V, 5 A peak, I^2t) --> Plant.step
    Plant.sense: counts --> encoder register;  bridge volts --> ADC;  truth limits --> lines

The arm advances only in :meth:`SimBackend.advance` (one control period under the outputs last
written): the driver's sample clock is the emulation's clock.

Like the Q8's own watchdog, the emulated board zeroes its analog output and drops every digital
output when no analog write arrives within ``watchdog_s`` while enabled. It counts emulated time
(:meth:`SimBackend.advance`) and, once the board hangs, wall time: a hung board's emulated arm is
no longer clocked by the driver, but its watchdog still expires.

Fault injection (:meth:`SimBackend.inject`) makes the board misbehave on purpose:
``hang`` (every call blocks ``hang_s`` then fails, as a board that stopped answering), ``nan``
(analog inputs read NaN), ``out_of_range`` (analog inputs read 15 V, beyond the rails of a sane
register), ``counts_jump`` (the encoder register jumps by 2**20 counts).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PlantParams
from flexlink_sim.plant import Plant
from numpy.typing import NDArray

from flexlink_hardware.board import (
    Q8_ADC,
    Q8_DAC,
    Q8_ENCODER_BITS,
    BoardError,
    BoardWiring,
)

__all__ = ["FAULTS", "SimBackend", "SimBoardState"]

#: Fault modes of :meth:`SimBackend.inject`.
FAULTS = ("none", "hang", "nan", "out_of_range", "counts_jump")

_N_ANALOG = 8
_N_ENCODERS = 8
_N_DIGITAL = 32


@dataclass(frozen=True)
class SimBoardState:
    """What the emulated hardware is doing (truth a real board does not report)."""

    dac_v: float
    enable_line: bool
    amplifier_current_a: float
    hub_angle_rad: float
    hub_rate_rad_s: float
    tip_deflection_m: float
    watchdog_tripped: bool
    fault: str


class SimBackend:
    """Q8 register emulation over flexlink_sim's amplifier and plant.

    Parameters
    ----------
    params : PlantParams
        Preset of the emulated arm.
    dt_s : float
        Emulation step = the driver's control period [s].
    config : ModelConfig
        Beam model of the emulated arm; its drive must be ``"current"`` (the Quanser amplifier).
    initial_hub_angle_rad : float
        Where the arm rests at power-up [rad] (the encoder register still reads 0 there).
    noise_seed : int or None
        Strain-gauge noise seed (None: noise-free), as for :class:`~flexlink_sim.plant.Plant`.
    wiring : BoardWiring
        Which terminals the amplifier, encoder, gauge and switches are wired to.
    watchdog_s : float
        Board watchdog timeout [s] of emulated time.
    """

    name = "sim"

    def __init__(
        self,
        params: PlantParams,
        dt_s: float = 1e-3,
        *,
        config: ModelConfig | None = None,
        initial_hub_angle_rad: float = 0.0,
        noise_seed: int | None = None,
        wiring: BoardWiring | None = None,
        watchdog_s: float = 0.1,
    ) -> None:
        cfg = config if config is not None else ModelConfig(drive="current")
        if cfg.drive != "current":
            raise ValueError(
                f"the sim board drives the arm through the current amplifier: model drive must "
                f"be 'current', got {cfg.drive!r}"
            )
        sg = params.strain_gauge
        if sg.adc_bits != Q8_ADC.bits or sg.adc_range_v != Q8_ADC.high_v:
            raise ValueError(
                f"preset {params.name}: strain_gauge ADC ({sg.adc_bits} bit, +-{sg.adc_range_v} V)"
                f" differs from the Q8's ({Q8_ADC.bits} bit, +-{Q8_ADC.high_v} V)"
            )
        self.params = params
        self.dt_s = float(dt_s)
        self.wiring = wiring if wiring is not None else BoardWiring()
        self.watchdog_s = float(watchdog_s)
        self.plant = Plant(params, cfg, self.dt_s, batch=1, noise_seed=noise_seed)
        self.amplifier = Amplifier(params.amplifier, "current", batch=1, dt_s=self.dt_s)
        self.x = self.plant.initial_state(initial_hub_angle_rad)
        self._is_open = False
        self._dac = np.zeros(_N_ANALOG)
        self._dout = np.zeros(_N_DIGITAL, dtype=bool)
        self._counter_offset = np.zeros(_N_ENCODERS, dtype=np.int64)
        self._since_write_s = 0.0
        self._last_write_wall = time.monotonic()
        self._watchdog_tripped = False
        self._fault = "none"
        self._hang_s = 0.05
        self._last_current = 0.0
        self._snap_counts = 0
        self._snap_bridge_v = 0.0
        self._snap_limits = (False, False)
        self._refresh()
        self._zero_counters_at_power_up()

    # ------------------------------------------------------------------ emulation
    def _refresh(self) -> None:
        """Sample the terminals' signals for the current state, once per period.

        Like the board's sample clock: hub counts, bridge volts (noise drawn here), limit lines.
        """
        sensed = self.plant.sense(self.x)
        truth = self.plant.truth(self.x)
        self._snap_counts = int(sensed.encoder_counts[0])
        self._snap_bridge_v = Q8_ADC.quantize_scalar(float(sensed.bridge_voltage_v[0]))
        self._snap_limits = (bool(truth.limit_low[0]), bool(truth.limit_high[0]))

    def _zero_counters_at_power_up(self) -> None:
        self._counter_offset[:] = self._snap_counts

    def _encoder_counts_now(self) -> int:
        return self._snap_counts

    def inject(self, fault: str, hang_s: float = 0.05) -> None:
        """Make the board misbehave from now on (``"none"`` heals it); see the module doc."""
        if fault not in FAULTS:
            raise ValueError(f"sim board fault {fault!r} is not one of {', '.join(FAULTS)}")
        if not hang_s > 0.0:
            raise ValueError(f"hang_s={hang_s!r} must be > 0")
        self._fault = fault
        self._hang_s = float(hang_s)

    def _trip(self) -> None:
        w = self.wiring
        self._watchdog_tripped = True
        self._dac[:] = 0.0
        self._dout[:] = not w.enable_active_high

    def _check_wall_watchdog(self) -> None:
        w = self.wiring
        enabled = bool(self._dout[w.enable_line]) == w.enable_active_high
        if enabled and self._fault == "hang":
            if time.monotonic() - self._last_write_wall > self.watchdog_s:
                self._trip()

    def state(self) -> SimBoardState:
        """Return the emulated hardware's truth (for diagnostics and tests)."""
        self._check_wall_watchdog()
        w = self.wiring
        truth = self.plant.truth(self.x)
        return SimBoardState(
            dac_v=float(self._dac[w.command_dac_channel]),
            enable_line=bool(self._dout[w.enable_line]),
            amplifier_current_a=self._last_current,
            hub_angle_rad=float(truth.hub_angle_rad[0]),
            hub_rate_rad_s=float(truth.hub_rate_rad_s[0]),
            tip_deflection_m=float(truth.tip_deflection_m[0]),
            watchdog_tripped=self._watchdog_tripped,
            fault=self._fault,
        )

    def advance(self, dt_s: float) -> None:
        """Run the amplifier and the arm for one period under the outputs last written."""
        if abs(dt_s - self.dt_s) > 1e-12:
            raise ValueError(f"the sim board steps {self.dt_s} s, asked for {dt_s} s")
        w = self.wiring
        enabled = bool(self._dout[w.enable_line]) == w.enable_active_high
        if enabled:
            self._since_write_s += self.dt_s
            if self._since_write_s > self.watchdog_s:
                self._trip()
                enabled = False
        out = self.amplifier.apply(self._dac[w.command_dac_channel], enabled)
        self._last_current = float(out.drive[0])
        self.x = self.plant.step(self.x, out.drive)
        self._refresh()

    # ------------------------------------------------------------------ BoardBackend
    def _io(self, what: str) -> None:
        if not self._is_open:
            raise BoardError(f"sim board: {what} on a closed board")
        if self._fault == "hang":
            time.sleep(self._hang_s)
            self._check_wall_watchdog()
            raise BoardError(f"sim board: {what} did not answer within {self._hang_s} s")

    @staticmethod
    def _check_channels(channels: Sequence[int], n: int, kind: str) -> list[int]:
        ch = [int(c) for c in channels]
        if any(c < 0 or c >= n for c in ch):
            raise BoardError(f"sim board: {kind} channels {list(channels)} not in 0..{n - 1}")
        return ch

    def open(self) -> None:
        """Power the terminals: outputs at 0 V and low, watchdog cleared."""
        self._is_open = True
        self._dac[:] = 0.0
        self._dout[:] = False
        self._since_write_s = 0.0
        self._watchdog_tripped = False

    def close(self) -> None:
        """Zero the outputs and release the board (the emulated arm keeps its state).

        A hung board cannot be reached: it is released, its outputs stay as they are (until its
        watchdog expires) and :class:`BoardError` says so.
        """
        was_open, self._is_open = self._is_open, False
        if self._fault == "hang" and was_open:
            self._check_wall_watchdog()
            raise BoardError("sim board: close did not reach the board (it does not answer)")
        self._dac[:] = 0.0
        self._dout[:] = False

    def read_encoder_counts(self, channels: Sequence[int]) -> NDArray[np.int64]:
        """Read the encoder registers: counts since power-up or the last load, 24-bit wrapped."""
        self._io("read_encoder")
        ch = self._check_channels(channels, _N_ENCODERS, "encoder")
        hub = self._snap_counts
        enc = self.wiring.encoder_channel
        jump = (1 << 20) if self._fault == "counts_jump" else 0
        half = 1 << (Q8_ENCODER_BITS - 1)
        counts = [
            ((hub - int(self._counter_offset[c]) + jump + half) % (2 * half)) - half
            if c == enc
            else 0
            for c in ch
        ]
        return np.array(counts, dtype=np.int64)

    def set_encoder_counts(self, channels: Sequence[int], counts: Sequence[int]) -> None:
        """Load encoder registers with ``counts``."""
        self._io("set_encoder_counts")
        ch = self._check_channels(channels, _N_ENCODERS, "encoder")
        for c, value in zip(ch, counts, strict=True):
            self._counter_offset[c] = self._snap_counts - int(value)

    def read_analog_v(self, channels: Sequence[int]) -> NDArray[np.float64]:
        """Analog inputs [V]: the gauge's bridge output through the 14-bit ADC, others 0 V."""
        self._io("read_analog")
        ch = self._check_channels(channels, _N_ANALOG, "analog input")
        gauge = self.wiring.strain_gauge_adc_channel
        volts = np.array([self._snap_bridge_v if c == gauge else 0.0 for c in ch])
        if self._fault == "nan":
            volts[:] = np.nan
        elif self._fault == "out_of_range":
            volts[:] = 15.0
        return volts

    def write_analog_v(self, channels: Sequence[int], volts: Sequence[float]) -> None:
        """Analog outputs [V] through the 12-bit DAC (clipped at the rails)."""
        self._io("write_analog")
        ch = self._check_channels(channels, _N_ANALOG, "analog output")
        v = [float(x) for x in volts]
        if len(v) != len(ch) or not all(math.isfinite(x) for x in v):
            raise BoardError(f"sim board: cannot write {list(volts)} V to channels {ch}")
        for c, x in zip(ch, v, strict=True):
            self._dac[c] = Q8_DAC.quantize_scalar(x)
        self._since_write_s = 0.0
        self._last_write_wall = time.monotonic()

    def read_digital(self, lines: Sequence[int]) -> NDArray[np.bool_]:
        """Digital inputs: the limit switches (active high as wired), others low."""
        self._io("read_digital")
        ch = self._check_channels(lines, _N_DIGITAL, "digital")
        w = self.wiring
        low, high = self._snap_limits
        level = {
            w.limit_low_line: low == w.limit_active_high,
            w.limit_high_line: high == w.limit_active_high,
        }
        return np.array([level.get(c, False) for c in ch], dtype=bool)

    def write_digital(self, lines: Sequence[int], values: Sequence[bool]) -> None:
        """Digital outputs (the amplifier enable)."""
        self._io("write_digital")
        ch = self._check_channels(lines, _N_DIGITAL, "digital")
        for c, value in zip(ch, values, strict=True):
            self._dout[c] = bool(value)
