"""The data-acquisition board behind the driver: one small interface, the Q8's channel formats.

A board backend does register-level I/O only (ros2_control's hardware component ``read()`` /
``write()`` half): encoder counters, analog inputs and outputs in volts, digital lines. It knows
nothing of the arm; :mod:`flexlink_hardware.driver_core` turns volts and counts into SI readings.

Array layout: every read/write takes a 1-D sequence of channel numbers and returns or takes a 1-D
array of the same length (one value per channel, in the given order).

The Q8 formats (:data:`Q8_ADC`, :data:`Q8_DAC`, :data:`Q8_ENCODER_BITS`) come from the Quanser Q8
data sheet: 8 single-ended analog inputs, 14-bit, +-10 V; 8 analog outputs, 12-bit, +-10 V; 8
quadrature encoder inputs with 24-bit counters; 32 digital I/O lines. The thesis (3.3.7) confirms
8 analog inputs/outputs and 8 encoder ports but gives no resolution; the resolutions are therefore
an assumption taken from the data sheet and are the only place they are stated.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "Q8_ADC",
    "Q8_DAC",
    "Q8_ENCODER_BITS",
    "AnalogFormat",
    "BoardBackend",
    "BoardError",
    "BoardUnavailableError",
    "BoardWiring",
    "ClockedBoard",
    "wrap_counts",
]


class BoardError(RuntimeError):
    """The board failed: it stopped answering, returned garbage, or refused an operation."""


class BoardUnavailableError(BoardError):
    """The backend cannot be used on this machine (its vendor library is not installed)."""


@dataclass(frozen=True)
class AnalogFormat:
    """A converter's range and resolution: ``bits`` over ``[low_v, high_v]``.

    Codes are two's-complement-like offsets ``0 .. 2**bits - 1``; code ``k`` stands for
    ``low_v + k * lsb_v``. Inputs are clipped at the rails like a real converter saturates.
    """

    low_v: float
    high_v: float
    bits: int

    @cached_property
    def lsb_v(self) -> float:
        """One code step [V]: ``(high_v - low_v) / 2**bits``."""
        return (self.high_v - self.low_v) / float(2**self.bits)

    def to_code(self, volts: NDArray[np.float64]) -> NDArray[np.int64]:
        """Convert volts to codes (round to nearest, clip at the rails); shape is kept."""
        v = np.asarray(volts, dtype=np.float64)
        code = np.rint((v - self.low_v) / self.lsb_v)
        return np.clip(code, 0, 2**self.bits - 1).astype(np.int64)

    def to_volts(self, code: NDArray[np.int64]) -> NDArray[np.float64]:
        """Convert codes back to volts [V]; shape is kept."""
        return self.low_v + np.asarray(code, dtype=np.float64) * self.lsb_v

    def quantize_scalar(self, volts: float) -> float:
        """:meth:`quantize` of one value [V] (the same rounding and clipping, no arrays)."""
        code = min(max(round((volts - self.low_v) / self.lsb_v), 0), 2**self.bits - 1)
        return self.low_v + code * self.lsb_v

    def quantize(self, volts: NDArray[np.float64]) -> NDArray[np.float64]:
        """Volts as the converter represents them: ``to_volts(to_code(volts))`` [V]."""
        return self.to_volts(self.to_code(volts))


#: Q8 analog inputs: 14 bit over +-10 V (LSB 1.22 mV). Source: Q8 data sheet (assumed, see above).
Q8_ADC = AnalogFormat(low_v=-10.0, high_v=10.0, bits=14)
#: Q8 analog outputs: 12 bit over +-10 V (LSB 4.88 mV). Source: Q8 data sheet (assumed).
Q8_DAC = AnalogFormat(low_v=-10.0, high_v=10.0, bits=12)
#: Q8 encoder counters: 24 bit, signed (wrap at +-2**23). Source: Q8 data sheet (assumed).
Q8_ENCODER_BITS = 24


def wrap_counts(counts: NDArray[np.int64], bits: int = Q8_ENCODER_BITS) -> NDArray[np.int64]:
    """Wrap unbounded counts into a signed ``bits``-bit counter register, like the hardware."""
    c = np.asarray(counts, dtype=np.int64)
    half = np.int64(1) << np.int64(bits - 1)
    return ((c + half) % (half * 2)) - half


@dataclass(frozen=True)
class BoardWiring:
    """Which board channel carries which signal of the arm (the terminal-board cabling).

    Defaults follow the Quanser flexible-link wiring as assumed here (one link on channel 0):
    encoder 0 = hub, analog input 0 = strain-gauge bridge, analog output 0 = amplifier command,
    digital output 0 = amplifier enable, digital inputs 0/1 = low/high limit switch.
    """

    encoder_channel: int = 0
    strain_gauge_adc_channel: int = 0
    command_dac_channel: int = 0
    enable_line: int = 0
    limit_low_line: int = 0
    limit_high_line: int = 1
    #: Level of the enable line that turns the amplifier on.
    enable_active_high: bool = True
    #: Level a limit-switch line reads when the hub is at the switch (assumed active high).
    limit_active_high: bool = True


@runtime_checkable
class BoardBackend(Protocol):
    """Register-level I/O of a data-acquisition board (what the driver needs, nothing more).

    Every method may raise :class:`BoardError`. ``open`` must leave all analog outputs at 0 V and
    all digital outputs low; ``close`` must do the same before releasing the board.
    """

    #: Short backend name (``"sim"``, ``"quanser"``) used in diagnostics.
    name: str

    def open(self) -> None:
        """Connect to the board and put every output in its safe state (0 V, lines low)."""
        ...

    def close(self) -> None:
        """Zero every output and release the board; safe to call twice or after a failure."""
        ...

    def read_encoder_counts(self, channels: Sequence[int]) -> NDArray[np.int64]:
        """Return the counter registers of ``channels`` [counts], shape (len(channels),)."""
        ...

    def set_encoder_counts(self, channels: Sequence[int], counts: Sequence[int]) -> None:
        """Load the counter registers of ``channels`` with ``counts`` (used to set the zero)."""
        ...

    def read_analog_v(self, channels: Sequence[int]) -> NDArray[np.float64]:
        """Sample the analog inputs of ``channels`` [V], shape (len(channels),)."""
        ...

    def write_analog_v(self, channels: Sequence[int], volts: Sequence[float]) -> None:
        """Set the analog outputs of ``channels`` to ``volts`` [V]."""
        ...

    def read_digital(self, lines: Sequence[int]) -> NDArray[np.bool_]:
        """Return the levels of the digital input ``lines``, shape (len(lines),)."""
        ...

    def write_digital(self, lines: Sequence[int], values: Sequence[bool]) -> None:
        """Set the digital output ``lines`` to ``values``."""
        ...


@runtime_checkable
class ClockedBoard(Protocol):
    """A board whose world advances only when told: the emulated arm of the sim board.

    The driver calls :meth:`advance` once per control period after writing the outputs; a real
    board does not implement it (its world advances by itself).
    """

    def advance(self, dt_s: float) -> None:
        """Let the emulated arm run for ``dt_s`` [s] under the outputs last written."""
        ...
