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
  process (% of one core over the episode), and the lockstep speed as a multiple of real time;
- ``bare_relay``: the machine's own floor for lockstep speed, no graph logic: three roles in a
  ring (``plant`` publishes tick k on ``relay_a``, ``controller`` republishes it on ``relay_b``,
  ``amplifier`` on ``relay_c``, and the plant publishes tick k+1 when k comes back; one tick in
  flight, the current tick republished after 20 ms without an answer), each on an
  ``EventsExecutor`` spun as the graph's nodes are (``spin_once`` with a timeout), with the
  graph's ``COMMAND_QOS`` and ``MotorCommand`` messages, on topics under a namespace unique to
  the run (``/flexlink_relay<pid>_<variant>``). ``multi_process``: the plant in this process,
  the other two as child processes of this file; ``composed``: the three nodes in this process
  on one executor. ``duration`` x 1 kHz ticks, at most 10000, after 100 warm-up ticks; reports
  ticks, wall time, speed as a multiple of real time, resends, CPU per process and in total (%
  of one core over the measured window) and CPU microseconds per tick.

``machine`` also names the cpuidle driver and the guest halt-polling window
(``guest_halt_poll_ns``): on this VM (0) an idle vCPU halts at once and every cross-process
wake-up pays a VM exit, which sets much of the multi-process numbers.

Targets (issue 4, this 2-core machine) are checked and reported under ``targets``; the lockstep
ones carry the bare relay's speed (``bare_relay_speed_x_realtime``) beside the graph's.
Run: ``python bench/graph.py [--duration 60] [--setpoint 0.5] [--relay-only]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import psutil
import rclpy
from flexlink_bringup.episode import EpisodeClient, init_context, make_executor
from flexlink_bringup.graph import (
    GraphOptions,
    config_path,
    graph_environment,
    ros_args,
    write_overrides,
)
from flexlink_bringup.launcher import Launcher, ProcessSpec
from flexlink_record.foxglove_bridge import FoxgloveWatcher
from rclpy.executors import Executor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from flexlink_msgs.msg import MotorCommand
from flexlink_ros import COMMAND_QOS, percentiles_us, ros_session

ROOT = Path(__file__).resolve().parents[1]
LATE_S = 500e-6
RELAY_ROLES = ("plant", "controller", "amplifier")
RELAY_TOPICS = ("relay_a", "relay_b", "relay_c")  # published by the role of the same index
TICK_TOPICS = tuple(  # one message per tick each
    f"/flexlink/{t}"
    for t in (
        "encoder",
        "strain_gauge",
        "joint_states",
        "ground_truth",
        "motor_voltage",
        "motor_drive",
    )
)
RELAY_STOP = 2**64 - 1  # the tick (uint64) of the plant's final "stop" message
RELAY_RESEND_S = 0.02
RELAY_LINGER_S = 0.2  # a role forwards stop messages this long before it exits
RELAY_MAX_TICKS = 10_000
RELAY_WARMUP_TICKS = 100


def idle_polling() -> dict[str, Any]:
    """How an idle CPU waits here: the cpuidle driver and the guest halt-polling window.

    On a VM with ``haltpoll`` and ``guest_halt_poll_ns`` 0 every idle vCPU halts at once, and
    waking it (a message for another process, a timer) costs a VM exit and entry: that is most
    of a cross-process message's latency here (docs/graph.md). ``None`` where the file is absent.
    """

    def read(path: str) -> str | None:
        try:
            return Path(path).read_text().strip()
        except OSError:
            return None

    poll = read("/sys/module/haltpoll/parameters/guest_halt_poll_ns")
    return {
        "cpuidle_driver": read("/sys/devices/system/cpu/cpuidle/current_driver"),
        "guest_halt_poll_ns": int(poll) if poll is not None else None,
    }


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


class _RelayForwarder:
    """Republish every message of ``src`` on ``dst``; forward the stop message, then stop."""

    def __init__(self, node: Node, src: str, dst: str) -> None:
        self.stopped_at: float | None = None  # monotonic time of the first stop message
        self._pub = node.create_publisher(MotorCommand, dst, COMMAND_QOS)
        node.create_subscription(MotorCommand, src, self._on_message, COMMAND_QOS)

    def _on_message(self, msg: MotorCommand) -> None:
        self._pub.publish(msg)
        if msg.tick == RELAY_STOP and self.stopped_at is None:
            self.stopped_at = time.monotonic()

    def done(self, linger_s: float = RELAY_LINGER_S) -> bool:
        """True ``linger_s`` after the first stop: until then repeated stops are forwarded too.

        A role that left at once could take its only forwarded stop with it (a best-effort
        message still in flight when the process ends), and the next role would never stop.
        """
        return self.stopped_at is not None and time.monotonic() - self.stopped_at > linger_s


