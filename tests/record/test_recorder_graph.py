"""The recorder node in a real rclpy graph: counts, late topics, metadata, SIGINT, SIGKILL.

Also the middleware's losses: a recorder stopped with SIGSTOP under a burst loses messages in
Fast DDS's shared-memory transport, and counts and reports exactly those (message-lost events).
"""

from __future__ import annotations

import os
import re
import signal
import time
from pathlib import Path
from typing import Any

import pytest
import yaml
from flexlink_record.info import LOST_METADATA_NAME, bag_info, format_info, read_tick
from flexlink_record.reader import BagReader
from flexlink_record.recorder_node import LOST_WARNING_PERIOD_S, RecorderNode
from flexlink_record.recover import recover_bag
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from record_support import NS, spin_until
from rosbags.rosbag2 import Reader as RosbagsReader
from std_msgs.msg import String

from flexlink_msgs.msg import EncoderReading, MotorCommand, Setpoint, StrainGaugeReading
from flexlink_ros import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS

pytestmark = pytest.mark.graph


def _log(recorder: object) -> str:
    """The recorder's output so far (also after ``stop``, which closes the log file)."""
    return recorder.log_path.read_text(errors="replace")  # type: ignore[attr-defined]


def _start_recorder(start_node: object, tmp_path: Path, *params: str) -> Any:
    """A recorder of ``NS/*`` into ``tmp_path/bag`` that discovers fast and records no parameters;
    ``params``: more ``name:=value`` parameters."""
    extra = [arg for param in params for arg in ("-p", param)]
    return start_node(  # type: ignore[operator]
        "flexlink_record", "recorder",
        "-p", f"output_dir:={tmp_path}", "-p", "bag_name:=bag", "-p", "discovery_period_s:=0.1",
        "-p", "parameter_namespace:=''", "-p", f"include:=['{NS}/*']", *extra,
    )  # fmt: skip


def _deadline_publish(count: int, period_s: float, publish: object) -> list[float]:
    """Call ``publish(j)`` for j < count at a fixed period; return the wall times [s]."""
    times = []
    start = time.perf_counter()
    for j in range(count):
        target = start + j * period_s
        while time.perf_counter() < target:
            pass
        publish(j)  # type: ignore[operator]
        times.append(time.time())
    return times


