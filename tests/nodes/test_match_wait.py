"""An episode starts only once the plant's own ends have matched the graph (ArmNode.unmatched_ends).

The bug: ``flexlink up``'s episode client waited until *it* saw the controller's subscriptions,
but the plant had not yet discovered the controller; the realtime episode then ran its first
0.5-1.8 s with nobody answering (5 of 6 quiet runs). The plant now waits, at most
``match_timeout_s``, until a ``motor_drive`` publisher and an ``encoder`` subscriber have matched
it, as DDS counts them, and warns when it starts without them.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest
import rclpy
from plant_harness import NAMESPACE, PlantProcess, Probe
from rclpy.executors import SingleThreadedExecutor

from flexlink_msgs.srv import ResetEpisode, RunEpisode

WARNING = "episode starts without"
MATCH_TIMEOUT_S = 1.0


@pytest.mark.graph
def test_an_episode_without_peers_waits_and_names_what_is_missing(tmp_path: Path) -> None:
    proc = PlantProcess(
        "flexlink_sim", "plant", {"mode": "realtime", "match_timeout_s": MATCH_TIMEOUT_S}, "plant"
    )
    proc.start(tmp_path)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("match_wait_client", namespace=NAMESPACE, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    reset = node.create_client(ResetEpisode, f"{NAMESPACE}/plant/reset_episode")
    run = node.create_client(RunEpisode, f"{NAMESPACE}/plant/run_episode")

    def call(client: Any, request: Any, timeout_s: float) -> Any:
        future = client.call_async(request)
        deadline = time.monotonic() + timeout_s
        while not future.done():
            assert time.monotonic() < deadline, f"no answer\n{proc.log()}"
            executor.spin_once(timeout_sec=0.05)
        return future.result()

    try:
        deadline = time.monotonic() + 90
        while not (reset.service_is_ready() and run.service_is_ready()):
            assert time.monotonic() < deadline, f"no plant services\n{proc.log()}"
            executor.spin_once(timeout_sec=0.05)
        call(reset, ResetEpisode.Request(setpoint_rad=0.1, duration_s=0.1), 30)
        started = time.monotonic()
        result = call(run, RunEpisode.Request(duration_s=0.1), 60)
        took = time.monotonic() - started
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        code = proc.stop()
    log = proc.log()
    assert code == 0, log
    assert result.success, result.message
    assert took >= MATCH_TIMEOUT_S, f"the episode did not wait: {took:.3f} s"
    assert WARNING in log, log
    line = next(ln for ln in log.splitlines() if WARNING in ln)
    assert f"a publisher of {NAMESPACE}/motor_drive" in line, line
    assert f"a subscriber of {NAMESPACE}/encoder" in line, line


@pytest.mark.graph
def test_an_episode_with_its_peers_matched_starts_without_a_warning(tmp_path: Path) -> None:
    proc = PlantProcess("flexlink_sim", "plant", {"mode": "realtime"}, "plant")
    proc.start(tmp_path)
    probe = Probe("plant")
    try:
        probe.wait_ready(timeout_s=90.0)
        _, run, _ = probe.episode(lambda j: 0.0, duration_s=0.2)
    finally:
        probe.close()
        code = proc.stop()
    log = proc.log()
    assert code == 0, log
    assert run.success, run.message
    assert WARNING not in log, log
