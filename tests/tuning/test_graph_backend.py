"""Graph backend and tuner node on a real lockstep node graph (plant, amplifier, controller).

The same gains scored on the graph (encoder + strain gauge received by tick) and on the batch
backend give the same fitness to numerical precision; the tuner node runs a small GA on the graph,
publishes ``tuning_progress`` and writes gains whose batch fitness is the one it reported.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rclpy
import yaml
from flexlink_bringup.graph import GraphOptions, graph_processes, params_files, write_overrides
from flexlink_bringup.launcher import Launcher, find_executable
from flexlink_tuning.batch import BatchBackend
from flexlink_tuning.graph import GraphBackend
from flexlink_tuning.outputs import read_gains_yaml
from flexlink_tuning.settings import EpisodeSettings, FitnessSettings
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rounding import U, sum_order_rtol

from flexlink_msgs.msg import TuningProgress

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[2]
EPISODE = EpisodeSettings(preset="link2", model="amm", setpoint_rad=0.5, duration_s=0.8)
FITNESS = FitnessSettings()


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    tmp = tmp_path_factory.mktemp("graph")
    opts = GraphOptions(
        mode="lockstep",
        record=False,
        preset="link2",
        model="amm",
        params={"plant": {"noise_seed": -1}},  # --preset sets plant, controller, amplifier
    )
    files = params_files(opts, write_overrides(opts, tmp / "overrides.yaml"))
    with Launcher(
        graph_processes(opts, files), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    ):
        yield


def test_graph_and_batch_give_the_same_fitness(graph: None) -> None:
    gains = np.array([[17.9569, 3.9904, 1.2505], [17.3955, 1.8010, 17.6588], [3.0, 0.5, 8.0]])
    backend = GraphBackend(EPISODE, FITNESS, mode="lockstep", timeout_s=60.0)
    try:
        f_graph = backend(gains)
        episode = backend.evaluator.run_one(gains[0])
    finally:
        backend.close()
    batch = BatchBackend(EPISODE, FITNESS)
    rec = batch.simulate(gains)
    f_batch = batch.score(rec)
    # The graph's plant steps one arm (B = 1), the batch three: their matrix products may sum
    # in other orders, ~1e-12 of the state apart over an episode (tests/sim/test_plant.py). That
    # reaches the loop only through the quantized encoder and ADC readings, which it leaves
    # alone unless a reading sits within it of a step (~3e-10 per reading, ~1e-6 per run: this
    # test would then fail on the encoder line). So the measured tip positions are equal and
    # the fitness differs at most by the order of the score's sum over T ticks (pairwise for
    # B = 1, row by row for B = 3) of non-negative terms: rtol 2 gamma_T (+ 2u, the penalty).
    rtol = sum_order_rtol(round(EPISODE.duration_s / EPISODE.dt_s)) + 2 * U
    np.testing.assert_allclose(f_graph, f_batch, rtol=rtol, atol=0.0)
    # sample for sample: what the graph measured is what the offline simulator measured
    np.testing.assert_array_equal(episode.encoder_angle_rad, rec.encoder_angle_rad[:, 0])
    np.testing.assert_allclose(
        episode.tip_deflection_m, rec.sg_tip_deflection_m[:, 0], rtol=0, atol=1e-15
    )
    assert episode.length_m == pytest.approx(0.22)
    assert len(set(np.round(f_graph, 12))) == 3  # different gains, different scores


def test_thesis_bfo_gains_on_link2_are_unsafe_on_the_graph_too(graph: None) -> None:
    """Both backends score the thesis' BFO gains unsafe, with the same reasons."""
    bfo = np.array([17.3955, 1.8010, 17.6588])
    backend = GraphBackend(EPISODE, FITNESS, mode="lockstep", timeout_s=60.0)
    try:
        backend.evaluator.wait_for_graph()
        episode = backend.evaluator.run_one(bfo)
        score = backend.evaluator.score_details(episode)
    finally:
        backend.close()
    reasons = score.reasons[0]
    assert any(r.startswith("adc_clipping:") for r in reasons), reasons
    assert score.fitness[0] > FITNESS.penalty_m2s
    batch = BatchBackend(EPISODE, FITNESS)
    assert batch.unsafe(bfo) == reasons
    np.testing.assert_allclose(score.fitness, batch.score(batch.simulate(bfo[None, :])), rtol=1e-12)


