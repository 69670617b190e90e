"""A recorder that the machine deschedules mid-episode still records every tick of a lockstep run.

On a loaded 2-core VM the recorder process can be off the CPU for tens of milliseconds while a
lockstep graph sends it 7-8 messages per tick at 2-3x real time. With Fast DDS's default
shared-memory queue (512 messages per receive port) a block of ticks went missing on every
topic, before any reader queue (docs/recording.md, "Known limits"). ``flexlink up`` runs the
graph with the transport profile ``config/fastdds.xml``. Here the recorder is stopped with
SIGSTOP for ``STALL_S`` in the middle of a real ``flexlink up`` lockstep episode.

Without the profile this test loses 150-300 ticks on this machine (measured with
``FASTRTPS_DEFAULT_PROFILES_FILE`` pointing at an empty profile file).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import psutil
import pytest
from conftest import executable
from flexlink_bringup.episode import EpisodeClient
from flexlink_record.info import bag_info
from rclpy.executors import SingleThreadedExecutor

pytestmark = [pytest.mark.graph, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
DURATION_S = 3.0
STALL_AFTER_S = 0.3  # after the episode's start [s]
STALL_S = 0.15  # ~400 ticks at 2.6x real time: 3000 messages for the recorder


def _recorder_process(up: subprocess.Popen[str]) -> psutil.Process:
    children = psutil.Process(up.pid).children(recursive=True)
    found = [p for p in children if Path(p.cmdline()[1]).name == "recorder"]
    assert len(found) == 1, [p.cmdline() for p in children]
    return found[0]


def test_a_recorder_stopped_mid_episode_misses_no_tick(tmp_path: Path, rclpy_context: Any) -> None:
    cli = executable("flexlink_bringup", "flexlink")
    up = subprocess.Popen(
        [sys.executable, cli, "up", "--mode", "lockstep", "--gains",
         str(ROOT / "config" / "gains" / "thesis_ga.yaml"), "--runs-dir", str(tmp_path / "runs"),
         "--forever", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    client = EpisodeClient(context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(client)
    stalled: dict[str, float] = {}
    try:
        client.wait_for_graph(executor, timeout_s=120.0, need_recorder=True)
        end = time.monotonic() + 1.0  # the recorder's new subscriptions match on its side too
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        recorder = _recorder_process(up)

        def stall() -> None:
            time.sleep(STALL_AFTER_S)
            recorder.send_signal(signal.SIGSTOP)
            stalled["stop"] = time.monotonic()
            try:
                time.sleep(STALL_S)
            finally:
                recorder.send_signal(signal.SIGCONT)
                stalled["cont"] = time.monotonic()

        staller = threading.Thread(target=stall)
        staller.start()
        try:
            result = client.episode(executor, setpoint_rad=0.5, duration_s=DURATION_S)
            episode_end = time.monotonic()
        finally:
            staller.join()
        assert result.success, result.message
    finally:
        executor.remove_node(client)
        client.destroy_node()
        up.send_signal(signal.SIGINT)
        out, _ = up.communicate(timeout=60)
    assert up.returncode in (0, 130), out[-3000:]
    # the stall happened inside the episode, or this test proves nothing
    assert stalled["cont"] < episode_end, (stalled, episode_end)
    (run_dir,) = [p for p in (tmp_path / "runs").iterdir() if p.is_dir()]
    info = {t.name: t for t in bag_info(run_dir / "bag").topics}
    ticks = round(DURATION_S * 1000)
    losses = "\n".join(
        f"{t.name}: {t.count} messages, {t.missed_ticks} missed" for t in info.values()
    )
    for topic in ("encoder", "strain_gauge", "ground_truth", "motor_voltage", "motor_drive"):
        stats = info[f"/flexlink/{topic}"]
        assert stats.missed_ticks == 0 and stats.count - stats.duplicate_ticks == ticks, losses
    assert info["/clock"].count >= ticks, losses