def _relay_forwarder(node: Node, role: str) -> _RelayForwarder:
    i = RELAY_ROLES.index(role)
    return _RelayForwarder(node, RELAY_TOPICS[i - 1], RELAY_TOPICS[i])


class _RelayPlant:
    """Publish tick k on ``relay_a``; publish k+1 when k comes back on ``relay_c``."""

    def __init__(self, node: Node) -> None:
        self.node = node
        self._pub = node.create_publisher(MotorCommand, RELAY_TOPICS[0], COMMAND_QOS)
        node.create_subscription(MotorCommand, RELAY_TOPICS[-1], self._on_message, COMMAND_QOS)
        self._msg = MotorCommand()
        self.tick = 0
        self._end = 0
        self._sent_at = 0.0
        self.resends = 0

    def _send(self, tick: int) -> None:
        self._msg.tick = tick
        self._pub.publish(self._msg)
        self._sent_at = time.perf_counter()

    def _on_message(self, msg: MotorCommand) -> None:
        if msg.tick != self.tick or self.tick >= self._end:
            return  # a duplicate (after a resend), a stale answer or the echoed stop
        self.tick += 1
        if self.tick < self._end:
            self._send(self.tick)

    def wait_matched(self, executor: Executor, timeout_s: float = 30.0) -> None:
        """Spin until every relay topic has its publisher and subscriber (graph counts)."""
        until = time.monotonic() + timeout_s
        node = self.node
        while not (
            self._pub.get_subscription_count() >= 1
            and all(
                node.count_publishers(t) >= 1 and node.count_subscribers(t) >= 1
                for t in RELAY_TOPICS
            )
        ):
            if time.monotonic() > until:
                raise RuntimeError(f"the relay did not match within {timeout_s:g} s")
            executor.spin_once(timeout_sec=0.02)

    def run(self, executor: Executor, count: int, timeout_s: float = 120.0) -> float:
        """Relay ``count`` ticks round the ring; return the wall time [s]."""
        self._end = self.tick + count
        t0 = time.perf_counter()
        self._send(self.tick)
        while self.tick < self._end:
            executor.spin_once(timeout_sec=RELAY_RESEND_S / 4)
            now = time.perf_counter()
            if self.tick < self._end and now - self._sent_at > RELAY_RESEND_S:
                self.resends += 1
                self._send(self.tick)
            if now - t0 > timeout_s:
                raise RuntimeError(f"relay stuck at tick {self.tick} after {timeout_s:g} s")
        return time.perf_counter() - t0

    def send_stop(self) -> None:
        self._send(RELAY_STOP)


def _relay_measure(
    plant: _RelayPlant, executor: Executor, ticks: int, pids: dict[str, int]
) -> dict[str, Any]:
    """Warm up, then relay ``ticks`` ticks; speed and CPU of ``pids`` over that window."""
    plant.wait_matched(executor)
    plant.run(executor, RELAY_WARMUP_TICKS)
    resends0 = plant.resends
    cpu0 = _cpu(pids)
    wall = plant.run(executor, ticks)
    cpu1 = _cpu(pids)
    cpu = {k: 100.0 * (cpu1[k] - cpu0[k]) / wall for k in pids}
    total_cpu_s = sum(cpu1[k] - cpu0[k] for k in pids)
    return {
        "success": True,
        "ticks": ticks,
        "warmup_ticks": RELAY_WARMUP_TICKS,
        "wall_s": wall,
        "speed_x_realtime": ticks * 1e-3 / wall,
        "resends": plant.resends - resends0,
        "cpu_pct_per_process": cpu,
        "cpu_pct_total": float(sum(cpu.values())),
        "cpu_us_per_tick": total_cpu_s / ticks * 1e6,
    }


def relay_multi_process(ticks: int, tmp: Path) -> dict[str, Any]:
    """The bare relay through three processes: the plant here, the other roles as children."""
    ns = f"/flexlink_relay{os.getpid()}_multi_process"
    procs: dict[str, subprocess.Popen[bytes]] = {}
    context = init_context()
    executor = EventsExecutor(context=context)
    node = rclpy.create_node("relay_plant", namespace=ns, context=context)
    log = (tmp / "relay.log").open("ab")
    try:
        plant = _RelayPlant(node)
        executor.add_node(node)
        for role in RELAY_ROLES[1:]:
            argv = [sys.executable, __file__, "--relay-role", role, "--relay-namespace", ns]
            procs[role] = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT)
        pids = {"plant": os.getpid(), **{role: p.pid for role, p in procs.items()}}
        result = _relay_measure(plant, executor, ticks, pids)
        t_stop = time.monotonic()  # stop messages until the children are gone (then SIGINT)
        while any(p.poll() is None for p in procs.values()) and time.monotonic() < t_stop + 5.0:
            plant.send_stop()
            executor.spin_once(timeout_sec=RELAY_RESEND_S)
        result["children_exited_on_stop"] = all(p.poll() is not None for p in procs.values())
        result["children_stop_s"] = time.monotonic() - t_stop
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs.values():
            try:
                p.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log.close()
        executor.remove_node(node)
        node.destroy_node()
        executor.shutdown(timeout_sec=0.5)
        context.try_shutdown()
    result["child_exit_codes"] = {role: p.returncode for role, p in procs.items()}
    return result


