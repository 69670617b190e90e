"""Fixtures of the live-view tests: a real ``foxglove_bridge`` process."""

from __future__ import annotations

import os
import subprocess
from collections.abc import Iterator

import pytest
from view_support import bridge_executable, free_port, wait_for_port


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
