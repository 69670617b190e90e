"""``flexlink analyze`` and ``flexlink design lqr`` from the command line (in process)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from flexlink_bringup.cli import main
from flexlink_bringup.graph import params_for

ROOT = Path(__file__).resolve().parents[2]
GA = ROOT / "config" / "gains" / "thesis_ga.yaml"
SF = ROOT / "config" / "gains" / "quanser_2dsfl.yaml"


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_analyze_json_has_the_contract_keys_and_the_verdict(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    doc = _run(
        capsys, "analyze", "--gains", str(GA), "--preset", "link2", "--duration", "1",
        "--out", str(tmp_path), "--json",
    )  # fmt: skip
    for key in ("stable", "spectral_radius", "modes", "gain_margin_db", "phase_margin_deg",
                "fitness", "metrics", "unsafe", "disk_margin"):  # fmt: skip
        assert key in doc, key
    # the thesis' GA gains on link 2, strain-gauge reading, one-tick delay: unstable (issue 16's
    # 1.016); a spectral radius > 1 has a mode with negative damping
    assert doc["stable"] is False
    assert doc["spectral_radius"] == pytest.approx(1.016, abs=1e-3)
    assert min(m["zeta"] for m in doc["modes"]) < 0
    assert all({"freq_hz", "zeta"} <= set(m) for m in doc["modes"])
    assert isinstance(doc["unsafe"], list)
    assert doc["fitness"] > 0 and "settling_time_s" in doc["metrics"]["tip"]
    for name in ("bode.png", "poles.png", "step.png", "analysis.json"):
        assert (tmp_path / name).stat().st_size > 1000
    # no delay: the same gains are stable (docs/model.md)
    doc0 = _run(
        capsys, "analyze", "--gains", str(GA), "--preset", "link2", "--duration", "0.5",
        "--zero-delay", "--json",
    )  # fmt: skip
    assert doc0["stable"] is True and doc0["spectral_radius"] < 1


def test_analyze_takes_a_state_feedback_file_and_refuses_a_contradiction(
    capsys: pytest.CaptureFixture[str],
) -> None:
    doc = _run(capsys, "analyze", "--gains", str(SF), "--preset", "link1", "--duration", "0.5",
               "--json")  # fmt: skip
    assert doc["law"] == "state_feedback" and doc["stable"] is True
    assert doc["gains"]["k_alpha"] == pytest.approx(-80.66)
    assert main(["analyze", "--gains", str(SF), "--controller", "tip_feedback"]) == 2
    assert "sets law: state_feedback" in capsys.readouterr().err


def test_design_lqr_writes_a_gains_file_the_analyzer_finds_stable(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "lqr.yaml"
    doc = _run(capsys, "design", "lqr", "--preset", "link2", "--q", "2500,1,1,50", "--r", "100",
               "--out", str(out), "--json")  # fmt: skip
    assert doc["K_a"][0] == pytest.approx((2500 / 100) ** 0.5, rel=1e-9)  # sqrt(q_theta / r)
    values = params_for([out], "controller")
    assert values["law"] == "state_feedback"
    assert values["k_theta"] == pytest.approx(doc["K_a"][0] / 0.5, rel=1e-12)
    res = _run(capsys, "analyze", "--gains", str(out), "--preset", "link2", "--duration", "0.5",
               "--json")  # fmt: skip
    assert res["stable"] is True and res["gain_margin_db"] > 0
    assert main(["design", "lqr", "--q", "1,2,3"]) == 2
    assert "must have 4 values" in capsys.readouterr().err
