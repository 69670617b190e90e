"""Fixtures of the live-view tests: a real ``foxglove_bridge`` process."""

from __future__ import annotations

import os
import subprocess
import threading
from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from view_support import FakePlant, bridge_executable, free_port, wait_for_port


@pytest.fixture
def bridge() -> Iterator[tuple[int, subprocess.Popen[bytes]]]:
    """A ``foxglove_bridge`` process (as ``ros2 run`` starts it) on a free port."""
    port = free_port()
    proc = subprocess.Popen(
        [
            str(bridge_executable()),
            "--ros-args",
            "-r",
            "__ns:=/flexlink",
            "-p",
            f"port:={port}",
            "-p",
            "discovery_period_s:=0.2",
        ],
        env=os.environ.copy(),
    )
    try:
        wait_for_port(port, proc)
        yield port, proc
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture
def plant() -> Iterator[FakePlant]:
    context = Context()
    rclpy.init(context=context)
    node = FakePlant(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        yield node
    finally:
        stop.set()
        thread.join(timeout=5)
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
