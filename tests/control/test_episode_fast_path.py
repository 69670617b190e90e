"""The lean episode loop against its definition: the public per-tick calls, tick by tick.

``simulate_episode`` calls unchecked cores of ``Plant.sense/step``, the controller and the
amplifier and computes the ground truth and limit flags outside the per-tick path. The
reference loop below is the definition (docs/DESIGN.md "One tick"): ``Plant.sense``,
``Plant.truth``, ``TipFeedbackController.step``, ``Amplifier.apply`` and ``Plant.step`` called
one after the other. Every recorded sample must be bitwise the same, and so must the state the
objects are left in.
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any

import numpy as np
import pytest
from flexlink_control.episode import (
    RECORD_FIELDS,
    SCORING_FIELDS,
    EpisodeRecord,
    simulate_episode,
)
from flexlink_control.tip_feedback import ControlError, TipFeedbackController, TipFeedbackGains
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import load_preset
from flexlink_sim.plant import Plant
from flexlink_sim.sensors import encoder_counts

PER_TICK = sorted(RECORD_FIELDS)  # every per-tick field of EpisodeRecord


def _reference(
    plant: Plant,
    ctrl: TipFeedbackController,
    amp: Amplifier,
    setpoint: float,
    duration_s: float,
    theta0: float = 0.0,
    zero_delay: bool = False,
) -> dict[str, Any]:
    """The closed loop by definition: public calls only, one tick at a time."""
    B = plant.batch
    T = round(duration_s / plant.dt_s)
    x = plant.initial_state(theta0)
    amp.reset()
    enc = plant.params.encoder
    th0 = np.full(B, theta0)
    ctrl.reset(np.asarray(encoder_counts(th0, enc) * enc.resolution_rad, float), 0.0)
    sp = np.full(B, setpoint)
    out: dict[str, list[Any]] = {k: [] for k in PER_TICK}
    d_prev = np.zeros(B)
    for _ in range(T):
        s = plant.sense(x)
        tr = plant.truth(x)
        u = ctrl.step(s.encoder_angle_rad, s.tip_deflection_m, sp)
        o = amp.apply(u)
        for k, v in (
            ("encoder_angle_rad", s.encoder_angle_rad),
            ("encoder_counts", s.encoder_counts),
            ("bridge_voltage_v", s.bridge_voltage_v),
            ("sg_tip_deflection_m", s.tip_deflection_m),
            ("command_v", u),
            ("drive", o.drive),
            ("saturated", o.saturated),
            ("hub_angle_rad", tr.hub_angle_rad),
            ("hub_rate_rad_s", tr.hub_rate_rad_s),
            ("tip_deflection_m", tr.tip_deflection_m),
            ("tip_position_m", tr.tip_position_m),
            ("armature_current_a", tr.armature_current_a),
            ("limit_low", tr.limit_low),
            ("limit_high", tr.limit_high),
        ):
            out[k].append(np.array(v, copy=True))
        x = plant.step(x, o.drive if zero_delay else d_prev)
        d_prev = o.drive
    return {k: np.stack(v) for k, v in out.items()}


def _state(plant: Plant, ctrl: TipFeedbackController, amp: Amplifier) -> list[Any]:
    return [
        ctrl.hub_rate_rad_s.copy(),
        ctrl.tip_rate_m_s.copy(),
        amp.thermal_a2.copy(),
        amp.bad_command_count.copy(),
        plant.compliance_limited.copy(),
    ]


def _objects(
    drive: str, model: str, batch: int, gains: TipFeedbackGains, seed: int | None
) -> tuple[Plant, TipFeedbackController, Amplifier]:
    params = load_preset("link2")
    cfg = ModelConfig(model=model, drive=drive)  # type: ignore[arg-type]
    return (
        Plant(params, cfg, batch=batch, noise_seed=seed),
        TipFeedbackController(gains, batch=batch),
        Amplifier(params.amplifier, mode=drive, batch=batch),  # type: ignore[arg-type]
    )


# gains that reach the amplifier limit, its I^2t fold-back, the voltage compliance and the
# hard stops (large kp), next to well-behaved ones
WILD = TipFeedbackGains(
    np.array([17.9569, 80.0, 400.0, 2000.0, 5.0, 60.0]),
    np.array([3.9904, 0.1, 0.0, 0.0, 8.0, 1.0]),
    np.array([1.2505, 50.0, 0.0, -300.0, 90.0, 20.0]),
)


@pytest.mark.parametrize(
    ("drive", "model", "batch", "seed", "zero_delay", "theta0"),
    [
        ("current", "amm", 6, None, False, 0.0),
        ("current", "amm", 6, 7, False, 0.2),
        ("current", "amm", 1, 3, False, 0.0),
        ("voltage", "fem", 6, None, True, -0.1),
    ],
)
def test_every_sample_and_the_final_state_match_the_reference_loop(
    drive: str, model: str, batch: int, seed: int | None, zero_delay: bool, theta0: float
) -> None:
    gains = WILD if batch == 6 else TipFeedbackGains(17.9569, 3.9904, 1.2505)
    ref_objs = _objects(drive, model, batch, gains, seed)
    fast_objs = _objects(drive, model, batch, gains, seed)
    with np.errstate(all="ignore"):
        ref = _reference(*ref_objs, 0.6, 1.0, theta0, zero_delay)
        rec = simulate_episode(
            *fast_objs, 0.6, 1.0, initial_hub_angle_rad=theta0, zero_delay=zero_delay
        )
    for k in PER_TICK:
        got = getattr(rec, k)
        assert got.dtype == ref[k].dtype, k
        np.testing.assert_array_equal(got, ref[k], err_msg=k, strict=True)
    for a, b in zip(_state(*ref_objs), _state(*fast_objs), strict=True):
        np.testing.assert_array_equal(a, b)
    if batch == 6 and drive == "current":
        # the test reaches the branches it is meant to cover
        assert rec.saturated.any() and (rec.limit_low | rec.limit_high).any()
        assert ref_objs[2].thermal_a2.max() > 9.0  # fold-back engaged


def test_a_nan_command_takes_the_amplifier_fault_path_as_in_the_reference() -> None:
    # inf - inf in eq. 4.1 (a far setpoint, huge gains): the controller outputs NaN, the
    # amplifier outputs 0 and counts it
    gains = TipFeedbackGains(np.array([1e308, 20.0]), np.array([1e308, 2.0]), 0.0)
    ref_objs = _objects("current", "amm", 2, gains, None)
    fast_objs = _objects("current", "amm", 2, gains, None)
    with np.errstate(all="ignore"):
        ref = _reference(*ref_objs, 3.0, 0.3)
        rec = simulate_episode(*fast_objs, 3.0, 0.3)
    assert fast_objs[2].bad_command_count[0] > 0
    for k in PER_TICK:
        np.testing.assert_array_equal(getattr(rec, k), ref[k], err_msg=k)
    np.testing.assert_array_equal(ref_objs[2].bad_command_count, fast_objs[2].bad_command_count)


@pytest.mark.parametrize(
    "selection",
    [SCORING_FIELDS, {"limit_high"}, {"command_v"}, {"tip_position_m", "limit_low"}, set()],
)
def test_a_field_selection_records_the_same_values_and_leaves_the_rest_empty(
    selection: set[str],
) -> None:
    # the large kp with a negative kf drives hubs onto both stops
    gains = TipFeedbackGains(
        np.array([17.9569, 2000.0, 2000.0]),
        np.array([3.9904, 0.0, 0.0]),
        np.array([1.25, -300, -300]),
    )
    sp = np.array([0.6, 0.6, -0.6])
    full = simulate_episode(*_objects("current", "amm", 3, gains, None), sp, 0.8)
    part = simulate_episode(*_objects("current", "amm", 3, gains, None), sp, 0.8, fields=selection)
    assert full.limit_high.any() and full.limit_low.any()
    for f in fields(EpisodeRecord):
        if f.name not in RECORD_FIELDS:
            continue
        got = getattr(part, f.name)
        if f.name in selection:
            np.testing.assert_array_equal(got, getattr(full, f.name), err_msg=f.name)
        else:
            assert got.shape == (0, 3), f.name
    if selection == SCORING_FIELDS:
        np.testing.assert_array_equal(part.measured_tip_position_m, full.measured_tip_position_m)


def test_an_unknown_field_is_named() -> None:
    with pytest.raises(ControlError, match="tip_speed"):
        simulate_episode(
            *_objects("current", "amm", 1, WILD.__class__(1.0, 0.0, 0.0), None),
            0.5,
            0.1,
            fields=["tip_speed"],
        )


def test_with_batch_shares_the_model_and_steps_identically() -> None:
    base = Plant(load_preset("link2"), batch=1)
    big = base.with_batch(5)
    fresh = Plant(load_preset("link2"), batch=5)
    assert big.batch == 5 and base.batch == 1 and big.discrete is base.discrete
    x = fresh.initial_state(0.1)
    d = np.linspace(-3.0, 3.0, 5)
    np.testing.assert_array_equal(big.step(x, d), fresh.step(x, d))
    with pytest.raises(ValueError, match="batch"):
        base.with_batch(0)


@pytest.mark.parametrize("model", ["amm", "fem"])
def test_plant_sense_is_the_sensors_module_chain(model: str) -> None:
    # Plant.sense precomputes the constants of the sensors functions: same values
    from flexlink_sim import sensors  # noqa: PLC0415

    params = load_preset("link2")
    plant = Plant(params, ModelConfig(model=model), batch=200)  # type: ignore[arg-type]
    rng = np.random.default_rng(0)
    x = rng.standard_normal((200, plant.n_states)) * 0.05
    s = plant.sense(x)
    theta = x @ plant.model.hub_angle_row
    curvature = x @ plant.model.curvature_row
    sg = params.strain_gauge
    volts = sensors.bridge_voltage(sensors.surface_strain(curvature, params.link.thickness_m), sg)
    counts = sensors.encoder_counts(theta, params.encoder)
    sampled = sensors.adc_quantize(volts, sg)
    defl = sensors.deflection_from_strain(
        sensors.strain_from_bridge(sampled, sg),
        params.link.length_m - sg.position_m,
        params.link.thickness_m,
    )
    np.testing.assert_array_equal(s.encoder_counts, counts)
    np.testing.assert_array_equal(s.encoder_angle_rad, counts * params.encoder.resolution_rad)
    np.testing.assert_allclose(s.bridge_voltage_v, sampled, rtol=0, atol=sg.adc_lsb_v)
    np.testing.assert_allclose(s.tip_deflection_m, defl, rtol=1e-12, atol=1e-6 * defl.std())
    # on the very voltages the plant sampled, the chain is exact
    np.testing.assert_array_equal(
        s.tip_deflection_m,
        sensors.deflection_from_strain(
            sensors.strain_from_bridge(s.bridge_voltage_v, sg),
            params.link.length_m - sg.position_m,
            params.link.thickness_m,
        ),
    )
    assert len(np.unique(counts)) > 10 and np.ptp(s.bridge_voltage_v) > 10 * sg.adc_lsb_v
