"""The optional preset fields: a second modal damping ratio and the strain-gauge measurement gain.

``damping.mode2_zeta`` gives the second flexible mode (and the higher ones) its own ratio in the
AMM and the FEM; ``strain_gauge.measurement_gain`` scales the bridge's output over the nominal
sensitivity the calibration divides by. Absent, both leave the model exactly as it was.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml
from flexlink_sim.beam import amm_model, fem_model, mode_ratios
from flexlink_sim.model import ModelConfig, build_beam, build_continuous_model
from flexlink_sim.params import PlantParams, PresetError, load_preset, with_overrides
from flexlink_sim.plant import Plant
from flexlink_sim.sensors import adc_clipped, bridge_voltage
from scipy.linalg import eig, matrix_balance

ROOT = Path(__file__).resolve().parents[2]
EPS = float(np.finfo(float).eps)


def _flexible_poles(p: PlantParams, config: ModelConfig, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Damping ratios of the n lowest oscillatory pole pairs, and a rounding bound on each.

    The eigenvalues are computed from the balanced ``A`` (``geev`` balances too); its backward
    error is at most ``c n eps ||A_bal||`` (c = 10 taken for the unknown constant of LAPACK's
    bound), which moves a simple eigenvalue by at most that times its condition number
    ``1 / |y^H x|`` (unit left and right eigenvectors, first order); ``zeta = -Re / |lambda|``
    then errs by at most twice that over ``|lambda|``.
    """
    m = build_continuous_model(p, config)
    a_bal, _ = matrix_balance(m.A)
    w, vl, vr = eig(a_bal, left=True, right=True)
    cond = 1.0 / np.abs(np.sum(vl.conj() * vr, axis=0))
    idx = [i for i in np.argsort(np.abs(w)) if w[i].imag > 1.0][:n]
    lam = w[idx]
    err = 10.0 * m.n_states * EPS * float(np.linalg.norm(a_bal, 2)) * cond[idx]
    return -lam.real / np.abs(lam), 2.0 * err / np.abs(lam)


def _with(p: PlantParams, zeta1: float, zeta2: float | None) -> PlantParams:
    """``p`` with the two ratios and no hub friction (the modes then decouple exactly)."""
    return dataclasses.replace(
        p,
        damping=dataclasses.replace(p.damping, modal_zeta=zeta1, mode2_zeta=zeta2),
        hub=dataclasses.replace(p.hub, viscous_friction_nm_s_rad=0.0),
    )


@pytest.mark.parametrize("preset", ["link1", "quanser_stage2"])
@pytest.mark.parametrize(
    "config",
    [
        ModelConfig(model="amm", n_modes=2, drive="torque"),
        ModelConfig(model="amm", n_modes=3, drive="torque"),
        ModelConfig(model="fem", n_elements=1, drive="torque"),
        ModelConfig(model="fem", n_elements=6, drive="torque"),
    ],
    ids=["amm2", "amm3", "fem1", "fem6"],
)
def test_modes_1_and_2_get_their_own_ratios(preset: str, config: ModelConfig) -> None:
    p = _with(load_preset(preset), 0.03, 0.11)
    n = 3 if config.n_modes == 3 or config.n_elements > 1 else 2
    zetas, bound = _flexible_poles(p, config, n)
    assert np.all(bound < 1e-6)  # far below the difference it has to resolve
    assert abs(zetas[0] - 0.03) <= bound[0]
    np.testing.assert_array_less(np.abs(zetas[1:] - 0.11), bound[1:])  # mode 3: zeta2 too


@pytest.mark.parametrize("model", ["amm", "fem"])
def test_second_ratio_absent_is_the_single_ratio_model_bit_for_bit(model: str) -> None:
    """No ``mode2_zeta``: the beam is the one built from the scalar ratio (the old call), and a
    ``mode2_zeta`` equal to ``modal_zeta`` builds the same matrices (the same IEEE products,
    per element, in the array path)."""
    p = load_preset("link1")
    assert p.damping.mode2_zeta is None
    cfg = ModelConfig(model=model, n_modes=2, n_elements=4)  # type: ignore[arg-type]
    link = p.link
    kw = dict(
        length_m=link.length_m,
        EI=link.EI,
        rho_A=link.rho_A,
        hub_inertia=p.hub_inertia_kg_m2,
        tip_mass=p.payload.tip_mass_kg,
        tip_inertia=p.payload.tip_inertia_kg_m2,
        modal_zeta=float(p.damping.modal_zeta),
        hub_friction=p.hub.viscous_friction_nm_s_rad,
        root_compliance=link.root_compliance_rad_nm,
    )
    old = amm_model(2, "hub", **kw) if model == "amm" else fem_model(4, "hub", **kw)
    new = build_beam(p, cfg)
    np.testing.assert_array_equal(new.D, old.D)
    same = _with(p, p.damping.modal_zeta, p.damping.modal_zeta)
    same = dataclasses.replace(same, hub=p.hub)
    np.testing.assert_array_equal(build_beam(same, cfg).D, new.D)
    np.testing.assert_array_equal(
        build_continuous_model(same, cfg).A, build_continuous_model(p, cfg).A
    )


