"""The rig presets (Quanser's config_2dslf.m), the stiffness calibration and the drive friction."""

from __future__ import annotations

import dataclasses
import math
from typing import Literal

import numpy as np
import pytest
from flexlink_sim.beam import fem_model, static_tip_stiffness
from flexlink_sim.model import ModelConfig, build_beam, build_continuous_model
from flexlink_sim.params import (
    PlantParams,
    PresetError,
    load_preset,
    root_compliance_for_stiffness,
)
from flexlink_sim.plant import Plant, coulomb_stick_slip

PRESETS = ("link1", "link2", "quanser_stage1", "quanser_stage2")
BOUNDARIES: tuple[Literal["hub", "clamped"], ...] = ("hub", "clamped")


def with_compliance(p: PlantParams, c: float) -> PlantParams:
    return dataclasses.replace(p, link=dataclasses.replace(p.link, root_compliance_rad_nm=c))


def with_coulomb(p: PlantParams, f_c: float, b: float = 0.0) -> PlantParams:
    hub = dataclasses.replace(p.hub, coulomb_friction_nm=f_c, viscous_friction_nm_s_rad=b)
    return dataclasses.replace(p, hub=hub)


def test_quanser_stage2_values_follow_config_2dslf() -> None:
    p = load_preset("quanser_stage2")
    assert (p.link.width_m, p.link.thickness_m) == (0.0381, 0.000889)  # 1.5 in x 0.035 in
    assert p.link.length_m == 0.20185
    # Quanser's stiffness by beam theory, E X T^3 / (4 L) "= 6.9"
    E, X, T, L = 2.068427e11, 1.5 * 0.0254, 0.035 * 0.0254, 0.20185
    assert p.link.static_stiffness_nm_rad == pytest.approx(E * X * T**3 / (4 * L), rel=1e-12)
    assert p.link.static_stiffness_nm_rad == pytest.approx(6.9, abs=0.05)
    # J22 = M22 (a^2 + b^2)/12 + M22 L22^2 = 0.0064387 is the end effector alone about the hub
    j22 = 0.157 * (44.5e-3**2 + 22.4e-3**2) / 12 + 0.157 * 0.202**2
    assert j22 == pytest.approx(0.0064387, rel=1e-5)
    pay = p.payload
    assert pay.compound_inertia_reading == "end_effector"
    assert pay.tip_mass_kg * L**2 + pay.tip_inertia_kg_m2 == pytest.approx(j22, rel=1e-5)
    assert p.motor.gear_efficiency == 0.75 and p.motor.gear_ratio == 50.0
    assert p.hub_inertia_kg_m2 == pytest.approx(4.4455e-4 + 2500 * 1.03e-6, rel=1e-12)
    assert p.hub.viscous_friction_nm_s_rad == 1.5  # B21
    assert p.strain_gauge.volts_per_strain == pytest.approx(1 / 1.235e-4, rel=1e-4)
    m = build_continuous_model(p)
    assert m.torque_per_amp == pytest.approx(0.75 * 50 * 0.0232, rel=1e-15)


def test_quanser_stage1_values_follow_config_2dslf() -> None:
    p = load_preset("quanser_stage1")
    assert (p.link.width_m, p.link.thickness_m, p.link.length_m) == (0.0762, 0.00127, 0.202)
    assert p.link.static_stiffness_nm_rad == pytest.approx(40.0, abs=0.05)  # Ks1_th "= 40.0"
    pay = p.payload
    assert pay.tip_mass_kg * 0.202**2 + pay.tip_inertia_kg_m2 == pytest.approx(0.17043, rel=1e-5)
    assert p.hub.viscous_friction_nm_s_rad == 4.0  # B11
    assert p.encoder.counts_per_rev == 409_600


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("calibrated", [None, 2.5])
def test_static_hub_to_tip_stiffness_is_the_presets(name: str, calibrated: float | None) -> None:
    """Geometry by default; the calibrated value when a root compliance sets one."""
    p = load_preset(name)
    want = p.link.beam_stiffness_nm_rad
    if calibrated is not None:
        p = with_compliance(p, root_compliance_for_stiffness(calibrated, p.link))
        want = calibrated
    assert p.link.static_stiffness_nm_rad == pytest.approx(want, rel=1e-12)
    # FEM: cubic elements are exact for a static tip load (any number, either boundary)
    for n in (1, 3, 8):
        for boundary in BOUNDARIES:
            beam = build_beam(p, ModelConfig(model="fem", n_elements=n, boundary=boundary))
            assert static_tip_stiffness(beam) == pytest.approx(want, rel=1e-9)
    # AMM: the modal sum converges with the number of modes (error ~ 1/n^3)
    for boundary in BOUNDARIES:
        beam = build_beam(p, ModelConfig(model="amm", n_modes=24, boundary=boundary))
        assert static_tip_stiffness(beam) == pytest.approx(want, rel=2e-4)