def test_recorded_episode_has_every_message_and_the_run_metadata(
    tmp_path: Path, rclpy_context: object, start_node: object
) -> None:
    meta = tmp_path / "run.yaml"
    meta.write_text(yaml.safe_dump({"preset": {"name": "link1", "link": {"length_m": 0.22}},
                                    "gains": {"kp": 17.9569, "kd": 3.9904, "kf": 1.2505},
                                    "model": "amm"}))  # fmt: skip
    recorder = start_node(  # type: ignore[operator]
        "flexlink_record", "recorder",
        "-p", f"output_dir:={tmp_path}", "-p", "bag_name:=bag", "-p", "scenario:=graph test",
        "-p", f"run_metadata_file:={meta}", "-p", "discovery_period_s:=0.1",
        "-p", f"exclude:=['{NS}/ignored']", "-p", f"include:=['{NS}/*']",
        "-p", f"parameter_namespace:={NS}",
    )  # fmt: skip
    node = Node("plant_stub", namespace=NS, context=rclpy_context)  # type: ignore[arg-type]
    node.declare_parameter("kp", 17.9569)
    executor = SingleThreadedExecutor(context=rclpy_context)  # type: ignore[arg-type]
    executor.add_node(node)
    enc = node.create_publisher(EncoderReading, "encoder", SENSOR_QOS)
    sg = node.create_publisher(StrainGaugeReading, "strain_gauge", SENSOR_QOS)
    cmd = node.create_publisher(MotorCommand, "motor_voltage", COMMAND_QOS)
    sp = node.create_publisher(Setpoint, "setpoint", LATCHED_QOS)
    ignored = node.create_publisher(String, "ignored", 10)
    other = node.create_publisher(String, f"{NS}_other", 10)
    sp.publish(Setpoint(hub_angle_rad=0.5, tip_position_m=0.11))
    pubs = (enc, sg, cmd, sp)
    assert spin_until(node, executor, lambda: all(p.get_subscription_count() for p in pubs), 20.0)

    def tick(j: int) -> None:
        enc.publish(EncoderReading(tick=j, angle_rad=j * 1e-4))
        sg.publish(StrainGaugeReading(tick=j, tip_deflection_m=1e-5))
        cmd.publish(MotorCommand(tick=j, voltage_v=1.0))

    n = 1000
    _deadline_publish(n, 1e-3, tick)  # 1 kHz, one tick = 3 messages
    for _ in range(5):
        ignored.publish(String(data="no"))
        other.publish(String(data="no"))
    late = node.create_publisher(String, "late", 10)  # appears after the start
    assert spin_until(node, executor, lambda: late.get_subscription_count() > 0, 10.0)
    for k in range(7):
        late.publish(String(data=f"late {k}"))
    spin_until(node, executor, lambda: False, 1.0)  # serve the parameter services, let it drain
    assert recorder.stop(signal.SIGINT) == 0, _log(recorder)
    executor.remove_node(node)
    node.destroy_node()

    bag = tmp_path / "bag"
    with RosbagsReader(bag) as rosbag:  # rosbags reads metadata.yaml + MCAP
        counts = {c.topic: c.msgcount for c in rosbag.connections}
    assert counts[f"{NS}/encoder"] == n
    assert counts[f"{NS}/strain_gauge"] == n
    assert counts[f"{NS}/motor_voltage"] == n
    assert counts[f"{NS}/setpoint"] == 1
    assert counts[f"{NS}/late"] == 7
    assert f"{NS}/ignored" not in counts and f"{NS}_other" not in counts
    with (bag / "bag_0.mcap").open("rb") as stream:  # mcap + mcap_ros2 decode it
        mreader = make_reader(stream, decoder_factories=[DecoderFactory()])
        ticks = [m.tick for _, _, _, m in mreader.iter_decoded_messages([f"{NS}/encoder"])]
        assert sorted(ticks) == list(range(n))
    with BagReader(bag) as reader:
        run = reader.run_metadata()
        params = reader.metadata_records()["flexlink_parameters"]
        qos = reader.topics[f"{NS}/encoder"].offered_qos_profiles[0]
    assert run["gains"] == {"kp": 17.9569, "kd": 3.9904, "kf": 1.2505}
    assert run["model"] == "amm" and run["scenario"] == "graph test"
    assert run["recorder"]["chunk_duration_s"] == 0.5
    assert "flexlink_record" in run["software"]
    assert '"kp": 17.9569' in params[f"{NS}/plant_stub"]
    assert qos["reliability"] == "best_effort"
    assert (bag / "metadata.yaml").exists()
    # nothing lost, and the bag says so: a count of 0 for every recorded topic
    with BagReader(bag) as reader:
        lost = reader.metadata_records()[LOST_METADATA_NAME]
    assert lost == {topic: "0" for topic in counts}, lost
    info = bag_info(bag)
    assert info.lost_in_middleware == 0
    assert {t.name: t.lost_in_middleware for t in info.topics} == {t: 0 for t in counts}
    out = _log(recorder)
    assert "messages lost in the middleware: none" in out, out


def _killed_recording(
    tmp_path: Path,
    rclpy_context: object,
    start_node: object,
    chunk_s: float,
    count: int,
    quiet_s: float,
) -> tuple[list[float], float, list[int]]:
    """Record ``count`` encoder ticks at 1 kHz, wait ``quiet_s``, SIGKILL, recover.

    Returns the send times, the kill time (wall) and the ticks in the recovered bag, in order.
    """
    recorder = _start_recorder(start_node, tmp_path, f"chunk_duration_s:={chunk_s}")
    node = Node("killer", namespace=NS, context=rclpy_context)  # type: ignore[arg-type]
    executor = SingleThreadedExecutor(context=rclpy_context)  # type: ignore[arg-type]
    executor.add_node(node)
    enc = node.create_publisher(EncoderReading, "encoder", SENSOR_QOS)
    assert spin_until(node, executor, lambda: enc.get_subscription_count() > 0, 20.0)
    sent = _deadline_publish(count, 1e-3, lambda j: enc.publish(EncoderReading(tick=j)))
    time.sleep(quiet_s)
    t_kill = time.time()
    assert recorder.stop(signal.SIGKILL) == -signal.SIGKILL
    executor.remove_node(node)
    node.destroy_node()
    assert not (tmp_path / "bag" / "metadata.yaml").exists()
    result = recover_bag(tmp_path / "bag")
    with BagReader(result.output) as reader:
        ticks = [read_tick(m.data)[0] for m in reader.messages([f"{NS}/encoder"])]
    return sent, t_kill, ticks


