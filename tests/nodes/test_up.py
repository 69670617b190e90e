"""``flexlink up``: one episode end to end (its output), and bad input named without a traceback."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from flexlink_bringup.graph import config_path, params_for
from graph_harness import GA_GAINS

pytestmark = pytest.mark.graph


def _up(tmp_path: Path, *args: str, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "flexlink_bringup.cli", "up", *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_flexlink_up_runs_a_lockstep_step_and_reports_metrics(tmp_path: Path) -> None:
    proc = _up(
        tmp_path,
        "--mode",
        "lockstep",
        "--duration",
        "0.5",
        "--setpoint",
        "0.3",
        "--gains",
        str(GA_GAINS),
        "--no-record",
        "--report",
        "--quiet",
        "--composed",
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert "episode: ok" in out
    assert "ticks 500, late ticks 0" in out
    assert "tip position p(L,t) [m]" in out and "hub angle theta [rad]" in out
    assert "step metrics of the ground truth" in out
    assert "kp=17.9569" in proc.stderr
    assert not (tmp_path / "runs").exists()  # --no-record writes no run directory


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--duration", "-1"], "--duration -1.0"),
        (["--setpoint", "nan"], "--setpoint nan"),
        (["--gains", "no_such_gains.yaml"], "no_such_gains.yaml"),
        (["--domain-id", "400"], "--domain-id 400"),
    ],
)
def test_bad_input_is_named_and_exits_2(tmp_path: Path, args: list[str], named: str) -> None:
    proc = _up(tmp_path, *args, "--no-record", timeout=60.0)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert named in proc.stderr
    assert "Traceback" not in proc.stderr


def test_flexlink_up_with_the_driver_reports_the_measured_metrics_from_the_bag(
    tmp_path: Path,
) -> None:
    """A driver publishes no ground truth: --report still prints Table 4.1 from the bag.

    Without ``--gains``: the controller runs (and the log names) its declared defaults.
    """
    proc = _up(
        tmp_path,
        "--mode",
        "lockstep",
        "--plant",
        "driver",
        "--duration",
        "1.0",
        "--setpoint",
        "0.5",
        "--runs-dir",
        str(tmp_path / "runs"),
        "--report",
        "--quiet",
        timeout=180.0,
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    out = proc.stdout
    assert "ground-truth step metrics: none" in out
    # no --gains: the controller's declared defaults (the thesis' GA gains), named in the log
    assert "kp=17.9569 kd=3.9904 kf=1.2505" in proc.stderr, proc.stderr
    assert "measured (encoder + strain gauge, from the bag):" in out
    assert "Settling time (2 %)" in out and "Fitness eq. 4.2" in out
    assert list((tmp_path / "runs").glob("*/plot.png"))
    # the driver runs the graph's preset (config/graph.yaml's /flexlink/**), not its schema's
    # default, the thesis' link1 with another encoder
    (params,) = (tmp_path / "runs").glob("*/overrides.yaml")
    graph = config_path("graph.yaml")
    assert params_for([graph, params], "driver")["preset"] == "quanser_stage2"
    assert params_for([graph], "plant")["preset"] == "quanser_stage2"


@pytest.mark.parametrize("own_profile", [False, True], ids=["default", "users-own"])
def test_flexlink_up_gives_every_node_the_graph_middleware_profile(
    tmp_path: Path, own_profile: bool
) -> None:
    """The children get config/fastdds.xml unless the user chose a Fast DDS profile file."""
    env = {k: v for k, v in os.environ.items() if not k.endswith("_DEFAULT_PROFILES_FILE")}
    want = str(config_path("fastdds.xml"))
    if own_profile:
        mine = tmp_path / "mine.xml"
        mine.write_text(
            '<?xml version="1.0" encoding="UTF-8" ?>'
            '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"/>'
        )
        env["FASTRTPS_DEFAULT_PROFILES_FILE"] = want = str(mine)
    proc = subprocess.Popen(
        [sys.executable, "-m", "flexlink_bringup.cli", "up", "--forever", "--no-record",
         "--quiet"],
        cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 30.0
        kids: list[psutil.Process] = []
        while len(kids) < 3 and time.monotonic() < deadline:
            kids = psutil.Process(proc.pid).children(recursive=True)
            time.sleep(0.1)
        assert len(kids) >= 3, "flexlink up did not start plant, amplifier and controller"
        seen = {Path(k.cmdline()[1]).name: k.environ().get("FASTRTPS_DEFAULT_PROFILES_FILE")
                for k in kids}  # fmt: skip
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    assert seen == dict.fromkeys(("plant", "amplifier", "controller"), want)
