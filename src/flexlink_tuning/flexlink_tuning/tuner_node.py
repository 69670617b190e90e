"""The tuner node (``ros2 run flexlink_tuning tuner``): GA or BFO over the running node graph.

Runs one tuning job and exits: for every candidate it resets the plant, sets the controller's
gains through its parameter service, runs the episode and scores what it measured
(:class:`flexlink_tuning.graph.GraphEvaluator`); after every iteration it publishes
``tuning_progress`` (flexlink_msgs/TuningProgress) and writes the checkpoint, so a restarted node
with the same ``out_dir`` resumes. Ctrl-C / SIGTERM stop it cleanly (the last checkpoint stays).

Parameters (``ros2 param describe /flexlink/tuner <name>``): ``method``, ``seed``, ``budget``,
``out_dir``, ``settings``, ``mode``, ``graph_namespace``, ``timeout_s``, ``settle_s``.
If a recorder runs in the graph it records every episode (it records the graph's topics).
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rclpy.node import Node
from std_msgs.msg import Header

from flexlink_msgs.msg import TuningProgress
from flexlink_ros import LATCHED_QOS, NodeRuntime, ParamSpec, declare_parameters, run_nodes
from flexlink_tuning.graph import GraphEvaluator
from flexlink_tuning.session import tune
from flexlink_tuning.settings import load_tuning_settings

__all__ = ["TUNER_PARAMS", "TunerNode", "main"]

TUNER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "method",
        "ga",
        "optimizer: thesis 4.2.1 GA or 4.2.2 BFO",
        choices=("ga", "bfo"),
        read_only=True,
    ),
    ParamSpec("seed", 0, "random seed (numpy default_rng)", low=0, high=2**31 - 1, read_only=True),
    ParamSpec(
        "budget",
        0,
        "maximum episodes; 0 = the method's full run",
        low=0,
        high=10**7,
        read_only=True,
    ),
    ParamSpec(
        "out_dir",
        "tuning_out",
        "output directory (checkpoint, gains, history, plots); a restart with the same one resumes",
        read_only=True,
    ),
    ParamSpec(
        "settings", "tuning", "tuning settings YAML (config/tuning.yaml) or path", read_only=True
    ),
    ParamSpec(
        "mode",
        "lockstep",
        "how the plant runs: lockstep (sim) or realtime (real arm: "
        "home and wait for rest between episodes)",
        choices=("lockstep", "realtime"),
        read_only=True,
    ),
    ParamSpec(
        "graph_namespace", "/flexlink", "namespace of the plant and controller", read_only=True
    ),
    ParamSpec(
        "timeout_s",
        30.0,
        "wait this long for a service answer [s]",
        low=0.1,
        high=3600.0,
        read_only=True,
    ),
    ParamSpec(
        "settle_s",
        1.0,
        "realtime: wait at least this long after each reset [s]",
        low=0.0,
        high=600.0,
        read_only=True,
    ),
)


class TunerNode(Node):
    """Tuning job on the graph; see the module docstring."""

    def __init__(self, name: str = "tuner", **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.values = declare_parameters(self, TUNER_PARAMS)
        v = self.values
        self.settings = load_tuning_settings(str(v["settings"]))
        self.pub_progress = self.create_publisher(TuningProgress, "tuning_progress", LATCHED_QOS)
        # the clients and subscriptions of the graph; spun through run_nodes' executor
        self.evaluator = GraphEvaluator(
            self,
            None,
            self.settings.episode,
            self.settings.fitness,
            namespace=str(v["graph_namespace"]),
            mode=str(v["mode"]),
            timeout_s=float(v["timeout_s"]),
            settle_s=float(v["settle_s"]),
        )
        self.stop: threading.Event | None = None
        s = self.settings
        self.max_iterations = (
            s.ga.max_generations
            if v["method"] == "ga"
            else s.bfo.n_chemotactic * s.bfo.n_reproduction * s.bfo.n_elimination
        )

    def publish_progress(self, rec: dict[str, Any]) -> None:
        """Publish one history record as ``tuning_progress``."""
        kp, kd, kf = rec["best_x"]
        self.pub_progress.publish(
            TuningProgress(
                header=Header(stamp=self.get_clock().now().to_msg()),
                method=str(self.values["method"]),
                backend="graph",
                iteration=int(rec["iteration"]),
                max_iterations=int(self.max_iterations),
                evaluations=int(rec["evaluations"]),
                best_fitness=float(rec["best_fitness"]),
                iteration_best_fitness=float(rec["iteration_best_fitness"]),
                mean_fitness=float(rec["mean_fitness"]),
                best_kp=float(kp),
                best_kd=float(kd),
                best_kf=float(kf),
            )
        )
        self.get_logger().info(
            f"iteration {rec['iteration']}: best F {rec['best_fitness']:.6g} m^2 s, "
            f"{rec['evaluations']} episodes"
        )

    def bind_runtime(self, runtime: NodeRuntime) -> None:
        """Spin run_nodes' executor in every wait of the job; stop it on run_nodes' stop flag."""
        self.evaluator.executor = runtime.executor
        self.stop = runtime.stop
        self.evaluator.stop_check = self._check_stop

    def _check_stop(self) -> None:
        if self.stop is not None and self.stop.is_set():
            raise _StoppedError

    def run_forever(self) -> int:
        """Run the job (the whole life of the node, flexlink_ros.run_nodes); the exit code.

        0 when the job is done, 130 when Ctrl-C / SIGTERM stopped it (the last checkpoint is
        kept: a restart with the same ``out_dir`` resumes).
        """
        try:
            self.run_job()
        except _StoppedError:
            self.get_logger().info(
                f"stopped; the checkpoint in {self.values['out_dir']} resumes the job"
            )
            return 130
        return 0

    def run_job(self) -> dict[str, Any]:
        """Wait for the graph, run the tuning and return the summary."""
        v = self.values
        self.evaluator.wait_for_graph()
        summary = tune(
            str(v["method"]),
            self.evaluator,
            Path(str(v["out_dir"])),
            backend="graph",
            settings=self.settings,
            seed=int(v["seed"]),
            budget=int(v["budget"]) or None,
            callback=self.publish_progress,
        )
        self.get_logger().info(
            f"done: {summary['best_gains']} F={summary['best_fitness']:.6g} m^2 s, "
            f"gains in {summary['out']['gains']}"
        )
        return summary


class _StoppedError(Exception):
    """SIGINT/SIGTERM came during the job (raised in the job's waits)."""


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run flexlink_tuning tuner``; returns the exit code.

    0 the job is done, 130 stopped by Ctrl-C / SIGTERM (resumable), 2 bad parameters or
    settings, or the graph refused (``tuner: error: ...``).
    """
    return run_nodes([_tuner_in_flexlink], args)


def _tuner_in_flexlink() -> TunerNode:
    """Return the tuner node in ``/flexlink`` (a ``-r __ns:=`` remap still wins)."""
    return TunerNode(namespace="/flexlink")


if __name__ == "__main__":
    sys.exit(main())
