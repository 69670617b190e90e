"""Every node exits within 2 s of SIGINT or SIGTERM, also mid-episode; no orphans are left.

(An rclpy executor that swallows SIGTERM leaves orphans behind a launcher; run_nodes checks a
flag between ``spin_once`` calls and the plant's episode loops check it every tick.)
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
from flexlink_bringup.launcher import Launcher, LaunchError, ProcessSpec
from graph_harness import PROBE_QOS, ROOT, node_log, start_graph

from flexlink_msgs.msg import EncoderReading
from flexlink_msgs.srv import RunEpisode

pytestmark = pytest.mark.graph


def _wait_exit(proc: subprocess.Popen[bytes], timeout_s: float) -> float:
    t0 = time.monotonic()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return float("inf")
    return time.monotonic() - t0


@pytest.mark.parametrize(
    ("mode", "sig", "composed"),
    [
        ("realtime", signal.SIGTERM, False),
        ("lockstep", signal.SIGINT, False),
        ("lockstep", signal.SIGTERM, True),
    ],
    ids=["realtime-SIGTERM", "lockstep-SIGINT", "composed-lockstep-SIGTERM"],
)
def test_every_node_exits_within_2_s_of_a_signal_during_an_episode(
    tmp_path: Path, mode: str, sig: signal.Signals, composed: bool
) -> None:
    graph = start_graph(tmp_path, mode=mode, composed=composed)
    try:
        graph.client.reset(graph.executor, setpoint_rad=0.2, duration_s=0.0)
        graph.client.set_controller(graph.executor, theta_d=0.2)
        # An endless episode (duration 0): the plant is inside its tick loop when signalled.
        run = graph.client.graph.run_client.call_async(RunEpisode.Request(duration_s=0.0))
        ticks: list[int] = []

        def on_encoder(m: EncoderReading) -> None:
            ticks.append(m.tick)

        graph.node("shutdown_probe").create_subscription(
            EncoderReading, "encoder", on_encoder, PROBE_QOS
        )
        graph.spin_until(lambda: len(ticks) > 200, 30.0, "the episode to run")
        assert not run.done()
        procs = {name: c.proc for name, c in graph.launcher.children.items()}
        for proc in procs.values():
            os.killpg(proc.pid, sig)
        took = {name: _wait_exit(proc, 5.0) for name, proc in procs.items()}
        assert all(t < 2.0 for t in took.values()), (took, node_log(tmp_path)[-3000:])
        codes = {name: proc.returncode for name, proc in procs.items()}
        assert all(code == 0 for code in codes.values()), (codes, node_log(tmp_path)[-3000:])
    finally:
        graph.close()


def _descendants(pid: int) -> list[int]:
    try:
        return [p.pid for p in psutil.Process(pid).children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_flexlink_up_stops_every_child_on_a_signal(tmp_path: Path, sig: signal.Signals) -> None:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "flexlink_bringup.cli",
            "up",
            "--forever",
            "--no-record",
            "--mode",
            "lockstep",
            "--quiet",
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
    )
    try:
        deadline = time.monotonic() + 30.0
        kids: list[int] = []
        while time.monotonic() < deadline:
            kids = _descendants(proc.pid)
            if len(kids) >= 3:
                break
            time.sleep(0.1)
        assert len(kids) >= 3, "flexlink up did not start plant, amplifier and controller"
        time.sleep(1.0)  # let the children finish importing, so the signal hits a running node
        proc.send_signal(sig)
        took = _wait_exit(proc, 10.0)
        assert took < 3.0, f"flexlink up took {took:.1f} s to stop"
        alive = [
            k
            for k in kids
            if psutil.pid_exists(k) and psutil.Process(k).status() != psutil.STATUS_ZOMBIE
        ]
        assert not alive, f"orphans left: {alive}"
    finally:
        if proc.poll() is None:
            proc.kill()
        out = proc.communicate()[0].decode(errors="replace")
    assert "plant: started" in out, out


def test_a_child_that_ignores_sigint_and_sigterm_is_killed(tmp_path: Path) -> None:
    stubborn = (
        "-c",
        "import signal, time\n"
        "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
        "signal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
        "print('ready', flush=True)\n"
        "time.sleep(60)\n",
    )
    out = (tmp_path / "out.txt").open("wb")
    launcher = Launcher(
        [ProcessSpec("stubborn", "", sys.executable, stubborn)], stdout=out, grace_s=0.3
    )
    launcher.start()
    deadline = time.monotonic() + 10
    while b"ready" not in (tmp_path / "out.txt").read_bytes():
        assert time.monotonic() < deadline
        time.sleep(0.05)
    t0 = time.monotonic()
    codes = launcher.stop()
    assert codes["stubborn"] == -signal.SIGKILL
    assert time.monotonic() - t0 < 2.0


def test_missing_executables_optional_skipped_required_refused() -> None:
    lines: list[str] = []
    launcher = Launcher(
        [ProcessSpec("viewer", "flexlink_record", "no_such_viewer", optional=True)],
        log=lines.append,
    )
    launcher.start()
    assert launcher.skipped == ["viewer"] and not launcher.children
    assert "not installed" in lines[0]
    launcher.stop()
    with pytest.raises(LaunchError, match="no_such_node"):
        Launcher([ProcessSpec("x", "flexlink_sim", "no_such_node")]).start()
    assert (ROOT / "config" / "graph.yaml").exists()
