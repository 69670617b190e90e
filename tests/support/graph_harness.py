"""Start real node processes (the installed console scripts) and talk to them from pytest.

- :class:`RunningGraph` starts processes through :class:`flexlink_bringup.launcher.Launcher`
  (process groups, SIGINT -> SIGTERM -> SIGKILL on the way out) with the parameter files that
  ``flexlink up`` would use, and gives the test an :class:`EpisodeClient` on its own rclpy
  context, spun by an ``EventsExecutor`` in the test's thread.
- :class:`Probe` records topics with arrival times (perf_counter) and can play a node (publish
  drives or readings) in the test process.
- Waiting is on the graph (matched publishers/subscribers, services), never a fixed sleep.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from flexlink_bringup.episode import EpisodeClient, init_context, make_executor
from flexlink_bringup.graph import GraphOptions, config_path, ros_args, write_overrides
from flexlink_bringup.launcher import Launcher, ProcessSpec
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

ROOT = Path(__file__).resolve().parents[2]
GA_GAINS = ROOT / "config" / "gains" / "thesis_ga.yaml"

#: Deep best-effort history for probes (a Python subscriber on a loaded machine lags in bursts).
PROBE_QOS = QoSProfile(
    depth=1000,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    history=HistoryPolicy.KEEP_LAST,
    durability=DurabilityPolicy.VOLATILE,
)

#: Which console script runs which node.
EXECUTABLES = {
    "plant": ("flexlink_sim", "plant"),
    "amplifier": ("flexlink_sim", "amplifier"),
    "controller": ("flexlink_control", "controller"),
}


def spin_until(executor: Executor, cond: Callable[[], bool], timeout_s: float, what: str) -> None:
    """Spin ``executor`` until ``cond()``; fail the test with ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        executor.spin_once(timeout_sec=0.02)


@dataclass
class RunningGraph:
    """A set of node processes plus a client node in the test process."""

    launcher: Launcher
    context: Context
    executor: Executor
    client: EpisodeClient
    files: list[Path]
    extra_nodes: list[Node] = field(default_factory=list)

    def node(self, name: str) -> Node:
        """Create another node (a probe) on the test's context and executor."""
        n = Node(name, namespace="/flexlink", context=self.context)
        self.executor.add_node(n)
        self.extra_nodes.append(n)
        return n

    def spin_until(self, cond: Callable[[], bool], timeout_s: float, what: str) -> None:
        """Spin the test's executor until ``cond()`` (see :func:`spin_until`)."""
        self.check_alive()
        spin_until(self.executor, cond, timeout_s, what)

    def check_alive(self) -> None:
        """Fail when a node process has exited."""
        dead = self.launcher.exited()
        if dead:
            raise AssertionError(f"node process exited: {dead}")

    def close(self) -> dict[str, int]:
        """Stop the processes and the client; return the processes' return codes."""
        try:
            for n in [*self.extra_nodes, self.client]:
                self.executor.remove_node(n)
                n.destroy_node()
            self.executor.shutdown(timeout_sec=0.5)
        finally:
            self.context.try_shutdown()
            codes = self.launcher.stop()
        return codes


def write_params(
    tmp: Path, opts: GraphOptions, extra: dict[str, dict[str, Any]] | None = None
) -> list[Path]:
    """Return the parameter files of a test graph: graph.yaml, gains, overrides (+ ``extra``)."""
    opts.params = {k: dict(v) for k, v in (extra or {}).items()}
    files = [config_path("graph.yaml")]
    if opts.gains is not None:
        files.append(Path(opts.gains))
    files.append(write_overrides(opts, tmp / "overrides.yaml"))
    return files


def start_graph(
    tmp: Path,
    nodes: tuple[str, ...] = ("plant", "amplifier", "controller"),
    *,
    mode: str = "lockstep",
    composed: bool = False,
    gains: Path | None = GA_GAINS,
    params: dict[str, dict[str, Any]] | None = None,
    wait: bool = True,
    continuous: bool = False,
    collect: bool = True,
) -> RunningGraph:
    """Start ``nodes`` as separate processes (or one composed process) and a client.

    ``continuous``: the continuous realtime mode (:class:`GraphOptions`), as ``flexlink up
    --forever`` starts it. ``collect`` false: the client subscribes no 1 kHz topic of its own.
    """
    opts = GraphOptions(
        mode=mode, composed=composed, record=False, gains=gains, continuous=continuous
    )
    files = write_params(tmp, opts, params)
    args = ros_args(files)
    if composed:
        import sys  # noqa: PLC0415

        specs = [
            ProcessSpec("composed", "", sys.executable, ("-m", "flexlink_bringup.composed", *args))
        ]
    else:
        specs = [ProcessSpec(n, *EXECUTABLES[n], args) for n in nodes]
    log = tmp / "nodes.log"
    out = log.open("ab")
    launcher = Launcher(specs, stdout=out, stderr=out)
    launcher.start()
    context = init_context()
    client = EpisodeClient(context=context, collect=collect)
    executor = make_executor(context)
    executor.add_node(client)
    graph = RunningGraph(launcher, context, executor, client, files)
    if wait and set(nodes) == {"plant", "amplifier", "controller"}:
        try:
            deadline = time.monotonic() + 60.0
            while True:
                graph.check_alive()
                try:
                    client.wait_for_graph(executor, timeout_s=1.0)
                    break
                except Exception:
                    if time.monotonic() > deadline:
                        raise
        except BaseException:
            graph.close()
            raise
    return graph


def node_log(tmp: Path) -> str:
    """Return what the node processes printed (for assertion messages)."""
    path = tmp / "nodes.log"
    return path.read_text(errors="replace") if path.exists() else ""


def load_yaml(path: Path) -> Any:
    """Read a YAML file."""
    return yaml.safe_load(path.read_text())