def test_root_compliance_refuses_a_stiffer_than_the_beam_value() -> None:
    link = load_preset("quanser_stage2").link
    with pytest.raises(PresetError, match=r"6\.857"):
        root_compliance_for_stiffness(7.0, link)
    with pytest.raises(PresetError, match="must be finite"):
        root_compliance_for_stiffness(math.nan, link)
    assert root_compliance_for_stiffness(2.5, link) == pytest.approx(0.2541796, rel=1e-6)


@pytest.mark.parametrize("boundary", ["hub", "clamped"])
def test_root_spring_amm_matches_fem_frequencies(boundary: Literal["hub", "clamped"]) -> None:
    p = load_preset("quanser_stage2")
    p = with_compliance(p, root_compliance_for_stiffness(2.5, p.link))
    amm = build_beam(p, ModelConfig(model="amm", n_modes=3, boundary=boundary))
    fem = build_beam(p, ModelConfig(model="fem", n_elements=30, boundary=boundary))
    np.testing.assert_allclose(amm.frequencies_hz, fem.frequencies_hz[:3], rtol=2e-5)
    # softer than the rigid clamp
    rigid = build_beam(load_preset("quanser_stage2"), ModelConfig(boundary=boundary))
    assert amm.frequencies_hz[0] < rigid.frequencies_hz[0]


def test_root_spring_tends_to_the_rigid_clamp() -> None:
    p = load_preset("link2")
    rigid = build_beam(p, ModelConfig(n_modes=3))
    stiff = build_beam(with_compliance(p, 1e-9), ModelConfig(n_modes=3))
    np.testing.assert_allclose(stiff.frequencies_hz, rigid.frequencies_hz, rtol=1e-6)
    np.testing.assert_allclose(stiff.hub_angle_map, rigid.hub_angle_map, rtol=1e-5, atol=1e-9)


def test_root_spring_amm_keeps_unit_modal_mass_and_the_hub_angle() -> None:
    """M = I stays true: the hub-angle map carries the root spring's extra hub rotation."""
    p = load_preset("quanser_stage2")
    c = root_compliance_for_stiffness(2.5, p.link)
    p = with_compliance(p, c)
    amm = build_beam(p, ModelConfig(model="amm", n_modes=2))
    fem = build_beam(p, ModelConfig(model="fem", n_elements=30))
    # the same physical state, reached from rest by the same impulse of hub torque, has the same
    # hub rate in both models: theta_dot = a^T M^-1 a (impulse 1 N m s)
    rate_amm = amm.hub_angle_map @ np.linalg.solve(amm.M, amm.torque_input)
    rate_fem = fem.hub_angle_map @ np.linalg.solve(fem.M, fem.torque_input)
    assert rate_amm == pytest.approx(rate_fem, rel=2e-3)  # two modes vs converged FEM


def test_viscous_hub_friction_enters_both_models_the_same_way() -> None:
    """With B21 = 1.5 N m s/rad (and no structural damping) AMM and FEM have the same poles."""
    p = load_preset("quanser_stage2")
    p = dataclasses.replace(p, damping=dataclasses.replace(p.damping, modal_zeta=0.0))

    def poles(model: str, **kw: int) -> np.ndarray:
        m = build_continuous_model(p, ModelConfig(model=model, drive="torque", **kw))  # type: ignore[arg-type]
        eig = np.linalg.eigvals(m.A)
        eig = eig[(np.abs(eig) > 1e-6) & (np.abs(eig) < 2 * np.pi * 100)]
        return eig[np.lexsort((eig.imag, np.round(eig.real, 3)))]

    amm, fem = poles("amm", n_modes=4), poles("fem", n_elements=20)
    assert len(amm) == len(fem) >= 3
    np.testing.assert_allclose(amm, fem, rtol=1e-4)
    # the hub's own pole, about -b / J_h (the heavy drive friction decouples the light hub)
    assert np.min(amm.real) == pytest.approx(-1.5 / p.hub_inertia_kg_m2, rel=0.1)


