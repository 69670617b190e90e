"""BoardArmIO: the arm on the emulated Q8 board behind the ArmIO contract.

The sim board (:class:`~flexlink_hardware.sim_backend.SimBackend`) is the Q8's registers over
the flexlink_sim amplifier and plant, so the IO is checked on the real read/write cycle: the
lifecycle (calibrate, home, reset moves), one closed-loop step against the same loop on the
model (:class:`~flexlink_sim.arm_io.SimArmIO`), and the fault paths (a limit switch, a garbage
reading, a stop request), each of which must leave the amplifier disabled at 0 V.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from flexlink_control.metrics import step_metrics
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_hardware.board_arm_io import BoardArmIO, FaultPlan
from flexlink_hardware.driver_core import DriverSettings
from flexlink_hardware.motion import MoveSettings
from flexlink_hardware.sim_backend import SimBackend
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.arm_io import ArmError, ArmIO, SimArmIO
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import load_preset

PARAMS = load_preset("link1")
DT = 1e-3
GAINS = TipFeedbackGains(17.9569, 3.9904, 1.2505)  # thesis Table 4.2, GA gains of link 1
NEVER = lambda: False  # noqa: E731 (a stop flag nobody raises)


def _board_io(
    initial_rad: float = 0.0, fault: FaultPlan | None = None, homing: str = "none"
) -> tuple[BoardArmIO, list[SimBackend]]:
    boards: list[SimBackend] = []

    def make() -> SimBackend:
        boards.append(SimBackend(PARAMS, DT, initial_hub_angle_rad=initial_rad, noise_seed=5))
        return boards[-1]

    io = BoardArmIO(
        make,
        DriverSettings.from_params(PARAMS, DT),
        MoveSettings,
        emulated=True,
        paced=False,  # the emulation runs as fast as it can: lockstep
        homing=homing,  # type: ignore[arg-type]
        strain_offset_samples=50,
        fault_plan=fault,
    )
    return io, boards


def _disabled(board: SimBackend) -> bool:
    st = board.state()
    return st.dac_v == 0.0 and st.enable_line != board.wiring.enable_active_high


def _step(io: ArmIO, theta0: float, setpoint: float, ticks: int) -> np.ndarray:
    """The lockstep graph's loop on an IO: sample, command, apply the previous drive."""
    ctrl = TipFeedbackController(GAINS, dt_s=DT)
    amp = Amplifier(PARAMS.amplifier, mode="current", batch=1, dt_s=DT)
    (start,) = io.reset((theta0,), NEVER)
    ctrl.reset(start, 0.0)
    theta = np.empty(ticks)
    d_prev = 0.0
    for j in range(ticks):
        s = io.sample(j)
        theta[j] = s.angle_rad[0]
        u = ctrl.step_one(s.angle_rad[0], s.tip_deflection_m[0], setpoint)
        io.apply((d_prev,))
        d_prev, _ = amp.drive_one(u)
    return theta


def test_it_is_an_arm_io_that_can_run_lockstep_only_when_emulated() -> None:
    io, _ = _board_io()
    assert isinstance(io, ArmIO)
    assert (io.n_joints, io.drive_kind, io.lockstep_ok) == (1, "current", True)
    assert io.counts_per_rev == PARAMS.encoder.counts_per_rev
    real = BoardArmIO(lambda: SimBackend(PARAMS, DT), io.settings, MoveSettings, emulated=False)
    assert not real.lockstep_ok


def test_nothing_runs_before_configure() -> None:
    io, boards = _board_io()
    with pytest.raises(ArmError, match="no board connected"):
        io.sample(0)
    assert boards == [] and io.safe_stop() == [] and io.diagnostics()["connected"] is False


def test_homing_on_the_low_switch_then_a_reset_move() -> None:
    io, boards = _board_io(initial_rad=0.4, homing="limit_switch")
    io.configure(NEVER)
    assert io.diagnostics()["connected"] is True and not io.active
    io.activate(NEVER)
    board = boards[-1]
    assert io.active
    # homed: the encoder reads the true hub angle (within two counts)
    truth = board.state().hub_angle_rad
    assert io.sample(0).angle_rad[0] == pytest.approx(truth, abs=2 * io.settings.rad_per_count)
    (reached,) = io.reset((0.3,), NEVER)
    assert abs(reached - 0.3) <= MoveSettings().target_tolerance_rad
    assert board.state().dac_v == 0.0  # 0 V after the move, amplifier still enabled
    assert io.active


def test_a_step_on_the_board_is_the_step_on_the_model() -> None:
    io, _ = _board_io()
    io.configure(NEVER)
    io.activate(NEVER)
    board = _step(io, 0.0, 0.5, 2000)
    model = _step(SimArmIO(PARAMS, ModelConfig(), DT, noise_seed=5), 0.0, 0.5, 2000)
    t = np.arange(2000) * DT
    a, b = step_metrics(t, board, 0.5), step_metrics(t, model, 0.5)
    # what differs on the way: the 12-bit DAC (2.4 mA per code), the calibrated strain offset
    for key in ("rise_time_s", "settling_time_s"):
        va, vb = getattr(a, key), getattr(b, key)
        assert math.isfinite(va) and abs(va - vb) <= 0.02 * abs(vb), (key, va, vb)
    assert abs(a.overshoot_pct - b.overshoot_pct) <= 2.0
    assert np.max(np.abs(board - model)) < 0.02 * 0.5


def test_a_limit_switch_on_a_tick_is_a_fault_that_disables() -> None:
    io, boards = _board_io()
    io.configure(NEVER)
    io.activate(NEVER)
    low = io.settings.limit_low_rad
    io.reset((low + 0.05,), NEVER)
    with pytest.raises(ArmError, match="low limit switch tripped"):
        for j in range(5000):
            io.sample(j)
            io.apply((-1.0,))  # 1 A towards the low stop
    assert _disabled(boards[-1]) and not io.active


@pytest.mark.parametrize(("kind", "message"), [("nan", "not a number"), ("counts_jump", "jumped")])
def test_a_garbage_reading_is_a_fault_that_disables(kind: str, message: str) -> None:
    io, boards = _board_io(fault=FaultPlan(kind, at_tick=7))
    io.configure(NEVER)
    io.activate(NEVER)
    io.reset((0.0,), NEVER)
    done = 0
    with pytest.raises(ArmError, match=message):
        for j in range(20):
            io.sample(j)
            io.apply((0.2,))
            done = j + 1
    assert done == 7  # from the planned tick on, not before
    assert _disabled(boards[-1])


def test_a_stop_request_ends_homing_with_the_amplifier_off() -> None:
    io, boards = _board_io(initial_rad=0.4, homing="limit_switch")
    io.configure(NEVER)
    calls = iter(range(10**6))
    with pytest.raises(ArmError, match="stopped"):
        io.activate(lambda: next(calls) > 100)
    assert _disabled(boards[-1])


def test_cleanup_releases_and_configure_opens_a_fresh_board() -> None:
    io, boards = _board_io()
    io.configure(NEVER)
    io.activate(NEVER)
    io.cleanup()
    assert io.io is None and _disabled(boards[-1])
    io.configure(NEVER)
    assert len(boards) == 2