def _tuner_command(tmp_path: Path, out: Path, max_generations: int) -> list[str]:
    """``ros2 run flexlink_tuning tuner`` for a GA of 4 on this module's episode, into ``out``."""
    exe = find_executable("flexlink_tuning", "tuner")
    assert exe is not None, "ros2 run flexlink_tuning tuner: not installed"
    raw = yaml.safe_load((ROOT / "config" / "tuning.yaml").read_text())
    raw["episode"].update(duration_s=EPISODE.duration_s)
    raw["ga"].update(population=4, max_generations=max_generations)
    settings = tmp_path / "tuning.yaml"
    settings.write_text(yaml.safe_dump(raw))
    return [
        str(exe),
        "--ros-args",
        "-r",
        "__ns:=/flexlink",
        "-p",
        "method:=ga",
        "-p",
        f"out_dir:={out}",
        "-p",
        f"settings:={settings}",
        "-p",
        "timeout_s:=60.0",
    ]


def test_tuner_node_runs_a_ga_on_the_graph(graph: None, tmp_path: Path) -> None:
    out = tmp_path / "out"
    args = _tuner_command(tmp_path, out, max_generations=2)

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("progress_listener", context=context)
    ex = SingleThreadedExecutor(context=context)
    ex.add_node(node)
    got: list[TuningProgress] = []
    qos = QoSProfile(
        depth=10,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    node.create_subscription(TuningProgress, "/flexlink/tuning_progress", got.append, qos)
    proc = subprocess.Popen(
        [*args, "-p", "seed:=4"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=dict(os.environ),
    )
    try:
        deadline = time.monotonic() + 240
        while proc.poll() is None and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.1)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
    finally:
        if proc.poll() is None:
            proc.terminate()
        log = proc.communicate(timeout=20)[0]
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert proc.returncode == 0, log
    summary = json.loads((out / "summary.json").read_text())
    assert summary["backend"] == "graph" and summary["generations"] == 2
    assert summary["evaluations"] == 4 + 2
    assert got, "no tuning_progress received"
    assert got[-1].method == "ga" and got[-1].backend == "graph"
    assert got[-1].best_fitness == pytest.approx(summary["best_fitness"], rel=1e-12)
    gains = read_gains_yaml(out / "best_gains.yaml")
    f_batch = BatchBackend(EPISODE, FITNESS)(gains[None, :])[0]
    assert f_batch == pytest.approx(summary["best_fitness"], rel=1e-12, abs=1e-15)


def test_a_signal_stops_the_tuner_node_with_130_and_keeps_its_checkpoint(
    graph: None, tmp_path: Path
) -> None:
    """Ctrl-C mid-job: exit code 130, no traceback, the last checkpoint kept (resumable)."""
    out = tmp_path / "out"
    args = _tuner_command(tmp_path, out, max_generations=50)
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    checkpoint = out / "checkpoint.json"
    try:
        deadline = time.monotonic() + 240
        while not checkpoint.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert checkpoint.exists() and proc.poll() is None, "no generation was checkpointed"
        proc.send_signal(signal.SIGINT)
        log = proc.communicate(timeout=60)[0]  # at most one episode and its drain
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, log
    assert "Traceback" not in log and "resumes the job" in log, log
    state = json.loads(checkpoint.read_text())["state"]  # whole: written atomically
    assert state["evaluations"] >= 4 and not state["done"], state
    assert not (out / "summary.json").exists()
