"""The Quanser backend's use of the HIL API, against a recording stand-in for quanser.hardware.

No Q8 and no HIL API exist on this machine, so this checks our side only: which HIL calls are
made with which channel/buffer arrays (the shapes and dtypes of Quanser's Python examples), that
open leaves the outputs safe, that close zeroes them, and that every HIL error becomes a
BoardError naming the call. The stand-in is a plain object; it does not emulate a board.
"""

from __future__ import annotations

import sys
import types
from collections.abc import Iterator
from typing import ClassVar

import numpy as np
import pytest
from flexlink_hardware.board import BoardBackend, BoardError


class HILError(Exception):
    pass


class RecordingHIL:
    instances: ClassVar[list[RecordingHIL]] = []

    def __init__(self) -> None:
        self.calls: list[tuple[str, tuple]] = []
        self.fail: str | None = None
        RecordingHIL.instances.append(self)

    def __getattr__(self, name: str):
        def call(*args):
            if self.fail == name:
                raise HILError(f"-1073 {name} timed out")
            self.calls.append(
                (
                    name,
                    tuple(np.array(a, copy=True) if isinstance(a, np.ndarray) else a for a in args),
                )
            )
            if name == "read_encoder":
                args[2][:] = [1234]
            elif name == "read_analog":
                args[2][:] = [0.5]
            elif name == "read_digital":
                args[2][:] = [1, 0]

        return call


@pytest.fixture
def hil(monkeypatch: pytest.MonkeyPatch) -> Iterator[type[RecordingHIL]]:
    pkg = types.ModuleType("quanser")
    mod = types.ModuleType("quanser.hardware")
    mod.HIL = RecordingHIL  # type: ignore[attr-defined]
    mod.HILError = HILError  # type: ignore[attr-defined]
    pkg.hardware = mod  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "quanser", pkg)
    monkeypatch.setitem(sys.modules, "quanser.hardware", mod)
    RecordingHIL.instances.clear()
    yield RecordingHIL


def test_calls_and_buffers(hil: type[RecordingHIL]) -> None:
    from flexlink_hardware.quanser_backend import QuanserBackend, quanser_available  # noqa: PLC0415

    assert quanser_available()
    board = QuanserBackend(
        "q8", "0", digital_inputs=(0, 1), digital_outputs=(0,), analog_outputs=(0,)
    )
    assert isinstance(board, BoardBackend)
    board.open()
    card = hil.instances[-1]
    names = [c[0] for c in card.calls]
    assert names[:4] == ["open", "set_digital_directions", "write_analog", "write_digital"]
    assert card.calls[0][1] == ("q8", "0")
    _, (ch, n, volts) = card.calls[2]
    assert ch.dtype == np.uint32 and n == 1 and volts.dtype == np.float64 and volts[0] == 0.0
    _, (ch, n, levels) = card.calls[3]
    assert levels.dtype == np.int8 and levels[0] == 0
    assert board.read_encoder_counts([0]).tolist() == [1234]
    assert board.read_analog_v([0]).tolist() == [0.5]
    assert board.read_digital([0, 1]).tolist() == [True, False]
    board.write_analog_v([0], [1.25])
    assert card.calls[-1][0] == "write_analog" and card.calls[-1][1][2][0] == 1.25
    board.set_encoder_counts([0], [-1023])
    assert card.calls[-1][0] == "set_encoder_counts" and card.calls[-1][1][2].dtype == np.int32
    board.close()
    assert [c[0] for c in card.calls[-3:]] == ["write_analog", "write_digital", "close"]
    assert card.calls[-3][1][2][0] == 0.0
    board.close()  # twice is fine
    with pytest.raises(BoardError, match="closed board"):
        board.read_analog_v([0])


def test_hil_errors_become_board_errors_and_close_still_releases(
    hil: type[RecordingHIL],
) -> None:
    from flexlink_hardware.quanser_backend import QuanserBackend  # noqa: PLC0415

    board = QuanserBackend()
    board.open()
    card = hil.instances[-1]
    card.fail = "read_encoder"
    with pytest.raises(BoardError, match="read_encoder failed: -1073"):
        board.read_encoder_counts([0])
    card.fail = "write_analog"
    with pytest.raises(BoardError, match="write_analog"):
        board.close()
    # the enable line is still lowered and the board released although zeroing failed
    assert [c[0] for c in card.calls[-2:]] == ["write_digital", "close"]


def test_open_failure_names_the_board(hil: type[RecordingHIL]) -> None:
    from flexlink_hardware.quanser_backend import QuanserBackend  # noqa: PLC0415

    class Refusing(RecordingHIL):
        def open(self, *args):
            raise HILError("-1 board not found")

    sys.modules["quanser.hardware"].HIL = Refusing  # type: ignore[attr-defined]
    with pytest.raises(BoardError, match=r"cannot open Quanser board 'q8' id '3'.*not found"):
        QuanserBackend("q8", "3").open()
