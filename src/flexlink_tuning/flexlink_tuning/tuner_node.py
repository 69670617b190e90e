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

import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Header

from flexlink_msgs.msg import TuningProgress
from flexlink_ros import LATCHED_QOS, ParamSpec, declare_parameters
from flexlink_tuning.core import TuningError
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
        self.executor_ = SingleThreadedExecutor(context=self.context)
        self.executor_.add_node(self)
        self.evaluator = GraphEvaluator(
            self,
            self.executor_,
            self.settings.episode,
            self.settings.fitness,
            namespace=str(v["graph_namespace"]),
            mode=str(v["mode"]),
            timeout_s=float(v["timeout_s"]),
            settle_s=float(v["settle_s"]),
        )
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


def _raise_interrupt(signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run flexlink_tuning tuner``; returns the exit code."""
    rclpy.init(
        args=list(args) if args is not None else None,
        signal_handler_options=SignalHandlerOptions.NO,
    )
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    node: TunerNode | None = None
    code = 0
    try:
        node = TunerNode(namespace="/flexlink")
        node.run_job()
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 130
    except (TuningError, ValueError, OSError) as exc:
        print(f"tuner: error: {exc}", file=sys.stderr)
        code = 2
    finally:
        signal.signal(signal.SIGTERM, previous)
        if node is not None:
            node.executor_.shutdown(timeout_sec=0.5)
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
