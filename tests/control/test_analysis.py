"""The linear loop analysis against the loop the offline episode steps.

- The analyzer's closed-loop matrix equals the one-step map of the simulated loop (plant sense and
  step, the law's step, the amplifier, the one-tick latch, exactly simulate_episode's order),
  probed column by column on a copy of the preset whose sensors resolve 2^-52 (so the
  quantization the linearization leaves out is below rounding); eigenvalues agree to 1e-9.
- Its verdict agrees with a long simulation of that linearized loop (no quantization, no
  limits): the deflection grows for an unstable gain set and decays for a stable one, both laws.
- The LQR design makes the analyzer's loop stable; margins of L agree with the closed loop.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import control
import numpy as np
import pytest
from flexlink_control.analysis import analyze_loop, closed_loop, loop_modes, step_response
from flexlink_control.design import design_lqr
from flexlink_control.episode import simulate_episode
from flexlink_control.law import Controller, make_controller
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PlantParams, load_preset
from flexlink_sim.plant import Plant

DT = 1e-3
TIP = {"derivative_cutoff_hz": 50.0, "output_limit_v": 10.0}
SF = {
    "law": "state_feedback",
    "alpha_filter_hz": 2.0,
    "alpha_filter_zeta": 0.9,
    "rate_filter_hz": 40.0,
    "rate_filter_zeta": 0.9,
    "output_limit_v": 10.0,
}
GA = {**TIP, "kp": 17.9569, "kd": 3.9904, "kf": 1.2505}
BFO = {**TIP, "kp": 17.3955, "kd": 1.8010, "kf": 17.6588}


def linear_preset(name: str) -> PlantParams:
    """The preset with quantization and limits out of reach (the linearization's assumptions).

    Encoder steps 2 pi / 2^52 rad (int64 counts up to ~1.3e4 rad), ADC steps 1.6e-18 V over
    +-1e12 V, no noise, amplifier limits at 1e12 A / 1e15 V.
    """
    p = load_preset(name)
    return dataclasses.replace(
        p,
        encoder=dataclasses.replace(p.encoder, counts_per_rev=2**52),
        strain_gauge=dataclasses.replace(
            p.strain_gauge, adc_bits=100, adc_range_v=1e12, noise_std_v=0.0
        ),
        amplifier=dataclasses.replace(
            p.amplifier, peak_current_a=1e12, max_continuous_current_a=1e12, max_voltage_v=1e15
        ),
    )


def objects(
    params: PlantParams, values: dict[str, Any], model: str = "amm", limit_v: float | None = None
) -> tuple[Plant, Controller, Amplifier]:
    plant = Plant(params, ModelConfig(model=model), DT, hard_stops=False)  # type: ignore[arg-type]
    v = dict(values)
    if limit_v is not None:
        v["output_limit_v"] = limit_v
    ctrl = make_controller(v, dt_s=DT, length_m=params.link.length_m)
    return plant, ctrl, Amplifier(params.amplifier, "current", 1, DT)


def probed_one_step_map(plant: Plant, ctrl: Controller, amp: Amplifier, lag: int = 1) -> np.ndarray:
    """Columns (f(h e_i) - f(0)) / h of one tick of simulate_episode's loop.

    State [x, c, d_1 .. d_lag]: plant, the law's filters, the drives of the last ``lag`` ticks,
    newest first; the plant applies d_lag (``lag`` 1: the graph's one-tick latch).
    """
    n, nc = plant.n_states, ctrl.state().size

    def tick(z: np.ndarray, setpoint: float) -> np.ndarray:
        x, c, line = z[:n].reshape(1, n), z[n : n + nc], z[n + nc :]
        ctrl.set_state(c)
        r = plant.sense(x)  # the readings the controller gets (quantized at 2^-52 here)
        u = ctrl.step_readings(r.encoder_angle_rad, r.tip_deflection_m, np.array([setpoint]))
        d, _sat = amp.drive_of(u)
        x_next = plant.step(x, line[-1:])  # d_{j-lag} acts over this tick
        return np.concatenate([x_next[0], ctrl.state(), d, line[:-1]])

    nz = n + nc + lag
    h = 1e-4
    base = tick(np.zeros(nz), 0.0)
    return np.column_stack([(tick(h * np.eye(nz)[i], 0.0) - base) / h for i in range(nz)])


@pytest.mark.parametrize(
    ("preset", "values", "model"),
    [
        ("link2", GA, "amm"),
        ("link1", BFO, "fem"),
        (
            "link2",
            {
                **SF,
                "k_theta": 31.62,
                "k_alpha": -80.66,
                "k_theta_dot": 0.848,
                "k_alpha_dot": -1.422,
            },
            "amm",
        ),
    ],
)
def test_eigenvalues_match_the_simulated_one_step_map(
    preset: str, values: dict[str, Any], model: str
) -> None:
    plant, ctrl, amp = objects(linear_preset(preset), values, model, limit_v=1e12)
    probed = probed_one_step_map(plant, ctrl, amp)
    loop = closed_loop(*objects(load_preset(preset), values, model))
    # Entries: linear arithmetic on entries of size <= ~1e3, quantization 2^-52 / h ~ 1e-11.
    np.testing.assert_allclose(loop.A, probed, rtol=0, atol=1e-8 * max(1.0, np.abs(probed).max()))
    ev_a = np.linalg.eigvals(loop.A)
    ev_p = np.linalg.eigvals(probed)
    # Pair every eigenvalue away from the origin (the origin's poles -- delay, 10 kHz current
    # loop -- are a defective cluster whose computed values scatter by sqrt(eps))
    big = ev_a[np.abs(ev_a) > 1e-3]
    for lam in big:
        assert np.min(np.abs(ev_p - lam)) < 1e-9, lam
    assert np.sum(np.abs(ev_p) > 1e-3) == big.size
    rho_a, rho_p = np.max(np.abs(ev_a)), np.max(np.abs(ev_p))
    assert rho_a == pytest.approx(rho_p, abs=1e-9)


def test_extra_command_delay_matches_the_probed_map() -> None:
    plant, ctrl, amp = objects(linear_preset("link1"), GA, limit_v=1e12)
    probed = probed_one_step_map(plant, ctrl, amp, lag=3)
    loop = closed_loop(*objects(load_preset("link1"), GA), command_delay_ticks=2)
    assert loop.delay_ticks == 3
    np.testing.assert_allclose(loop.A, probed, rtol=0, atol=1e-8 * max(1.0, np.abs(probed).max()))
    ev_a, ev_p = np.linalg.eigvals(loop.A), np.linalg.eigvals(probed)
    for lam in ev_a[np.abs(ev_a) > 1e-3]:
        assert np.min(np.abs(ev_p - lam)) < 1e-9, lam


def deflection_growth(preset: str, values: dict[str, Any], seconds: float) -> float:
    """Growth of the true tip deflection in a long run of the linearized loop.

    simulate_episode on the linear preset (no clip), from rest, a 1 mrad step. The run is cut
    where the hub passes 100 rad (the encoder's int64 counts would overflow soon after) or goes
    non-finite; the result is the envelope max |y| of the last quarter of the valid run over
    that of its second quarter (> 1: growing, < 1: decaying).
    """
    plant, ctrl, amp = objects(linear_preset(preset), values, limit_v=1e12)
    with np.errstate(all="ignore"):
        rec = simulate_episode(plant, ctrl, amp, 1e-3, seconds)
    theta = rec.hub_angle_rad[:, 0]
    out = ~np.isfinite(theta) | (np.abs(theta) > 100.0)
    n = int(np.argmax(out)) if out.any() else theta.size
    assert n >= 40, n
    y = np.abs(rec.tip_deflection_m[:n, 0])
    return float(y[3 * n // 4 :].max() / y[n // 4 : n // 2].max())


def lqr_values(preset: str, r: float = 100.0) -> dict[str, Any]:
    """LQR gains, Quanser's Q; R = 100 (Quanser's R = 10 is unstable here, docs/control.md)."""
    d = design_lqr(load_preset(preset), (2500.0, 1.0, 1.0, 50.0), r)
    names = ("k_theta", "k_alpha", "k_theta_dot", "k_alpha_dot")
    return {**SF, **dict(zip(names, d.K_v.tolist(), strict=True))}


@pytest.mark.parametrize(
    ("preset", "law", "expect_stable"),
    [
        ("link1", "ga", True),
        ("link2", "bfo", False),
        ("link2", "lqr", True),
        ("link2", "sf_unstable", False),
    ],
)
def test_verdict_agrees_with_a_long_linear_simulation(
    preset: str, law: str, expect_stable: bool
) -> None:
    values = {
        "ga": GA,
        "bfo": BFO,
        "lqr": lqr_values(preset) if law == "lqr" else {},
        # a hub-angle gain with the deflection rate fed back with the wrong sign
        "sf_unstable": {
            **SF,
            "k_theta": 30.0,
            "k_alpha": 0.0,
            "k_theta_dot": 0.8,
            "k_alpha_dot": 20.0,
        },
    }[law]
    result = analyze_loop(closed_loop(*objects(load_preset(preset), values)))
    assert result.stable is expect_stable, result.spectral_radius
    growth = deflection_growth(preset, values, 8.0)
    if expect_stable:
        assert growth < 0.2, growth
    else:
        assert growth > 10.0, growth


def test_lqr_gains_make_the_analyzers_loop_stable() -> None:
    for preset in ("link1", "link2"):
        result = analyze_loop(closed_loop(*objects(load_preset(preset), lqr_values(preset))))
        assert result.stable, (preset, result.spectral_radius)
        assert result.gain_margin_db is not None and result.gain_margin_db > 0
        assert result.phase_margin_deg is not None and result.phase_margin_deg > 0
    # Quanser's weights (R = 10) on the thesis' link 2: the design model (one mode, no filters,
    # no delay, no drive damping) promises a stable loop; the loop as run is not (docs/control.md)
    d = design_lqr(load_preset("link2"), (2500.0, 1.0, 1.0, 50.0), 10.0)
    assert np.all(d.poles.real < 0)
    result = analyze_loop(closed_loop(*objects(load_preset("link2"), lqr_values("link2", 10.0))))
    assert not result.stable
    assert d.K_a[0] == pytest.approx(15.8114, abs=1e-4)  # sqrt(2500 / 10): Quanser's 15.81 too


def test_loop_transfer_closes_to_the_analyzers_loop_and_step_response_settles() -> None:
    loop = closed_loop(*objects(load_preset("link1"), GA))
    closed = control.feedback(loop.loop, 1)  # negative feedback of L at the plant input
    ev_l = np.linalg.eigvals(np.asarray(closed.A))
    ev = np.linalg.eigvals(loop.A)
    for lam in ev[np.abs(ev) > 1e-3]:
        assert np.min(np.abs(ev_l - lam)) < 1e-9
    _t, out = step_response(loop, 0.5, 4.0)
    # the linear loop from rest settles at theta_d, undeflected (the rigid mode is a pure
    # integrator: no steady-state error for a step)
    length = load_preset("link1").link.length_m
    assert out["hub_angle_rad"][-1] == pytest.approx(0.5, abs=2e-3)
    assert out["tip_position_m"][-1] == pytest.approx(0.5 * length, abs=2e-3 * length)
    assert abs(out["tip_deflection_m"][-1]) < 1e-5


def test_modes_of_known_eigenvalues() -> None:
    # z = exp(s dt) for s = -zeta w +- j w sqrt(1 - zeta^2), w = 2 pi 10 Hz, zeta = 0.1
    w, zeta = 2 * np.pi * 10.0, 0.1
    s = complex(-zeta * w, w * np.sqrt(1 - zeta**2))
    z = np.array([np.exp(s * DT), np.exp(s.conjugate() * DT), 0.0, 0.5])
    modes = loop_modes(z, DT)
    assert len(modes) == 2  # the pair once, the real pole; the pole at the origin left out
    osc = next(m for m in modes if m.z.imag > 0)
    assert osc.freq_hz == pytest.approx(10.0, rel=1e-12)
    assert osc.zeta == pytest.approx(0.1, rel=1e-12)
