"""Fixtures of the recording tests (their helpers are in tests/support/record_support.py)."""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import rclpy
from rclpy.context import Context
from record_support import Episode, NodeProcess, executable, make_episode


@pytest.fixture
def episode() -> Episode:
    return make_episode()


@pytest.fixture
def rclpy_context() -> Iterator[object]:
    """An initialised rclpy context for in-test nodes (shut down afterwards)."""
    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def start_node(tmp_path: Path) -> Iterator[Callable[..., NodeProcess]]:
    started: list[NodeProcess] = []

    def _start(package: str, name: str, *ros_args: str) -> NodeProcess:
        argv = [executable(package, name), "--ros-args", *ros_args]
        proc = NodeProcess(argv, tmp_path / f"{name}_{len(started)}.log")
        started.append(proc)
        return proc

    yield _start
    for proc in started:
        if proc.proc.poll() is None:
            proc.stop(signal.SIGKILL)
