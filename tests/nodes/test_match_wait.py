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

import pytest
from flexlink_bringup.episode import EpisodeClient, init_context
from plant_harness import NAMESPACE, PlantProcess, Probe
from rclpy.executors import SingleThreadedExecutor

WARNING = "episode starts without"
MATCH_TIMEOUT_S = 1.0


@pytest.mark.graph
def test_an_episode_without_peers_waits_and_names_what_is_missing(tmp_path: Path) -> None:
    proc = PlantProcess(
        "flexlink_sim", "plant", {"mode": "realtime", "match_timeout_s": MATCH_TIMEOUT_S}, "plant"
    )
    proc.start(tmp_path)
    context = init_context()
    # collect=False: the client subscribes neither motor_drive nor ground_truth, and has no
    # encoder subscription: the plant has no peer for its ends
    client = EpisodeClient(name="match_wait_client", context=context, collect=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(client)
    try:
        client.reset(executor, setpoint_rad=0.1, duration_s=0.1, timeout_s=90.0)
        started = time.monotonic()
        result = client.run(executor, duration_s=0.1, timeout_s=60.0)
        took = time.monotonic() - started
    finally:
        executor.shutdown()
        client.destroy_node()
        context.try_shutdown()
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
