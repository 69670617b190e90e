"""The Foxglove bridge: a real bridge process, a real rclpy publisher, a real WebSocket client.

The client decodes the CDR it receives with ``mcap_ros2`` from the schema the bridge advertised
and must get back exactly the values the publisher sent, tick by tick.
"""

from __future__ import annotations

import asyncio
import os
import subprocess
import time
from typing import Any

import pytest
import websockets
from flexlink_record.foxglove_bridge import (
    BridgeError,
    FoxgloveWatcher,
    parameter_name,
    split_parameter_name,
    to_foxglove_parameter,
)
from flexlink_record.foxglove_bridge_node import subscription_qos
from mcap_ros2._dynamic import generate_dynamic
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from view_support import (
    NS,
    SUBPROTOCOLS,
    FakePlant,
    FoxgloveClient,
    bridge_executable,
    check_arrivals,
    deflection_value,
    encoder_value,
    free_port,
    voltage_value,
)

pytestmark = pytest.mark.graph

N_TICKS = 200


def wait_for(predicate: Any, timeout_s: float = 20.0) -> None:
    end = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > end:
            raise TimeoutError("condition not met in time")
        time.sleep(0.01)


TOPICS = {
    f"{NS}/encoder": ("flexlink_msgs/msg/EncoderReading", "encoder"),
    f"{NS}/strain_gauge": ("flexlink_msgs/msg/StrainGaugeReading", "strain"),
    f"{NS}/ground_truth": ("flexlink_msgs/msg/PlantGroundTruth", "truth"),
    f"{NS}/motor_voltage": ("flexlink_msgs/msg/MotorCommand", "command"),
}


async def _episode(port: int, plant: FakePlant) -> tuple[FoxgloveClient, dict[int, str]]:
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS) as ws:
        assert ws.subprotocol in SUBPROTOCOLS
        client = FoxgloveClient(ws)
        await client.until(lambda: all(client.channel_of(t) for t in TOPICS))
        await client.pump(0.3)  # the SDK may refuse a subscribe sent the instant it advertises
        # Lazy: no ROS subscription before a client subscribes (no cost for unwatched topics).
        assert plant.encoder.get_subscription_count() == 0
        subs: dict[int, str] = {}
        for i, topic in enumerate(TOPICS, start=1):
            channel = client.channel_of(topic)
            assert channel is not None
            assert channel["encoding"] == "cdr"
            assert channel["schemaEncoding"] == "ros2msg"
            assert channel["schemaName"] == TOPICS[topic][0]
            subs[i] = topic
        await client.send(
            {
                "op": "subscribe",
                "subscriptions": [
                    {"id": i, "channelId": client.channel_id(t)} for i, t in subs.items()
                ],
            }
        )
        for attr in ("encoder", "strain", "truth", "command"):
            pub = getattr(plant, attr)
            await client.until(lambda pub=pub: pub.get_subscription_count() >= 1)
        for j in range(N_TICKS):  # one episode: ticks 0..N-1 at ~500 Hz
            plant.publish_tick(j)
            await client.pump(0.002)
        # best effort: the last ticks may be lost too, so wait until 1 s passes without a message
        last, quiet_from, end = -1, time.monotonic(), time.monotonic() + 20.0
        while time.monotonic() - quiet_from < 1.0 and time.monotonic() < end:
            await client.pump(0.1)
            if len(client.messages) != last:
                last, quiet_from = len(client.messages), time.monotonic()
        # Unsubscribing removes the ROS subscription again.
        await client.send({"op": "unsubscribe", "subscriptionIds": list(subs)})
        await client.until(lambda: plant.encoder.get_subscription_count() == 0)
        return client, subs


