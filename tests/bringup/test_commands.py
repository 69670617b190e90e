"""`flexlink modes` and `flexlink simulate` through the real command line entry point."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from flexlink_bringup.cli import main


def _json(capsys: pytest.CaptureFixture[str], argv: list[str]) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_modes_clamped_free_textbook(capsys: pytest.CaptureFixture[str]) -> None:
    out = _json(
        capsys,
        [
            "modes",
            "--preset",
            "link2",
            "--model",
            "amm",
            "--modes",
            "3",
            "--boundary",
            "clamped",
            "--no-payload",
            "--json",
        ],
    )
    np.testing.assert_allclose(out["beta_L"], [1.875104, 4.694091, 7.854757], atol=1e-5)
    f_expected = (
        (np.array(out["beta_L"]) / out["length"]) ** 2
        * np.sqrt(out["EI"] / out["rho_A"])
        / (2 * np.pi)
    )
    np.testing.assert_allclose(out["frequencies_hz"], f_expected, rtol=1e-12)
    assert out["tip_mass"] == 0.0 and out["tip_inertia"] == 0.0
    for key in ("EI", "rho_A", "length", "hub_inertia"):
        assert isinstance(out[key], float)


def test_modes_fem_hub_matches_amm_hub(capsys: pytest.CaptureFixture[str]) -> None:
    amm = _json(capsys, ["modes", "--model", "amm", "--json"])
    fem = _json(capsys, ["modes", "--model", "fem", "--elements", "12", "--json"])
    assert "beta_L" not in fem
    np.testing.assert_allclose(fem["frequencies_hz"][:2], amm["frequencies_hz"], rtol=1e-5)
    assert amm["tip_mass"] == pytest.approx(0.105176)


def test_modes_reports_the_parameters_it_used(capsys: pytest.CaptureFixture[str]) -> None:
    out = _json(capsys, ["modes", "--preset", "quanser_stage2", "--boundary", "hub", "--json"])
    assert out["preset"] == "quanser_stage2" and out["source"].endswith("quanser_stage2.yaml")
    assert out["length"] == 0.20185 and out["thickness"] == 0.000889
    assert out["tip_mass"] == 0.157 and out["gear_efficiency"] == 0.75
    assert out["static_stiffness"] == pytest.approx(6.8578, rel=1e-4)  # Quanser's "6.9"
    assert out["root_compliance"] == 0.0 and out["hub_viscous_friction"] == 1.5
    assert out["encoder_counts_per_rev"] == 204_800
    assert out["EI"] == pytest.approx(out["youngs_modulus"] * 0.0381 * 0.000889**3 / 12)
    assert len(out["frequencies_hz"]) == 2 and len(out["beta_L"]) == 2
    assert out["modal_zeta"] == 0.02 and out["mode2_zeta"] == 0.02  # no damping.mode2_zeta


def test_modes_reports_the_second_ratio(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    src = Path(__file__).resolve().parents[2] / "config" / "link1.yaml"
    text = src.read_text(encoding="utf-8").replace("damping:\n", "damping:\n  mode2_zeta: 0.07\n")
    preset = tmp_path / "two_ratios.yaml"
    preset.write_text(text, encoding="utf-8")
    out = _json(capsys, ["modes", "--preset", str(preset), "--json"])
    assert (out["modal_zeta"], out["mode2_zeta"]) == (0.02, 0.07)
    assert main(["modes", "--preset", str(preset)]) == 0
    assert "zeta 0.02 (modes 2+: 0.07)" in capsys.readouterr().out


def test_modes_table_and_errors(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["modes", "--preset", "link1"]) == 0
    assert "beta L" in capsys.readouterr().out
    assert main(["modes", "--modes", "0"]) == 2
    assert "n_modes" in capsys.readouterr().err
    assert main(["modes", "--preset", "nosuchlink"]) == 2


def test_simulate_bangbang_writes_csv_and_pngs(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = _json(
        capsys,
        [
            "simulate",
            "--preset",
            "link1",
            "--model",
            "both",
            "--duration",
            "0.8",
            "--out",
            str(tmp_path),
            "--json",
        ],
    )
    with (tmp_path / "bangbang.csv").open() as stream:
        rows = list(csv.DictReader(stream))
    assert len(rows) == 801
    assert float(rows[100]["torque_nm"]) == 0.5 and float(rows[400]["torque_nm"]) == -0.5
    assert float(rows[700]["torque_nm"]) == 0.0
    # rigid-body check: after the symmetric pulse the hub is at rest near T (0.3)^2 / J_total
    theta = float(rows[-1]["amm_hub_angle_rad"])
    assert theta == pytest.approx(0.5 * 0.09 / 0.2338, rel=0.02)
    assert abs(float(rows[-1]["fem_hub_angle_rad"]) - theta) < 1e-3
    for name in ("hub_angle.png", "tip_deflection.png", "tip_position.png", "bangbang.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    assert out["models"] == ["amm", "fem"]
