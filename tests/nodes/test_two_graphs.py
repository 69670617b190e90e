"""Issue 21, reproduction 1: one graph per ROS domain, and no cross-talk between two graphs.

Real processes, two graphs on the test's one ROS domain:

- with a graph running, ``flexlink up`` refuses to start a second one (exit 2, naming the
  nodes it saw) and starts no node; how long discovery took to see the running graph is
  printed (the default ``--discovery-wait`` is set from such measurements);
- a second amplifier and controller of another ``graph_id`` answering the first graph's
  readings (two graphs that started at the same moment, so neither refused) never drive its
  plant: the plant counts their drives, ignores them (the episode equals one without them) and
  the episode is a fault.
"""

from __future__ import annotations

import subprocess
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from flexlink_bringup.episode import episode_faults, running_graph_nodes
from flexlink_bringup.graph import ros_args
from flexlink_bringup.launcher import Launcher, ProcessSpec
from graph_harness import EXECUTABLES, node_log, start_graph

pytestmark = pytest.mark.graph

GRAPH = {"graph_id": 11}


def test_a_second_graph_is_refused_and_another_graphs_drives_never_reach_the_plant(
    tmp_path: Path,
) -> None:
    graph = start_graph(tmp_path, params={"plant": GRAPH, "amplifier": GRAPH, "controller": GRAPH})
    intruders = None
    try:
        t0 = time.monotonic()
        seen = running_graph_nodes(wait_s=20.0)
        took = time.monotonic() - t0
        print(f"discovery saw the running graph after {took:.2f} s: {seen}")
        assert seen and set(seen) <= {
            "/flexlink/plant",
            "/flexlink/amplifier",
            "/flexlink/controller",
        }

        proc = subprocess.run(
            [sys.executable, "-m", "flexlink_bringup.cli", "up", "--mode", "lockstep",
             "--duration", "1", "--no-record"],
            cwd=tmp_path, capture_output=True, text=True, timeout=120, check=False,
        )  # fmt: skip
        assert proc.returncode == 2, proc.stdout + proc.stderr
        assert "another flexlink graph runs on ROS_DOMAIN_ID" in proc.stderr
        assert "(/flexlink/" in proc.stderr  # the nodes it saw are named
        assert "started" not in proc.stderr and "episode:" not in proc.stdout

        clean = graph.client.episode(graph.executor, setpoint_rad=0.5, duration_s=0.5)
        assert clean.success and episode_faults(clean) == []

        # The other graph's amplifier and controller, on the same topics. Nobody enables the
        # other amplifier again after a watchdog trip: its watchdog is long, or one late answer
        # of the other controller on a loaded machine (10 ms) silences it for the whole test.
        args = ros_args(graph.files)
        extra = {"amplifier": ("-p", "watchdog_timeout_s:=10.0"), "controller": ()}
        specs = [
            ProcessSpec(
                f"{name}_b",
                EXECUTABLES[name][0],
                EXECUTABLES[name][1],
                (*args, "-r", f"__node:={name}_b", "-p", "graph_id:=22", *extra[name]),
            )
            for name in ("amplifier", "controller")
        ]
        client = graph.client
        listened = ("encoder", "strain_gauge", "setpoint", "motor_voltage")
        before = {t: client.count_subscribers(client.topic[t]) for t in listened}
        out = (tmp_path / "intruders.log").open("ab")
        intruders = Launcher(specs, stdout=out, stderr=out)
        intruders.start()
        for topic, nodes in (
            ("motor_drive", "the second amplifier"),
            ("motor_voltage", "the second controller"),
        ):
            name = client.topic[topic]
            graph.spin_until(partial(lambda n: client.count_publishers(n) >= 2, name), 60.0, nodes)
        for topic in listened:  # the intruders listen to the graph's readings and commands
            name, had = client.topic[topic], before[topic]
            graph.spin_until(
                partial(lambda n, k: client.count_subscribers(n) > k, name, had),
                60.0,
                f"the intruders' subscription to {name}",
            )
        # This graph seeing the intruders is not the plant matching them yet (discovery is
        # per participant, and slow on a loaded machine): a lockstep episode of 0.5 s can end
        # before their first drive. The property needs an episode they drove in; take the
        # first of at most 5 (all of them must be ignored alike).
        for attempt in range(1, 6):
            mixed = client.episode(graph.executor, setpoint_rad=0.5, duration_s=0.5)
            foreign = mixed.stats["other_graph_drives"]
            print(f"mixed episode {attempt}: {foreign} foreign drives, {mixed.ticks} ticks")
            if mixed.stats["other_graph_drives"] > 0:
                break
        assert not intruders.exited(), (tmp_path / "intruders.log").read_text()
    finally:
        if intruders is not None:
            intruders.stop()
        graph.close()
    assert mixed.stats["other_graph_drives"] > 0, mixed.stats
    faults = episode_faults(mixed)
    assert any("another graph's amplifier" in f for f in faults), faults
    # ignored: the same processes computed the same episode from the same data
    assert mixed.ticks == clean.ticks == 500
    np.testing.assert_array_equal(mixed.tick, clean.tick)
    np.testing.assert_array_equal(
        mixed.hub_angle_rad, clean.hub_angle_rad, err_msg=node_log(tmp_path)
    )