def test_cdr_messages_arrive_unchanged_and_decode_to_the_published_values(
    bridge: tuple[int, Any], plant: FakePlant
) -> None:
    port, _proc = bridge
    client, subs = asyncio.run(_episode(port, plant))
    decoders = {}
    for topic in TOPICS:
        channel = client.channel_of(topic)
        assert channel is not None
        decoders[topic] = generate_dynamic(channel["schemaName"], channel["schema"])[
            channel["schemaName"]
        ]
    by_topic: dict[str, dict[int, Any]] = {t: {} for t in TOPICS}
    arrived: dict[str, list[tuple[int, bytes]]] = {t: [] for t in TOPICS}
    for sub_id, log_time, payload in client.messages:
        msg = decoders[subs[sub_id]](payload)
        by_topic[subs[sub_id]][msg.tick] = msg
        arrived[subs[sub_id]].append((int(msg.tick), payload))
        assert log_time > 0
    # Best effort (sensor QoS, the bridge's bounded client buffer): every message that arrives
    # is the published one, in order; losses are counted, not bounded (a rate: bench/graph.py).
    counts = {topic: check_arrivals(topic, a, N_TICKS) for topic, a in arrived.items()}
    print(f"bridge: of {N_TICKS} ticks per topic (lost, repeats received): {counts}")
    for j, enc in by_topic[f"{NS}/encoder"].items():
        assert enc.angle_rad == encoder_value(j)
        assert enc.counts == 3 * j and enc.counts_per_rev == 4096
        assert enc.header.frame_id == "hub"
        assert enc.header.stamp.sec * 1_000_000_000 + enc.header.stamp.nanosec == j * 1_000_000
    for j, sg in by_topic[f"{NS}/strain_gauge"].items():
        assert sg.tip_deflection_m == deflection_value(j)
        assert sg.bridge_voltage_v == 0.5
    for j, gt in by_topic[f"{NS}/ground_truth"].items():
        assert gt.model == "amm"
        assert list(gt.coordinates) == [deflection_value(j), 0.25 * j]
        assert gt.tip_position_m == 0.9 * encoder_value(j) + deflection_value(j)
    for j, cmd in by_topic[f"{NS}/motor_voltage"].items():
        assert cmd.voltage_v == voltage_value(j)


async def _parameters(port: int, plant: FakePlant) -> tuple[dict[str, Any], dict[str, Any]]:
    async with websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS) as ws:
        client = FoxgloveClient(ws)
        await client.until(lambda: any(op.get("op") == "serverInfo" for op in client.json_ops))
        info = next(op for op in client.json_ops if op.get("op") == "serverInfo")
        assert "parameters" in info["capabilities"]

        def reply(request_id: str) -> dict[str, Any] | None:
            return next((op for op in client.json_ops if op.get("id") == request_id), None)

        # The bridge discovers the node through the graph; ask until its parameters show up.
        # Until it has discovered the node's parameter services it answers at once with none, so
        # this waits on a deadline (a loaded CI run needed more than 50 quick tries: ~6 s).
        got: dict[str, Any] = {}
        deadline = time.monotonic() + 60.0
        attempt = 0
        while time.monotonic() < deadline:
            attempt += 1
            rid = f"get{attempt}"
            await client.send({"op": "getParameters", "parameterNames": [], "id": rid})
            await client.until(lambda rid=rid: reply(rid) is not None)
            got = {p["name"]: p for p in reply(rid)["parameters"]}  # type: ignore[index]
            if "/flexlink/plant.kp" in got:
                break
            await client.pump(0.1)
        await client.send(
            {
                "op": "setParameters",
                "parameters": [{"name": "/flexlink/plant.kp", "value": 4.0, "type": "float64"}],
                "id": "set1",
            }
        )
        await client.until(lambda: reply("set1") is not None, timeout_s=10)
        after = {p["name"]: p for p in reply("set1")["parameters"]}  # type: ignore[index]
        return got, after


def test_node_parameters_are_visible_and_settable(
    bridge: tuple[int, Any], plant: FakePlant
) -> None:
    port, _proc = bridge
    got, after = asyncio.run(_parameters(port, plant))
    # (on a failure: every parameter the bridge did return, e.g. another /flexlink/plant's)
    assert "/flexlink/plant.kp" in got, sorted(got)
    assert got["/flexlink/plant.kp"]["value"] == 2.5
    assert got["/flexlink/plant.model"]["value"] == "amm"
    assert after["/flexlink/plant.kp"]["value"] == 4.0
    wait_for(lambda: plant.get_parameter("kp").value == 4.0, timeout_s=5)
    assert isinstance(plant.get_parameter("kp").value, float)