def test_coulomb_rule_sticks_or_slips() -> None:
    tau = coulomb_stick_slip(np.array([0.5, -0.5, 3.0, -3.0, 0.0]), 2.0, 1.0)
    np.testing.assert_array_equal(tau, [-0.25, 0.25, -1.0, 1.0, -0.0])


def _torque_run(p: PlantParams, torque: float, ticks: int, batch: int = 1) -> np.ndarray:
    plant = Plant(p, ModelConfig(drive="torque"), batch=batch, hard_stops=False)
    x = plant.initial_state(0.0)
    out = []
    for _ in range(ticks):
        x = plant.step(x, np.full(batch, torque))
        out.append(plant.truth(x).hub_rate_rad_s[0])
    return np.array(out)


def test_coulomb_friction_holds_a_torque_below_it_and_yields_above() -> None:
    p = with_coulomb(load_preset("quanser_stage2"), 0.3)
    held = _torque_run(p, 0.2, 500)
    # stuck: the hub rate is zero at every tick's end (to rounding), the link may ring
    assert np.max(np.abs(held)) < 1e-12
    moving = _torque_run(p, 0.5, 500)
    assert moving[-1] > 0.1  # slips and accelerates with the excess torque


def test_coulomb_friction_stops_a_coasting_hub_without_chatter() -> None:
    p = with_coulomb(load_preset("quanser_stage2"), 0.05)
    plant = Plant(p, ModelConfig(drive="torque"), hard_stops=False)
    x = plant.initial_state(0.0)
    x[0, plant.ndof : 2 * plant.ndof] = plant.model.beam.rigid_shape * 1.0  # 1 rad/s rigid spin
    rates = []
    for _ in range(2000):
        x = plant.step(x, np.zeros(1))
        rates.append(plant.truth(x).hub_rate_rad_s[0])
    r = np.array(rates)
    stopped = np.flatnonzero(np.abs(r) < 1e-12)
    assert stopped.size > 0
    k = stopped[0]
    # rigid estimate of the stopping time J_total w0 / F_c (the link rings a little)
    J = plant.model.beam.rigid_shape[0] ** 2  # AMM hub: q0 = sqrt(J_total) theta in rigid rotation
    assert k * 1e-3 == pytest.approx(J * 1.0 / 0.05, rel=0.1)
    # once stopped it stays stopped: no sign flips of the rate afterwards (no chatter)
    assert np.max(np.abs(r[k:])) < 1e-9


def test_coulomb_friction_b1_equals_batch() -> None:
    """The same stick/slip code for B = 1 and B > 1 (rows agree to rounding)."""
    p = with_coulomb(load_preset("quanser_stage2"), 0.2, 1.5)
    single = Plant(p)
    triple = Plant(p, batch=3)
    x1 = single.initial_state(0.0)
    x3 = triple.initial_state(0.0)
    for k in range(600):
        d = 1.5 if k < 200 else (-1.0 if k < 400 else 0.0)
        x1 = single.step(x1, np.array([d]))
        x3 = triple.step(x3, np.array([d, 0.3, d]))
        # the three columns of a batch row differ from B = 1 only in the summation order of the
        # (B, n) @ (n, n+2) product: a few ulps of the state's magnitude
        np.testing.assert_allclose(x3[0], x1[0], rtol=1e-9, atol=1e-12)
    # rows of one batch may differ in the last bits too (OpenBLAS kernels per row block)
    np.testing.assert_allclose(x3[0], x3[2], rtol=1e-9, atol=1e-12)
    assert single.friction_torque_nm[0] == pytest.approx(triple.friction_torque_nm[0], abs=1e-9)
    assert abs(triple.friction_torque_nm[1]) <= 0.2


def test_fem_root_spring_coordinates() -> None:
    p = load_preset("link2")
    beam = fem_model(
        2,
        "hub",
        length_m=0.22,
        EI=p.link.EI,
        rho_A=p.link.rho_A,
        hub_inertia=p.hub_inertia_kg_m2,
        tip_mass=0.0,
        tip_inertia=0.0,
        modal_zeta=0.0,
        root_compliance=0.1,
    )
    assert beam.coordinate_names == ("theta", "s1", "v2", "s2", "v3", "s3")
    assert beam.K[1, 1] == pytest.approx(10.0 + 4 * p.link.EI / 0.11, rel=1e-12)
    # slope at the root is s1
    q = np.zeros(beam.ndof)
    q[1] = 1.0
    assert beam.deflection_matrix(np.array([0.0]), derivative=1)[0] @ q == pytest.approx(1.0)
