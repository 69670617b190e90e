"""The arm node: one arm's tick loop on ROS topics, over any :class:`~flexlink_sim.arm_io.ArmIO`.

The ros2_control shape (docs/architecture.md, section 3): the IO implements read and write
(:class:`~flexlink_sim.arm_io.SimArmIO` the model, ``flexlink_hardware``'s ``BoardArmIO`` a
board), this node owns everything else: the services, the realtime, lockstep and continuous
loops, resends, drive latching, the episode statistics, faults and diagnostics. The plant node
(``flexlink_sim plant``) is an ArmNode over a SimArmIO; the driver (``flexlink_hardware
driver``) is the lifecycle node over an ArmNode and a BoardArmIO.

Each tick j (docs/plant-interface.md, DESIGN.md "One tick"): latch the drive that answers tick
j-1, ``io.sample(j)``, publish ``encoder``, ``strain_gauge``, ``joint_states`` and
``ground_truth`` (those two only while subscribed, the truth only from an IO that has one;
``/clock`` in lockstep) with tick j and one stamp, ``io.apply(d_{j-1})``.

Modes
-----
``realtime``
    Absolute wall-clock deadlines ``t0 + j dt`` (no drift): sleep in ``spin_once`` until
    ``spin_margin_s`` before the deadline, then busy-wait on ``time.perf_counter``. The latest
    drive is applied; a tick whose drive is not the answer to the previous tick is *late*. A drive
    older than ``drive_timeout_s`` counts as zero (a dead amplifier cannot leave current on).
``lockstep``
    Tick j+1 only after ``motor_drive`` tick j arrived; ``/clock`` carries the sim time. If the
    drive has not come after ``lockstep_resend_s`` (wall), tick j's readings are published again
    (the controller answers a repeated tick from its cache), so one lost best-effort message
    cannot stall the graph; after ``lockstep_stall_s`` the episode fails. Only an IO with
    ``lockstep_ok`` (a model, an emulated board) can wait.
``continuous`` (with ``realtime``)
    From start-up the realtime loop runs until Ctrl-C/SIGTERM, ticks numbered from 0, from where
    the arm is: the sensors stream with no service call and the arm follows whatever the
    controller commands (docs/use-like-a-robot.md). ``reset_episode`` and ``run_episode`` are
    refused with the reason. The loop is the node's ``run_forever`` (flexlink_ros.run_nodes
    calls it instead of its own spin loop); it also serves the helper node's services.

Faults: an :class:`~flexlink_sim.arm_io.ArmError` from the IO (a limit switch on the real
arm, a board failure, a garbage reading) ends a running episode with ``success=false`` and the
reason; :meth:`ArmNode.on_arm_fault` latches it (the IO has zeroed and disabled already).

Services ``~/reset_episode`` and ``~/run_episode`` (flexlink_msgs/srv) live on a helper node
served by a ``SingleThreadedExecutor`` (they block for the episode), while topics run on the
``EventsExecutor`` that the episode loop spins (flexlink_ros.run_nodes).
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from flexlink_msgs.msg import (
    EncoderReading,
    MotorDrive,
    PlantGroundTruth,
    Setpoint,
    StrainGaugeReading,
)
from flexlink_msgs.srv import ResetEpisode, RunEpisode
from flexlink_ros import (
    COMMAND_QOS,
    GRAPH_ID_PARAM,
    LATCHED_QOS,
    SENSOR_QOS,
    NodeRuntime,
    ParamSpec,
    declare_parameters,
    diagnostic_status,
    fifo_process,
    fifo_scheduling,
    percentiles_us,
    validate_parameters,
)
from flexlink_sim.arm_io import ArmError, ArmIO, ArmSample
from flexlink_sim.params import PlantParams, load_preset
from flexlink_sim.tick import EPISODE_COUNTERS, EpisodeStats, stamp_ns, to_stamp

__all__ = ["CONTINUOUS_REFUSAL", "PLANT_PARAMS", "STOPPED", "ArmNode"]

#: The reason of an episode or a move that SIGINT/SIGTERM ended.
STOPPED = "stopped (SIGINT/SIGTERM)"

#: Ticks whose readings a lockstep arm keeps for resends (it resends at most
#: ``lockstep_pipeline`` ticks back).
_RESEND_DEPTH = 4

#: Parameter schema of an arm node: the plant's (config/graph.yaml holds values for these keys
#: only); the driver declares its board's on top (flexlink_hardware.driver_node.DRIVER_PARAMS).
PLANT_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "preset",
        "link1",
        "physical preset: a name in config/ (link1, link2) or a YAML path",
        read_only=True,
    ),
    ParamSpec("model", "amm", "beam model", choices=("amm", "fem"), read_only=True),
    ParamSpec("n_modes", 2, "AMM: number of flexible assumed modes", low=1, high=8, read_only=True),
    ParamSpec("n_elements", 1, "FEM: number of beam elements", low=1, high=40, read_only=True),
    ParamSpec(
        "drive",
        "current",
        "what motor_drive carries: current (i_ref [A], linear current "
        "amplifier) or voltage (armature voltage [V])",
        choices=("current", "voltage"),
        read_only=True,
    ),
    ParamSpec("sample_rate_hz", 1000.0, "tick rate [Hz]", low=10.0, high=20000.0, read_only=True),
    ParamSpec(
        "mode",
        "realtime",
        "realtime: wall-clock deadlines; lockstep: one tick per drive, sim time on /clock",
        choices=("realtime", "lockstep"),
        read_only=True,
    ),
    ParamSpec(
        "continuous",
        False,
        "realtime only: run the 1 kHz loop from start-up until shutdown (no episodes; the arm "
        "follows the controller live)",
        read_only=True,
    ),
    ParamSpec(
        "noise_seed",
        -1,
        "seed of the sensor noise (numpy default_rng); -1 = no noise",
        low=-1,
        high=2**31 - 1,
        read_only=True,
    ),
    ParamSpec(
        "spin_margin_s",
        0.00025,
        "realtime: stop sleeping this long before a deadline and busy-wait the rest [s]",
        low=0.0,
        high=0.01,
    ),
    ParamSpec(
        "thread_priority",
        50,
        "realtime: SCHED_FIFO priority of the tick loop's thread during an episode (0: left as "
        "it is); without CAP_SYS_NICE or an rtprio limit a warning and no change",
        low=0,
        high=99,
    ),
    ParamSpec(
        "start_delay_s",
        0.005,
        "realtime: first deadline this long after run_episode [s]",
        low=0.0,
        high=1.0,
    ),
    ParamSpec(
        "drive_timeout_s",
        0.05,
        "realtime: a drive older than this counts as zero [s]",
        low=0.001,
        high=10.0,
    ),
    ParamSpec(
        "match_timeout_s",
        5.0,
        "wait this long for the graph to match this node's ends (a motor_drive publisher, an "
        "encoder subscriber) before an episode starts [s]",
        low=0.0,
        high=60.0,
    ),
    ParamSpec(
        "setpoint_settle_s",
        0.05,
        "an episode starts at least this long after the reset published the setpoint, so the "
        "controller has it at tick 0 [s]",
        low=0.0,
        high=10.0,
    ),
    ParamSpec(
        "lockstep_pipeline",
        2,
        "lockstep: ticks in flight; 2 publishes tick j+1 as soon "
        "as drive j-1 is in (x_{j+1} needs only d_{j-1}), 1 waits for drive j first; the "
        "result is the same",
        low=1,
        high=2,
    ),
    ParamSpec(
        "lockstep_resend_s",
        0.02,
        "lockstep: republish a tick's readings when its drive "
        "has not come after this wall time [s]",
        low=0.001,
        high=10.0,
    ),
    ParamSpec(
        "lockstep_stall_s",
        5.0,
        "lockstep: fail the episode when a tick's drive has not come after this wall time [s]",
        low=0.01,
        high=600.0,
    ),
    ParamSpec(
        "late_threshold_s",
        0.0005,
        "a tick woken later than this counts as an overrun [s]",
        low=1e-6,
        high=1.0,
    ),
    ParamSpec(
        "diagnostics_period_s",
        1.0,
        "period of /diagnostics [s]",
        low=0.05,
        high=60.0,
        read_only=True,
    ),
    GRAPH_ID_PARAM,
)

#: Why a continuous plant refuses reset_episode and run_episode.
CONTINUOUS_REFUSAL = (
    "the plant runs continuously (parameter continuous: true): it streams from start-up and the "
    "arm follows the controller's theta_d; for episodes start it with continuous: false "
    "(flexlink up --forever --episodes, ros2 launch ... continuous:=false)"
)

_CLOCK_QOS = QoSProfile(depth=1)  # reliable, keep last 1 (rclpy's /clock subscriber is best effort)


class ArmNode(Node):
    """One arm on ROS topics over an :class:`~flexlink_sim.arm_io.ArmIO`; see the module doc.

    A subclass builds the IO (:meth:`make_io`) and may refuse episodes while the arm is not
    ready (:meth:`arm_refusal`), latch faults its own way (:meth:`on_arm_fault`) and add
    diagnostics (:meth:`extra_diagnostics`, :meth:`status`): public hooks only.

    Parameters
    ----------
    name : str
        Node name.
    extra_params : tuple of ParamSpec
        Parameters of the subclass, declared before :meth:`make_io` runs (``self.extra``).
    """

    def __init__(self, name: str, extra_params: tuple[ParamSpec, ...] = (), **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.values = declare_parameters(self, PLANT_PARAMS)
        self.extra = declare_parameters(self, extra_params) if extra_params else {}
        self._extra_specs = extra_params
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        v = self.values
        self.dt_s = 1.0 / float(v["sample_rate_hz"])
        self.dt_ns = round(self.dt_s * 1e9)
        self.mode = str(v["mode"])
        self.graph_id = int(v["graph_id"])
        self.continuous = bool(v["continuous"])
        if self.continuous and self.mode != "realtime":
            raise ValueError(
                f"parameter continuous=true needs mode realtime, not {self.mode!r} (lockstep "
                "runs episodes)"
            )
        self.params: PlantParams = load_preset(str(v["preset"]))
        self.link_length_m = float(self.params.link.length_m)
        self.io: ArmIO = self.make_io()
        if self.mode == "lockstep" and not self.io.lockstep_ok:
            raise ValueError(
                f"{name}: mode=lockstep needs an arm that can wait for the controller (a model "
                "or an emulated board); use mode=realtime"
            )
        self.drive_mode = (
            MotorDrive.MODE_CURRENT if self.io.drive_kind == "current" else MotorDrive.MODE_VOLTAGE
        )
        self.fault = ""  # the latched fault (on_arm_fault), "" while none

        self.pub_encoder = self.create_publisher(EncoderReading, "encoder", SENSOR_QOS)
        self.pub_strain = self.create_publisher(StrainGaugeReading, "strain_gauge", SENSOR_QOS)
        self.pub_joint = self.create_publisher(JointState, "joint_states", SENSOR_QOS)
        self.pub_truth = (
            self.create_publisher(PlantGroundTruth, "ground_truth", SENSOR_QOS)
            if self.io.has_truth
            else None
        )
        self.pub_setpoint = self.create_publisher(Setpoint, "setpoint", LATCHED_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.pub_clock = (
            self.create_publisher(Clock, "/clock", _CLOCK_QOS) if self.mode == "lockstep" else None
        )
        self.sub_drive = self.create_subscription(
            MotorDrive, "motor_drive", self._on_drive, COMMAND_QOS
        )

        # Blocking services on a helper node (see run_nodes); names under this node's name.
        self.service_node = rclpy.create_node(
            f"{self.get_name()}_episodes",
            namespace=self.get_namespace(),
            context=self.context,
            use_global_arguments=False,
            start_parameter_services=False,
        )
        self.serve_episodes(self.get_fully_qualified_name())
        self.side_nodes = [self.service_node]
        self.runtime: NodeRuntime | None = None

        # Episode state.
        self.tick = 0
        self.duration_s = 0.0
        self.setpoint_rad = 0.0
        self.ready = False
        self.reset_time = -math.inf
        self.running = False
        self.sim_offset_ns = 0
        self.last_stamp_ns = -self.dt_ns
        # Latest drive: tick, value (A or V), arrival (perf_counter).
        self.drive_tick = -1
        self.drive_value = 0.0
        self.drive_time = -math.inf
        self.drives: dict[int, float] = {}
        # Newest tick whose readings went out in this episode: a drive for a later tick can only
        # be left over from an earlier episode and is ignored.
        self.published_tick = -1
        # The last stamp before this episode [ns]: every reading of the episode is stamped later.
        self.episode_floor_ns = self.last_stamp_ns
        self.pub_time: np.ndarray = np.zeros(0)
        self.loop_latency: np.ndarray = np.zeros(0)
        self.lateness: np.ndarray = np.zeros(0)
        # Counters (whole life of the node) and the last episode's statistics.
        self.counters = {
            "episodes": 0,
            "ticks": 0,
            "late_ticks": 0,
            "overrun_ticks": 0,
            "resends": 0,
            "rejected_drives": 0,
            "stale_drives": 0,
            "foreign_drives": 0,
            "other_graph_drives": 0,
            "limit_ticks": 0,
            "limit_hits": 0,
        }
        self.limit_state = (False, False)
        self.last_stats: EpisodeStats | None = None
        self.scheduling = "normal"  # of the last realtime episode's tick loop
        # the stamp and readings of the last ticks (lockstep resends publish them again)
        self.sent: dict[int, tuple[int, ArmSample]] = {}
        # One message object per topic, refilled every tick (cheaper than building new ones).
        self._m_enc = EncoderReading(counts_per_rev=self.io.counts_per_rev)
        self._m_sg = StrainGaugeReading()
        self._m_js = JointState(name=["hub"])
        self._m_gt = PlantGroundTruth(model=str(v["model"]))
        for m in (self._m_enc, self._m_sg, self._m_js, self._m_gt):
            m.header.frame_id = "hub"
        self._m_clock = Clock()
        self.create_timer(float(v["diagnostics_period_s"]), self.publish_diagnostics)

    # ------------------------------------------------------------------ hooks of a subclass
    def make_io(self) -> ArmIO:
        """Build the arm's IO from ``self.values``, ``self.extra`` and ``self.params``."""
        raise NotImplementedError(f"{type(self).__name__} must build its ArmIO (make_io)")

    def arm_refusal(self) -> str | None:
        """Why an episode cannot start on the arm now (None: it can)."""
        return None

    def on_arm_fault(self, reason: str) -> None:
        """Latch an :class:`ArmError` (the IO zeroed and disabled): log and report it."""
        errors = self.io.safe_stop()
        self.fault = reason + (f" ({'; '.join(errors)})" if errors else "")
        self.get_logger().error(f"FAULT: {self.fault}; amplifier disabled, output zero")
        self.publish_diagnostics()

    def extra_diagnostics(self) -> dict[str, Any]:
        """Key-value pairs a subclass adds to ``/diagnostics``."""
        return {}

    def status(self) -> tuple[int, str]:
        """Return the diagnostic level and message of the arm now."""
        if self.fault:
            return DiagnosticStatus.ERROR, f"FAULT: {self.fault}"
        if any(self.limit_state):
            return DiagnosticStatus.WARN, "limit switch hit: hub at the hard stop"
        if self.counters["rejected_drives"]:
            n = self.counters["rejected_drives"]
            return DiagnosticStatus.WARN, f"{n} bad drives rejected (held zero)"
        return DiagnosticStatus.OK, "episode running" if self.running else "idle"

    def hardware_id(self) -> str:
        """Return the ``hardware_id`` of the diagnostic status."""
        return "flexlink"

    # ------------------------------------------------------------------ services
    def serve_episodes(self, prefix: str) -> None:
        """Offer ``reset_episode`` and ``run_episode`` under ``prefix`` (a node name)."""
        self.service_node.create_service(ResetEpisode, f"{prefix}/reset_episode", self.handle_reset)
        self.service_node.create_service(RunEpisode, f"{prefix}/run_episode", self.handle_run)

    def bind_runtime(self, runtime: NodeRuntime) -> None:
        """Get the executor and stop flag from run_nodes (the episode loop spins them)."""
        self.runtime = runtime

    def stopping(self) -> bool:
        """SIGINT/SIGTERM came (run_nodes' stop flag)."""
        return self.runtime is not None and self.runtime.stop.is_set()

    @property
    def run_forever(self) -> Any:
        """The continuous loop for run_nodes, or None when this arm runs episodes."""
        return self._run_continuous if self.continuous else None

    def _run_continuous(self) -> None:
        """Run the realtime loop from where the arm is until the stop flag is set."""
        if self.runtime is None:
            raise RuntimeError("the continuous loop needs the runtime of run_nodes")
        refused = self.arm_refusal()
        if refused is not None:
            self.get_logger().error(f"continuous: {refused}; no loop")
            return
        self.tick = 0
        self._fifo_middleware()
        self.get_logger().info("continuous: the 1 kHz loop runs from now until shutdown")
        stats = self.run_episode(sys.maxsize, wait_for_drive=False)
        reason = stats["reason"] or "ok"
        self.get_logger().info(
            f"continuous loop ended after {stats['ticks']} ticks ({reason}): "
            f"late {stats['late_ticks']}, overruns {stats['overrun_ticks']}, wake-up lateness "
            f"p99 {stats['lateness_us']['p99']:.0f} us max {stats['lateness_us']['max']:.0f} us, "
            f"loop latency p99 {stats['loop_latency_us']['p99']:.0f} us max "
            f"{stats['loop_latency_us']['max']:.0f} us"
        )

    def _fifo_middleware(self) -> None:
        """Continuous: all of the process's threads SCHED_FIFO (``thread_priority``), for good.

        The tick loop's thread gets it per episode; for a run that never ends, the middleware's
        receive threads get it too, so the drives reach the loop on time on a busy machine.
        """
        refused = fifo_process(int(self.values["thread_priority"]))
        if refused is not None:
            self.get_logger().warning(refused)

    def _on_set_parameters(self, params: Sequence[Any]) -> Any:
        result = validate_parameters(PLANT_PARAMS, params)
        if result.successful and self._extra_specs:
            result = validate_parameters(self._extra_specs, params)
        return result

    def _after_set_parameters(self, params: Sequence[Any]) -> None:
        """Take the values that were set: the loops read ``self.values`` at each episode."""
        theirs = []
        for p in params:
            if p.name in self.values:
                self.values[p.name] = p.value
            elif p.name in self.extra:
                self.extra[p.name] = p.value
                theirs.append(p)
        if theirs:
            self.on_extra_parameters(theirs)

    def on_extra_parameters(self, params: Sequence[Any]) -> None:
        """React to a change of the subclass's parameters (validated, ``self.extra`` updated)."""

    def _on_drive(self, msg: MotorDrive) -> None:
        now = time.perf_counter()
        if msg.graph_id != self.graph_id:
            # Another graph's amplifier on this ROS domain: never applied, counted (an episode
            # that saw one fails, docs/graph.md "One graph per domain").
            self.counters["other_graph_drives"] += 1
            return
        tick = int(msg.tick)
        value = float(msg.current_a if msg.mode == MotorDrive.MODE_CURRENT else msg.voltage_v)
        if msg.mode != self.drive_mode or not math.isfinite(value):
            # A drive of the wrong kind or not finite never reaches the arm: zero instead.
            self.counters["rejected_drives"] += 1
            value = 0.0
        if not msg.enabled or msg.fault:
            value = 0.0
        if not self.running:
            return
        if tick > self.published_tick or stamp_ns(msg.header.stamp) <= self.episode_floor_ns:
            # answers no reading of this episode: a tick not published yet, or a stamp of an
            # earlier episode (stamps never run backwards; a drive carries its reading's stamp)
            self.counters["foreign_drives"] += 1
            return
        if tick < self.drive_tick and not msg.fault:
            self.counters["stale_drives"] += 1
        else:
            self.drive_tick = tick
            self.drive_value = value
            self.drive_time = now
        if tick not in self.drives:
            self.drives[tick] = value
            if 0 <= tick < self.pub_time.size:
                self.loop_latency[tick] = now - self.pub_time[tick]
            if len(self.drives) > 16:
                for old in [k for k in self.drives if k < tick - 8]:
                    del self.drives[old]

    def handle_reset(
        self, request: ResetEpisode.Request, response: ResetEpisode.Response
    ) -> ResetEpisode.Response:
        """``reset_episode``: check the request, bring the arm to rest, latch the setpoint."""
        theta0 = float(request.initial_hub_angle_rad)
        setpoint = float(request.setpoint_rad)
        duration = float(request.duration_s)
        bad = [
            f"{name}={val!r}"
            for name, val in (
                ("initial_hub_angle_rad", theta0),
                ("setpoint_rad", setpoint),
                ("duration_s", duration),
            )
            if not math.isfinite(val)
        ]
        lim = self.params.limits
        if bad:
            response.message = f"not finite: {', '.join(bad)}"
        elif duration < 0.0:
            response.message = f"duration_s={duration!r} is negative"
        elif (outside := lim.refusal("initial_hub_angle_rad", theta0)) is not None:
            response.message = outside
        elif self.continuous:
            response.message = CONTINUOUS_REFUSAL
        elif self.running:
            response.message = "an episode is running"
        elif (refused := self.arm_refusal()) is not None:
            response.message = refused
        else:
            try:
                (reached,) = self.io.reset((theta0,), self.stopping)
            except ArmError as exc:
                self.on_arm_fault(f"reset failed: {exc}")
                response.message = self.fault
                self.get_logger().warning(f"reset_episode refused: {response.message}")
                return response
            self.tick = 0
            self.duration_s = duration
            self.setpoint_rad = setpoint
            self.ready = True
            self.reset_time = time.monotonic()  # run_episode waits setpoint_settle_s after it
            self.limit_state = (False, False)
            self._publish_setpoint()
            response.success = True
            response.message = (
                f"reset: theta0={reached} rad, setpoint={setpoint} rad, duration={duration} s"
            )
        if not response.success:
            self.get_logger().warning(f"reset_episode refused: {response.message}")
        return response

    def _publish_setpoint(self) -> None:
        self.pub_setpoint.publish(
            Setpoint(
                header=Header(
                    stamp=to_stamp(self._next_episode_start_ns(), TimeMsg), frame_id="hub"
                ),
                hub_angle_rad=self.setpoint_rad,
                tip_position_m=self.link_length_m * self.setpoint_rad,
                duration_s=self.duration_s,
                link_length_m=self.link_length_m,
            )
        )

    def handle_run(
        self, request: RunEpisode.Request, response: RunEpisode.Response
    ) -> RunEpisode.Response:
        """``run_episode``: run the reset episode; the statistics as the JSON message."""
        duration = float(request.duration_s)
        if not math.isfinite(duration) or duration < 0.0:
            response.message = f"duration_s={duration!r} is not a finite number >= 0"
            return response
        if self.continuous:
            response.message = CONTINUOUS_REFUSAL
            return response
        if not self.ready:
            response.message = "call reset_episode first (each episode starts from a reset)"
            return response
        if self.runtime is None:
            response.message = "the node is not run by run_nodes (no executor to spin)"
            return response
        if duration <= 0.0:
            duration = self.duration_s
        elif duration != self.duration_s:
            # the latched setpoint tells the amplifier (and recorder) the episode's length
            self.duration_s = duration
            self._publish_setpoint()
        n_ticks = round(duration / self.dt_s) if duration > 0 else sys.maxsize
        self.ready = False
        try:
            stats = self.run_episode(n_ticks)
        except Exception as exc:  # the service must answer; the reason goes to the caller
            self.get_logger().error(f"episode failed: {exc!r}")
            response.message = f"episode failed: {exc!r}"
            return response
        response.success = bool(stats["success"])
        response.ticks = int(stats["ticks"])
        response.late_ticks = int(stats["late_ticks"])
        response.wall_time_s = float(stats["wall_time_s"])
        response.message = json.dumps(stats, allow_nan=True, separators=(",", ":"))
        return response

    # ------------------------------------------------------------------ episode
    def _next_episode_start_ns(self) -> int:
        """Return the stamp of the next episode's tick 0 [ns], which its setpoint carries.

        Lockstep: sim time carries on from the last stamp (run_episode starts there); realtime:
        now (a lower bound: the wall clock at tick 0 is later).
        """
        if self.mode == "lockstep":
            return self.last_stamp_ns + self.dt_ns
        return int(self.get_clock().now().nanoseconds)

    def _now_ns_for_tick(self, j: int) -> int:
        if self.mode == "lockstep":
            return self.sim_offset_ns + j * self.dt_ns
        return self.get_clock().now().nanoseconds

    def _sample_and_publish(self, j: int) -> None:
        """Sample tick j from the IO and publish its messages (kept for resends in lockstep)."""
        ns = self._now_ns_for_tick(j)
        self.last_stamp_ns = ns
        sample = self.io.sample(j)
        low, high = sample.limit_low[0], sample.limit_high[0]
        if low or high:
            self.counters["limit_ticks"] += 1
            if (low, high) != self.limit_state:
                self.counters["limit_hits"] += 1
                side = "low" if low else "high"
                self.get_logger().warning(
                    f"limit switch {side} hit at tick {j}: hub held at the hard stop "
                    f"({sample.angle_rad[0]:.4f} rad)"
                )
        self.limit_state = (low, high)
        if self.mode == "lockstep":
            self.sent[j] = (ns, sample)
            self.sent.pop(j - _RESEND_DEPTH, None)
        self._publish(j, ns, sample)

    def _publish(self, j: int, ns: int, sample: ArmSample, resend: bool = False) -> None:
        """Fill the node's reusable messages with tick j's ``sample`` and publish them."""
        stamp = to_stamp(ns, TimeMsg)
        enc, sg = self._m_enc, self._m_sg
        enc.header.stamp = stamp
        enc.tick = j
        enc.counts = sample.counts[0]
        enc.angle_rad = sample.angle_rad[0]
        sg.header.stamp = stamp
        sg.tick = j
        sg.bridge_voltage_v = sample.bridge_voltage_v[0]
        sg.tip_deflection_m = sample.tip_deflection_m[0]
        if self.pub_clock is not None:
            self._m_clock.clock = stamp
            self.pub_clock.publish(self._m_clock)
        if j < self.pub_time.size and not resend:
            self.pub_time[j] = time.perf_counter()
        self.pub_encoder.publish(enc)
        self.pub_strain.publish(sg)
        # joint_states and ground_truth often have no subscriber (no recorder or viewer): their
        # QoS is volatile, so a message nobody has matched can never be received; skip the
        # ground truth, the fill and the serialization then (about 10 % of a composed tick).
        if self.pub_joint.get_subscription_count():
            js = self._m_js
            js.header.stamp = stamp
            js.position = list(sample.angle_rad)
            js.velocity = list(self.io.joint_rates(sample))
            self.pub_joint.publish(js)
        if self.pub_truth is not None and self.pub_truth.get_subscription_count():
            truth = self.io.truth(sample)
            if truth is None:
                return
            gt = self._m_gt
            gt.header.stamp = stamp
            gt.tick = j
            gt.hub_angle_rad = float(truth.hub_angle_rad[0])
            gt.hub_rate_rad_s = float(truth.hub_rate_rad_s[0])
            gt.coordinates = truth.coordinates[0].tolist()
            gt.coordinate_rates = truth.coordinate_rates[0].tolist()
            gt.tip_deflection_m = float(truth.tip_deflection_m[0])
            gt.tip_position_m = float(truth.tip_position_m[0])
            gt.armature_current_a = float(truth.armature_current_a[0])
            gt.hub_torque_nm = float(truth.hub_torque_nm[0])
            gt.limit_low = bool(truth.limit_low[0])
            gt.limit_high = bool(truth.limit_high[0])
            self.pub_truth.publish(gt)

    def _resend(self, j: int) -> None:
        sent = self.sent.get(j)
        if sent is not None:
            self._publish(j, sent[0], sent[1], resend=True)

    def unmatched_ends(self) -> list[str]:
        """Name this node's ends that no other node has matched yet (empty: the loop is closed).

        Matched as DDS counts them (``get_subscription_count``/``get_publisher_count``): the
        other end discovered *this* node. A node that merely appears in the ROS graph is not
        enough: another process (``flexlink up``'s episode client) may see the controller's
        subscriptions while this plant has not discovered the controller yet, and a realtime
        episode started then ran its first 0.5-1.8 s without any drive (measured: 5 of 6 quiet
        ``flexlink up`` runs). Only ``encoder`` is asked of the readings: a controller that
        answers it alone (the hub loop) is valid, and both come from the same node.
        """
        missing = []
        if self.sub_drive.get_publisher_count() < 1:
            missing.append(f"a publisher of {self.sub_drive.topic_name}")
        if self.pub_encoder.get_subscription_count() < 1:
            missing.append(f"a subscriber of {self.pub_encoder.topic_name}")
        return missing

    def _wait_for_matched_ends(self) -> None:
        rt = self.runtime
        if rt is None:
            return
        deadline = time.monotonic() + float(self.values["match_timeout_s"])
        while self.unmatched_ends() and time.monotonic() < deadline:
            if rt.stop.is_set():
                return
            rt.executor.spin_once(timeout_sec=0.01)
        missing = self.unmatched_ends()
        if missing:
            self.get_logger().warning(
                f"episode starts without {' and '.join(missing)} after "
                f"{self.values['match_timeout_s']} s (match_timeout_s)"
            )
        settled = self.reset_time + float(self.values["setpoint_settle_s"])
        while time.monotonic() < settled and not rt.stop.is_set():
            rt.executor.spin_once(timeout_sec=max(0.0, settled - time.monotonic()))

    def run_episode(self, n_ticks: int, *, wait_for_drive: bool = True) -> dict[str, Any]:
        """Run ticks 0..n_ticks-1 from the reset state; return the episode statistics.

        The statistics (:meth:`flexlink_sim.tick.EpisodeStats.as_dict`, kept as ``last_stats``;
        also the JSON message of ``run_episode``): ``success``, ``reason``,
        ``ticks``, ``late_ticks`` (drive not the answer to the previous tick), ``overrun_ticks``
        (woken later than ``late_threshold_s``), ``resends`` (lockstep), ``wall_time_s``,
        ``dt_s``, ``mode``, and ``lateness_us``, ``period_jitter_us``, ``loop_latency_us``
        (``{p50, p99, max, n}`` in microseconds). ``wait_for_drive`` false (the continuous
        loop) starts at once instead of waiting until a ``motor_drive`` publisher and an
        ``encoder`` subscriber have matched this node (:meth:`unmatched_ends`, at most
        ``match_timeout_s``).

        An :class:`ArmError` ends the episode: :meth:`on_arm_fault` latches it, and the
        statistics (the same keys) cover the ticks that ran, with ``success`` false and the
        fault as ``reason``. After an episode that ended without a fault the IO goes
        :meth:`ArmIO.idle` (a real DAC holds its last value); a fault has stopped it already
        (:meth:`ArmIO.safe_stop`).
        """
        rt = self.runtime
        if rt is None:
            raise RuntimeError("run_episode needs the runtime of run_nodes")
        if wait_for_drive:
            self._wait_for_matched_ends()
        cap = n_ticks if n_ticks < 10_000_000 else 1_000_000
        self.pub_time = np.full(cap, np.nan)
        self.loop_latency = np.full(cap, np.nan)
        self.lateness = np.full(cap, np.nan)
        self.drive_tick = -1
        self.drive_value = 0.0
        self.drive_time = -math.inf
        self.drives = {}
        self.published_tick = -1
        self.sent = {}
        self.running = True
        self.counters["episodes"] += 1
        # Sim time carries on from the last stamp, so /clock never runs backwards; a drive
        # stamped at or before it answers an earlier episode (queued while a reset blocked).
        self.episode_floor_ns = self.last_stamp_ns
        self.sim_offset_ns = self.last_stamp_ns + self.dt_ns
        before = dict(self.counters)
        t_start = time.perf_counter()
        faulted = False
        try:
            if self.mode == "lockstep":
                ticks, reason = self._lockstep(rt, n_ticks)
            else:
                priority = int(self.values["thread_priority"])
                with fifo_scheduling(priority) as refused:
                    if refused is not None:
                        self.get_logger().warning(refused, once=True)
                    fifo = priority > 0 and refused is None
                    self.scheduling = f"SCHED_FIFO {priority}" if fifo else "normal"
                    ticks, reason = self._realtime(rt, n_ticks)
            self.io.idle()
        except ArmError as exc:
            # the arm is stopped (latched); the statistics cover the ticks that ran
            self.on_arm_fault(f"tick {self.tick}: {exc}")
            ticks, reason, faulted = self.tick, str(self.fault), True
        finally:
            self.running = False
        wall = time.perf_counter() - t_start
        n = min(ticks, cap)
        wake = self.lateness[:n]
        d = {key: self.counters[key] - before[key] for key in EPISODE_COUNTERS}
        stats = EpisodeStats(
            success=reason == "",
            reason=reason,
            mode=self.mode,
            dt_s=self.dt_s,
            ticks=ticks,
            wall_time_s=wall,
            speed_x_realtime=(ticks * self.dt_s / wall) if wall > 0 else math.nan,
            scheduling=self.scheduling if self.mode == "realtime" else "normal",
            late_ticks=d["late_ticks"],
            overrun_ticks=d["overrun_ticks"],
            resends=d["resends"],
            rejected_drives=d["rejected_drives"],
            stale_drives=d["stale_drives"],
            foreign_drives=d["foreign_drives"],
            other_graph_drives=d["other_graph_drives"],
            limit_ticks=d["limit_ticks"],
            limit_hits=d["limit_hits"],
            lateness_us=percentiles_us(wake),
            period_jitter_us=percentiles_us(np.abs(np.diff(wake))),
            loop_latency_us=percentiles_us(self.loop_latency[:n]),
        )
        self.last_stats = stats
        if reason and not faulted:  # (a fault is logged when latched)
            self.get_logger().error(f"episode ended early at tick {ticks}: {reason}")
        return stats.as_dict()

    def _lockstep(self, rt: NodeRuntime, n_ticks: int) -> tuple[int, str]:
        depth = int(self.values["lockstep_pipeline"])
        apply = self.io.apply
        for j in range(n_ticks):
            if rt.stop.is_set():
                return j, STOPPED
            self._sample_and_publish(j)
            self.published_tick = j
            self.counters["ticks"] += 1
            # x_{j+1} = step(x_j, d_{j-1}); with depth 1 also wait for d_j before tick j+1.
            reason = self._wait_for_drive(rt, j + 1 - depth, j)
            if reason:
                return j + 1, reason
            apply((self.drives.get(j - 1, 0.0) if j > 0 else 0.0,))
            self.tick = j + 1
        reason = self._wait_for_drive(rt, n_ticks - 1, n_ticks - 1)  # every tick answered
        return n_ticks, reason

    def _wait_for_drive(self, rt: NodeRuntime, k: int, newest: int) -> str:
        """Spin until the drive of tick ``k`` is in; resend unanswered ticks up to ``newest``."""
        if k < 0 or k in self.drives:
            return ""
        resend_s = float(self.values["lockstep_resend_s"])
        stall_s = float(self.values["lockstep_stall_s"])
        spin = rt.executor.spin_once
        t_wait = time.perf_counter()
        next_resend = t_wait + resend_s
        while k not in self.drives:
            now = time.perf_counter()
            if now >= next_resend:
                if now - t_wait > stall_s:
                    return (
                        f"no motor_drive for tick {k} after {stall_s} s (are the amplifier and "
                        "the controller running?)"
                    )
                if rt.stop.is_set():
                    return STOPPED
                for t in range(k, newest + 1):
                    if t not in self.drives:
                        self.counters["resends"] += 1
                        self._resend(t)
                next_resend = now + resend_s
            spin(timeout_sec=min(next_resend - now, 0.05))
        return ""

    def _realtime(self, rt: NodeRuntime, n_ticks: int) -> tuple[int, str]:
        dt = self.dt_s
        margin = float(self.values["spin_margin_s"])
        drive_timeout = float(self.values["drive_timeout_s"])
        threshold = float(self.values["late_threshold_s"])
        spin = rt.executor.spin_once
        side = rt.side_executor if self.continuous else None
        clock = time.perf_counter
        apply = self.io.apply
        t0 = clock() + float(self.values["start_delay_s"])
        for j in range(n_ticks):
            deadline = t0 + j * dt
            if side is not None and j % 10 == 0:
                side.spin_once(timeout_sec=0.0)  # continuous: the helper node's services
            while True:
                remaining = deadline - clock()
                if remaining <= margin:
                    break
                spin(timeout_sec=remaining - margin)
            if rt.stop.is_set():
                return j, STOPPED
            while clock() < deadline:
                pass
            woke = clock()
            late = woke - deadline
            if j < self.lateness.size:
                self.lateness[j] = late
            if late > threshold:
                self.counters["overrun_ticks"] += 1
            # Latch the newest drive: it should answer tick j-1.
            if j > 0 and self.drive_tick != j - 1:
                self.counters["late_ticks"] += 1
            drive = self.drive_value if woke - self.drive_time <= drive_timeout else 0.0
            self._sample_and_publish(j)
            self.published_tick = j
            apply((drive,))
            self.tick = j + 1
            self.counters["ticks"] += 1
        return n_ticks, ""

    # ------------------------------------------------------------------ diagnostics
    def publish_diagnostics(self) -> None:
        """Publish the node's counters, the IO's state and the last episode's timing."""
        s = self.last_stats
        values: dict[str, Any] = dict(self.counters)
        values.update(
            {
                "mode": self.mode,
                "running": self.running,
                "tick": self.tick,
                "limit_low": self.limit_state[0],
                "limit_high": self.limit_state[1],
            }
        )
        values.update(self.io.diagnostics())
        values.update(self.extra_diagnostics())
        if s is not None:
            for key, pct in (
                ("lateness_us", s.lateness_us),
                ("loop_latency_us", s.loop_latency_us),
                ("period_jitter_us", s.period_jitter_us),
            ):
                for stat in ("p50", "p99", "max"):
                    values[f"last_episode_{key}_{stat}"] = f"{pct[stat]:.1f}"
        level, message = self.status()
        status = diagnostic_status(
            self.get_fully_qualified_name(), level, message, values, hardware_id=self.hardware_id()
        )
        stamp = to_stamp(self.get_clock().now().nanoseconds, TimeMsg)
        self.pub_diag.publish(
            DiagnosticArray(header=Header(stamp=stamp, frame_id="hub"), status=[status])
        )
