"""End to end: an excitation run through the real graph, then ``flexlink identify`` on its bag
and on a CSV written from it (the same answer), and bad data refused by the command."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from flexlink_control.excitation import ExcitationSpec
from flexlink_ident.data import load_bag, write_csv
from flexlink_ident.fit import modal_summary
from flexlink_ident.parameters import get_value
from flexlink_ident.simulate import ModelChoice
from flexlink_sim.params import load_preset, root_compliance_for_stiffness
from ident_support import simulated_record

ROOT = Path(__file__).resolve().parents[2]
GA_GAINS = ROOT / "config" / "gains" / "thesis_ga.yaml"


def _flexlink(cwd: Path, *args: str, timeout: float = 600.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "flexlink_bringup.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def _truth_file(tmp_path: Path) -> Path:
    """config/link1.yaml with the issue's truth: stiffness x 0.4 (root compliance), zeta 0.05."""
    text = (ROOT / "config" / "link1.yaml").read_text()
    link = load_preset("link1").link
    c = root_compliance_for_stiffness(0.4 * link.static_stiffness_nm_rad, link)
    text = re.sub(r"root_compliance_rad_nm: [^\s#]+", f"root_compliance_rad_nm: {c!r}", text)
    text = re.sub(r"modal_zeta: [^\s#]+", "modal_zeta: 0.05", text)
    text = text.replace("name: link1", "name: link1_truth")
    path = tmp_path / "link1_truth.yaml"
    path.write_text(text)
    return path


@pytest.mark.graph
@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_graph_excitation_run_identified_from_bag_and_csv(tmp_path: Path) -> None:
    truth_path = _truth_file(tmp_path)
    truth = load_preset(truth_path)
    up = _flexlink(
        tmp_path, "up", "--mode", "lockstep", "--composed", "--quiet", "--duration", "8",
        "--gains", str(GA_GAINS), "--preset", str(truth_path), "--runs-dir", "runs",
        "--input", "chirp", "--amplitude", "2", "--f0", "0.5", "--f1", "40",
    )  # fmt: skip
    assert up.returncode == 0, up.stdout + up.stderr
    assert "excitation chirp 2 V added to the feedback" in up.stderr
    bags = sorted((tmp_path / "runs").glob("*chirp2V_closed*/bag"))
    assert len(bags) == 1
    data = load_bag(bags[0])
    # the excitation's definition is in the bag's metadata
    spec = ExcitationSpec.from_dict(data.excitation)
    assert spec == ExcitationSpec("chirp", 2.0, 8.0, f0_hz=0.5, f1_hz=40.0)
    assert data.preset == str(truth_path) and data.input_kind == "current"
    assert data.n_samples == 8000 and data.notes == []
    # lockstep graph == offline closed loop with the same excitation (noise seed 0 in graph.yaml)
    offline, _ = simulated_record(truth, spec, noise_seed=0)
    np.testing.assert_allclose(data.input, offline.input, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(data.hub_angle_rad, offline.hub_angle_rad)
    np.testing.assert_allclose(data.tip_deflection_m, offline.tip_deflection_m, atol=1e-12)

    answers = []
    csv_path = write_csv(data, tmp_path / "run.csv")
    for source, out in ((bags[0], "ident_bag"), (csv_path, "ident_csv")):
        proc = _flexlink(
            tmp_path, "identify", str(source), "--preset", "link1", "--out", out, "--json"
        )
        assert proc.returncode == 0, proc.stderr
        assert "[identify] fitting:" in proc.stderr  # the progress line
        report = json.loads(proc.stdout)
        answers.append(report)
        assert {"parameters", "frequencies_hz", "damping_ratios", "fit_percent", "preset"} <= set(
            report
        )
        for name, entry in report["parameters"].items():
            assert {"value", "stderr", "initial"} <= set(entry), name
        ident = load_preset(tmp_path / out / "identified.yaml")  # a usable preset
        assert ident.name == "link1_identified"
        assert "identified: stiffness" in (tmp_path / out / "identified.yaml").read_text()
        for png in ("time_response.png", "frf.png", "parameters.png"):
            assert (tmp_path / out / png).stat().st_size > 10_000
    f_true, z_true = modal_summary(truth, ModelChoice())
    bag_report, csv_report = answers
    assert bag_report["frequencies_hz"][0] == pytest.approx(f_true[0], rel=0.02)
    assert bag_report["damping_ratios"][0] == pytest.approx(z_true[0], rel=0.2)
    k = bag_report["parameters"]["stiffness"]
    assert k["value"] == pytest.approx(get_value(truth, "stiffness"), rel=0.05)
    assert k["initial"] == pytest.approx(get_value(load_preset("link1"), "stiffness"))
    assert bag_report["fit_percent"]["validation"] > 90.0
    # the CSV of the same run gives the same answer (same samples, same arithmetic)
    for name, entry in bag_report["parameters"].items():
        assert csv_report["parameters"][name]["value"] == pytest.approx(entry["value"], rel=1e-9)
    for part in ("fit", "validation"):
        assert csv_report["fit_percent"][part] == pytest.approx(
            bag_report["fit_percent"][part], rel=1e-9
        )


@pytest.mark.parametrize(
    ("content", "named"),
    [
        ("t_s,hub_angle_rad,current_a\n0,0,1\n", "missing column 'tip_deflection_m'"),
        ("t_s,hub_angle_rad,tip_deflection_m,current_a\n0,0,0,1\n0,0,0,1\n", "not increasing"),
        ("t_s,hub_angle_rad,tip_deflection_m,current_a\n0,nan,0,1\n", "not finite"),
    ],
)
def test_identify_refuses_bad_data_naming_it(tmp_path: Path, content: str, named: str) -> None:
    (tmp_path / "bad.csv").write_text(content)
    proc = _flexlink(tmp_path, "identify", "bad.csv", "--preset", "link1", "--out", "o")
    assert proc.returncode == 2
    assert named in proc.stderr and "Traceback" not in proc.stderr


def test_identify_refuses_unknown_and_unavailable_parameters(tmp_path: Path) -> None:
    t = np.arange(2000) * 1e-3
    rows = "\n".join(f"{float(ti)!r},{float(np.sin(ti))!r},0.0,0.1" for ti in t)
    (tmp_path / "ok.csv").write_text("t_s,hub_angle_rad,tip_deflection_m,current_a\n" + rows)
    proc = _flexlink(
        tmp_path, "identify", "ok.csv", "--preset", "link1", "--out", "o", "--free", "mass"
    )
    assert proc.returncode == 2 and "unknown parameter 'mass'" in proc.stderr
    proc = _flexlink(tmp_path, "identify", "ok.csv", "--out", "o")
    assert proc.returncode == 2 and "give --preset" in proc.stderr


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--open-loop"], "--open-loop needs --input"),
        (["--input", "chirp", "--amplitude", "nan"], "amplitude_v must be a finite number"),
        (["--input", "chirp", "--f0", "50", "--f1", "10"], "f0_hz (50.0) must be below f1_hz"),
    ],
)
def test_up_refuses_bad_excitation_flags_before_starting(
    tmp_path: Path, args: list[str], named: str
) -> None:
    proc = _flexlink(tmp_path, "up", "--no-record", *args, timeout=120.0)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert named in proc.stderr and "Traceback" not in proc.stderr
    assert "graph up" not in proc.stderr
