"""Helpers of the live-view tests: ports, the bridge executable, a Foxglove WebSocket client."""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from ament_index_python.packages import get_package_prefix

#: Subprotocols a Foxglove client offers: the SDK server speaks the first (the renamed protocol,
#: same framing as the second, which the original ws-protocol spec names).
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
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

    async def send(self, op: dict[str, Any]) -> None:
        await self.ws.send(json.dumps(op))


def python_exe() -> str:
    return sys.executable
