"""Offline closed loop: tick order, determinism, and the GA gains settling the tip."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from flexlink_control.episode import simulate_episode
from flexlink_control.tip_feedback import ControlError, TipFeedbackController, TipFeedbackGains
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PlantParams, load_preset
from flexlink_sim.plant import Plant

GA = TipFeedbackGains(17.9569, 3.9904, 1.2505)  # thesis section 4.3


@pytest.fixture(scope="module")
def link2() -> PlantParams:
    return load_preset("link2")


def _loop(
    params: PlantParams, gains: TipFeedbackGains, batch: int = 1, **plant_kw: Any
) -> tuple[Plant, TipFeedbackController, Amplifier]:
    plant = Plant(params, batch=batch, **plant_kw)
    return (
        plant,
        TipFeedbackController(gains, batch=batch),
        Amplifier(params.amplifier, batch=batch),
    )


@pytest.mark.parametrize("model", ["amm", "fem"])
@pytest.mark.parametrize(("preset", "zero_delay"), [("link1", False), ("link2", True)])
def test_ga_gains_settle_tip_at_setpoint(preset: str, zero_delay: bool, model: str) -> None:
    # Thesis GA gains, theta_d = 0.5 rad: the tip settles within 2 % of L theta_d.
    # link2 is run without the graph's one-tick command delay: with it, its sampled loop is
    # linearly unstable (max |z| = 1.004) and limit-cycles at the amplifier's current limit
    # (docs/model.md, "Closed loop with the thesis' gains").
    params = load_preset(preset)
    plant, ctrl, amp = _loop(params, GA, config=ModelConfig(model=model))  # type: ignore[arg-type]
    rec = simulate_episode(plant, ctrl, amp, 0.5, 2.0, zero_delay=zero_delay)
    target = params.link.length_m * 0.5
    late = rec.time_s >= 1.5
    assert np.all(np.abs(rec.tip_position_m[late, 0] - target) <= 0.02 * target)
    # the strain-gauge reading (eq. 3.41) over-weights higher modes while they ring: later
    last = rec.time_s >= 1.75
    assert np.all(np.abs(rec.measured_tip_position_m[last, 0] - target) <= 0.02 * target)
    assert not rec.limit_high.any() and not rec.limit_low.any()


def test_command_acts_one_sample_after_its_readings(link2: PlantParams) -> None:
    plant, ctrl, amp = _loop(link2, GA)
    delayed = simulate_episode(plant, ctrl, amp, 0.5, 0.01)
    direct = simulate_episode(plant, ctrl, amp, 0.5, 0.01, zero_delay=True)
    # tick 0: same readings, same command; the plant has not moved at tick 1 with the delay
    assert delayed.command_v[0, 0] == direct.command_v[0, 0] == pytest.approx(17.9569 * 0.5)
    assert delayed.hub_angle_rad[1, 0] == 0.0
    assert direct.hub_angle_rad[1, 0] > 0.0
    assert delayed.armature_current_a[1, 0] == 0.0 and delayed.armature_current_a[2, 0] > 0.0
    # replaying the recorded drives through the plant with the one-tick shift reproduces it
    x = plant.initial_state(0.0)
    d_prev = 0.0
    for j in range(len(delayed.time_s)):
        assert plant.truth(x).hub_angle_rad[0] == delayed.hub_angle_rad[j, 0]
        x = plant.step(x, np.array([d_prev]))
        d_prev = delayed.drive[j, 0]


def test_batch_matches_single_and_seeded_noise_repeats(link2: PlantParams) -> None:
    gains = TipFeedbackGains(
        np.array([17.9569, 10.0]), np.array([3.9904, 2.0]), np.array([1.2505, 0.0])
    )
    plant, ctrl, amp = _loop(link2, gains, batch=2)
    both = simulate_episode(plant, ctrl, amp, np.array([0.5, -0.3]), 0.3)
    plant1, ctrl1, amp1 = _loop(link2, TipFeedbackGains(10.0, 2.0, 0.0))
    one = simulate_episode(plant1, ctrl1, amp1, -0.3, 0.3)
    np.testing.assert_allclose(both.hub_angle_rad[:, 1], one.hub_angle_rad[:, 0], atol=1e-12)
    runs = [simulate_episode(*_loop(link2, GA, noise_seed=3), 0.5, 0.2) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].bridge_voltage_v, runs[1].bridge_voltage_v)
    noiseless = simulate_episode(*_loop(link2, GA), 0.5, 0.2)
    assert not np.array_equal(runs[0].bridge_voltage_v, noiseless.bridge_voltage_v)
    assert len(noiseless.time_s) == 200 and noiseless.time_s[-1] == pytest.approx(0.199)


def test_mismatches_are_errors(link2: PlantParams) -> None:
    plant = Plant(link2)
    with pytest.raises(ControlError, match="drive"):
        simulate_episode(
            plant, TipFeedbackController(GA), Amplifier(link2.amplifier, "voltage"), 0.5, 0.1
        )
    with pytest.raises(ControlError, match="batch"):
        simulate_episode(
            plant, TipFeedbackController(GA, batch=2), Amplifier(link2.amplifier), 0.5, 0.1
        )
    with pytest.raises(ControlError, match="duration_s"):
        simulate_episode(plant, TipFeedbackController(GA), Amplifier(link2.amplifier), 0.5, -1.0)
