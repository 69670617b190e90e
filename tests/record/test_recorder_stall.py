"""A recorder that the machine deschedules mid-episode still records every tick of a lockstep run.

On a loaded 2-core VM the recorder process can be off the CPU for tens of milliseconds while a
lockstep graph sends it 7-8 messages per tick at 2-3x real time. With Fast DDS's default
shared-memory queue (512 messages per receive port) a block of ticks went missing on every
topic, before any reader queue (docs/recording.md, "Known limits"). ``flexlink up`` runs the
graph with the transport profile ``config/fastdds.xml``. Here the recorder is stopped with
SIGSTOP for ``STALL_S`` in the middle of a real ``flexlink up`` lockstep episode.

Without the profile the short stall loses 150-300 ticks on this machine (measured with
``FASTRTPS_DEFAULT_PROFILES_FILE`` pointing at an empty profile file). A long stall loses ticks
with the profile too, and then the bag says exactly how many (the recorder's count of messages
the middleware lost; it fails when the recorder's message-lost events never run). With the old
``queue_depth`` of 1000 one 1.0 s stall also left 18-51 missed ticks uncounted on three topics
(replaced in a full reader queue after the recorder resumed); that depends on how fast the
recorder drains after SIGCONT, and this test does not reliably catch it.
"""

from __future__ import annotations

import signal
import subprocess
import threading
import time
from pathlib import Path
from typing import Any

import psutil
import pytest
from flexlink_record.info import TopicStats, bag_info
from record_support import lockstep_up_graph

pytestmark = [pytest.mark.graph, pytest.mark.slow]

ROOT = Path(__file__).resolve().parents[2]
STALL_AFTER_S = 0.3  # after the episode's start [s]
PER_TICK = ("encoder", "strain_gauge", "ground_truth", "motor_voltage", "motor_drive")


def _recorder_process(up: subprocess.Popen[str]) -> psutil.Process:
    children = psutil.Process(up.pid).children(recursive=True)
    found = [p for p in children if Path(p.cmdline()[1]).name == "recorder"]
    assert len(found) == 1, [p.cmdline() for p in children]
    return found[0]


def _stalled_episode(
    tmp_path: Path, rclpy_context: Any, duration_s: float, stall_s: float
) -> dict[str, TopicStats]:
    """Run a ``flexlink up`` lockstep episode, the recorder stopped for ``stall_s`` inside it."""
    stalled: dict[str, float] = {}
    gains = ROOT / "config" / "gains" / "thesis_ga.yaml"
    # Two seconds to match: under two CPU hogs one run matched motor_voltage and motor_drive only
    # after > 1.3 s (recorded from tick ~1760 on).
    with lockstep_up_graph(tmp_path, rclpy_context, gains, settle_s=2.0) as graph:
        recorder = _recorder_process(graph.up)

        def stall() -> None:
            time.sleep(STALL_AFTER_S)
            recorder.send_signal(signal.SIGSTOP)
            stalled["stop"] = time.monotonic()
            try:
                time.sleep(stall_s)
            finally:
                recorder.send_signal(signal.SIGCONT)
                stalled["cont"] = time.monotonic()

        staller = threading.Thread(target=stall)
        staller.start()
        try:
            result = graph.client.episode(graph.executor, setpoint_rad=0.5, duration_s=duration_s)
            episode_end = time.monotonic()
        finally:
            staller.join()
        assert result.success, result.message
    # the stall happened inside the episode, or the test proves nothing
    assert stalled["cont"] < episode_end, (stalled, episode_end)
    (run_dir,) = [p for p in graph.runs_dir.iterdir() if p.is_dir()]
    return {t.name: t for t in bag_info(run_dir / "bag").topics}


def _table(info: dict[str, TopicStats]) -> str:
    return "\n".join(
        f"{t.name}: {t.count} messages, {t.missed_ticks} missed, {t.lost_in_middleware} lost, "
        f"{t.unrecorded_start_ticks} before the recording began"
        for t in info.values()
    )


def test_a_recorder_stopped_mid_episode_misses_no_tick(tmp_path: Path, rclpy_context: Any) -> None:
    duration_s = 3.0
    info = _stalled_episode(tmp_path, rclpy_context, duration_s, stall_s=0.15)  # ~400 ticks
    ticks = round(duration_s * 1000)
    for topic in PER_TICK:
        stats = info[f"/flexlink/{topic}"]
        assert stats.missed_ticks == 0, _table(info)
        assert stats.count - stats.duplicate_ticks == ticks, _table(info)
        assert stats.lost_in_middleware == 0, _table(info)
    assert info["/clock"].count >= ticks, _table(info)


def test_a_long_stall_loses_ticks_and_the_bag_counts_every_one(
    tmp_path: Path, rclpy_context: Any
) -> None:
    # 2 s: more than the profile's 8192-message port queue holds (8 messages per tick) even when
    # a loaded machine slows the lockstep graph to 0.6x real time
    info = _stalled_episode(tmp_path, rclpy_context, duration_s=10.0, stall_s=2.0)
    if info["/flexlink/encoder"].missed_ticks == 0:
        # a loaded machine ran the graph too slowly to overflow the queue in 2 s: nothing was
        # lost, so there is nothing to count (a longer stall is no cure: a recorder stopped for
        # ~5 s recorded nothing after it resumed, a Fast DDS shared-memory matter not handled)
        pytest.skip(f"the 2 s stall lost no tick (graph slowed by load):\n{_table(info)}")
    for topic in PER_TICK:
        stats = info[f"/flexlink/{topic}"]
        assert stats.unrecorded_start_ticks == 0, _table(info)  # matched before the episode
        assert stats.lost_in_middleware == stats.missed_ticks, _table(info)
