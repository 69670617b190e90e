"""The 1 kHz node graph: timing, latency, CPU and lockstep speed, beside a bare Python loop.

Prints one JSON object. Measured side by side in one run (machine load affects all alike):

- ``bare_loop``: a Python deadline loop with no ROS (absolute deadlines, sleep to
  ``margin`` before each, then busy-wait): the machine's own limit for wake-up lateness and for
  ticks more than 500 us late (VM preemption);
- ``realtime`` and ``lockstep`` episodes of the real graph (plant, amplifier, controller; no
  recorder), ``multi_process`` (one process per node), ``composed`` (one process) and
  ``multi_process_bridge`` (one process per node plus the Foxglove bridge, with a WebSocket client
  subscribed to every ``/flexlink`` topic as the Foxglove app with the layout open would be): tick
  wake-up lateness and period jitter p50/p99/max, sensor-to-drive loop latency p50/p99/max
  (the plant's own measurement: drive tick j arrival minus tick j publish), late ticks (drive
  not the answer to the previous tick), overrun ticks (woken > 500 us late), CPU per node
  process (% of one core over the episode), and the lockstep speed as a multiple of real time.

Targets (issue 4, this 2-core machine) are checked and reported under ``targets``.
Run: ``python bench/graph.py [--duration 60] [--setpoint 0.5]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import psutil
from flexlink_bringup.episode import EpisodeClient, init_context, make_executor
from flexlink_bringup.graph import GraphOptions, config_path, ros_args, write_overrides
from flexlink_bringup.launcher import Launcher, ProcessSpec
from flexlink_record.foxglove_bridge import FoxgloveWatcher
from flexlink_sim.node_support import percentiles_us

ROOT = Path(__file__).resolve().parents[1]
LATE_S = 500e-6


def bare_loop(duration_s: float, dt: float = 1e-3, margin_s: float = 250e-6) -> dict[str, Any]:
    """A deadline loop with no ROS: what Python on this machine can do at 1 kHz."""
    n = round(duration_s / dt)
    late = np.empty(n)
    clock = time.perf_counter
    proc = psutil.Process()
    cpu0 = proc.cpu_times()
    t0 = clock() + 0.01
    start = clock()
    for j in range(n):
        deadline = t0 + j * dt
        remaining = deadline - clock()
        if remaining > margin_s:
            time.sleep(remaining - margin_s)
        while clock() < deadline:
            pass
        late[j] = clock() - deadline
    wall = clock() - start
    cpu1 = proc.cpu_times()
    cpu = (cpu1.user + cpu1.system - cpu0.user - cpu0.system) / wall
    return {
        "ticks": n,
        "lateness_us": percentiles_us(late),
        "period_jitter_us": percentiles_us(np.abs(np.diff(late))),
        "late_ticks_over_500us": int(np.sum(late > LATE_S)),
        "late_fraction": float(np.mean(late > LATE_S)),
        "cpu_pct": 100.0 * cpu,
    }


def _cpu(pids: dict[str, int]) -> dict[str, float]:
    out: dict[str, float] = {}
    for name, pid in pids.items():
        try:
            t = psutil.Process(pid).cpu_times()
            out[name] = t.user + t.system
        except psutil.NoSuchProcess:
            out[name] = math.nan
    return out


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def graph_run(
    mode: str,
    composed: bool,
    duration_s: float,
    setpoint: float,
    tmp: Path,
    *,
    bridge: bool = False,
) -> dict[str, Any]:
    """Start the graph, run one episode, return the plant's statistics and CPU per process.

    ``bridge``: also run ``foxglove_bridge`` with a client subscribed to every /flexlink topic.
    """
    opts = GraphOptions(
        mode=mode,
        composed=composed,
        record=False,
        gains=ROOT / "config" / "gains" / "thesis_ga.yaml",
    )
    overrides = write_overrides(opts, tmp / f"overrides_{mode}_{int(composed)}.yaml")
    files = [config_path("graph.yaml"), ROOT / "config" / "gains" / "thesis_ga.yaml", overrides]
    args = ros_args(files)
    if composed:
        specs = [
            ProcessSpec("composed", "", sys.executable, ("-m", "flexlink_bringup.composed", *args))
        ]
    else:
        specs = [
            ProcessSpec("plant", "flexlink_sim", "plant", args),
            ProcessSpec("amplifier", "flexlink_sim", "amplifier", args),
            ProcessSpec("controller", "flexlink_control", "controller", args),
        ]
    port = _free_port()
    if bridge:
        bridge_args = (*args, "-p", f"port:={port}")
        specs.append(
            ProcessSpec("foxglove_bridge", "flexlink_record", "foxglove_bridge", bridge_args)
        )
    log = (tmp / "nodes.log").open("ab")
    with Launcher(specs, stdout=log, stderr=log) as launcher:
        context = init_context()
        client = EpisodeClient(context=context, collect=False)
        executor = make_executor(context)
        executor.add_node(client)
        try:
            deadline = time.monotonic() + 60
            while True:
                if launcher.exited():
                    raise RuntimeError(f"node exited: {launcher.exited()}")
                try:
                    client.wait_for_graph(executor, timeout_s=1.0)
                    break
                except Exception:
                    if time.monotonic() > deadline:
                        raise
            client.reset(executor, setpoint_rad=setpoint, duration_s=duration_s)
            client.set_controller(executor, theta_d=setpoint)
            client.enable_amplifier(executor)
            watcher = FoxgloveWatcher(port, topic_prefixes=("/flexlink/",)) if bridge else None
            if watcher is not None:  # connect, then wait for the bridge's ROS subscriptions
                before = client.count_subscribers("/flexlink/encoder")
                watcher.__enter__()
                until = time.monotonic() + 10.0
                while client.count_subscribers("/flexlink/encoder") <= before:
                    if time.monotonic() > until:
                        raise RuntimeError("the bridge did not subscribe /flexlink/encoder")
                    executor.spin_once(timeout_sec=0.05)
            pids = launcher.pids()
            cpu0 = _cpu(pids)
            t0 = time.perf_counter()
            result = client.run(executor, duration_s=duration_s, drain_s=0.0)
            wall = time.perf_counter() - t0
            cpu1 = _cpu(pids)
            bridged = watcher.messages if watcher is not None else None
            if watcher is not None:
                watcher.close()
        finally:
            executor.remove_node(client)
            client.destroy_node()
            executor.shutdown(timeout_sec=0.5)
            context.try_shutdown()
    s = result.stats
    cpu = {k: 100.0 * (cpu1[k] - cpu0[k]) / wall for k in pids}
    return {
        "success": result.success,
        "reason": s.get("reason", ""),
        "ticks": result.ticks,
        "wall_time_s": result.wall_time_s,
        "speed_x_realtime": s.get("speed_x_realtime"),
        "lateness_us": s.get("lateness_us"),
        "period_jitter_us": s.get("period_jitter_us"),
        "loop_latency_us": s.get("loop_latency_us"),
        "late_ticks": result.late_ticks,
        "overrun_ticks": s.get("overrun_ticks"),
        "resends": s.get("resends"),
        "cpu_pct_per_process": cpu,
        "cpu_pct_total": float(sum(cpu.values())),
        **({"bridge_messages_to_client": bridged} if bridge else {}),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=60.0, help="seconds per run")
    parser.add_argument("--setpoint", type=float, default=0.5)
    args = parser.parse_args()
    if not math.isfinite(args.duration) or args.duration <= 0:
        parser.error(f"--duration {args.duration!r} must be > 0")
    tmp = Path(tempfile.mkdtemp(prefix="flexlink-bench-graph-"))
    out: dict[str, Any] = {
        "bench": "graph",
        "duration_s": args.duration,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "load_avg_1min": os.getloadavg()[0],
        },
        "bare_loop": bare_loop(args.duration),
    }
    for mode in ("realtime", "lockstep"):
        out[mode] = {}
        for composed in (False, True):
            key = "composed" if composed else "multi_process"
            try:
                out[mode][key] = graph_run(mode, composed, args.duration, args.setpoint, tmp)
            except Exception as exc:
                out[mode][key] = {"success": False, "reason": repr(exc)}
        try:
            out[mode]["multi_process_bridge"] = graph_run(
                mode, False, args.duration, args.setpoint, tmp, bridge=True
            )
        except Exception as exc:
            out[mode]["multi_process_bridge"] = {"success": False, "reason": repr(exc)}
    bare = out["bare_loop"]
    checks: dict[str, Any] = {}
    for key in ("multi_process", "composed"):
        rt = out["realtime"].get(key, {})
        ls = out["lockstep"].get(key, {})
        if rt.get("success"):
            p99 = rt["lateness_us"]["p99"]
            allowed = 1.2 * max(bare["late_ticks_over_500us"], 1)
            checks[f"realtime_{key}"] = {
                "lateness_p99_le_50us": {"value": p99, "ok": p99 <= 50.0},
                "overrun_le_1.2x_bare": {
                    "value": rt["overrun_ticks"],
                    "bare": bare["late_ticks_over_500us"],
                    "ok": rt["overrun_ticks"] <= allowed,
                },
                "loop_latency_p99_le_500us": {
                    "value": rt["loop_latency_us"]["p99"],
                    "ok": rt["loop_latency_us"]["p99"] <= 500.0,
                },
                "cpu_total_le_100pct": {
                    "value": rt["cpu_pct_total"],
                    "ok": rt["cpu_pct_total"] <= 100.0,
                },
            }
        if ls.get("success"):
            need = 10.0 if key == "composed" else 3.0
            checks[f"lockstep_{key}"] = {
                f"speed_ge_{need:g}x": {
                    "value": ls["speed_x_realtime"],
                    "ok": ls["speed_x_realtime"] >= need,
                },
            }
    out["targets"] = checks
    print(json.dumps(out, indent=2, allow_nan=True))


if __name__ == "__main__":
    main()