def test_sigkill_then_recover_loses_at_most_the_last_chunk(
    tmp_path: Path, rclpy_context: object, start_node: object
) -> None:
    chunk_s = 0.2
    sent, t_kill, ticks = _killed_recording(tmp_path, rclpy_context, start_node, chunk_s, 1500, 0.0)
    assert ticks == list(range(len(ticks))), "a contiguous prefix, in order"
    # Bound: a chunk is closed once its oldest message is chunk_duration_s old (checked after
    # every drain, 20 ms); a SIGKILL keeps what was written (page cache).
    bound_s = chunk_s + 0.2
    must_have = sum(1 for t in sent if t < t_kill - bound_s)
    assert len(ticks) >= must_have, (len(ticks), must_have)
    assert must_have > 1000


def test_sigkill_after_the_messages_stopped_keeps_every_message(
    tmp_path: Path, rclpy_context: object, start_node: object
) -> None:
    """The open chunk also ages while nothing comes: it is closed without a further message."""
    chunk_s = 0.2
    quiet_s = chunk_s + 0.5  # nothing published: the chunk must still be closed by its age
    _, _, ticks = _killed_recording(tmp_path, rclpy_context, start_node, chunk_s, 300, quiet_s)
    assert ticks == list(range(300))


def test_recorder_refuses_an_unwritable_output_dir_at_start(start_node: object) -> None:
    recorder = start_node(  # type: ignore[operator]
        "flexlink_record", "recorder", "-p", "output_dir:=/proc/flexlink", "-p", "bag_name:=bag"
    )
    assert recorder.proc.wait(timeout=30) == 2
    out = recorder.output()
    assert "cannot create bag" in out and "/proc" in out, out


def test_recorder_refuses_an_existing_bag(tmp_path: Path, start_node: object) -> None:
    (tmp_path / "bag").mkdir()
    recorder = start_node(  # type: ignore[operator]
        "flexlink_record", "recorder", "-p", f"output_dir:={tmp_path}", "-p", "bag_name:=bag"
    )
    assert recorder.proc.wait(timeout=30) == 2
    assert "refusing to overwrite" in recorder.output()


#: The burst sent to a stopped recorder: more than a Fast DDS shared-memory port queue holds
#: (512 by default, 8192 with config/fastdds.xml) and more than its segment (512 KB / 4 MB).
BURST = 20000
WARMUP = 10  # sent and received before the stop: Fast DDS counts a loss from the gap after the
TRAILER = 20  # last message it received, up to the next one it receives: both are needed


def test_messages_lost_in_the_middleware_are_counted_and_reported(
    tmp_path: Path, rclpy_context: object, start_node: object
) -> None:
    """A stopped recorder loses most of a burst before its queue; it counts exactly those."""
    # queue_depth: the reader queue is not where messages are lost here
    recorder = _start_recorder(start_node, tmp_path, "queue_depth:=100000")
    node = Node("burst", namespace=NS, context=rclpy_context)  # type: ignore[arg-type]
    executor = SingleThreadedExecutor(context=rclpy_context)  # type: ignore[arg-type]
    executor.add_node(node)
    enc = node.create_publisher(EncoderReading, "encoder", SENSOR_QOS)
    assert spin_until(node, executor, lambda: enc.get_subscription_count() > 0, 20.0)
    msg = EncoderReading()
    sent = 0

    def send(count: int, period_s: float = 0.0) -> None:
        nonlocal sent
        for _ in range(count):
            msg.tick = sent
            enc.publish(msg)
            sent += 1
            if period_s:
                time.sleep(period_s)

    send(WARMUP, 0.002)
    time.sleep(0.5)  # received: the reader knows where the writer's sequence numbers are
    os.kill(recorder.proc.pid, signal.SIGSTOP)
    try:
        send(BURST)
    finally:
        os.kill(recorder.proc.pid, signal.SIGCONT)
    time.sleep(0.5)  # the recorder takes what its transport still holds
    send(TRAILER, 0.002)  # the first one shows the middleware the gap
    # the event callbacks run every housekeeping pass (0.1 s); a loss within a second of the
    # last warning is warned about once the second is over
    time.sleep(1.0 + LOST_WARNING_PERIOD_S)
    assert recorder.stop(signal.SIGINT) == 0, _log(recorder)
    executor.remove_node(node)
    node.destroy_node()

    bag = tmp_path / "bag"
    topic = f"{NS}/encoder"
    with BagReader(bag) as reader:
        ticks = [read_tick(m.data)[0] for m in reader.messages([topic])]
        lost_record = reader.metadata_records()[LOST_METADATA_NAME]
    lost = int(lost_record[topic])
    print(f"sent {sent}, recorded {len(ticks)}, lost {lost}")  # the measurement (pytest -s)
    assert sorted(set(ticks)) == ticks, "in order, no duplicates"
    assert ticks[:WARMUP] == list(range(WARMUP)) and ticks[-1] == sent - 1
    assert lost > 0, "the burst overflowed the middleware: the loss must have been counted"
    assert len(ticks) + lost == sent, (
        len(ticks),
        lost,
        sent,
    )  # every message: in the bag or counted
    info = bag_info(bag)
    stats = next(t for t in info.topics if t.name == topic)
    assert stats.lost_in_middleware == lost == stats.missed_ticks
    assert info.lost_in_middleware == lost
    assert f"{lost} lost in the middleware" in format_info(info)
    assert info.as_dict()["topics"][0]["lost_in_middleware"] == lost
    out = _log(recorder)
    warned = [int(n) for n in re.findall(f"{topic}: the middleware lost ([0-9]+) message", out)]
    assert sum(warned) == lost and "Known limits" in out, out  # while recording, rate-limited
    assert f"{lost} message(s) lost in the middleware, not in the bag: {topic} {lost}" in out, out


