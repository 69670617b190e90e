"""The ``graph`` backend: score candidates on the running node graph (simulated or real arm).

For each candidate, one after the other (one graph runs one episode at a time):

1. set ``kp``, ``kd``, ``kf`` through the controller's standard parameter service
   (``<ns>/controller/set_parameters``, rcl_interfaces/srv/SetParameters), with ``theta_d``;
2. ``<ns>/plant/reset_episode`` (setpoint and duration from the tuning settings; the plant
   publishes the latched ``setpoint`` the controller regulates to). In ``realtime`` mode (the
   real arm) the reset homes the arm, and the backend then waits ``settle_s`` and until the
   encoder reports no motion before the episode starts;
3. ``<ns>/plant/run_episode``, while collecting ``encoder``, ``strain_gauge`` and ``motor_drive``
   by tick (and ``ground_truth``'s limit flags when a simulated plant publishes them);
4. score ``p = L * encoder angle + strain-gauge deflection`` with
   :func:`flexlink_tuning.scoring.score_details`, the function the batch backend uses, with
   ``L`` from the plant's ``setpoint`` message (``tip_position_m / hub_angle_rad``), and the
   unsafe rules on the received bridge voltage, deflection, encoder angle, drive current and
   saturation flags (ADC range and I^2t constants from the episode's preset).

A tick missing from what was received (a best-effort encoder or strain-gauge message lost; in
lockstep also a motor drive, which the I^2t replay needs) makes the episode be run again (up to
``retries`` times), so the score is always computed on every tick. In realtime a tick may have
no drive at all (a reading the controller did not get): the replay holds the previous current,
as the plant holds the newest drive (:func:`held`).

This module imports rclpy (node layer); the optimizers and scoring do not.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import rclpy
from flexlink_ros.graph_client import GraphClient, TickRecorder
from flexlink_sim.params import load_preset
from numpy.typing import NDArray
from rclpy.context import Context
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions

from flexlink_msgs.msg import (
    EncoderReading,
    MotorDrive,
    PlantGroundTruth,
    Setpoint,
    StrainGaugeReading,
)
from flexlink_ros import LATCHED_QOS
from flexlink_tuning.core import GAIN_NAMES, TuningError
from flexlink_tuning.scoring import EpisodeScore, score_details
from flexlink_tuning.settings import EpisodeSettings, FitnessSettings

__all__ = ["GraphBackend", "GraphEpisode", "GraphError", "GraphEvaluator", "MultiGraphBackend"]

#: Deep best-effort queue: compatible with the sensor-data publishers, loses nothing at 1 kHz.
_STREAM_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5000,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)


class GraphError(TuningError):
    """The graph is not there, a service refused or timed out, or ticks stayed missing."""


@dataclass
class GraphEpisode:
    """What one graph episode measured (arrays of shape (T,), by tick).

    Attributes
    ----------
    time_s : ndarray
        ``tick * dt`` [s].
    encoder_angle_rad, tip_deflection_m : ndarray
        Encoder angle [rad], strain-gauge deflection [m].
    bridge_voltage_v, current_a : ndarray
        Sampled strain-gauge voltage [V]; amplifier current reference [A] (NaN where a
        ``motor_drive`` message was not received: realtime only, lockstep re-runs).
    saturated, limit_low, limit_high : ndarray of bool
        Amplifier clipped the command; limit switches (False when not published).
    length_m, setpoint_rad : float
        L [m] and theta_d [rad] from the plant's ``setpoint`` message.
    wall_time_s : float
        Wall time of ``run_episode`` [s].
    late_ticks : int
        Realtime: ticks whose drive was late.
    """

    time_s: NDArray[np.float64]
    encoder_angle_rad: NDArray[np.float64]
    tip_deflection_m: NDArray[np.float64]
    bridge_voltage_v: NDArray[np.float64]
    current_a: NDArray[np.float64]
    saturated: NDArray[np.bool_]
    limit_low: NDArray[np.bool_]
    limit_high: NDArray[np.bool_]
    length_m: float
    setpoint_rad: float
    wall_time_s: float
    late_ticks: int

    @property
    def measured_tip_position_m(self) -> NDArray[np.float64]:
        """``L * encoder angle + deflection`` [m], shape (T,)."""
        return self.length_m * self.encoder_angle_rad + self.tip_deflection_m


def held(values: NDArray[np.float64]) -> NDArray[np.float64]:
    """Fill NaN entries with the previous finite value (zero-order hold; 0 before the first).

    Parameters
    ----------
    values : ndarray, shape (T,)
        A per-tick record with NaN where a sample was not received.
    """
    x = np.asarray(values, dtype=np.float64)
    known = np.isfinite(x)
    last = np.maximum.accumulate(np.where(known, np.arange(x.size), -1))
    return np.where(last >= 0, x[np.maximum(last, 0)], 0.0)


class GraphEvaluator:
    """Evaluate gains on the graph through ``node`` (which the caller spins via ``executor``).

    Parameters
    ----------
    node : rclpy.node.Node
        The node that owns the clients and subscriptions (the tuner node or a private one).
    executor : rclpy.executors.Executor or None
        Executor ``node`` is added to; spun here while waiting (None: set :attr:`executor`
        before the first wait, as the tuner node does once run_nodes has made it).
    episode, fitness : EpisodeSettings, FitnessSettings
        Setpoint, duration and the scoring rule.
    namespace : str
        Namespace of the graph (``/flexlink``).
    mode : {"lockstep", "realtime"}
        How the plant runs; ``realtime`` adds the home-and-settle wait.
    timeout_s : float
        Limit for each service answer [s] (an episode gets ``timeout_s + 20 * duration``).
    settle_s : float
        Realtime: wait at least this long after the reset [s].
    retries : int
        Re-runs of an episode with missing ticks (encoder, strain gauge; in lockstep also
        motor drive).
    """

    def __init__(
        self,
        node: Node,
        executor: Executor | None,
        episode: EpisodeSettings,
        fitness: FitnessSettings,
        *,
        namespace: str = "/flexlink",
        mode: str = "lockstep",
        timeout_s: float = 30.0,
        settle_s: float = 1.0,
        retries: int = 4,
    ) -> None:
        if mode not in ("lockstep", "realtime"):
            raise GraphError(f"mode must be lockstep or realtime, got {mode!r}")
        self.node = node
        self.episode, self.fitness = episode, fitness
        self.mode, self.timeout_s, self.settle_s, self.retries = mode, timeout_s, settle_s, retries
        ns = namespace.rstrip("/")
        self.graph = GraphClient(node, executor, namespace=ns, error=GraphError)
        self._enc = TickRecorder(
            node,
            EncoderReading,
            f"{ns}/encoder",
            ("angle_rad",),
            _STREAM_QOS,
            on_message=self._on_enc,
        )
        self._sg = TickRecorder(
            node,
            StrainGaugeReading,
            f"{ns}/strain_gauge",
            ("tip_deflection_m", "bridge_voltage_v"),
            _STREAM_QOS,
        )
        self._drive = TickRecorder(
            node, MotorDrive, f"{ns}/motor_drive", ("current_a", "saturated"), _STREAM_QOS
        )
        self._truth = TickRecorder(
            node,
            PlantGroundTruth,
            f"{ns}/ground_truth",
            ("limit_low", "limit_high"),
            _STREAM_QOS,
        )
        self._recorders = [self._enc, self._sg, self._drive, self._truth]
        self.setpoint: Setpoint | None = None
        self.episodes = 0
        self.episode_wall_s = 0.0
        node.create_subscription(Setpoint, f"{ns}/setpoint", self._on_setpoint, LATCHED_QOS)
        self._enc_topic = f"{ns}/encoder"
        self._last_enc = (0.0, math.nan)

    @property
    def executor(self) -> Executor | None:
        """Return the executor spun in every wait (the graph client's)."""
        return self.graph.executor

    @executor.setter
    def executor(self, executor: Executor | None) -> None:
        self.graph.executor = executor

    @property
    def stop_check(self) -> Callable[[], None] | None:
        """Return the check called in every wait (it raises to abandon the wait, e.g. Ctrl-C)."""
        return self.graph.stop_check

    @stop_check.setter
    def stop_check(self, check: Callable[[], None] | None) -> None:
        self.graph.stop_check = check

    # -------------------------------------------------------------- callbacks
    def _on_enc(self, msg: EncoderReading) -> None:
        self._last_enc = (time.monotonic(), msg.angle_rad)

    def _on_setpoint(self, msg: Setpoint) -> None:
        self.setpoint = msg

    # -------------------------------------------------------------- plumbing
    def wait_for_graph(self, timeout_s: float | None = None) -> None:
        """Spin until the plant's services and the controller's parameter service exist."""
        limit = self.timeout_s if timeout_s is None else timeout_s
        missing: list[str] = []

        def up() -> bool:
            missing[:] = self.graph.missing_services()
            if not self.graph.controller_params.services_are_ready():
                missing.append(f"{self.graph.controller_params.remote_node_name}/set_parameters")
            if self.node.count_publishers(self._enc_topic) < 1:
                missing.append(f"a publisher of {self._enc_topic}")
            return not missing

        if not self.graph.spin_until(up, limit):
            raise GraphError(f"graph not up after {limit:.0f} s: missing {', '.join(missing)}")

    def plant_parameters(
        self, names: tuple[str, ...] = ("preset", "model"), timeout_s: float | None = None
    ) -> dict[str, Any]:
        """Return the running plant's (or driver's) parameters ``names`` (its parameter service).

        Raises
        ------
        GraphError
            When neither ``<ns>/plant`` nor ``<ns>/driver`` answers within ``timeout_s``.
        """
        return self.graph.plant_parameters(
            names, self.timeout_s if timeout_s is None else timeout_s
        )

    def set_gains(self, gains: NDArray[np.float64]) -> None:
        """Set ``kp, kd, kf`` (and ``theta_d``) on the controller; raise naming a refusal.

        ``theta_d`` is set too, to the episode's setpoint, so the controller regulates to it
        from tick 0 even if the plant's latched ``setpoint`` message reaches it late.
        """
        values = dict(zip(GAIN_NAMES, (float(g) for g in gains), strict=True))
        try:
            self.graph.set_controller(
                self.timeout_s, **values, theta_d=float(self.episode.setpoint_rad)
            )
        except GraphError as exc:
            raise GraphError(f"gains {gains.tolist()}: {exc}") from None

    def _wait_still(self) -> None:
        """Realtime: wait ``settle_s``, then until the encoder angle stops changing."""
        self.graph.spin_for(self.settle_s, 0.05)
        deadline = time.monotonic() + self.timeout_s
        prev = self._last_enc[1]
        while time.monotonic() < deadline:
            self.graph.spin(0.2)
            now = self._last_enc[1]
            if now == prev or math.isnan(now):  # no motion (or no stream between episodes)
                return
            prev = now
        raise GraphError(f"the arm did not come to rest within {self.timeout_s:.0f} s")

    def _missing_ticks(self, n: int) -> bool:
        """Whether a tick of ``range(n)`` lacks a reading (or, in lockstep, a drive)."""
        # Lockstep answers every tick with one drive: a missing one was lost on the way
        # here, and the I^2t replay of the score (fold-back) needs each tick's current (the
        # state hovers at the threshold while folded back: one lost drive at peak current
        # hid a fold-back from the score, a CI failure of test_graph_backend). Realtime
        # may have no drive for a tick (a reading the controller did not get): held.
        needed = [self._enc, self._sg] + ([self._drive] if self.mode == "lockstep" else [])
        return any(len(r) < n or any(j not in r for j in range(n)) for r in needed)

    def run_one(self, gains: NDArray[np.float64]) -> GraphEpisode:
        """Run one episode with ``gains`` and return what was measured, by tick."""
        ep = self.episode
        n = ep.n_ticks
        self.set_gains(np.asarray(gains, dtype=np.float64))
        for attempt in range(self.retries + 1):
            self.graph.reset(
                setpoint_rad=ep.setpoint_rad, duration_s=ep.duration_s, timeout_s=self.timeout_s
            )
            if self.mode == "realtime":
                self._wait_still()
            # the latched setpoint of this reset (length and target)
            if not self.graph.spin_until(
                lambda: (
                    self.setpoint is not None and self.setpoint.hub_angle_rad == ep.setpoint_rad
                ),
                self.timeout_s,
                0.02,
            ):
                raise GraphError("no setpoint message from the plant after reset_episode")
            run = self.graph.run(
                duration_s=ep.duration_s,
                timeout_s=self.timeout_s + 20.0 * ep.duration_s,
                recorders=self._recorders,
            )
            self.graph.drain(
                self._recorders,
                1.0,
                lambda: len(self._enc) >= n and len(self._sg) >= n and len(self._drive) >= n,
                0.01,
            )
            if not run.success:
                raise GraphError(f"run_episode failed: {run.message}")
            try:
                ran = json.loads(run.message).get("mode", self.mode)
            except (ValueError, AttributeError):
                ran = self.mode
            if ran != self.mode:
                raise GraphError(
                    f"the plant ran in {ran!r} mode, not {self.mode!r}: another graph on this "
                    "ROS domain? (set ROS_DOMAIN_ID)"
                )
            if not self._missing_ticks(n):
                break
            self.node.get_logger().warning(
                f"episode {self.episodes}: {n - len(self._enc)} encoder / {n - len(self._sg)} "
                f"strain-gauge / {n - len(self._drive)} motor-drive ticks missing, run "
                f"{attempt + 1} of {self.retries + 1}"
            )
        else:
            raise GraphError(f"ticks still missing after {self.retries + 1} runs")
        self.episodes += 1
        self.episode_wall_s += float(run.wall_time_s)
        sp = self.setpoint
        assert sp is not None  # waited for above
        length = sp.link_length_m or sp.tip_position_m / sp.hub_angle_rad
        ticks = range(n)
        return GraphEpisode(
            time_s=np.arange(n, dtype=np.float64) * ep.dt_s,
            encoder_angle_rad=self._enc.column("angle_rad", ticks).astype(np.float64),
            tip_deflection_m=self._sg.column("tip_deflection_m", ticks).astype(np.float64),
            bridge_voltage_v=self._sg.column("bridge_voltage_v", ticks).astype(np.float64),
            current_a=self._drive.column("current_a", ticks).astype(np.float64),
            saturated=self._drive.column("saturated", ticks, False).astype(bool),
            limit_low=self._truth.column("limit_low", ticks, False).astype(bool),
            limit_high=self._truth.column("limit_high", ticks, False).astype(bool),
            length_m=float(length),
            setpoint_rad=float(sp.hub_angle_rad),
            wall_time_s=float(run.wall_time_s),
            late_ticks=int(run.late_ticks),
        )

    def score(self, e: GraphEpisode) -> float:
        """Penalised eq. 4.2 fitness of one graph episode [m^2 s]."""
        return float(self.score_details(e).fitness[0])

    def score_details(self, e: GraphEpisode) -> EpisodeScore:
        """Fitness and unsafe reasons of one graph episode (``B = 1``)."""
        ep = self.episode
        params = load_preset(ep.preset)
        col = (slice(None), None)
        # a tick without a received motor_drive (realtime only: lockstep re-runs the episode)
        # holds the previous current, as the plant holds the newest drive
        current = held(e.current_a)
        return score_details(
            e.time_s,
            e.measured_tip_position_m[col],
            e.length_m * e.setpoint_rad,
            duration_s=ep.duration_s,
            dt_s=ep.dt_s,
            settings=self.fitness,
            limit_low=e.limit_low[col],
            limit_high=e.limit_high[col],
            saturated=e.saturated[col],
            bridge_voltage_v=e.bridge_voltage_v[col],
            tip_deflection_m=e.tip_deflection_m[col],
            hub_angle_rad=e.encoder_angle_rad[col],
            current_a=current[col],
            gauge=params.strain_gauge,
            amplifier=params.amplifier,
            length_m=e.length_m,
        )

    def unsafe(self, gains: NDArray[np.float64]) -> list[str]:
        """Run one graph episode with ``gains`` and return why it is unsafe (``[]``: safe)."""
        return self.score_details(self.run_one(np.asarray(gains, dtype=np.float64))).reasons[0]

    def __call__(self, gains: NDArray[np.float64]) -> NDArray[np.float64]:
        """Fitness ``(N,)`` [m^2 s] of ``(N, 3)`` gains, one graph episode each."""
        g = np.atleast_2d(np.asarray(gains, dtype=np.float64))
        return np.array([self.score(self.run_one(row)) for row in g], dtype=np.float64)


class GraphBackend:
    """A :class:`GraphEvaluator` on its own rclpy context, node and executor (for the CLI).

    Parameters
    ----------
    episode, fitness : EpisodeSettings, FitnessSettings
        As for the batch backend.
    namespace, mode, timeout_s : see :class:`GraphEvaluator`.
    domain_id : int, optional
        ROS domain of the graph (default: ``ROS_DOMAIN_ID``).
    """

    def __init__(
        self,
        episode: EpisodeSettings,
        fitness: FitnessSettings,
        *,
        namespace: str = "/flexlink",
        mode: str = "lockstep",
        timeout_s: float = 30.0,
        domain_id: int | None = None,
    ) -> None:
        self.context = Context()
        kw: dict[str, Any] = {} if domain_id is None else {"domain_id": domain_id}
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO, **kw)
        name = "tuner_client" if domain_id is None else f"tuner_client_{domain_id}"
        self.node = rclpy.create_node(name, namespace=namespace, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.evaluator = GraphEvaluator(
            self.node,
            self.executor,
            episode,
            fitness,
            namespace=namespace,
            mode=mode,
            timeout_s=timeout_s,
        )
        self._waited = False

    def plant_parameters(self) -> dict[str, Any]:
        """Return the running plant's ``preset`` and ``model`` (waits for the graph first)."""
        if not self._waited:
            self.evaluator.wait_for_graph()
            self._waited = True
        return self.evaluator.plant_parameters()

    def __call__(self, gains: NDArray[np.float64]) -> NDArray[np.float64]:
        """Fitness ``(N,)`` of ``(N, 3)`` gains on the graph."""
        if not self._waited:
            self.evaluator.wait_for_graph()
            self._waited = True
        return self.evaluator(gains)

    def unsafe(self, gains: NDArray[np.float64]) -> list[str]:
        """Why one gain set is unsafe on the graph (one more episode; ``[]``: safe)."""
        if not self._waited:
            self.evaluator.wait_for_graph()
            self._waited = True
        return self.evaluator.unsafe(gains)

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class MultiGraphBackend:
    """Several graphs on separate ROS domain ids, one :class:`GraphBackend` (and thread) each.

    A population is split into ``len(domain_ids)`` ordered chunks that run at the same time,
    one per graph; the results are joined in order, so the optimizer sees what one graph would
    give (the graphs must run the same preset and settings).

    Parameters
    ----------
    episode, fitness : EpisodeSettings, FitnessSettings
        As for :class:`GraphBackend`.
    domain_ids : sequence of int
        One ROS domain per graph (each started with its own ``ROS_DOMAIN_ID``).
    **kwargs
        ``namespace``, ``mode``, ``timeout_s`` for every :class:`GraphBackend`.
    """

    def __init__(
        self,
        episode: EpisodeSettings,
        fitness: FitnessSettings,
        domain_ids: list[int],
        **kwargs: Any,
    ) -> None:
        if not domain_ids or len(set(domain_ids)) != len(domain_ids):
            raise GraphError(f"domain_ids must be distinct and not empty, got {domain_ids}")
        self.backends = [GraphBackend(episode, fitness, domain_id=d, **kwargs) for d in domain_ids]
        self._pool = ThreadPoolExecutor(max_workers=len(self.backends))

    def __call__(self, gains: NDArray[np.float64]) -> NDArray[np.float64]:
        """Fitness ``(N,)`` of ``(N, 3)`` gains, chunks scored on the graphs in parallel."""
        g = np.atleast_2d(np.asarray(gains, dtype=np.float64))
        chunks = np.array_split(g, len(self.backends))
        futures = [
            self._pool.submit(b, c) for b, c in zip(self.backends, chunks, strict=True) if len(c)
        ]
        return np.concatenate([f.result() for f in futures]) if futures else np.zeros(0)

    def plant_parameters(self) -> dict[str, Any]:
        """Return the plants' ``preset`` and ``model``; GraphError when the graphs disagree."""
        seen = [b.plant_parameters() for b in self.backends]
        if any(s != seen[0] for s in seen[1:]):
            raise GraphError(f"the graphs run different plants: {seen}")
        return seen[0]

    def unsafe(self, gains: NDArray[np.float64]) -> list[str]:
        """Why one gain set is unsafe, on the first graph (``[]``: safe)."""
        return self.backends[0].unsafe(gains)

    def close(self) -> None:
        """Close every backend and the thread pool."""
        self._pool.shutdown()
        for b in self.backends:
            b.close()
