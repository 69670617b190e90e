"""Helpers of the live-view tests: ports, the bridge executable, a Foxglove WebSocket client."""

from __future__ import annotations

import asyncio
import json
import math
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from ament_index_python.packages import get_package_prefix
from rclpy.context import Context
from rclpy.node import Node
from websockets.typing import Subprotocol

from flexlink_msgs.msg import (
    EncoderReading,
    MotorCommand,
    MotorDrive,
    PlantGroundTruth,
    Setpoint,
    StrainGaugeReading,
)
from flexlink_ros import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS

#: Subprotocols a Foxglove client offers: the SDK server speaks the first (the renamed protocol,
#: same framing as the second, which the original ws-protocol spec names).
SUBPROTOCOLS = [Subprotocol("foxglove.sdk.v1"), Subprotocol("foxglove.websocket.v1")]
OP_MESSAGE_DATA = 0x01


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def wait_for_port(port: int, proc: subprocess.Popen[bytes], timeout_s: float = 30.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"bridge exited with {proc.returncode}")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.05)
    raise TimeoutError(f"nothing listens on port {port} after {timeout_s} s")


def bridge_executable() -> Path:
    return (
        Path(get_package_prefix("flexlink_record")) / "lib" / "flexlink_record" / "foxglove_bridge"
    )


class FoxgloveClient:
    """A minimal Foxglove WebSocket client over ``websockets`` (JSON and binary ops)."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        self.channels: dict[int, dict[str, Any]] = {}
        self.messages: list[tuple[int, int, bytes]] = []  # (subscription id, log time, payload)
        self.json_ops: list[dict[str, Any]] = []

    async def _handle(self, frame: str | bytes) -> None:
        if isinstance(frame, bytes):
            if frame[0] == OP_MESSAGE_DATA:
                sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                self.messages.append((sub_id, log_time, bytes(frame[13:])))
            return
        op = json.loads(frame)
        if op.get("op") == "advertise":
            for ch in op["channels"]:
                self.channels[ch["id"]] = ch
        elif op.get("op") == "unadvertise":
            for cid in op["channelIds"]:
                self.channels.pop(cid, None)
        self.json_ops.append(op)

    async def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            try:
                frame = await asyncio.wait_for(self.ws.recv(), timeout=left)
            except TimeoutError:
                return
            await self._handle(frame)

    async def until(self, predicate: Any, timeout_s: float = 20.0) -> None:
        end = time.monotonic() + timeout_s
        while not predicate():
            left = end - time.monotonic()
            if left <= 0:
                raise TimeoutError("condition not met in time")
            await self.pump(min(left, 0.1))

    def channel_of(self, topic: str) -> dict[str, Any] | None:
        return next((c for c in self.channels.values() if c["topic"] == topic), None)

    def channel_id(self, topic: str) -> int:
        """The id of the channel the bridge advertised for ``topic`` (KeyError if none)."""
        channel = self.channel_of(topic)
        if channel is None:
            raise KeyError(f"the bridge advertised no channel for {topic}")
        return int(channel["id"])

    async def send(self, op: dict[str, Any]) -> None:
        await self.ws.send(json.dumps(op))


def check_arrivals(topic: str, arrivals: list[tuple[int, bytes]], n_ticks: int) -> tuple[int, int]:
    """What a best-effort path must keep: order and content, not every message.

    ``arrivals`` are one topic's (tick, CDR payload) in the order the client got them. New ticks
    must come in increasing order and within 0..n_ticks-1; a tick that comes again (the lockstep
    plant republishes unanswered ticks: identical messages, docs/plant-interface.md) must be
    byte-identical to its first arrival. Returns (ticks lost, repeats received).
    """
    first: dict[int, bytes] = {}
    newest = -1
    repeats = 0
    for tick, payload in arrivals:
        assert 0 <= tick < n_ticks, f"{topic}: tick {tick} outside the episode's 0..{n_ticks - 1}"
        if tick in first:
            assert payload == first[tick], f"{topic}: tick {tick} came again, changed"
            repeats += 1
            continue
        assert tick > newest, f"{topic}: tick {tick} came after tick {newest}"
        first[tick], newest = payload, tick
    assert first, f"{topic}: nothing came through the bridge"
    return n_ticks - len(first), repeats


def python_exe() -> str:
    return sys.executable


NS = "/flexlink"


def encoder_value(j: int) -> float:
    return 0.3 * math.sin(0.01 * j)


def deflection_value(j: int) -> float:
    return 1e-3 * math.cos(0.02 * j)


def voltage_value(j: int) -> float:
    return 2.0 - 0.01 * j


def current_value(j: int) -> float:
    return 0.1 * math.sin(0.05 * j)


def truth_current_value(j: int) -> float:
    return 0.9 * current_value(j)


class FakePlant(Node):
    """Publishes the per-tick plant messages with values known from the tick index."""

    def __init__(self, context: Context) -> None:
        super().__init__("plant", namespace=NS, context=context)
        self.declare_parameter("kp", 2.5)
        self.declare_parameter("model", "amm")
        self.encoder = self.create_publisher(EncoderReading, "encoder", SENSOR_QOS)
        self.strain = self.create_publisher(StrainGaugeReading, "strain_gauge", SENSOR_QOS)
        self.truth = self.create_publisher(PlantGroundTruth, "ground_truth", SENSOR_QOS)
        self.command = self.create_publisher(MotorCommand, "motor_voltage", COMMAND_QOS)
        self.drive = self.create_publisher(MotorDrive, "motor_drive", COMMAND_QOS)
        self.setpoint = self.create_publisher(Setpoint, "setpoint", LATCHED_QOS)

    def publish_tick(self, j: int) -> None:
        sec, nsec = divmod(j * 1_000_000, 1_000_000_000)
        enc = EncoderReading(tick=j, counts=j * 3, counts_per_rev=4096, angle_rad=encoder_value(j))
        enc.header.stamp.sec, enc.header.stamp.nanosec = sec, nsec
        enc.header.frame_id = "hub"
        self.encoder.publish(enc)
        sg = StrainGaugeReading(tick=j, bridge_voltage_v=0.5, tip_deflection_m=deflection_value(j))
        sg.header.stamp.sec, sg.header.stamp.nanosec = sec, nsec
        self.strain.publish(sg)
        gt = PlantGroundTruth(
            tick=j,
            model="amm",
            hub_angle_rad=encoder_value(j),
            coordinates=[deflection_value(j), 0.25 * j],
            tip_deflection_m=deflection_value(j),
            tip_position_m=0.9 * encoder_value(j) + deflection_value(j),
            armature_current_a=truth_current_value(j),
        )
        gt.header.stamp.sec, gt.header.stamp.nanosec = sec, nsec
        self.truth.publish(gt)
        self.command.publish(MotorCommand(tick=j, voltage_v=voltage_value(j)))
        drive = MotorDrive(tick=j, mode=0, current_a=current_value(j), enabled=True)
        drive.header.stamp.sec, drive.header.stamp.nanosec = sec, nsec
        self.drive.publish(drive)

    def publish_setpoint(self, theta_d: float, length_m: float = 0.9) -> None:
        self.setpoint.publish(Setpoint(hub_angle_rad=theta_d, tip_position_m=length_m * theta_d))
