"""Plant: exact ZOH vs a stiff ODE solver, energy, hard stops, compliance, sensors."""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest
from flexlink_sim.model import ModelConfig, ModelError, build_continuous_model, discretize
from flexlink_sim.openloop import bangbang_drive, simulate_open_loop
from flexlink_sim.params import PlantParams, load_preset
from flexlink_sim.plant import Plant, PlantError
from flexlink_sim.sensors import (
    adc_quantize,
    bridge_voltage,
    deflection_from_strain,
    encoder_counts,
    strain_from_bridge,
    surface_strain,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from rounding import U, fd_jacobian, gamma, propagated_bound
from scipy.integrate import solve_ivp


@pytest.fixture(scope="module")
def link2() -> PlantParams:
    return load_preset("link2")


def _undamped(p: PlantParams, **motor: float) -> PlantParams:
    return dataclasses.replace(
        p,
        damping=dataclasses.replace(p.damping, modal_zeta=0.0),
        hub=dataclasses.replace(p.hub, viscous_friction_nm_s_rad=0.0),
        motor=dataclasses.replace(p.motor, **motor),
    )


@pytest.mark.parametrize("model", ["amm", "fem"])
def test_zoh_matches_radau_on_bangbang(link2: PlantParams, model: str) -> None:
    # link1: the 0.5 N m test stays far from the stops (0.19 rad); link2 without stops
    for params in (load_preset("link1"), link2):
        config = ModelConfig(model=model, drive="torque")  # type: ignore[arg-type]
        plant = Plant(params, config, dt_s=1e-3, hard_stops=False)
        drive = bangbang_drive(1.0, 1e-3)
        rec = simulate_open_loop(plant, drive)
        A, B = plant.model.A, plant.model.B
        x = np.zeros(plant.n_states)
        theta = [0.0]
        segments = [(0.0, 0.3, 0.5), (0.3, 0.6, -0.5), (0.6, 1.0, 0.0)]
        t_eval_all = rec.time_s
        out_t: list[float] = [0.0]
        for t0, t1, tau in segments:
            t_eval = t_eval_all[(t_eval_all > t0 + 1e-12) & (t_eval_all <= t1 + 1e-12)]
            sol = solve_ivp(
                lambda _t, s, tau=tau, A=A, B=B: A @ s + B * tau,
                (t0, t1),
                x,
                method="Radau",
                rtol=1e-10,
                atol=1e-12,
                max_step=1e-3,
                t_eval=t_eval,
            )
            theta += list(sol.y.T @ plant.model.hub_angle_row)
            out_t += list(sol.t)
            x = sol.y[:, -1]
        assert np.allclose(out_t, t_eval_all)
        np.testing.assert_allclose(rec.hub_angle_rad[:, 0], theta, atol=1e-6, rtol=0)


def test_zoh_matches_radau_with_current_loop(link2: PlantParams) -> None:
    # the stiff electrical pole (~1e4 rad/s) with the analog PI current loop, i_ref = 1 A
    plant = Plant(link2, ModelConfig(drive="current"), hard_stops=False)
    rec = simulate_open_loop(plant, np.ones(100))
    A, B = plant.model.A, plant.model.B
    sol = solve_ivp(
        lambda _t, s: A @ s + B,
        (0, 0.1),
        np.zeros(plant.n_states),
        method="Radau",
        rtol=1e-10,
        atol=1e-12,
        max_step=1e-4,
        t_eval=rec.time_s,
    )
    np.testing.assert_allclose(
        rec.hub_angle_rad[:, 0], sol.y.T @ plant.model.hub_angle_row, atol=1e-8
    )
    np.testing.assert_allclose(
        rec.armature_current_a[:, 0], sol.y.T @ plant.model.current_row, atol=1e-8
    )


def test_explicit_euler_would_be_unstable_but_zoh_is_not(link2: PlantParams) -> None:
    m = build_continuous_model(link2, ModelConfig(drive="voltage"))
    eig = np.linalg.eigvals(m.A)
    assert np.max(np.abs(1 + eig * 1e-3)) > 1.5  # Euler at 1 ms: |1 + lambda dt| >> 1
    d = discretize(m, 1e-3)
    assert np.max(np.abs(np.linalg.eigvals(d.Phi))) <= 1.0 + 1e-12
    with pytest.raises(ModelError, match="dt_s"):
        discretize(m, 0.0)


@pytest.mark.parametrize("model", ["amm", "fem"])
@pytest.mark.parametrize("drive", ["torque", "voltage"])
def test_energy_conserved_without_damping(link2: PlantParams, model: str, drive: str) -> None:
    # R_a = 0 in voltage drive: the motor only converts (K_t = K_b), so kinetic + strain +
    # magnetic energy must stay constant with the terminals shorted (u = 0).
    params = _undamped(link2, armature_resistance_ohm=0.0)
    cfg = ModelConfig(model=model, n_modes=3, n_elements=3, drive=drive)  # type: ignore[arg-type]
    plant = Plant(params, cfg, hard_stops=False)
    m = plant.model
    x = np.zeros((1, plant.n_states))
    # deflected, moving, with current: solve static tip load on the rotating frame
    x[0, : m.ndof] = 1e-3 * m.beam.tip_force_input / np.linalg.norm(m.beam.tip_force_input)
    x[0, m.ndof : 2 * m.ndof] = 0.2 * m.beam.rigid_shape
    if drive == "voltage":
        x[0, -1] = 0.3
    e0 = float(m.energy(x[0]))
    energies = []
    for _ in range(10_000):  # 10 s
        x = plant.step(x, 0.0)
        energies.append(float(m.energy(x[0])))
    assert e0 > 0
    assert np.max(np.abs(np.array(energies) - e0)) / e0 < 1e-8


def test_damping_dissipates(link2: PlantParams) -> None:
    plant = Plant(link2, ModelConfig(drive="torque"), hard_stops=False)
    m = plant.model
    x = np.zeros((1, plant.n_states))
    x[0, : m.ndof] = 1e-3 * m.beam.tip_force_input
    e0 = float(m.energy(x[0]))
    for _ in range(2000):
        x = plant.step(x, 0.0)
    assert float(m.energy(x[0])) < 0.2 * e0


def _flexible_zetas(m: object, n: int = 2) -> np.ndarray:
    """Damping ratios of the n lowest oscillatory pole pairs of a continuous model."""
    eig = np.linalg.eigvals(m.A)  # type: ignore[attr-defined]
    osc = eig[eig.imag > 1.0]
    osc = osc[np.argsort(np.abs(osc))][:n]
    return -osc.real / np.abs(osc)


@pytest.mark.parametrize("preset", ["link1", "link2", "quanser_stage1", "quanser_stage2"])
@pytest.mark.parametrize("elements", [1, 8])
def test_amm_and_fem_give_the_flexible_modes_the_same_damping(preset: str, elements: int) -> None:
    """One damping model: modal zeta on every flexible mode of each model's own modes."""
    p = load_preset(preset)
    amm = build_continuous_model(p, ModelConfig(model="amm", n_modes=2, drive="torque"))
    fem = build_continuous_model(p, ModelConfig(model="fem", n_elements=elements, drive="torque"))
    z_amm, z_fem = _flexible_zetas(amm), _flexible_zetas(fem)
    np.testing.assert_allclose(z_fem, z_amm, rtol=0.10)
    if p.hub.viscous_friction_nm_s_rad == 0.0:  # the structural ratio itself
        np.testing.assert_allclose(z_amm, p.damping.modal_zeta, rtol=1e-9)
        np.testing.assert_allclose(z_fem, p.damping.modal_zeta, rtol=1e-9)


def _step_with(plant: Plant, drive: float, x: np.ndarray) -> np.ndarray:
    """One plant step from ``x`` under the constant ``drive`` (a function of x for fd_jacobian)."""
    return plant.step(x, np.array([drive]))


def _step_rounding_bound(
    plant: Plant, x_a: np.ndarray, x_b: np.ndarray, drives: np.ndarray
) -> np.ndarray:
    """Bound on |x_a[K] - x_b[K]|: one arm stepped K times by two evaluations of ``Plant.step``
    that differ only in the summation order of their dot products (another batch row or size).

    Per step, every dot product of n terms (``x @ W``: Phi x, the back-EMF current, theta; and
    the hub rate at a stop) is within gamma(n) sum |x_i w_i| of exact in either evaluation; the
    back-EMF current reaches the state through Gamma (compliance limit), theta through the stop's
    position projection, the rate through its velocity projection; the few elementwise updates
    of a component (+ d Gamma, the two projections, the limited drive) add at most 6 u |x[k+1]|
    and 4 u |d| |Gamma|. Each step's difference is then carried to K by the matrices of the
    branches taken (the step is piecewise affine; ``fd_jacobian``): ``propagated_bound``.
    """
    n = plant.n_states
    W = np.abs(plant._W)
    a_abs, w_emf, w_theta = W[:, :n], W[:, n], W[:, n + 1]
    gam = np.abs(plant._Gamma)
    pos, vel, rate = np.abs(plant._pos_proj), np.abs(plant._vel_proj), np.abs(plant._rate_row)
    mag = np.abs(x_a) + np.abs(x_b)
    now, nxt = mag[:-1], mag[1:]
    d_max = np.abs(drives)[:, None] + 2.0 * plant._imax
    local = gamma(n) * (
        now @ a_abs
        + np.outer(now @ w_emf, gam)
        + np.outer(now @ w_theta, pos)
        + np.outer((now @ a_abs + nxt) @ rate, vel)
    ) + U * (6.0 * nxt + 4.0 * d_max * gam)
    scale = np.abs(x_a).max(axis=0) + 1e-12
    jacobians = [
        fd_jacobian(functools.partial(_step_with, plant, d), x_a[k][None, :], scale)
        for k, d in enumerate(drives)
    ]
    return propagated_bound(local, jacobians)


def test_batch_rows_are_independent_and_equal_to_single(link2: PlantParams) -> None:
    """Rows 0 and 2 of a batch get the input of a single plant, row 1 another: rows 0 and 2
    follow the single plant through a hard stop and the voltage compliance limit, and row 1
    changes nothing in them. Not bit for bit: a batch row's matrix product may sum in another
    order than a single arm's or another row's (the BLAS kernel depends on the CPU, the batch
    size and the row's place in its block; an AMD EPYC gave 5e-14 between rows 0 and 2), so
    they agree to the rounding bound of ``_step_rounding_bound``, ~1e-12 of the state here."""
    single = Plant(link2)
    triple = Plant(link2, batch=3)
    x1 = single.initial_state(0.1)
    x3 = triple.initial_state(np.array([0.1, -0.2, 0.1]))
    drives = np.where(np.arange(500) < 250, 1.0, -4.0)
    traj1, traj3 = [x1[0]], [x3.copy()]
    stopped = limited = False
    for d in drives:
        x1 = single.step(x1, np.array([d]))
        x3 = triple.step(x3, np.array([d, 0.5, d]))
        limited |= bool(triple.compliance_limited[0])
        stopped |= bool(triple.truth(x3).limit_low[0])
        traj1.append(x1[0])
        traj3.append(x3.copy())
    assert stopped and limited  # the nonlinear branches are part of the comparison
    t1, t3 = np.array(traj1), np.array(traj3)
    bound = _step_rounding_bound(single, t1, t3[:, 0], drives)
    assert np.all(bound < 1e-8 * (np.abs(x1[0]) + 1e-6))  # tight enough to see any coupling
    assert np.all(np.abs(x3[0] - x1[0]) <= bound), (np.abs(x3[0] - x1[0]), bound)
    bound_rows = _step_rounding_bound(single, t3[:, 0], t3[:, 2], drives)
    assert np.all(np.abs(x3[0] - x3[2]) <= bound_rows), (np.abs(x3[0] - x3[2]), bound_rows)
    assert triple.truth(x3).hub_angle_rad[1] != pytest.approx(x1[0, 0])


def test_hard_stop_holds_hub_and_link_keeps_vibrating(link2: PlantParams) -> None:
    plant = Plant(link2, ModelConfig(drive="torque"))
    x = plant.initial_state(1.0)
    hit = None
    for k in range(1000):
        x = plant.step(x, 0.5)
        tr = plant.truth(x)
        assert tr.hub_angle_rad[0] <= link2.limits.high_rad + 1e-12
        if tr.limit_high[0] and hit is None:
            hit = k
    assert hit is not None
    tr = plant.truth(x)
    assert tr.limit_high[0] and not tr.limit_low[0]
    assert tr.hub_rate_rad_s[0] == pytest.approx(0.0, abs=1e-9)
    # torque reversed: the hub leaves the stop
    ys = []
    for _ in range(50):
        x = plant.step(x, 0.0)
        ys.append(plant.truth(x).tip_deflection_m[0])
    assert np.ptp(ys) > 1e-4  # the flexible part still vibrates
    for _ in range(200):
        x = plant.step(x, -0.5)
    assert plant.truth(x).hub_angle_rad[0] < link2.limits.high_rad - 0.01


def test_voltage_compliance_limits_current_link1() -> None:
    p = load_preset("link1")  # R_a = 11.5 ohm: 28 V allows only 2.43 A at rest
    plant = Plant(p, ModelConfig(drive="current"))
    x = plant.initial_state(0.0)
    Ra, kbn = p.motor.armature_resistance_ohm, plant.model.back_emf_v_s
    for k in range(20):
        emf = kbn * plant.truth(x).hub_rate_rad_s[0]  # evaluated once per tick, at its start
        x = plant.step(x, 5.0)
        assert plant.compliance_limited[0]
        i = plant.truth(x).armature_current_a[0]
        # the loop settles within the tick on the clipped reference (28 - emf) / R_a
        assert i == pytest.approx((28.0 - emf) / Ra, rel=2e-2), k
    assert i < 2.44
    # near the no-load speed 28 V / (K_b N_r) even a small forward current is refused
    assert kbn * plant.truth(x).hub_rate_rad_s[0] > 0.5 * 28.0
    fresh = Plant(p, ModelConfig(drive="current"))
    fresh.step(fresh.initial_state(0.0), 0.5)
    assert not fresh.compliance_limited[0]


def test_current_loop_tracks_reference(link2: PlantParams) -> None:
    plant = Plant(link2, ModelConfig(drive="current"))
    x = plant.initial_state(0.0)
    for _ in range(5):
        x = plant.step(x, 1.0)
    # PI loop: DC gain 1, only the back-EMF ramp leaves a small lag
    assert plant.truth(x).armature_current_a[0] == pytest.approx(1.0, abs=5e-3)
    assert plant.truth(x).hub_torque_nm[0] == pytest.approx(
        50 * 0.0234 * plant.truth(x).armature_current_a[0], rel=1e-12
    )
    # P-only loop (current_loop_integral: false): DC gain K_c / (K_c + R_a) ~ 0.87 or less
    p_only = dataclasses.replace(
        link2, amplifier=dataclasses.replace(link2.amplifier, current_loop_integral=False)
    )
    plant_p = Plant(p_only, ModelConfig(drive="current"))
    kc = plant_p.model.current_loop_kc
    assert kc == pytest.approx(2 * np.pi * 1e4 * link2.motor.armature_inductance_h)
    x = plant_p.initial_state(0.0)
    x = plant_p.step(x, 1.0)
    assert plant_p.truth(x).armature_current_a[0] < kc / (kc + link2.motor.armature_resistance_ohm)


def test_bad_inputs(link2: PlantParams) -> None:
    plant = Plant(link2, batch=2)
    x = plant.initial_state(0.0)
    with pytest.raises(PlantError, match="finite"):
        plant.step(x, np.array([0.0, np.nan]))
    with pytest.raises(PlantError, match="shape"):
        plant.step(x[:1], np.zeros(2))
    with pytest.raises(PlantError, match="limits"):
        plant.initial_state(2.0)
    with pytest.raises(PlantError, match="finite"):
        Plant(link2).step(Plant(link2).initial_state(0.0), np.array([np.inf]))
    with pytest.raises(ModelError, match="n_modes"):
        ModelConfig(n_modes=0)


def test_encoder_quantization(link2: PlantParams) -> None:
    res = 2 * np.pi / (4096 * 50)  # motor-shaft encoder, N_r = 50
    theta = np.array([0.0, 0.5 * res, res, -0.5 * res, 0.5])
    # 0.5 rad = 16297.47 counts -> floor 16297
    np.testing.assert_array_equal(encoder_counts(theta, link2.encoder), [0, 0, 1, -1, 16297])
    plant = Plant(link2, batch=5)
    x = plant.initial_state(theta)
    s = plant.sense(x)
    np.testing.assert_array_equal(s.encoder_counts, [0, 0, 1, -1, 16297])
    np.testing.assert_allclose(s.encoder_angle_rad, s.encoder_counts * res)
    # the thesis' 0.0015 rad is one count of the motor shaft; at the hub it is N_r times finer
    assert res * 50 == pytest.approx(0.0015, abs=5e-5)


def test_strain_gauge_calibration_is_exact_for_static_tip_load() -> None:
    p = load_preset("link2")
    cfg = ModelConfig(model="fem", n_elements=4, boundary="clamped", drive="torque")
    plant = Plant(p, cfg)
    beam = plant.model.beam
    F = 0.05
    x = np.zeros((1, plant.n_states))
    x[0, 1 : beam.ndof] = np.linalg.solve(beam.K[1:, 1:], F * beam.tip_force_input[1:])
    y_true = F * p.link.length_m**3 / (3 * p.link.EI)
    assert plant.truth(x).tip_deflection_m[0] == pytest.approx(y_true, rel=1e-10)
    # the pure chain without the ADC is exact
    eps = surface_strain(beam.curvature_map(0.0) @ x[0, : beam.ndof], p.link.thickness_m)
    v = bridge_voltage(eps, p.strain_gauge)
    y = deflection_from_strain(
        strain_from_bridge(v, p.strain_gauge), p.link.length_m, p.link.thickness_m
    )
    assert y == pytest.approx(y_true, rel=1e-10)
    # through the ADC: within half an LSB of bridge voltage
    lsb_m = deflection_from_strain(
        strain_from_bridge(p.strain_gauge.adc_lsb_v, p.strain_gauge),
        p.link.length_m,
        p.link.thickness_m,
    )
    assert abs(plant.sense(x).tip_deflection_m[0] - y_true) <= 0.5 * lsb_m + 1e-15
    # gauge away from the root: eq. 3.41 with L_b = L - x_g reads (L_b / L)^3 of the truth
    x_g = 0.02
    L_b = p.link.length_m - x_g
    eps_g = surface_strain(beam.curvature_map(x_g) @ x[0, : beam.ndof], p.link.thickness_m)
    y_g = deflection_from_strain(eps_g, L_b, p.link.thickness_m)
    assert y_g / y_true == pytest.approx((L_b / p.link.length_m) ** 3, rel=1e-9)


def test_adc_clips_and_quantizes(link2: PlantParams) -> None:
    g = link2.strain_gauge
    v = adc_quantize(np.array([0.0, 0.4 * g.adc_lsb_v, 0.6 * g.adc_lsb_v, 50.0, -50.0]), g)
    np.testing.assert_allclose(v, [0.0, 0.0, g.adc_lsb_v, 10.0 - g.adc_lsb_v, -10.0])


def test_seeded_noise_is_reproducible(link2: PlantParams) -> None:
    a, b = Plant(link2, noise_seed=7, batch=2), Plant(link2, noise_seed=7, batch=2)
    c = Plant(link2, batch=2)
    x = a.initial_state(0.0)
    ra = [a.sense(x).bridge_voltage_v for _ in range(20)]
    rb = [b.sense(x).bridge_voltage_v for _ in range(20)]
    np.testing.assert_array_equal(ra, rb)
    assert np.std(ra) == pytest.approx(link2.strain_gauge.noise_std_v, rel=0.5)
    np.testing.assert_array_equal(c.sense(x).bridge_voltage_v, [0.0, 0.0])


def test_drive_accepts_scalars_for_batch_of_one(link2: PlantParams) -> None:
    plant = Plant(link2)
    x = plant.initial_state(0.0)
    ref = plant.step(x, np.array([1.0]))
    for d in (1.0, 1, np.float64(1.0), np.array(1.0), np.array([[1.0]])):
        np.testing.assert_array_equal(plant.step(x, d), ref)
    with pytest.raises(PlantError, match=r"shape \(1,\)"):
        plant.step(x, np.array([1.0, 2.0]))


def test_amm_and_fem_agree_dynamically_when_converged(link2: PlantParams) -> None:
    # Two independent discretizations of the same beam: bang-bang response with enough modes
    # and elements. The rigid-body angular momentum gives the mean final angle exactly.
    drive = bangbang_drive(1.0, 1e-3, amplitude=0.05)
    runs = {}
    for cfg in (
        ModelConfig(model="amm", n_modes=5, drive="torque"),
        ModelConfig(model="fem", n_elements=12, drive="torque"),
    ):
        runs[cfg.model] = simulate_open_loop(Plant(link2, cfg, hard_stops=False), drive)
    np.testing.assert_allclose(runs["amm"].hub_angle_rad, runs["fem"].hub_angle_rad, atol=5e-6)
    np.testing.assert_allclose(runs["amm"].tip_position_m, runs["fem"].tip_position_m, atol=2e-6)
    L = link2.link.length_m
    J = link2.hub_inertia_kg_m2 + link2.link.rho_A * L**3 / 3 + link2.payload.tip_mass_kg * L**2
    mean_final = np.mean(runs["amm"].hub_angle_rad[800:, 0])
    assert mean_final == pytest.approx(0.05 * 0.3**2 / J, rel=2e-4)


def _bits(v: float | int) -> bytes:
    return np.float64(v).tobytes()  # -0.0 and 0.0 differ here


_SENSE_PAIRS: dict[tuple[str, int | None], tuple[Plant, Plant]] = {}


def _sense_pair(quantization: str, seed: int | None) -> tuple[Plant, Plant]:
    """Two link-1 plants alike (built once): their noise streams stay in step (equal draws)."""
    key = (quantization, seed)
    if key not in _SENSE_PAIRS:
        p = load_preset("link1")
        p = dataclasses.replace(
            p, encoder=dataclasses.replace(p.encoder, quantization=quantization)
        )
        _SENSE_PAIRS[key] = (Plant(p, noise_seed=seed), Plant(p, noise_seed=seed))
    return _SENSE_PAIRS[key]


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=2),
    st.sampled_from([1e-9, 1e-4, 1.0, 30.0]),
    st.sampled_from(["floor", "round"]),
    st.sampled_from([None, 3]),
)
def test_one_arm_sense_is_bit_identical_to_the_array_path(
    coords: list[float], scale: float, quantization: str, seed: int | None
) -> None:
    """The plant node's float path reads the same counts, volts and deflection, bit for bit."""
    one, ref = _sense_pair(quantization, seed)
    x = one.initial_state(0.0)
    x[0, :2] = np.array(coords) * scale  # hub and first flexible coordinate
    x[0, 1] *= 1e-3  # deflections and strains from small to beyond the ADC's range
    for _ in range(3):  # successive noise draws stay in step
        counts, angle, volts, defl, theta = one.sense_one(x)
        s = ref.sense(x)
        assert isinstance(counts, int) and counts == int(s.encoder_counts[0])
        assert _bits(angle) == _bits(s.encoder_angle_rad[0])
        assert _bits(volts) == _bits(s.bridge_voltage_v[0])
        assert _bits(defl) == _bits(s.tip_deflection_m[0])
        assert theta == pytest.approx(ref.truth(x).hub_angle_rad[0], rel=1e-14, abs=1e-300)


def test_one_arm_sense_keeps_the_sign_of_a_zero_reading(link2: PlantParams) -> None:
    """np.rint(-0.3) is -0.0: the float path publishes the same signed zero."""
    plant = Plant(link2)
    lsb_v = link2.strain_gauge.adc_lsb_v
    x = plant.initial_state(0.0)
    col = plant._sense_cols[:, 1]  # bridge volts per unit of each state
    k = int(np.argmax(np.abs(col)))
    x[0, k] = -0.3 * lsb_v / col[k]
    _, _, volts, defl, _ = plant.sense_one(x)
    assert volts == 0.0 and math.copysign(1.0, volts) == -1.0
    assert _bits(volts) == _bits(plant.sense(x).bridge_voltage_v[0])
    assert _bits(defl) == _bits(plant.sense(x).tip_deflection_m[0])
