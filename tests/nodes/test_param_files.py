"""Issue 21, reproduction 5: bad parameter files and angles are refused before anything starts.

A misspelt node key or parameter in a gains file was silently ignored (default gains, exit 0);
malformed YAML gave one rclpy traceback per node; a setpoint beyond the limit switches was
refused only after the 9 s start-up, leaving a run directory. Now ``flexlink up`` checks the
files against the nodes' schemas and the angles against the preset first: exit 2, one line
naming the key (or line) and the file, no node started, no run directory.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from flexlink_bringup.graph import load_params_file
from flexlink_bringup.param_check import check_params_files, node_schemas, unknown_entries


def _up(tmp_path: Path, *args: str) -> tuple[subprocess.CompletedProcess[str], float]:
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "flexlink_bringup.cli", "up", "--runs-dir", "runs", *args],
        cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    return proc, time.monotonic() - t0


def _gains(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "gains.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "named"),
    [
        (
            "/flexlink/controler:\n  ros__parameters:\n    kp: 20.0\n",
            "unknown node key '/flexlink/controler'",
        ),
        (
            "/flexlink/controller:\n  ros__parameters:\n    kpp: 20.0\n    kd: 4.0\n",
            "unknown parameter 'kpp' for '/flexlink/controller'",
        ),
        ("/flexlink/controller:\n  ros__parameters:\n    kp: [1, 2\n", "line 4"),
        ("/flexlink/controller:\n  ros__parameters:\n    kp: 1\n  - kd\n", "malformed YAML"),
        (
            "/flexlink/controller:\n  ros__parameters:\n   kp: 1\n  kd: 2\n",
            "kd beside ros__parameters",
        ),
    ],
    ids=["node-key", "parameter", "unclosed-list", "bad-indent", "not-yaml"],
)
def test_a_bad_gains_file_is_named_before_any_node_starts(
    tmp_path: Path, text: str, named: str
) -> None:
    gains = _gains(tmp_path, text)
    proc, _ = _up(tmp_path, "--gains", str(gains), "--mode", "lockstep")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert named in proc.stderr and str(gains) in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr  # one line
    assert "started" not in proc.stderr  # no node was started
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize(
    ("flag", "value"), [("--setpoint", "2.0"), ("--initial", "-1.8")], ids=["setpoint", "initial"]
)
def test_an_angle_beyond_the_limit_switches_is_refused_before_start_up(
    tmp_path: Path, flag: str, value: str
) -> None:
    proc, _ = _up(tmp_path, flag, value, "--mode", "lockstep")
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert f"{flag} {float(value)!r} rad is outside the limit switches" in proc.stderr
    assert "quanser_stage2" in proc.stderr and "Traceback" not in proc.stderr
    assert "started" not in proc.stderr
    assert not (tmp_path / "runs").exists()


def test_the_schema_check_knows_wildcards_ros_parameters_and_every_node() -> None:
    schemas = node_schemas()
    assert {"plant", "amplifier", "controller", "recorder"} <= set(schemas)
    ok: dict[str, dict[str, object]] = {
        "/**": {"use_sim_time": True, "sample_rate_hz": 1000.0},
        "/flexlink/controller": {"kp": 1.0, "qos_overrides./x.reliability": "reliable"},
        "flexlink/amplifier": {"watchdog_timeout_s": 0.01},
        "/*/plant": {"preset": "link1"},
    }
    assert unknown_entries(ok, schemas) == []
    bad = unknown_entries({"/**": {"kpp": 1.0}, "/other/controller": {"kp": 1.0}}, schemas)
    assert len(bad) == 2 and "'kpp'" in bad[0] and "'/other/controller'" in bad[1]
    assert "did you mean 'kp'" in unknown_entries({"/flexlink/controller": {"kpp": 1}}, schemas)[0]


def test_the_shipped_config_files_pass_the_check() -> None:
    root = Path(__file__).resolve().parents[2] / "config"
    files = [root / "graph.yaml", *sorted((root / "gains").glob("*.yaml"))]
    check_params_files(files)
    assert all(load_params_file(f) for f in files)