def test_bridge_stops_cleanly_on_sigterm(bridge: tuple[int, Any]) -> None:
    _port, proc = bridge
    proc.terminate()
    assert proc.wait(timeout=10) == 0


def test_parameter_names_round_trip() -> None:
    assert parameter_name("/flexlink/controller", "kp") == "/flexlink/controller.kp"
    assert split_parameter_name("/flexlink/controller.kp") == ("/flexlink/controller", "kp")
    assert split_parameter_name("/a/b.c.d") == ("/a/b", "c.d")
    for bad in ("kp", "/flexlink/controller", "/flexlink/controller.", "/flexlink/.kp"):
        with pytest.raises(BridgeError, match="is not"):
            split_parameter_name(bad)


def test_parameters_keep_their_ros_types() -> None:
    assert to_foxglove_parameter("/n.f", 2.0).get_value() == 2.0
    assert to_foxglove_parameter("/n.f", 2.0).type is not None  # float64 hint, not an integer
    assert to_foxglove_parameter("/n.i", 2).type is None
    assert to_foxglove_parameter("/n.l", [1.0, 2.0]).get_value() == [1.0, 2.0]
    with pytest.raises(BridgeError, match="object"):
        to_foxglove_parameter("/n.o", object())


def test_subscription_qos_matches_every_publisher() -> None:
    latched = subscription_qos([True], [True])
    assert latched.reliability == ReliabilityPolicy.RELIABLE
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL
    for reliable, transient in (
        ([False], [False]),
        ([True, False], [True, True]),
        ([True], [False]),
    ):
        qos = subscription_qos(reliable, transient)
        assert qos.reliability == ReliabilityPolicy.BEST_EFFORT
        assert qos.durability == DurabilityPolicy.VOLATILE


def test_bridge_threads_yield_to_the_graph(bridge: tuple[int, Any]) -> None:
    _port, proc = bridge

    def nice_values() -> list[int]:
        tids = [int(t) for t in os.listdir(f"/proc/{proc.pid}/task")]
        return [os.getpriority(os.PRIO_PROCESS, tid) for tid in tids]

    wait_for(lambda: min(nice_values()) >= 10, timeout_s=10)
    assert len(nice_values()) > 1  # DDS, executor and WebSocket threads, all of them


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["-p", "port:=70000"], "port"),
        (["-p", "message_backlog:=0"], "message_backlog"),
    ],
)
def test_bad_parameters_exit_2_naming_the_value(extra: list[str], message: str) -> None:
    proc = subprocess.run(
        [str(bridge_executable()), "--ros-args", *extra],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert message in proc.stderr and "Traceback" not in proc.stderr


def test_a_taken_port_exits_2_naming_it(bridge: tuple[int, Any]) -> None:
    port, _proc = bridge
    proc = subprocess.run(
        [str(bridge_executable()), "--ros-args", "-p", f"port:={port}"],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert f"127.0.0.1:{port}" in proc.stderr and "Traceback" not in proc.stderr


def test_watcher_subscribes_like_the_app_and_counts(
    bridge: tuple[int, Any], plant: FakePlant
) -> None:
    port, _proc = bridge
    with FoxgloveWatcher(port, topic_prefixes=(f"{NS}/",)) as watcher:
        wait_for(lambda: plant.encoder.get_subscription_count() >= 1)
        wait_for(lambda: plant.drive.get_subscription_count() >= 1)
        for j in range(50):
            plant.publish_tick(j)
            time.sleep(0.002)
        wait_for(lambda: watcher.per_topic.get(f"{NS}/encoder", 0) >= 45, timeout_s=10)
        assert watcher.payload_bytes > 0
        assert set(watcher.per_topic) <= {
            f"{NS}/{t}"
            for t in (
                "encoder",
                "strain_gauge",
                "ground_truth",
                "motor_voltage",
                "motor_drive",
                "setpoint",
            )
        }
    wait_for(lambda: plant.encoder.get_subscription_count() == 0)  # disconnected: no cost


def test_watcher_without_a_server_times_out_naming_the_url() -> None:
    with (
        pytest.raises(TimeoutError, match=r"ws://127.0.0.1:\d+"),
        FoxgloveWatcher(free_port(), connect_timeout_s=0.5),
    ):
        pass
