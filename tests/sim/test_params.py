"""Preset loading and validation (config/link1.yaml, config/link2.yaml)."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml
from flexlink_sim.params import PresetError, load_preset, preset_path

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("name", ["link1", "link2"])
def test_presets_load_with_thesis_values(name: str) -> None:
    p = load_preset(name)
    assert Path(p.source) == ROOT / "config" / f"{name}.yaml"
    assert p.link.length_m == 0.22
    assert p.link.youngs_modulus_pa == 2.0684e11
    # encoder on the motor shaft (3.3.2): 4096 counts per motor rev, x N_r per hub rev
    assert p.encoder.lines_per_rev == 1024 and p.encoder.counts_per_motor_rev == 4096
    assert p.encoder.counts_per_rev == 4096 * p.motor.gear_ratio
    assert p.amplifier.current_gain_a_v == 0.5
    assert (p.amplifier.max_continuous_current_a, p.amplifier.peak_current_a) == (3.0, 5.0)
    assert p.amplifier.max_voltage_v == 28.0
    assert p.strain_gauge.amplifier_gain == 2000.0
    # eq. 3.5: J_h = J_bracket + N_r^2 J_m
    expected = p.hub.bracket_inertia_kg_m2 + p.motor.gear_ratio**2 * p.motor.rotor_inertia_kg_m2
    assert p.hub_inertia_kg_m2 == pytest.approx(expected, rel=1e-15)
    # derived payload: J_ee = rho_A L^3 / 3 + m_p L^2 (J_p = 0)
    L = p.link.length_m
    j_ee = p.link.rho_A * L**3 / 3 + p.payload.tip_mass_kg * L**2 + p.payload.tip_inertia_kg_m2
    assert j_ee == pytest.approx(p.payload.compound_inertia_kg_m2, rel=1e-4)


@pytest.mark.parametrize(
    ("name", "counts", "resolution_rad"),
    [("link1", 409_600, 1.5340e-5), ("link2", 204_800, 3.0680e-5)],
)
def test_encoder_resolution_per_preset(name: str, counts: int, resolution_rad: float) -> None:
    """The encoder is on the motor shaft: 4096 x N_r counts per hub revolution."""
    enc = load_preset(name).encoder
    assert enc.counts_per_rev == counts
    assert enc.resolution_rad == pytest.approx(resolution_rad, rel=1e-4)
    assert enc.resolution_rad == pytest.approx(2 * math.pi / counts, rel=1e-15)


def test_encoder_counts_must_follow_from_lines_and_gear(tmp_path: Path) -> None:
    doc = yaml.safe_load((ROOT / "config" / "link2.yaml").read_text())
    doc["encoder"]["counts_per_rev"] = 4096  # the old hub-side reading
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(doc))
    with pytest.raises(PresetError, match=r"encoder.counts_per_rev.*204800.*motor"):
        load_preset(bad)


def test_link_specific_values() -> None:
    l1, l2 = load_preset("link1"), load_preset("link2")
    assert l1.link.thickness_m == 2.261e-3  # Table 3.1's 2.261 cm read as mm
    assert l2.link.thickness_m == 1.27e-3
    assert (l1.motor.gear_ratio, l2.motor.gear_ratio) == (100.0, 50.0)
    assert l2.motor.armature_inductance_h / l2.motor.armature_resistance_ohm == pytest.approx(
        1.0345e-4, rel=1e-3
    )
    assert l2.link.rho_A == pytest.approx(7850 * 0.0381 * 0.00127)
    assert l2.link.EI == pytest.approx(2.0684e11 * 0.0381 * 0.00127**3 / 12)


def _write(tmp_path: Path, mutate) -> Path:
    doc = yaml.safe_load((ROOT / "config" / "link2.yaml").read_text())
    mutate(doc)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize(
    ("mutate", "needle"),
    [
        (lambda d: d["link"].pop("width_m"), "link.width_m' is missing"),
        (
            lambda d: d["motor"].update(armature_resistance_ohm=-1.0),
            "motor.armature_resistance_ohm",
        ),
        (lambda d: d["link"].update(thickness_m=math.nan), "link.thickness_m' must be finite"),
        (lambda d: d["motor"].update(gear_ratio="fifty"), "motor.gear_ratio' must be a number"),
        (lambda d: d["encoder"].update(counts_per_rev=4096.5), "encoder.counts_per_rev"),
        (lambda d: d["encoder"].update(quantization="ceil"), "encoder.quantization"),
        (lambda d: d["amplifier"].update(current_loop_integral=1), "current_loop_integral"),
        (lambda d: d["hub"].update(viscous_friction_nm_s_rad=True), "hub.viscous_friction"),
        (lambda d: d["link"].update(colour="red"), "unknown field(s) ['colour']"),
        (lambda d: d.pop("damping"), "section 'damping' is missing"),
        (lambda d: d["payload"].update(tip_mass_kg=0.2), "payload.tip_mass_kg"),
        (lambda d: d["limits"].update(low_rad=2.0), "limits.low_rad"),
    ],
)
def test_invalid_values_name_field_and_file(tmp_path: Path, mutate, needle: str) -> None:
    path = _write(tmp_path, mutate)
    with pytest.raises(PresetError) as err:
        load_preset(path)
    assert needle in str(err.value)
    assert str(path) in str(err.value)


def test_missing_file_and_unknown_name(tmp_path: Path) -> None:
    with pytest.raises(PresetError, match="does not exist"):
        load_preset(tmp_path / "nope.yaml")
    with pytest.raises(PresetError, match="'link9' not found"):
        preset_path("link9")


def test_config_dir_env_takes_precedence(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    doc = yaml.safe_load((ROOT / "config" / "link2.yaml").read_text())
    doc["name"] = "custom"
    (tmp_path / "link2.yaml").write_text(yaml.safe_dump(doc))
    monkeypatch.setenv("FLEXLINK_CONFIG_DIR", str(tmp_path))
    assert load_preset("link2").name == "custom"


def test_one_limit_rule_for_every_given_angle() -> None:
    # plant and driver resets, theta_d, move targets and `flexlink up` all ask LimitParams
    lim = load_preset("link1").limits
    assert lim.between(lim.low_rad) and lim.between(lim.high_rad) and lim.between(0.0)
    assert not lim.between(lim.high_rad + 1e-9) and not lim.between(float("nan"))
    assert lim.refusal("setpoint_rad", 0.0) is None
    msg = lim.refusal("initial_hub_angle_rad", lim.low_rad - 0.1)
    assert msg is not None and msg.startswith("initial_hub_angle_rad=")
    assert f"outside the limit switches [{lim.low_rad}, {lim.high_rad}] rad" in msg
