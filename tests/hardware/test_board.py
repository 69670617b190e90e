"""Board formats, the sim board's registers and faults, the Quanser backend's absence, homing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flexlink_hardware.board import Q8_ADC, Q8_DAC, BoardBackend, BoardError, wrap_counts
from flexlink_hardware.driver_core import BoardIO, DriverError, DriverSettings
from flexlink_hardware.motion import LimitHoming, MoveSettings
from flexlink_hardware.quanser_backend import QuanserBackend, quanser_available
from flexlink_hardware.sim_backend import SimBackend
from flexlink_sim.params import load_preset

PARAMS = load_preset("link1")


def _io(**kw) -> tuple[SimBackend, BoardIO]:
    board = SimBackend(PARAMS, 1e-3, **kw)
    io = BoardIO(board, DriverSettings.from_params(PARAMS, 1e-3))
    io.connect()
    return board, io


def test_q8_converter_resolution() -> None:
    assert Q8_ADC.lsb_v == pytest.approx(20.0 / 2**14)  # 1.22 mV
    assert Q8_DAC.lsb_v == pytest.approx(20.0 / 2**12)  # 4.88 mV
    v = np.array([0.0, 0.001, 0.003, 12.0, -12.0])
    q = Q8_DAC.quantize(v)
    assert q[0] == 0.0 and q[1] == 0.0 and q[2] == pytest.approx(Q8_DAC.lsb_v)
    assert q[3] == pytest.approx(10.0 - Q8_DAC.lsb_v) and q[4] == -10.0
    assert wrap_counts(np.array([2**23, -(2**23) - 1]), 24).tolist() == [-(2**23), 2**23 - 1]


def test_sim_board_is_a_board_backend_and_zero_at_power_up() -> None:
    board, io = _io(initial_hub_angle_rad=0.3)
    assert isinstance(board, BoardBackend)
    assert io.read().counts == 0  # counter zero where the arm rests at power-up
    io.set_angle(0.3)
    assert io.read().angle_rad == pytest.approx(0.3, abs=2 * math.pi / 4096)


def test_positive_command_turns_the_hub_positive_only_when_enabled() -> None:
    board, io = _io()
    io.write_volts(1.0)  # enable line low: the amplifier outputs nothing
    for _ in range(100):
        io.advance()
    assert board.state().hub_angle_rad == 0.0
    io.enable()
    for _ in range(100):
        io.write_current(0.1)
        io.advance()
    assert board.state().dac_v == pytest.approx(0.2, abs=Q8_DAC.lsb_v)  # 0.1 A / 0.5 A/V
    assert board.state().amplifier_current_a == pytest.approx(0.1, abs=0.5 * Q8_DAC.lsb_v)
    assert io.read().angle_rad > 0.0


def test_board_watchdog_drops_the_enable_when_writes_stop() -> None:
    board, io = _io(watchdog_s=0.01)
    io.enable()
    io.write_current(0.1)
    for _ in range(20):
        io.advance()
    st = board.state()
    assert st.watchdog_tripped and not st.enable_line and st.dac_v == 0.0


@pytest.mark.parametrize("fault", ["hang", "nan", "out_of_range", "counts_jump"])
def test_injected_faults_are_board_errors_and_safe_stop_still_tries(fault: str) -> None:
    board, io = _io()
    io.enable()
    io.read()
    board.inject(fault, hang_s=0.001)
    with pytest.raises(BoardError):
        io.read()
    errors = io.safe_stop()
    assert io.enabled is False
    if fault == "hang":
        assert len(errors) == 2  # both writes attempted on a dead board
    else:
        assert not errors and not board.state().enable_line


def test_nan_drive_is_a_fault_that_disables() -> None:
    board, io = _io()
    io.enable()
    with pytest.raises(DriverError, match="nan"):
        io.write_current(math.nan)
    assert not board.state().enable_line and board.state().dac_v == 0.0


def test_homing_on_the_low_switch_finds_the_true_zero() -> None:
    board, io = _io(initial_hub_angle_rad=0.4)
    s = io.settings
    io.enable()
    h = LimitHoming(
        io.read().angle_rad,
        limit_low_rad=s.limit_low_rad,
        limit_high_rad=s.limit_high_rad,
        home_rad=0.0,
        settings=MoveSettings(),
        dt_s=s.dt_s,
        rad_per_count=s.rad_per_count,
    )
    loaded = False
    for _ in range(40000):
        if h.done:
            break
        u = h.step(io.read())
        if h.found and not loaded:
            io.set_angle(s.limit_low_rad)
            loaded = True
        io.write_volts(u)
        io.advance()
    assert h.done
    # the encoder now reads the true hub angle (within the count quantization)
    assert io.read().angle_rad == pytest.approx(
        board.state().hub_angle_rad, abs=2 * s.rad_per_count
    )
    # and the move home ended within its target tolerance (an angle: the motor-shaft encoder
    # resolves finer than the move's servo holds the hub)
    assert abs(board.state().hub_angle_rad) < MoveSettings().target_tolerance_rad


@pytest.mark.skipif(quanser_available(), reason="the Quanser HIL API is installed here")
def test_quanser_backend_says_what_to_install() -> None:
    with pytest.raises(BoardError, match=r"quanser\.hardware"):
        QuanserBackend()
