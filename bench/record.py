"""Benchmark of the recorder: zero loss and CPU at 1 kHz on all graph topics; writer throughput.

Live part: a publisher in this process emulates the 1 kHz graph (encoder, strain_gauge,
joint_states, ground_truth, motor_voltage, motor_drive, /clock: 7 messages per tick, with the QoS
of docs/plant-interface.md) for --duration seconds while the real ``recorder`` executable records
them; then the bag is read back and counted per topic against what was published. The recorder's
CPU is measured with psutil over the publishing window (user + system time / wall time, in % of
one core), next to this publisher's CPU in the same run. Offline part: BagWriter.write
throughput in messages/s for each chunk compression. Prints one JSON object.

  python bench/record.py                 # 60 s
  python bench/record.py --duration 5    # quick
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import psutil
import rclpy
from ament_index_python.packages import get_package_prefix
from flexlink_bringup.graph import graph_environment
from flexlink_record.info import bag_info
from flexlink_record.writer import BagWriter, WriterOptions
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from flexlink_msgs.msg import (
    EncoderReading,
    MotorCommand,
    MotorDrive,
    PlantGroundTruth,
    StrainGaugeReading,
)
from flexlink_ros import COMMAND_QOS, SENSOR_QOS

# Other developers' graphs on this machine may run in the same ROS domain and publish /flexlink/*
# and /clock: the bench uses its own domain (101..200, outside tests/conftest.py's 1..100) and
# its own namespace.
# (children, e.g. the null subscriber, inherit both through the environment).
os.environ.setdefault("FLEXLINK_BENCH_DOMAIN_ID", str(101 + os.getpid() % 100))
os.environ.setdefault("FLEXLINK_BENCH_NS", f"/flexlink_bench{os.getpid()}")
os.environ["ROS_DOMAIN_ID"] = os.environ["FLEXLINK_BENCH_DOMAIN_ID"]
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.update(graph_environment(os.environ))  # the graph's middleware settings (flexlink up)
NS = os.environ["FLEXLINK_BENCH_NS"]

TOPICS: dict[str, tuple[Any, Any]] = {
    f"{NS}/encoder": (EncoderReading, SENSOR_QOS),
    f"{NS}/strain_gauge": (StrainGaugeReading, SENSOR_QOS),
    f"{NS}/joint_states": (JointState, SENSOR_QOS),
    f"{NS}/ground_truth": (PlantGroundTruth, SENSOR_QOS),
    f"{NS}/motor_voltage": (MotorCommand, COMMAND_QOS),
    f"{NS}/motor_drive": (MotorDrive, COMMAND_QOS),
    "/clock": (Clock, 10),
}


def _messages(j: int) -> dict[str, object]:
    sec, nsec = divmod(j * 1_000_000, 1_000_000_000)
    enc = EncoderReading(tick=j, counts=j, counts_per_rev=4096, angle_rad=j * 1e-3)
    enc.header.stamp.sec, enc.header.stamp.nanosec = sec, nsec
    enc.header.frame_id = "hub"
    truth = PlantGroundTruth(tick=j, model="amm", coordinates=[0.1, 0.2, 0.3],
                             coordinate_rates=[0.0, 0.0, 0.0])  # fmt: skip
    truth.header = enc.header
    joint = JointState(name=["hub"], position=[j * 1e-3], velocity=[0.0])
    joint.header = enc.header
    clock = Clock()
    clock.clock.sec, clock.clock.nanosec = sec, nsec
    return {
        f"{NS}/encoder": enc,
        f"{NS}/strain_gauge": StrainGaugeReading(header=enc.header, tick=j),
        f"{NS}/joint_states": joint,
        f"{NS}/ground_truth": truth,
        f"{NS}/motor_voltage": MotorCommand(header=enc.header, tick=j, voltage_v=1.0),
        f"{NS}/motor_drive": MotorDrive(header=enc.header, tick=j, enabled=True),
        "/clock": clock,
    }


def _publish_phase(argv: list[str], duration_s: float, log_path: Path) -> dict[str, object]:
    """Start ``argv`` (a subscriber of all TOPICS), publish at 1 kHz, SIGINT it; CPU shares."""
    log = log_path.open("wb")
    proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT)
    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    pubs = {t: node.create_publisher(cls, t, qos) for t, (cls, qos) in TOPICS.items()}
    end = time.monotonic() + 30
    while time.monotonic() < end and not all(p.get_subscription_count() for p in pubs.values()):
        executor.spin_once(timeout_sec=0.05)
    if not all(p.get_subscription_count() for p in pubs.values()):
        proc.kill()
        raise SystemExit(f"{argv[0]} did not subscribe to every topic within 30 s")
    time.sleep(0.5)
    sub = psutil.Process(proc.pid)
    me = psutil.Process()
    n = round(duration_s * 1000)
    sub0, me0, wall0 = sub.cpu_times(), me.cpu_times(), time.perf_counter()
    late = 0
    for j in range(n):
        deadline = wall0 + j * 1e-3
        now = time.perf_counter()
        if deadline - now > 3e-4:
            time.sleep(deadline - now - 2.5e-4)
        while time.perf_counter() < deadline:
            pass
        if time.perf_counter() - deadline > 1e-3:
            late += 1
        for topic, msg in _messages(j).items():
            pubs[topic].publish(msg)
    wall = time.perf_counter() - wall0
    sub1, me1 = sub.cpu_times(), me.cpu_times()
    time.sleep(1.0)  # let the subscriber drain
    proc.send_signal(signal.SIGINT)
    code = proc.wait(timeout=30)
    log.close()
    executor.remove_node(node)
    node.destroy_node()
    rclpy.shutdown()
    return {
        "ticks": n,
        "wall_s": wall,
        "sub_cpu_pct": (sub1.user + sub1.system - sub0.user - sub0.system) / wall * 100.0,
        "pub_cpu_pct": (me1.user + me1.system - me0.user - me0.system) / wall * 100.0,
        "late": late,
        "code": code,
    }


def live(duration_s: float, executor_kind: str, workdir: Path) -> dict[str, object]:
    exe = Path(get_package_prefix("flexlink_record")) / "lib" / "flexlink_record" / "recorder"
    argv = [
        str(exe), "--ros-args", "-p", f"output_dir:={workdir}", "-p", "bag_name:=bag",
        "-p", "discovery_period_s:=0.2",
        "-p", "parameter_namespace:=''", "-p", f"include:=['{NS}/*', '/clock']",
    ]  # fmt: skip
    run = _publish_phase(argv, duration_s, workdir / "recorder.log")
    # Side by side: a raw subscriber whose callback does nothing, one executor callback per
    # message (what a recorder built on rclpy callbacks could not go below).
    floor_s = min(duration_s, 10.0)
    floor = _publish_phase(
        [sys.executable, __file__, "--null-subscriber", executor_kind], floor_s,
        workdir / "null.log",
    )  # fmt: skip
    n = int(run["ticks"])  # type: ignore[call-overload]
    info = bag_info(workdir / "bag")
    counts = {t.name: t.count for t in info.topics}
    lost = {t: n - counts.get(t, 0) for t in TOPICS}
    missed = {t.name: t.missed_ticks for t in info.topics if t.per_tick}
    rec_cpu = float(run["sub_cpu_pct"])  # type: ignore[arg-type]
    floor_cpu = float(floor["sub_cpu_pct"])  # type: ignore[arg-type]
    size = sum(f.stat().st_size for f in (workdir / "bag").iterdir())
    return {
        "duration_s": round(float(run["wall_s"]), 3),  # type: ignore[arg-type]
        "ticks": n,
        "topics": len(TOPICS),
        "messages_published": n * len(TOPICS),
        "messages_recorded": sum(counts.get(t, 0) for t in TOPICS),
        "ros_domain_id": int(os.environ["ROS_DOMAIN_ID"]),
        "lost_per_topic": lost,
        "missed_ticks_per_topic": missed,
        "zero_loss": all(v == 0 for v in lost.values()),
        "null_subscriber_executor": executor_kind,
        "recorder_cpu_pct_of_core": round(rec_cpu, 1),
        "null_raw_subscriber_cpu_pct_of_core": round(floor_cpu, 1),
        "recorder_to_null_subscriber_cpu_ratio": round(rec_cpu / floor_cpu, 2)
        if floor_cpu
        else None,
        "publisher_cpu_pct_of_core": round(float(run["pub_cpu_pct"]), 1),  # type: ignore[arg-type]
        "publisher_late_ticks": run["late"],
        "recorder_exit_code": run["code"],
        "bag_bytes": size,
        "target": {"zero_loss": True, "recorder_cpu_pct_of_core_max": 15.0},
    }


def null_subscriber(executor_kind: str) -> None:
    """Subscribe raw to TOPICS and do nothing: the rclpy floor of any Python recorder."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: PLC0415

    rclpy.init()
    node = rclpy.create_node("null_subscriber")
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    for topic, (cls, _) in TOPICS.items():
        node.create_subscription(cls, topic, lambda data: None, qos, raw=True)
    if executor_kind == "events":
        from rclpy.experimental import EventsExecutor  # noqa: PLC0415

        executor: object = EventsExecutor()
    else:
        executor = SingleThreadedExecutor()
    executor.add_node(node)  # type: ignore[attr-defined]
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    while not stop:
        executor.spin_once(timeout_sec=0.05)  # type: ignore[attr-defined]
    rclpy.shutdown()


