"""Issue 21, reproductions 2 and 3: an episode with a fault ends FAILED, a normal one logs no error.

Real processes (``flexlink up``); the fault is provoked from outside: the controller process is
stopped (SIGSTOP) for 0.5 s in the middle of a realtime episode, so the amplifier's watchdog cuts
the drive, as it did when a live plot starved the graph. The rules of :func:`episode_faults`
(limit switch, saturation held, late ticks, another graph's drives) are checked on results
built by hand.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import psutil
import pytest
import rclpy
from flexlink_bringup.episode import (
    EpisodeResult,
    FaultBounds,
    episode_faults,
    init_context,
    saturation_runs,
)
from flexlink_sim.tick import stamp_ns
from graph_harness import GA_GAINS
from rclpy.executors import SingleThreadedExecutor

from flexlink_msgs.msg import MotorDrive, PlantGroundTruth
from flexlink_ros import SENSOR_QOS


def _result(**kw: object) -> EpisodeResult:
    base: dict[str, object] = {
        "success": True,
        "message": "{}",
        "stats": {"mode": "realtime", "limit_hits": 0, "other_graph_drives": 0},
        "ticks": 2000,
        "late_ticks": 10,
        "wall_time_s": 2.0,
        "tick": np.zeros(0, dtype=np.int64),
        "time_s": np.zeros(0),
        "hub_angle_rad": np.zeros(0),
        "tip_position_m": np.zeros(0),
        "tip_deflection_m": np.zeros(0),
        "setpoint_rad": 0.5,
        "tip_target_m": 0.11,
    }
    base.update(kw)
    return EpisodeResult(**base)  # type: ignore[arg-type]


def test_a_clean_result_has_no_fault() -> None:
    assert episode_faults(_result()) == []


@pytest.mark.parametrize(
    ("kw", "named"),
    [
        ({"faults": ["watchdog: no motor_voltage for more than 0.01 s"]}, "amplifier: watchdog"),
        ({"stats": {"mode": "realtime", "limit_hits": 1, "limit_ticks": 40}}, "limit switch hit"),
        ({"late_ticks": 2984, "ticks": 3000}, "2984 of 3000 ticks late"),
        ({"stats": {"mode": "realtime", "other_graph_drives": 12}}, "another graph's amplifier"),
        ({"longest_saturation_s": 0.8, "saturated_ticks": 800}, "saturated for 0.800 s"),
        ({"success": False, "stats": {"reason": "no motor_drive for tick 7"}}, "tick 7"),
    ],
)
def test_each_fault_is_named(kw: dict[str, object], named: str) -> None:
    faults = episode_faults(_result(**kw))
    assert len(faults) == 1 and named in faults[0], faults


def test_late_ticks_count_in_realtime_only_and_bounds_are_settable() -> None:
    lockstep = _result(late_ticks=2000, stats={"mode": "lockstep"})
    assert episode_faults(lockstep) == []
    late = _result(late_ticks=600)
    assert episode_faults(late, FaultBounds(max_late_fraction=0.5)) == []
    assert episode_faults(late, FaultBounds(max_late_fraction=0.25))


def test_saturation_runs_are_counted_by_tick() -> None:
    drives = {t: 100 <= t < 350 for t in range(1000)} | {1000: True, 1002: True}
    assert saturation_runs(drives) == (252, 250)  # 100..349, 1000 and 1002 (1001 not received)
    assert saturation_runs({}) == (0, 0)


# ---------------------------------------------------------------------------- real processes


def _up(*args: str, cwd: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "flexlink_bringup.cli", "up", *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _child(proc: subprocess.Popen[str], name: str, timeout: float = 60.0) -> psutil.Process:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for kid in psutil.Process(proc.pid).children(recursive=True):
            try:
                if Path(kid.cmdline()[1]).name == name:
                    return kid
            except (psutil.Error, IndexError):
                continue
        time.sleep(0.1)
    raise AssertionError(f"no {name} process")


#: The realtime episode of the watchdog-trip test [s].
DURATION_S = 8


@pytest.mark.graph
def test_a_watchdog_trip_mid_episode_fails_the_episode(tmp_path: Path) -> None:
    """Reproduction 2: the watchdog cut the drive mid-episode, yet `episode: ok` and exit 0.

    The controller is stopped 1 s into the episode by the wall clock, the episode's start taken
    from the first ``ground_truth`` sample a probe receives (its stamp, the plant's wall clock,
    minus tick x 1 ms), and not before the probe saw a good drive (the amplifier's watchdog arms
    on the first command). Not the encoder: a probe on it is a matched encoder subscriber, with
    which the plant may start the episode before it has matched the controller (then the
    controller, not yet answering at 1 s, could not trip the watchdog: failed 1 run in 3).
    Before: a fixed sleep after "graph up" stopped it before the episode started on a loaded
    machine (the reset and run calls took over 1.5 s), and then waiting for the probe to receive
    tick 1000 stopped it after the episode had ended (the probe's receive queue delivers in
    order, seconds behind the graph when the test process is starved: CI). Either way the
    episode was rightly ok. Stopped for 0.5 s: 50 watchdog timeouts, however late the amplifier
    is served; the 8 s episode leaves the probe 6 s of lag.
    """
    context = init_context()
    probe = rclpy.create_node("honest_exit_probe", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe)
    starts: list[float] = []  # the episode's tick-0 wall time [s] from each reading

    def on_truth(m: PlantGroundTruth) -> None:
        starts.append(stamp_ns(m.header.stamp) * 1e-9 - int(m.tick) * 1e-3)

    probe.create_subscription(PlantGroundTruth, "/flexlink/ground_truth", on_truth, SENSOR_QOS)
    armed: list[float] = []  # wall time [s] of the first good drive seen: the watchdog is armed

    def on_drive(m: MotorDrive) -> None:
        if not armed and m.enabled and not m.fault and m.tick > 0:
            armed.append(time.time())

    probe.create_subscription(MotorDrive, "/flexlink/motor_drive", on_drive, SENSOR_QOS)
    try:
        proc = _up(
            "--mode", "realtime", "--duration", str(DURATION_S), "--gains", str(GA_GAINS),
            "--no-record",
            "--discovery-wait", "0.5", "--max-late-fraction", "1", "--max-saturation", "10",
            cwd=tmp_path,
        )  # fmt: skip
        controller = _child(proc, "controller")
        lines: list[str] = []

        def read() -> None:  # keeps the pipe from filling while the test waits
            assert proc.stderr is not None
            lines.extend(proc.stderr)

        reader = threading.Thread(target=read, daemon=True)
        reader.start()
        deadline = time.monotonic() + 120
        while not (starts and armed):  # the episode runs and the amplifier has served it
            assert time.monotonic() < deadline and proc.poll() is None, "".join(lines)
            executor.spin_once(timeout_sec=0.05)
        stop_at = max(starts[0] + 1.0, armed[0])  # 1 s into the episode, the watchdog armed
        time.sleep(max(0.0, stop_at - time.time()))
        late_s = time.time() - stop_at
        assert late_s < DURATION_S - 2.0, f"the probe saw the episode {late_s:.1f} s late"
        controller.send_signal(signal.SIGSTOP)
        time.sleep(0.5)
        controller.send_signal(signal.SIGCONT)
        out, _ = proc.communicate(timeout=120)
        reader.join(timeout=5)
        err = "".join(lines)
    finally:
        executor.shutdown(timeout_sec=1.0)
        probe.destroy_node()
        context.try_shutdown()
    assert proc.returncode == 1, out + err
    assert "episode: FAILED (" in out and "watchdog" in out.split("episode: FAILED (")[1], out
    assert "episode: ok" not in out
    assert "Traceback" not in err


@pytest.mark.graph
def test_a_normal_realtime_episode_logs_no_error(tmp_path: Path) -> None:
    """Reproduction 3: every normal realtime episode ended with a watchdog [ERROR] line.

    The end of the episode (its last tick, 999, answered) must log no error. On a machine so
    loaded that the graph itself falls behind, the watchdog may trip mid-episode (a real
    fault): then that is the only error, and the episode says FAILED.
    """
    proc = _up(
        "--mode", "realtime", "--duration", "1", "--gains", str(GA_GAINS), "--no-record",
        "--discovery-wait", "0.5", "--max-late-fraction", "1", "--max-saturation", "10",
        cwd=tmp_path,
    )  # fmt: skip
    out, err = proc.communicate(timeout=180)
    errors = [ln for ln in err.splitlines() if "[ERROR]" in ln]
    assert not any("after tick 999" in ln for ln in errors), err  # the end is no fault
    if errors:  # a trip mid-episode under heavy load: named, and the episode failed
        assert all("watchdog" in ln for ln in errors), err
        assert proc.returncode == 1 and "episode: FAILED (amplifier: watchdog" in out, out + err
    else:
        assert proc.returncode == 0, out + err
        assert "episode: ok" in out


@pytest.mark.graph
def test_a_limit_switch_hit_fails_the_episode(tmp_path: Path) -> None:
    """A step that drives the hub into the high limit switch (1.57 rad, link1) is a fault."""
    gains = tmp_path / "stiff.yaml"
    gains.write_text("/flexlink/controller:\n  ros__parameters: {kp: 100.0, kd: 0.0, kf: 0.0}\n")
    proc = _up(
        "--mode", "lockstep", "--duration", "1.5", "--initial", "1.2", "--setpoint", "1.55",
        "--preset", "link1", "--gains", str(gains), "--no-record", "--discovery-wait", "0.5",
        "--max-saturation", "10", cwd=tmp_path,
    )  # fmt: skip
    out, err = proc.communicate(timeout=180)
    assert proc.returncode == 1, out + err
    assert "episode: FAILED (" in out and "limit switch hit" in out, out
