"""``flexlink up --forever`` in continuous mode, recorded: two moves, then one report row per move.

Real processes (``flexlink up``'s plant, amplifier, controller and recorder); the test moves the
arm twice through the controller's ``theta_d`` parameter from a node of its own, stops the graph
with SIGINT and runs ``flexlink report`` on the bag.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from flexlink_bringup.cli import main as cli_main
from flexlink_bringup.episode import init_context
from flexlink_sim.node_support import SENSOR_QOS
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from std_srvs.srv import SetBool

from flexlink_msgs.msg import EncoderReading

pytestmark = pytest.mark.graph


def _wait(executor: Any, future: Any, timeout_s: float) -> Any:
    deadline = time.monotonic() + timeout_s
    while not future.done():
        if time.monotonic() > deadline:
            return None
        executor.spin_once(timeout_sec=0.05)
    return future.result()


def _call(executor: Any, make: Any, what: str) -> Any:
    """Call until answered (a new client's first answer can be lost before discovery)."""
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline:
        result = _wait(executor, make(), 2.0)
        if result is not None:
            return result
    raise AssertionError(f"no answer to {what}")


def _hold(executor: Any, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)


def test_forever_records_the_whole_run_and_reports_each_move(tmp_path: Path) -> None:
    up = subprocess.Popen(
        [sys.executable, "-m", "flexlink_bringup.cli", "up", "--forever", "--quiet",
         "--runs-dir", str(tmp_path / "runs")],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    context = init_context()
    node = Node("move_user", namespace="/flexlink", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        ticks: list[int] = []

        def on_encoder(msg: EncoderReading) -> None:
            ticks.append(int(msg.tick))

        node.create_subscription(EncoderReading, "encoder", on_encoder, SENSOR_QOS)
        params = AsyncParameterClient(node, "/flexlink/controller")
        enable = node.create_client(SetBool, "/flexlink/amplifier/enable")
        assert params.wait_for_services(timeout_sec=90.0), "no controller"
        assert enable.wait_for_service(timeout_sec=30.0), "no amplifier"
        deadline = time.monotonic() + 60.0  # the recorder subscribes once topics have publishers
        while not any(
            info.node_name == "recorder"
            for info in node.get_subscriptions_info_by_topic("/flexlink/setpoint")
        ):
            assert time.monotonic() < deadline, "the recorder did not subscribe to setpoint"
            _hold(executor, 0.2)
        # Its subscriptions match later than they appear, seconds later under heavy load
        # (docs/recording.md, "Known limits"); a setpoint sent before the match is lost to the
        # bag (the latched topic keeps only the newest): seen with a 2 s wait at load 15.
        _hold(executor, 10.0)
        for target in (0.3, -0.2):
            # re-enable first: a stall of the busy machine may have tripped the watchdog
            request = SetBool.Request(data=True)
            _call(executor, lambda r=request: enable.call_async(r), "enable")
            param = [Parameter("theta_d", value=target)]
            result = _call(executor, lambda p=param: params.set_parameters(p), "theta_d")
            assert result.results[0].successful
            # 3 s of the plant's ticks (a starved plant runs slower than the wall clock)
            start = ticks[-1] if ticks else 0
            deadline = time.monotonic() + 120.0
            while not ticks or ticks[-1] < start + 3000:
                assert time.monotonic() < deadline, "the plant did not run 3000 ticks"
                executor.spin_once(timeout_sec=0.05)
        _hold(executor, 5.0)  # a recorder starved by a busy machine lags by seconds
    finally:
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown(timeout_sec=0.5)
        context.try_shutdown()
        up.send_signal(signal.SIGINT)
        try:
            out, _ = up.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            up.kill()
            out, _ = up.communicate()
    assert "continuous mode" in out, out[-3000:]
    bags = sorted((tmp_path / "runs").glob("*_realtime_continuous/bag"))
    assert len(bags) == 1, out[-3000:]
    assert cli_main(["report", str(bags[0]), "--out", str(tmp_path / "report"), "--json"]) == 0
    data = json.loads((tmp_path / "report" / "report.json").read_text())
    moves = data["moves"]
    assert [m["theta_d_rad"] for m in moves] == [0.3, -0.2], moves
    for move in moves:
        assert move["tip"]["rise_time_s"] is not None and move["tip"]["rise_time_s"] > 0
        assert move["duration_s"] > 2.0
    assert moves[1]["from_rad"] > 0.1  # the second move starts where the first one took the hub