def relay_composed(ticks: int) -> dict[str, Any]:
    """The bare relay through three nodes in this process on one ``EventsExecutor``."""
    ns = f"/flexlink_relay{os.getpid()}_composed"
    context = init_context()
    executor = EventsExecutor(context=context)
    nodes = [
        rclpy.create_node(f"relay_{role}", namespace=ns, context=context) for role in RELAY_ROLES
    ]
    try:
        plant = _RelayPlant(nodes[0])
        for n, role in zip(nodes[1:], RELAY_ROLES[1:], strict=True):
            _relay_forwarder(n, role)  # the node's subscription keeps it alive
        for n in nodes:
            executor.add_node(n)
        result = _relay_measure(plant, executor, ticks, {"composed": os.getpid()})
    finally:
        for n in nodes:
            executor.remove_node(n)
            n.destroy_node()
        executor.shutdown(timeout_sec=0.5)
        context.try_shutdown()
    return result


def relay_role(role: str, namespace: str) -> None:
    """A child of :func:`relay_multi_process`: forward until stop, SIGINT or the parent's exit."""
    parent = os.getppid()
    with ros_session([]) as stop:
        node = rclpy.create_node(f"relay_{role}", namespace=namespace)
        forwarder = _relay_forwarder(node, role)
        executor = EventsExecutor()
        executor.add_node(node)
        try:
            while not stop.is_set() and not forwarder.done() and os.getppid() == parent:
                executor.spin_once(timeout_sec=0.05)
        finally:
            executor.remove_node(node)
            node.destroy_node()
            executor.shutdown(timeout_sec=0.5)


def bare_relay(duration_s: float, tmp: Path) -> dict[str, Any]:
    """Both bare relay variants, ``duration_s`` x 1 kHz ticks each (at most 10000)."""
    ticks = min(max(round(duration_s * 1000), 1), RELAY_MAX_TICKS)
    out: dict[str, Any] = {}
    runs = {
        "multi_process": lambda: relay_multi_process(ticks, tmp),
        "composed": lambda: relay_composed(ticks),
    }
    for key, run in runs.items():
        try:
            out[key] = run()
        except Exception as exc:
            out[key] = {"success": False, "reason": repr(exc)}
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
            per_topic = dict(watcher.per_topic) if watcher is not None else {}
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
        "plant_scheduling": s.get("scheduling"),
        "cpu_pct_per_process": cpu,
        "cpu_pct_total": float(sum(cpu.values())),
        **({"bridge_messages_to_client": bridged} if bridge else {}),
        # best effort: the share of the episode's ticks that reached the WebSocket client, per
        # per-tick topic (the tests check what arrives is right and in order; this is the rate)
        **(
            {
                "bridge_delivered_fraction": {
                    t: round(c / result.ticks, 4)
                    for t, c in sorted(per_topic.items())
                    if result.ticks and t in TICK_TOPICS
                }
            }
            if bridge
            else {}
        ),
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--duration", type=float, default=60.0, help="seconds per run")
    parser.add_argument("--setpoint", type=float, default=0.5)
    parser.add_argument(
        "--relay-only", action="store_true", help="run only the bare relay (a quick look)"
    )
    parser.add_argument("--relay-role", choices=RELAY_ROLES[1:], help=argparse.SUPPRESS)
    parser.add_argument("--relay-namespace", help=argparse.SUPPRESS)
    args = parser.parse_args()
    # The graph's middleware settings, as flexlink up gives them (the relay roles inherit them).
    os.environ.update(graph_environment(os.environ))
    if args.relay_role:
        relay_role(args.relay_role, args.relay_namespace)
        return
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
            **idle_polling(),
            "fastdds_profiles_file": os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE"),
        },
    }
    if args.relay_only:
        out["bare_relay"] = bare_relay(args.duration, tmp)
        print(json.dumps(out, indent=2, allow_nan=True))
        return
    out["bare_loop"] = bare_loop(args.duration)
    out["bare_relay"] = bare_relay(args.duration, tmp)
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
                "bare_relay_speed_x_realtime": out["bare_relay"][key].get("speed_x_realtime"),
            }
    out["targets"] = checks
    print(json.dumps(out, indent=2, allow_nan=True))


if __name__ == "__main__":
    main()