def offline(count: int, workdir: Path) -> dict[str, object]:
    data = serialize_message(_messages(12345)[f"{NS}/encoder"])
    out: dict[str, object] = {"message_bytes": len(data), "messages": count}
    for compression in ("zstd", "lz4", "none"):
        path = workdir / f"offline_{compression}"
        start = time.perf_counter()
        with BagWriter(path, WriterOptions(compression=compression, min_free_bytes=0)) as bag:
            cid = bag.add_topic(f"{NS}/encoder", "flexlink_msgs/msg/EncoderReading")
            t0 = time.time_ns()
            for j in range(count):
                bag.write(cid, t0 + j * 1000, data)
        elapsed = time.perf_counter() - start
        out[f"{compression}_msgs_per_s"] = round(count / elapsed)
        out[f"{compression}_bytes"] = (path / f"{path.name}_0.mcap").stat().st_size
        shutil.rmtree(path)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=60.0, help="live part length [s]")
    parser.add_argument(
        "--executor", choices=("events", "single"), default="events",
        help="executor of the null (callback) subscriber measured beside the recorder",
    )  # fmt: skip
    parser.add_argument("--offline-messages", type=int, default=200_000)
    parser.add_argument("--keep", action="store_true", help="keep the bag directory")
    parser.add_argument("--null-subscriber", metavar="EXECUTOR", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.null_subscriber:
        null_subscriber(args.null_subscriber)
        return
    workdir = Path(tempfile.mkdtemp(prefix="flexlink_bench_record_"))
    try:
        result = {
            "bench": "record",
            "cores": os.cpu_count(),
            "load_avg_1min_before": round(os.getloadavg()[0], 2),
            "live": live(args.duration, args.executor, workdir),
            "offline_writer": offline(args.offline_messages, workdir),
        }
        if args.keep:
            result["bag"] = str(workdir / "bag")
        print(json.dumps(result, indent=2))
    finally:
        if not args.keep:
            shutil.rmtree(workdir, ignore_errors=True)


if __name__ == "__main__":
    main()
