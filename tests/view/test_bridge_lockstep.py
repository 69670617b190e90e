"""The bridge during a real lockstep episode of the node graph (plant, amplifier, controller).

A WebSocket client subscribes ``ground_truth``, ``encoder`` and ``motor_voltage`` through the
bridge while :class:`flexlink_bringup.episode.EpisodeClient` runs a step; the CDR the client gets,
decoded with the advertised ``ros2msg`` schema, must equal what the plant published (as the
episode client received it over ROS), tick by tick, and arrive in order (a resent tick
byte-identical). The path is best effort, so losses are counted and printed, not bounded: the
delivered fraction is a rate (bench/graph.py).
"""

from __future__ import annotations

import asyncio
import math
import os
import subprocess
import sys
import threading
from collections.abc import Iterator
from typing import Any

import pytest
import websockets
from flexlink_bringup.episode import EpisodeClient, EpisodeResult, init_context, make_executor
from mcap_ros2._dynamic import generate_dynamic
from view_support import NS, SUBPROTOCOLS, FoxgloveClient, check_arrivals

pytestmark = [pytest.mark.graph, pytest.mark.slow]

WATCHED = ("ground_truth", "encoder", "motor_voltage")
DURATION_S = 1.0


@pytest.fixture
def lockstep_graph() -> Iterator[subprocess.Popen[bytes]]:
    """``flexlink up --mode lockstep --forever --no-record``: the graph without an episode."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "flexlink_bringup.cli", "up", "--mode", "lockstep", "--forever",
         "--no-record", "--quiet"],
        env=os.environ.copy(),
    )  # fmt: skip
    try:
        yield proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def run_episode(ready: threading.Event, out: list[Any]) -> None:
    context = init_context()
    client = EpisodeClient(name="view_test_client", context=context)
    executor = make_executor(context)
    executor.add_node(client)
    try:
        client.wait_for_graph(executor, timeout_s=60.0)
        ready.wait(60.0)  # the WebSocket client subscribed; wait for the bridge's subscriptions
        truth = f"{NS}/ground_truth"
        while client.count_subscribers(truth) < 2:  # the episode client's and the bridge's
            executor.spin_once(timeout_sec=0.05)
        out.append(client.episode(executor, setpoint_rad=0.3, duration_s=DURATION_S))
    except Exception as exc:
        out.append(exc)
    finally:
        executor.remove_node(client)
        client.destroy_node()
        context.try_shutdown()


async def watch(port: int, ready: threading.Event, done: threading.Event) -> FoxgloveClient:
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS) as ws:
        client = FoxgloveClient(ws)
        topics = [f"{NS}/{t}" for t in WATCHED]
        await client.until(lambda: all(client.channel_of(t) for t in topics), timeout_s=60)
        await client.pump(0.3)  # the SDK may refuse a subscribe sent the instant it advertises
        await client.send({
            "op": "subscribe",
            "subscriptions": [
                {"id": i, "channelId": client.channel_id(t)}
                for i, t in enumerate(topics)
            ],
        })  # fmt: skip
        ready.set()
        while not done.is_set():
            await client.pump(0.1)
        await client.pump(0.5)  # the last messages in flight
        return client


def test_bridge_forwards_a_lockstep_episode_unchanged(
    lockstep_graph: subprocess.Popen[bytes], bridge: tuple[int, Any]
) -> None:
    port, _proc = bridge
    ready, done = threading.Event(), threading.Event()
    out: list[Any] = []

    def episode() -> None:
        try:
            run_episode(ready, out)
        finally:
            done.set()

    worker = threading.Thread(target=episode, daemon=True)
    worker.start()
    client = asyncio.run(watch(port, ready, done))
    worker.join(timeout=60)
    assert out, "episode thread produced nothing"
    if isinstance(out[0], Exception):
        raise out[0]
    result: EpisodeResult = out[0]
    assert result.success, result.message
    n = int(result.ticks)
    assert n == round(DURATION_S * 1000)

    topics = [f"{NS}/{t}" for t in WATCHED]
    decoded: dict[str, dict[int, Any]] = {t: {} for t in topics}
    arrived: dict[str, list[tuple[int, bytes]]] = {t: [] for t in topics}  # in arrival order
    for sub_id, _log_time, payload in client.messages:
        channel = client.channel_of(topics[sub_id])
        assert channel is not None and channel["schemaEncoding"] == "ros2msg"
        decode = generate_dynamic(channel["schemaName"], channel["schema"])[channel["schemaName"]]
        msg = decode(payload)
        decoded[topics[sub_id]][int(msg.tick)] = msg
        arrived[topics[sub_id]].append((int(msg.tick), payload))
    # Best effort end to end (the bridge's subscriptions and its per-client buffer drop rather
    # than hold up the graph): what arrives must be what was published, in order, and the
    # losses are counted here; how much arrives on a loaded machine is a rate, measured by
    # bench/graph.py (multi_process_bridge: bridge_delivered_fraction), not asserted.
    counts = {topic: check_arrivals(topic, a, n) for topic, a in arrived.items()}
    print(f"bridge: of {n} ticks per topic (lost, repeats received): {counts}")
    reference = {
        int(t): (h, p, y)
        for t, h, p, y in zip(
            result.tick, result.hub_angle_rad, result.tip_position_m, result.tip_deflection_m,
            strict=True,
        )
    }  # fmt: skip
    truth = decoded[f"{NS}/ground_truth"]
    common = sorted(set(reference) & set(truth))
    assert common, "no tick reached both the episode client and the bridge's client"
    for tick in common:  # the same float64 values, bit for bit (CDR copies them)
        msg = truth[tick]
        assert (msg.hub_angle_rad, msg.tip_position_m, msg.tip_deflection_m) == reference[tick]
    # The encoder readings are the ground truth's hub angle, quantized: within one count.
    for tick, enc in decoded[f"{NS}/encoder"].items():
        if tick in truth:
            count = 2.0 * math.pi / enc.counts_per_rev
            assert abs(enc.angle_rad - truth[tick].hub_angle_rad) <= count * (1 + 1e-9), tick
    # The hub moved towards the setpoint and the controller drove it: real physics went through.
    assert max(result.hub_angle_rad) > 0.1
    assert any(m.voltage_v != 0.0 for m in decoded[f"{NS}/motor_voltage"].values())
