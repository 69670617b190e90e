"""The Quanser backend: the Q8 board through Quanser's HIL Python API (``quanser.hardware.HIL``).

Used when ``quanser.hardware`` is importable; otherwise :class:`QuanserBackend` raises
:class:`~flexlink_hardware.board.BoardUnavailableError` naming what to install. The HIL API is
not on PyPI: it ships with the Quanser SDK / QUARC (its ``python`` folder holds the wheels).
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from flexlink_hardware.board import BoardError, BoardUnavailableError

__all__ = ["INSTALL_HINT", "QuanserBackend", "quanser_available"]

INSTALL_HINT = (
    "the Quanser HIL Python API (module quanser.hardware) is not installed: install the Quanser "
    "SDK or QUARC for this OS, then its Python wheels, e.g. `python -m pip install "
    "--find-links <SDK>/python quanser_api quanser_hardware quanser_common`, or use board:=sim"
)


def quanser_available() -> bool:
    """Return True when ``quanser.hardware.HIL`` can be imported."""
    try:
        module = importlib.import_module("quanser.hardware")
    except ImportError:
        return False
    return hasattr(module, "HIL")


class QuanserBackend:
    """A Quanser HIL board (default the Q8, ``card_type="q8"``, ``card_id="0"``).

    Parameters
    ----------
    card_type : str
        HIL board type string (``"q8"``, ``"q8_usb"``, ...).
    card_id : str
        Board identifier (``"0"`` for the first board).
    digital_inputs, digital_outputs : sequence of int
        Lines to configure as inputs (limit switches) and outputs (amplifier enable) at open.

    Raises
    ------
    BoardUnavailableError
        At construction, when the HIL API cannot be imported.
    """

    name = "quanser"

    def __init__(
        self,
        card_type: str = "q8",
        card_id: str = "0",
        digital_inputs: Sequence[int] = (0, 1),
        digital_outputs: Sequence[int] = (0,),
        analog_outputs: Sequence[int] = (0,),
    ) -> None:
        try:
            hardware = importlib.import_module("quanser.hardware")
            self._hil_class: Any = hardware.HIL
            self._hil_error: type[BaseException] = getattr(hardware, "HILError", Exception)
        except (ImportError, AttributeError) as exc:
            raise BoardUnavailableError(INSTALL_HINT) from exc
        self.card_type = card_type
        self.card_id = card_id
        self._din = np.asarray(digital_inputs, dtype=np.uint32)
        self._dout = np.asarray(digital_outputs, dtype=np.uint32)
        self._aout = np.asarray(analog_outputs, dtype=np.uint32)
        self._card: Any = None

    def _call(self, what: str, *args: Any) -> None:
        """Call the HIL method ``what`` with ``args``; any HIL failure becomes a BoardError."""
        if self._card is None:
            raise BoardError(f"quanser {self.card_type}:{self.card_id}: {what} on a closed board")
        try:
            getattr(self._card, what)(*args)
        except self._hil_error as exc:  # the HIL API reports every failure this way
            raise BoardError(
                f"quanser {self.card_type}:{self.card_id}: {what} failed: {exc}"
            ) from exc

    def open(self) -> None:
        """Open the board, configure the digital directions and zero the outputs."""
        card = self._hil_class()
        try:
            card.open(self.card_type, self.card_id)
        except self._hil_error as exc:
            raise BoardError(
                f"cannot open Quanser board {self.card_type!r} id {self.card_id!r}: {exc}"
            ) from exc
        self._card = card
        self._call(
            "set_digital_directions",
            self._din,
            len(self._din),
            self._dout,
            len(self._dout),
        )
        self._safe_outputs()

    def _safe_outputs(self) -> None:
        """Zero the analog outputs, lower the digital ones (both tried; first error raised)."""
        errors: list[BoardError] = []
        if len(self._aout):
            try:
                self.write_analog_v(self._aout.tolist(), [0.0] * len(self._aout))
            except BoardError as exc:
                errors.append(exc)
        if len(self._dout):
            try:
                self.write_digital(self._dout.tolist(), [False] * len(self._dout))
            except BoardError as exc:
                errors.append(exc)
        if errors:
            raise errors[0]

    def close(self) -> None:
        """Zero the outputs (best effort) and close the board; safe to call twice."""
        card, error = self._card, None
        if card is None:
            return
        try:
            self._safe_outputs()
        except BoardError as exc:
            error = exc
        finally:
            self._card = None
            try:
                card.close()
            except self._hil_error:
                pass
        if error is not None:
            raise error

    def read_encoder_counts(self, channels: Sequence[int]) -> NDArray[np.int64]:
        """Read the encoder counters [counts]."""
        ch = np.asarray(channels, dtype=np.uint32)
        buf = np.zeros(len(ch), dtype=np.int32)
        self._call("read_encoder", ch, len(ch), buf)
        return buf.astype(np.int64)

    def set_encoder_counts(self, channels: Sequence[int], counts: Sequence[int]) -> None:
        """Load the encoder counters."""
        ch = np.asarray(channels, dtype=np.uint32)
        buf = np.asarray(counts, dtype=np.int32)
        self._call("set_encoder_counts", ch, len(ch), buf)

    def read_analog_v(self, channels: Sequence[int]) -> NDArray[np.float64]:
        """Sample the analog inputs [V]."""
        ch = np.asarray(channels, dtype=np.uint32)
        buf = np.zeros(len(ch), dtype=np.float64)
        self._call("read_analog", ch, len(ch), buf)
        return buf

    def write_analog_v(self, channels: Sequence[int], volts: Sequence[float]) -> None:
        """Set the analog outputs [V]."""
        ch = np.asarray(channels, dtype=np.uint32)
        buf = np.asarray(volts, dtype=np.float64)
        self._call("write_analog", ch, len(ch), buf)

    def read_digital(self, lines: Sequence[int]) -> NDArray[np.bool_]:
        """Read the digital input lines."""
        ch = np.asarray(lines, dtype=np.uint32)
        buf = np.zeros(len(ch), dtype=np.int8)
        self._call("read_digital", ch, len(ch), buf)
        return buf.astype(bool)

    def write_digital(self, lines: Sequence[int], values: Sequence[bool]) -> None:
        """Set the digital output lines."""
        ch = np.asarray(lines, dtype=np.uint32)
        buf = np.asarray(values, dtype=np.int8)
        self._call("write_digital", ch, len(ch), buf)