def test_a_publisher_with_incompatible_qos_is_reported(
    tmp_path: Path, rclpy_context: object, start_node: object
) -> None:
    """rclpy's default incompatible-QoS warning runs for a recorded topic (its event handler)."""
    recorder = _start_recorder(start_node, tmp_path)
    node = Node("qos_stub", namespace=NS, context=rclpy_context)  # type: ignore[arg-type]
    executor = SingleThreadedExecutor(context=rclpy_context)  # type: ignore[arg-type]
    executor.add_node(node)
    latched = node.create_publisher(Setpoint, "setpoint", LATCHED_QOS)  # recorded reliable
    assert spin_until(node, executor, lambda: latched.get_subscription_count() > 0, 20.0)
    node.create_publisher(Setpoint, "setpoint", SENSOR_QOS)  # best effort: cannot match it
    expected = f"New publisher discovered on topic '{NS}/setpoint', offering incompatible QoS"
    assert spin_until(node, executor, lambda: expected in recorder.output(), 10.0), (
        recorder.output()
    )
    assert recorder.stop(signal.SIGINT) == 0, _log(recorder)
    executor.remove_node(node)
    node.destroy_node()


def test_close_counts_losses_signalled_after_the_last_housekeeping_pass(
    tmp_path: Path, rclpy_context: object
) -> None:
    """close(executor) takes the message-lost events still pending before it writes the counts.

    In one process, with no housekeeping pass at all: the recorder's reader history holds at
    most ``max_samples`` messages (Fast DDS's default 5000, less than ``queue_depth`` here), the
    ones refused beyond it are counted lost when the next message is accepted.
    """
    overrides = {
        "output_dir": str(tmp_path), "bag_name": "bag", "include": [f"{NS}/*"],
        "parameter_namespace": "", "queue_depth": 100000,
    }  # fmt: skip
    recorder = RecorderNode(
        context=rclpy_context,
        parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
    )
    executor = SingleThreadedExecutor(context=rclpy_context)  # type: ignore[arg-type]
    executor.add_node(recorder)
    node = Node("inproc", namespace=NS, context=rclpy_context)  # type: ignore[arg-type]
    enc = node.create_publisher(EncoderReading, "encoder", SENSOR_QOS)
    end = time.monotonic() + 10.0
    while not enc.get_subscription_count() and time.monotonic() < end:
        recorder.discover()
        time.sleep(0.05)
    assert enc.get_subscription_count() == 1
    sent = 0
    for burst in (10, 8000, 1):  # received; more than the history holds; shows the gap
        for _ in range(burst):
            enc.publish(EncoderReading(tick=sent))
            sent += 1
        recorder.drain()
    assert recorder.lost_counts() == {f"{NS}/encoder": 0}, "no executor pass yet"
    recorder.close(executor)
    executor.remove_node(recorder)
    recorder.destroy_node()
    node.destroy_node()
    info = bag_info(tmp_path / "bag")
    (stats,) = info.topics
    assert stats.lost_in_middleware is not None and stats.lost_in_middleware > 0
    assert stats.count + stats.lost_in_middleware == sent, (stats.count, sent)
