"""SimArmIO: the model behind the ArmIO contract is the plant the offline simulator runs.

The loop below is what a lockstep graph does with it, in one process: ``sample(j)``, the
controller's and the amplifier's B = 1 float paths (``step_one``, ``drive_one``), then
``apply(d_{j-1})`` (the drive of the previous tick acts during this period: the loop's
one-tick computation delay). It must give the episode of
:func:`flexlink_control.episode.simulate_episode` (arrays, B = 1). Both run the same IEEE
operations on the same data in one process, and the fast paths are bit-identical to their
array paths (docs/architecture.md, section 4), so the readings are compared bit for bit.
"""

from __future__ import annotations

import numpy as np
import pytest
from flexlink_control.episode import simulate_episode
from flexlink_control.tip_feedback import TipFeedbackController, TipFeedbackGains
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.arm_io import ArmIO, ArmSample, SimArmIO
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import load_preset
from flexlink_sim.sensors import encoder_counts

GAINS = TipFeedbackGains(17.9569, 3.9904, 1.2505)  # thesis Table 4.2, GA gains of link 1
DT = 1e-3


def _io(model: str = "amm", seed: int | None = 3, preset: str = "link1") -> SimArmIO:
    return SimArmIO(load_preset(preset), ModelConfig(model=model), DT, noise_seed=seed)  # type: ignore[arg-type]


def _loop(io: SimArmIO, setpoint: float, ticks: int, theta0: float) -> list[ArmSample]:
    """The lockstep graph's loop on one process: readings, command, drive, one period."""
    params = io.params
    ctrl = TipFeedbackController(GAINS, dt_s=DT)
    amp = Amplifier(params.amplifier, mode="current", batch=1, dt_s=DT)
    io.reset((theta0,), lambda: False)
    enc = params.encoder
    ctrl.reset(float(encoder_counts(np.array([theta0]), enc)[0]) * enc.resolution_rad, 0.0)
    out = []
    d_prev = 0.0  # the drive answering tick j-1 acts during period j (one-tick delay)
    for j in range(ticks):
        s = io.sample(j)
        out.append(s)
        u = ctrl.step_one(s.angle_rad[0], s.tip_deflection_m[0], setpoint)
        io.apply((d_prev,))
        d_prev, _ = amp.drive_one(u)
    return out


@pytest.mark.parametrize(("model", "seed", "theta0"), [("amm", 3, 0.0), ("fem", None, 0.2)])
def test_the_loop_on_a_sim_arm_is_the_offline_episode(
    model: str, seed: int | None, theta0: float
) -> None:
    io = _io(model, seed)
    samples = _loop(io, 0.5, 600, theta0)
    rec = simulate_episode(
        io.plant.with_batch(1, noise_seed=seed),
        TipFeedbackController(GAINS, dt_s=DT),
        Amplifier(io.params.amplifier, mode="current", batch=1, dt_s=DT),
        0.5,
        0.6,
        initial_hub_angle_rad=theta0,
    )
    got = {
        "encoder_counts": [s.counts[0] for s in samples],
        "encoder_angle_rad": [s.angle_rad[0] for s in samples],
        "bridge_voltage_v": [s.bridge_voltage_v[0] for s in samples],
        "sg_tip_deflection_m": [s.tip_deflection_m[0] for s in samples],
        "limit_low": [s.limit_low[0] for s in samples],
        "limit_high": [s.limit_high[0] for s in samples],
    }
    for name, values in got.items():
        np.testing.assert_array_equal(np.array(values), getattr(rec, name)[:, 0], err_msg=name)
    truth = [io.truth(s) for s in samples[::100]]
    np.testing.assert_array_equal([t.hub_angle_rad[0] for t in truth], rec.hub_angle_rad[::100, 0])
    np.testing.assert_array_equal(
        [io.joint_rates(s)[0] for s in samples[::100]], rec.hub_rate_rad_s[::100, 0]
    )


def test_every_reset_starts_the_same_noise_and_state() -> None:
    io = _io(seed=11)
    first = _loop(io, 0.3, 300, 0.1)
    second = _loop(io, 0.3, 300, 0.1)
    assert first[-1].bridge_voltage_v != first[0].bridge_voltage_v  # the loop moved the arm
    assert [s.bridge_voltage_v for s in first] == [s.bridge_voltage_v for s in second]
    assert [s.counts for s in first] == [s.counts for s in second]


def test_a_resent_sample_keeps_its_state() -> None:
    io = _io()
    io.reset((0.0,), lambda: False)
    s0 = io.sample(0)
    io.apply((1.5,))
    s1 = io.sample(1)
    assert io.joint_rates(s0) == (0.0,)  # at rest at tick 0, whatever came after
    assert io.joint_rates(s1)[0] > 0.0  # 1.5 A for one period turned the hub
    assert io.truth(s0).hub_angle_rad[0] == 0.0


def test_the_hub_at_a_stop_is_reported_not_a_fault() -> None:
    io = _io(preset="link1")
    low = io.params.limits.low_rad
    io.reset((low,), lambda: False)
    s = io.sample(0)
    assert s.limit_low == (True,) and s.limit_high == (False,)


def test_it_is_an_arm_io_and_says_what_it_drives() -> None:
    io = _io()
    assert isinstance(io, ArmIO)
    assert (io.n_joints, io.drive_kind, io.lockstep_ok) == (1, "current", True)
    assert io.counts_per_rev == io.params.encoder.counts_per_rev
    assert io.safe_stop() == []
    assert io.diagnostics()["sim.model"] == "amm"
    voltage = SimArmIO(load_preset("link1"), ModelConfig(drive="voltage"), DT)
    assert voltage.drive_kind == "voltage"


def test_a_sample_of_another_io_is_refused() -> None:
    io = _io()
    with pytest.raises(TypeError, match="SimArmIO"):
        io.joint_rates(ArmSample((0,), (0.0,), (0.0,), (0.0,), (False,), (False,)))