def test_mode_ratios_rules() -> None:
    assert mode_ratios(0.02, 3) == 0.02
    np.testing.assert_array_equal(mode_ratios((0.02, 0.05), 4), [0.02, 0.05, 0.05, 0.05])
    np.testing.assert_array_equal(mode_ratios((0.02, 0.05), 1), [0.02])
    with pytest.raises(ValueError, match="finite and >= 0"):
        mode_ratios((0.02, float("nan")), 2)


def _preset_file(tmp_path: Path, mutate) -> Path:
    doc = yaml.safe_load((ROOT / "config" / "link1.yaml").read_text())
    mutate(doc)
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_optional_fields_load_and_are_validated(tmp_path: Path) -> None:
    def set_both(d: dict) -> None:
        d["damping"]["mode2_zeta"] = 0.08
        d["strain_gauge"]["measurement_gain"] = 0.9

    p = load_preset(_preset_file(tmp_path, set_both))
    assert (p.damping.mode2_zeta, p.strain_gauge.measurement_gain) == (0.08, 0.9)
    p = load_preset(_preset_file(tmp_path, lambda d: d["damping"].update(mode2_zeta=None)))
    assert p.damping.mode2_zeta is None and p.damping.mode_zetas == p.damping.modal_zeta
    for section, key, bad, needle in [
        ("damping", "mode2_zeta", -0.1, "must be >= 0"),
        ("damping", "mode2_zeta", "high", "must be a number"),
        ("strain_gauge", "measurement_gain", 0.0, "must be > 0"),
    ]:
        path = _preset_file(tmp_path, lambda d: d[section].update({key: bad}))  # noqa: B023
        with pytest.raises(PresetError, match=f"{section}.{key}' {needle}"):
            load_preset(path)
    q = with_overrides(load_preset("link1"), {"damping.mode2_zeta": 0.07})
    assert q.damping.mode_zetas == (0.02, 0.07)


def test_measurement_gain_scales_the_reading_and_the_bridge_voltage() -> None:
    """The bridge puts out g x nominal volts; the reading divides by the nominal: g x deflection.

    Unquantized rows are exact products (one rounding each, relative 2 eps); the sampled reading
    carries the ADC step, so it is compared within one LSB of calibrated deflection.
    """
    p = load_preset("link1")
    g = 0.8
    q = dataclasses.replace(p, strain_gauge=dataclasses.replace(p.strain_gauge, measurement_gain=g))
    a = Plant(p, ModelConfig(), dt_s=1e-3, batch=1, hard_stops=False)
    b = Plant(q, ModelConfig(), dt_s=1e-3, batch=1, hard_stops=False)
    np.testing.assert_array_equal(a.reading_rows[:, 0], b.reading_rows[:, 0])
    np.testing.assert_allclose(b.reading_rows[:, 1], g * a.reading_rows[:, 1], rtol=4 * EPS)
    x = a.initial_state(0.0)
    x[0, : a.ndof] += 1e-5 * np.arange(1, a.ndof + 1)  # a deflected state
    ra, rb = a.sense(x), b.sense(x)
    assert not adc_clipped(ra.bridge_voltage_v, p.strain_gauge).any()
    assert rb.bridge_voltage_v[0] == pytest.approx(
        g * ra.bridge_voltage_v[0], abs=p.strain_gauge.adc_lsb_v
    )
    lsb_m = a.reading_rows[:, 1] @ x[0] / ra.bridge_voltage_v[0] * p.strain_gauge.adc_lsb_v
    assert abs(ra.tip_deflection_m[0]) > 100 * abs(lsb_m)
    assert rb.tip_deflection_m[0] == pytest.approx(g * ra.tip_deflection_m[0], abs=abs(lsb_m))
    # the sensors module's chain agrees: the bridge's output per strain is g x nominal
    assert bridge_voltage(1e-4, q.strain_gauge) == pytest.approx(
        g * bridge_voltage(1e-4, p.strain_gauge), rel=4 * EPS
    )
