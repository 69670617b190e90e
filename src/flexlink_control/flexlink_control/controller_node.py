"""The controller node (``ros2 run flexlink_control controller``): eq. 4.1 or state feedback, 1 kHz.

Parameter ``law`` selects the control law (read only), both computed by the library (batch of
1, :func:`flexlink_control.law.make_controller`) from what a real arm measures: the encoder
angle and the strain-gauge tip deflection of the same tick.

- ``tip_feedback`` (default, thesis eq. 4.1): ``u = -Kp (theta - theta_d) - Kd theta_dot -
  Kf y_dot(L, t)`` (:class:`flexlink_control.tip_feedback.TipFeedbackController`), gains ``kp``,
  ``kd``, ``kf``, rates from derivative filters (cut-off ``derivative_cutoff_hz``).
- ``state_feedback`` (Quanser 2DSFL): ``u = K (r - x)`` on ``x = (theta, alpha, theta_dot,
  alpha_dot)``, ``alpha = y(L) / L`` with L from ``preset``
  (:class:`flexlink_control.state_feedback.StateFeedbackController`), gains ``k_theta``,
  ``k_alpha`` [V/rad], ``k_theta_dot``, ``k_alpha_dot`` [V s/rad], filters
  ``alpha_filter_hz``/``alpha_filter_zeta`` and ``rate_filter_hz``/``rate_filter_zeta``.

- Tick j is answered (``motor_voltage`` tick j) once both readings of tick j (same tick, same
  stamp) have arrived; readings of two ticks may be in flight at once (lockstep pipeline).
  A repeated tick (the lockstep plant republishes when a message was lost) is answered from a
  cache keyed by (tick, stamp): the filters are stepped once per tick, never twice.
- A new episode (:func:`flexlink_sim.tick.starts_episode`, the amplifier's rule too) starts at
  tick 0, unless it is this episode's tick 0 resent with its stamp, or at a tick lower than
  the newest answered with a later stamp (its tick 0 was lost); a late message (an older
  stamp) starts none. Sim time carries on across episodes, so the stamps tell: the filters
  are reset
  to rest at that tick's encoder angle and zero deflection (the episode starts at rest,
  undeflected; no derivative kick), exactly as :func:`flexlink_control.episode.simulate_episode`.
- The gains of either law and ``theta_d`` are dynamic parameters with ranges: a change takes
  effect at the next tick; a value out of range is refused with the reason. A ``setpoint``
  message sets ``theta_d`` through the same validation.
- Non-finite readings never produce a command: the node publishes 0 V for that tick, counts it
  (``/diagnostics``) and resets the filters at the next good tick.
- Identification (``flexlink up --input ...``): the parameter ``excitation`` holds an
  excitation definition (:class:`flexlink_control.excitation.ExcitationSpec` as JSON; empty:
  none). Its sample of tick j is added to the command (closed loop) or is the whole command
  (``open_loop``), through :class:`flexlink_control.excitation.Excitation`, which also trips the
  excitation off for the rest of the episode when the measured hub angle leaves
  +-``excitation_hub_limit_rad`` or the tip deflection exceeds ``excitation_deflection_limit_m``
  (open loop: 0 V from then on). Set between episodes; it restarts at every episode's tick 0.
- A ``theta_d`` beyond the limit switches of ``preset`` (``limits.low_rad``/``high_rad``) is
  refused with the reason, whether it comes as a parameter, a ``setpoint`` message or a move.

Continuous mode (``continuous: true``; docs/use-like-a-robot.md): the plant streams from start-up
and this node holds the hub where its first reading finds it (``theta_d`` := that encoder
angle). Every ``theta_d`` change that does not come from the ``setpoint`` topic (a parameter, a
move, the hold) is published on ``setpoint`` (latched), so a recording holds every target. The
action ``~/move_hub`` (flexlink_msgs/action/MoveHub) sets ``theta_d``, sends the hub angle and
tip deflection as feedback and answers settled or not, with the Table 4.1 metrics of the move
(:mod:`flexlink_control.move`). A new goal, or a ``theta_d`` change from elsewhere, ends the
running move (not settled); a cancelled move holds the hub where it is.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from flexlink_sim.params import load_preset
from flexlink_sim.tick import AnswerCache, EpisodeTracker, TickKey, stamp_ns, tick_key
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.action.server import ServerGoalHandle
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future

from flexlink_control.excitation import Excitation, ExcitationError, ExcitationSpec
from flexlink_control.law import LAWS, make_controller
from flexlink_control.move import (
    DEFAULT_TOLERANCE_FLOOR_RAD,
    MoveResult,
    MoveTracker,
    resolve_goal,
)
from flexlink_control.state_feedback import (
    QUANSER_ALPHA_FILTER,
    QUANSER_RATE_FILTER,
    QUANSER_STAGE2_K,
    StateFeedbackGains,
)
from flexlink_control.tip_feedback import TipFeedbackGains
from flexlink_msgs.action import MoveHub
from flexlink_msgs.msg import EncoderReading, MotorCommand, Setpoint, StrainGaugeReading
from flexlink_ros import (
    COMMAND_QOS,
    GRAPH_ID_PARAM,
    LATCHED_QOS,
    SENSOR_QOS,
    ParamSpec,
    declare_parameters,
    diagnostic_status,
    fifo_process,
    run_nodes,
    validate_parameters,
)

__all__ = ["CONTROLLER_PARAMS", "ControllerNode", "main"]

#: Parameter schema of the controller node (ranges as in docs/plant-interface.md).
CONTROLLER_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec(
        "law",
        "tip_feedback",
        "control law: tip_feedback (thesis eq. 4.1) or state_feedback (Quanser 2DSFL)",
        choices=LAWS,
        read_only=True,
    ),
    ParamSpec(
        "preset",
        "link1",
        "physical preset (the plant's): the state feedback takes the link length L from it "
        "(alpha = y(L) / L), and its limit switches (limits.low_rad, high_rad) bound theta_d",
        read_only=True,
    ),
    ParamSpec(
        "kp",
        17.9569,
        "eq. 4.1 proportional gain on the hub angle error [V/rad]",
        low=0.0,
        high=100.0,
    ),
    ParamSpec("kd", 3.9904, "eq. 4.1 gain on the hub rate [V s/rad]", low=0.0, high=50.0),
    ParamSpec(
        "kf", 1.2505, "eq. 4.1 gain on the tip-deflection rate [V s/m]", low=-1000.0, high=1000.0
    ),
    ParamSpec("theta_d", 0.0, "eq. 4.1 hub angle setpoint theta_des [rad]", low=-1.57, high=1.57),
    # state feedback; defaults: Quanser's stage-2 K [A/rad, A s/rad] over Table 3.4's 0.5 A/V
    ParamSpec(
        "k_theta",
        QUANSER_STAGE2_K[0] / 0.5,
        "state feedback gain on the hub angle error [V/rad]",
        low=0.0,
        high=1000.0,
    ),
    ParamSpec(
        "k_alpha",
        QUANSER_STAGE2_K[1] / 0.5,
        "state feedback gain on the filtered deflection angle alpha = y(L)/L [V/rad]",
        low=-1000.0,
        high=1000.0,
    ),
    ParamSpec(
        "k_theta_dot",
        QUANSER_STAGE2_K[2] / 0.5,
        "state feedback gain on the filtered hub rate [V s/rad]",
        low=-100.0,
        high=100.0,
    ),
    ParamSpec(
        "k_alpha_dot",
        QUANSER_STAGE2_K[3] / 0.5,
        "state feedback gain on the rate of the filtered deflection angle [V s/rad]",
        low=-100.0,
        high=100.0,
    ),
    ParamSpec(
        "alpha_filter_hz",
        QUANSER_ALPHA_FILTER[0],
        "state feedback: cut-off of the second-order low-pass on alpha [Hz] (Quanser: 2)",
        low=0.01,
        high=450.0,
        read_only=True,
    ),
    ParamSpec(
        "alpha_filter_zeta",
        QUANSER_ALPHA_FILTER[1],
        "state feedback: damping ratio of the low-pass on alpha (Quanser: 0.9)",
        low=0.05,
        high=10.0,
        read_only=True,
    ),
    ParamSpec(
        "rate_filter_hz",
        QUANSER_RATE_FILTER[0],
        "state feedback: cut-off of the second-order hub-rate derivative filter [Hz] (Quanser: 40)",
        low=0.1,
        high=450.0,
        read_only=True,
    ),
    ParamSpec(
        "rate_filter_zeta",
        QUANSER_RATE_FILTER[1],
        "state feedback: damping ratio of the hub-rate derivative filter (Quanser: 0.9)",
        low=0.05,
        high=10.0,
        read_only=True,
    ),
    ParamSpec(
        "derivative_cutoff_hz",
        50.0,
        "cut-off of the derivative filters [Hz]",
        low=1.0,
        high=450.0,
        read_only=True,
    ),
    ParamSpec(
        "output_limit_v",
        10.0,
        "output clip +-limit [V] (Q8 DAC range)",
        low=0.1,
        high=10.0,
        read_only=True,
    ),
    ParamSpec(
        "strict_tick_order",
        False,
        "answer ticks strictly in sequence, waiting for a missing tick to be resent (lockstep: "
        "flexlink up sets it; realtime answers the newest tick)",
        read_only=True,
    ),
    ParamSpec(
        "move_tolerance_floor_rad",
        DEFAULT_TOLERANCE_FLOOR_RAD,
        "continuous: the least default tolerance of a move_hub goal (one without its own "
        "tolerance: 2 % of the step, at least this) [rad]; ASSUMED 3 mrad, what the arm holds "
        "against friction (flexlink_control.move)",
        low=0.0,
        high=0.2,
    ),
    ParamSpec(
        "setpoint_wait_s",
        2.0,
        "strict_tick_order: how long the first reading of an episode waits for the setpoint "
        "the plant's reset stamped with the episode's tick-0 stamp, before it is answered with "
        "the current theta_d [s] (wall time)",
        low=0.0,
        high=60.0,
        read_only=True,
    ),
    ParamSpec(
        "sample_rate_hz",
        1000.0,
        "tick rate of the graph [Hz]",
        low=10.0,
        high=20000.0,
        read_only=True,
    ),
    ParamSpec(
        "diagnostics_period_s",
        1.0,
        "period of /diagnostics [s]",
        low=0.05,
        high=60.0,
        read_only=True,
    ),
    ParamSpec(
        "excitation",
        "",
        "identification excitation added to (or, open loop, replacing) the command: an "
        "ExcitationSpec as JSON (flexlink_control.excitation); empty: none",
    ),
    ParamSpec(
        "excitation_hub_limit_rad",
        1.4,
        "an excitation trips off when the measured hub angle leaves +-this [rad]",
        low=0.01,
        high=3.2,
    ),
    ParamSpec(
        "excitation_deflection_limit_m",
        0.05,
        "an excitation trips off when the measured tip deflection exceeds +-this [m]",
        low=1e-4,
        high=1.0,
    ),
    GRAPH_ID_PARAM,
    ParamSpec(
        "thread_priority",
        0,
        "SCHED_FIFO priority of every thread of this process (0: normal scheduling), so "
        "commands are answered on time on a busy machine; continuous mode sets 40; without "
        "CAP_SYS_NICE or an rtprio limit a warning and no change",
        low=0,
        high=99,
        read_only=True,
    ),
    ParamSpec(
        "continuous",
        False,
        "continuous mode: hold the hub angle of the first reading, publish every theta_d change "
        "on setpoint (the plant streams from start-up)",
        read_only=True,
    ),
)

_THETA_D = next(spec for spec in CONTROLLER_PARAMS if spec.name == "theta_d")

#: Feedback of a running move goes out every this many answered ticks (50 Hz at 1 kHz).
_FEEDBACK_EVERY = 20

_GAINS = ("kp", "kd", "kf")
_SF_GAINS = ("k_theta", "k_alpha", "k_theta_dot", "k_alpha_dot")
_CACHE = 8  # answers (and half-complete readings) kept, by (tick, stamp)


class ControllerNode(Node):
    """Eq. 4.1 on the encoder and strain-gauge topics; see the module docstring."""

    def __init__(self, name: str = "controller", **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.values = declare_parameters(self, CONTROLLER_PARAMS)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        v = self.values
        self.law = str(v["law"])
        self.gain_names = _GAINS if self.law == "tip_feedback" else _SF_GAINS
        self.controller = make_controller(
            v,
            dt_s=1.0 / float(v["sample_rate_hz"]),
            length_m=load_preset(str(v["preset"])).link.length_m,
            batch=1,
        )
        self.theta_d = float(v["theta_d"])
        self.strict = bool(v["strict_tick_order"])
        self.excitation: Excitation | None = None
        self._make_excitation()
        self.continuous = bool(v["continuous"])
        preset = load_preset(str(v["preset"]))
        self.limits = preset.limits
        self.link_length_m = float(preset.link.length_m)
        self.encoder_count_rad = 2.0 * math.pi / float(preset.encoder.counts_per_rev)
        reason = self._limit_reason(self.theta_d)
        if reason is not None:
            raise ValueError(f"parameter {reason}")
        self.hold_pending = self.continuous  # continuous: theta_d := the first reading's angle
        self._from_topic = False  # a theta_d change in progress came from the setpoint topic
        self.last_theta = math.nan
        self.last_y = math.nan
        # Readings by (tick, stamp) until both of a tick are in; answers of the last ticks.
        self.pending: dict[TickKey, list[Any]] = {}
        # the command of each recent tick, by (tick, stamp): a repeated tick gets it again
        self.answers: AnswerCache[tuple[int, Any, float]] = AnswerCache(_CACHE)
        # one message, refilled for every command (cheaper than building one per tick)
        self._m_cmd = MotorCommand(graph_id=int(v["graph_id"]))
        self._m_cmd.header.frame_id = "hub"
        # the newest tick answered and the new-episode rule (flexlink_sim.tick)
        self.episode = EpisodeTracker()
        # strict (lockstep): the stamp of the newest setpoint from the topic [ns]. A plant's
        # reset stamps its setpoint with the coming episode's tick-0 stamp; a reading of tick j
        # stamped s belongs to the episode that started at s - j * dt, and is answered only once
        # that episode's setpoint is in (the setpoint and the readings travel on different
        # topics, and a busy machine delivers them in any order).
        self.dt_ns = round(1e9 / float(v["sample_rate_hz"]))
        self.setpoint_stamp_ns = -1
        self.setpoint_wait_s = float(v["setpoint_wait_s"])
        # the episode start [ns] whose setpoint a reading waits for, and since when [monotonic s]
        self.awaiting: tuple[int, float] | None = None
        self.need_reset = True
        self.counters = {
            "deferred": 0,
            "awaiting_setpoint": 0,
            "setpoint_timeouts": 0,
            "answers": 0,
            "repeats": 0,
            "episodes": 0,
            "bad_readings": 0,
            "refused_parameters": 0,
            "saturated": 0,
            "excitation_trips": 0,
            "moves": 0,
            "moves_settled": 0,
        }
        self.last_refusal = ""
        self.pub_cmd = self.create_publisher(MotorCommand, "motor_voltage", COMMAND_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        # The setpoint subscription first: rclpy's executor serves ready subscriptions in the
        # order they were created, so when a busy machine delivers the reset's setpoint and
        # the first readings of the episode at once, the setpoint is taken before tick 0 is
        # answered (created after, the first ticks were answered with the previous setpoint:
        # a lockstep episode then started late by as many ticks as queued).
        self.create_subscription(Setpoint, "setpoint", self._on_setpoint, LATCHED_QOS)
        self.create_subscription(EncoderReading, "encoder", self._on_encoder, SENSOR_QOS)
        self.create_subscription(StrainGaugeReading, "strain_gauge", self._on_strain, SENSOR_QOS)
        self.pub_setpoint = self.create_publisher(Setpoint, "setpoint", LATCHED_QOS)
        # The running move of the move_hub action: goal handle, tracker, done future.
        self.move: _Move | None = None
        self.action = ActionServer(
            self,
            MoveHub,
            "~/move_hub",
            execute_callback=self._execute_move,
            goal_callback=lambda _goal: GoalResponse.ACCEPT,
            handle_accepted_callback=self._accept_move,
            cancel_callback=lambda _goal: CancelResponse.ACCEPT,
        )
        self.create_timer(
            float(v["diagnostics_period_s"]),
            self._publish_diagnostics,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )
        gains = " ".join(f"{k}={v[k]}" for k in self.gain_names)
        self.get_logger().info(f"controller ready: law={self.law} {gains} theta_d={self.theta_d}")
        refused = fifo_process(int(v["thread_priority"]))
        if refused is not None:
            self.get_logger().warning(refused)

    # ------------------------------------------------------------------ parameters
    def _make_excitation(self) -> None:
        """(Re)build the excitation from the parameters (validated already)."""
        v = self.values
        text = str(v["excitation"])
        if not text:
            self.excitation = None
            return
        limit = float(v["excitation_hub_limit_rad"])
        self.excitation = Excitation(
            ExcitationSpec.from_json(text),
            1.0 / float(v["sample_rate_hz"]),
            hub_limits_rad=(-limit, limit),
            deflection_limit_m=float(v["excitation_deflection_limit_m"]),
            output_limit_v=float(v["output_limit_v"]),
        )

    def _theta_d_reason(self, theta_d: float) -> str | None:
        """Why ``theta_d`` [rad] is refused (not finite, out of range, beyond the limits)."""
        return _THETA_D.check(theta_d) or self._limit_reason(theta_d)

    def _limit_reason(self, theta_d: float) -> str | None:
        lim = self.limits
        if math.isfinite(theta_d) and not lim.between(theta_d):
            return (
                f"theta_d={theta_d!r} is beyond the limit switches [{lim.low_rad}, "
                f"{lim.high_rad}] rad of preset {self.values['preset']}"
            )
        return None

    def _on_set_parameters(self, params: Sequence[Parameter]) -> Any:
        result = validate_parameters(CONTROLLER_PARAMS, params)
        if result.successful:
            for p in params:
                if p.name == "excitation" and p.value:
                    try:
                        ExcitationSpec.from_json(str(p.value))
                    except ExcitationError as exc:
                        result.successful = False
                        result.reason = f"excitation: {exc}"
                elif p.name == "theta_d":
                    reason = self._limit_reason(float(p.value))
                    if reason is not None:
                        result.successful = False
                        result.reason = reason
        if not result.successful:
            self.counters["refused_parameters"] += 1
            self.last_refusal = result.reason
            self.get_logger().warning(f"parameter update refused: {result.reason}")
        return result

    def _after_set_parameters(self, params: Sequence[Parameter]) -> None:
        changed = False
        for p in params:
            if p.name in _GAINS or p.name in _SF_GAINS:
                self.values[p.name] = float(p.value)
                changed = p.name in self.gain_names or changed
            elif p.name == "theta_d":
                self._set_theta_d(float(p.value))
            elif p.name.startswith("excitation"):
                self.values[p.name] = p.value
                self._make_excitation()
            elif p.name == "move_tolerance_floor_rad":  # the next goal's default tolerance
                self.values[p.name] = float(p.value)
        if changed:
            gains = tuple(float(self.values[k]) for k in self.gain_names)
            self.controller.set_gains(  # type: ignore[attr-defined]
                TipFeedbackGains(*gains)
                if self.law == "tip_feedback"
                else StateFeedbackGains(*gains)
            )

    def _on_setpoint(self, msg: Setpoint) -> None:
        try:
            self._take_setpoint(msg)
        finally:
            # a refused setpoint still opens its episode (run with the previous theta_d, the
            # refusal logged): a lockstep episode must not wait for a setpoint forever
            self.setpoint_stamp_ns = stamp_ns(msg.header.stamp)
            if self.strict:
                self._answer_awaiting_setpoint()

    def _answer_awaiting_setpoint(self) -> None:
        """Strict: answer the first complete reading of the episode the setpoint opened."""
        ready = [
            k
            for k, (e, g) in self.pending.items()
            if e is not None and g is not None and self._episode_open(k)
        ]
        if ready:
            self._maybe_answer(min(ready, key=lambda k: (k[1] - k[0] * self.dt_ns, k[0])))

    def _awaits_setpoint(self, key: TickKey) -> bool:
        """Strict: hold a reading that opens an episode until that episode's setpoint is in.

        Held at most ``setpoint_wait_s`` of wall time from the first time this episode's
        reading came (re-checked on every reading and setpoint: the plant resends unanswered
        ticks); then answered with the current ``theta_d``, counted (``setpoint_timeouts``) and
        logged: a plant that publishes no setpoint at its resets still runs, a second slower.
        """
        if self._episode_open(key):
            self.awaiting = None
            return False
        start_ns = key[1] - key[0] * self.dt_ns
        now = time.monotonic()
        if self.awaiting is None or self.awaiting[0] != start_ns:
            self.awaiting = (start_ns, now)
        if now - self.awaiting[1] < self.setpoint_wait_s:
            self.counters["awaiting_setpoint"] += 1
            return True
        self.awaiting = None
        self.counters["setpoint_timeouts"] += 1
        self.get_logger().warning(
            f"no setpoint stamped {start_ns} ns (the start of the episode of tick {key[0]}) "
            f"within {self.setpoint_wait_s} s: answering with theta_d = {self.theta_d} rad"
        )
        return False

    def _episode_open(self, key: TickKey) -> bool:
        """Tell whether the setpoint of the episode of reading ``key`` (tick, stamp) is in."""
        tick, stamp = key
        return stamp - tick * self.dt_ns <= self.setpoint_stamp_ns

    def _take_setpoint(self, msg: Setpoint) -> None:
        value = float(msg.hub_angle_rad)
        if not math.isfinite(value):
            self.counters["refused_parameters"] += 1
            self.last_refusal = f"setpoint hub_angle_rad={value!r} is not finite"
            self.get_logger().warning(self.last_refusal)
            return
        reason = self._theta_d_reason(value)
        if reason is not None:
            self.counters["refused_parameters"] += 1
            self.last_refusal = f"setpoint refused: {reason}"
            self.get_logger().warning(self.last_refusal)
            return
        self._from_topic = True
        try:
            self.set_parameters([Parameter("theta_d", Parameter.Type.DOUBLE, value)])
        finally:
            self._from_topic = False

    def _set_theta_d(self, value: float) -> None:
        """Take a new theta_d (validated); continuous: publish it, end a move aiming elsewhere."""
        if value == self.theta_d and not self.hold_pending:
            return
        self.theta_d = value
        self.hold_pending = False
        move = self.move
        if move is not None and value != move.tracker.goal.target_rad:
            self._end_move(False, f"theta_d changed to {value} rad by another command")
        if self.continuous and not self._from_topic:
            msg = Setpoint(
                hub_angle_rad=value,
                tip_position_m=self.link_length_m * value,
                link_length_m=self.link_length_m,
            )
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = "hub"
            self.pub_setpoint.publish(msg)

    # ------------------------------------------------------------------ readings
    def _on_encoder(self, msg: EncoderReading) -> None:
        key = tick_key(msg)
        self.pending.setdefault(key, [None, None])[0] = msg
        self._maybe_answer(key)

    def _on_strain(self, msg: StrainGaugeReading) -> None:
        key = tick_key(msg)
        self.pending.setdefault(key, [None, None])[1] = msg
        self._maybe_answer(key)

    def _maybe_answer(self, key: TickKey) -> None:
        enc, sg = self.pending[key]
        if enc is None or sg is None:
            return
        del self.pending[key]
        cached = self.answers.get(key)
        if cached is not None:  # a repeated tick: same answer, filters not stepped again
            self.counters["repeats"] += 1
            self._publish_command(*cached)
            return
        tick, stamp = key
        new_episode = self.episode.starts_episode(tick, stamp)
        follows = self.episode.follows(tick, stamp)
        joins = tick >= 2 and (new_episode or self.episode.last_tick < 0)
        if self.strict and (tick == 0 or not follows) and self._awaits_setpoint(key):
            self.pending[key] = [enc, sg]  # answered when the setpoint comes (_on_setpoint)
            return
        if self.strict and tick > 0 and not follows and not joins:
            # The previous tick is not answered yet (a lost or late message, also tick 0 of an
            # episode): answer in order once the plant has resent it, so the filters see the
            # ticks in sequence (lockstep determinism). Tick 1 first means tick 0 is still to
            # come (the plant publishes tick 2 only with drive 0 in); a first tick >= 2 is a
            # controller joining a running episode, answered as it comes.
            self.pending[key] = [enc, sg]
            self.counters["deferred"] += 1
            return
        if new_episode:
            self.need_reset = True
            self.counters["episodes"] += 1
            if self.excitation is not None:
                self.excitation.reset()
        theta = float(enc.angle_rad)
        y = float(sg.tip_deflection_m)
        if not (math.isfinite(theta) and math.isfinite(y)):
            self.counters["bad_readings"] += 1
            u = 0.0
            self.need_reset = True
        else:
            if self.need_reset:
                # As simulate_episode: filters at rest on the rest state's noise-free readings,
                # the (noise-free) encoder angle and zero deflection.
                self.controller.reset(theta, 0.0)
                self.need_reset = False
            if self.hold_pending:  # continuous: hold the hub where the first reading finds it
                self.set_parameters([Parameter("theta_d", Parameter.Type.DOUBLE, theta)])
                self.hold_pending = False
            self.last_theta, self.last_y = theta, y
            u = self.controller.step_one(theta, y, self.theta_d)
            exc = self.excitation
            if exc is not None:
                tripped = bool(exc.tripped[0])
                u = exc.apply_one(tick, u, theta, y)
                if not tripped and exc.tripped[0]:
                    self.counters["excitation_trips"] += 1
                    self.get_logger().warning(
                        f"excitation tripped at tick {tick}: hub {theta:.4f} rad, tip deflection "
                        f"{y:.5f} m beyond the limits"
                        + (" (open loop: 0 V from now on)" if exc.spec.open_loop else "")
                    )
            if abs(u) >= self.controller.output_limit_v:
                self.counters["saturated"] += 1
        answer = (tick, enc.header.stamp, u)
        self.episode.answered(tick, stamp)
        self.answers.put(key, answer)
        if len(self.pending) > _CACHE:  # readings whose partner was lost
            for old in [k for k in self.pending if k[1] < stamp][: len(self.pending) - _CACHE]:
                del self.pending[old]
        self.counters["answers"] += 1
        self._publish_command(*answer)
        if self.move is not None and math.isfinite(theta) and math.isfinite(y):
            self._track_move(stamp * 1e-9, theta, y)
        if self.strict:  # a deferred next tick may be complete now
            for nxt, (e, g) in list(self.pending.items()):
                if nxt[0] == tick + 1 and nxt[1] > stamp and e is not None and g is not None:
                    self._maybe_answer(nxt)
                    break

    def _publish_command(self, tick: int, stamp: Any, voltage_v: float) -> None:
        """Publish the command of ``tick``, stamped with the stamp of the readings it answers."""
        cmd = self._m_cmd
        cmd.header.stamp = stamp
        cmd.tick = tick
        cmd.voltage_v = voltage_v
        self.pub_cmd.publish(cmd)

    # ------------------------------------------------------------------ move_hub action
    def _accept_move(self, goal_handle: ServerGoalHandle) -> None:
        """End the running move (not settled) when a new goal comes, then execute the new one."""
        if self.move is not None:
            self._end_move(False, "preempted by a new move_hub goal")
        goal_handle.execute()

    async def _execute_move(self, goal_handle: ServerGoalHandle) -> MoveHub.Result:
        req = goal_handle.request
        start = self.last_theta
        if not math.isfinite(start):
            return self._finish(goal_handle, MoveResult(False, "no encoder reading yet", 0.0,
                                                        start, self.last_y))  # fmt: skip
        try:
            goal = resolve_goal(
                float(req.target_angle_rad),
                float(req.tolerance_rad),
                float(req.timeout_s),
                start,
                resolution_rad=self.encoder_count_rad,
                floor_rad=float(self.values["move_tolerance_floor_rad"]),
            )
        except ValueError as exc:
            return self._finish(goal_handle, MoveResult(False, str(exc), 0.0, start, self.last_y))
        reason = self._theta_d_reason(goal.target_rad)
        if reason is None:
            result = self.set_parameters(
                [Parameter("theta_d", Parameter.Type.DOUBLE, goal.target_rad)]
            )[0]
            reason = None if result.successful else result.reason
        if reason is not None:
            refusal = MoveResult(False, f"refused: {reason}", 0.0, start, self.last_y)
            return self._finish(goal_handle, refusal)
        self.counters["moves"] += 1
        done: Future = Future()
        self.move = _Move(goal_handle, MoveTracker(goal, self.link_length_m), done)
        self.get_logger().info(
            f"move_hub: {start:.4f} -> {goal.target_rad} rad (tolerance {goal.tolerance_rad:.4g} "
            f"rad, timeout {goal.timeout_s} s)"
        )
        await done
        return self._finish(goal_handle, done.result())

    def _track_move(self, t_s: float, theta: float, y: float) -> None:
        move = self.move
        if move is None:
            return
        if move.handle.is_cancel_requested:
            # Hold where the hub is now; the move ends not settled.
            self._end_move(False, "cancelled: holding the hub at its current angle")
            self.set_parameters([Parameter("theta_d", Parameter.Type.DOUBLE, theta)])
            return
        state = move.tracker.add(t_s, theta, y)
        move.ticks += 1
        if move.ticks % _FEEDBACK_EVERY == 0:
            fb = MoveHub.Feedback(
                hub_angle_rad=theta, tip_deflection_m=y, elapsed_s=move.tracker.elapsed_s
            )
            move.handle.publish_feedback(fb)
        if state == "settled":
            self._end_move(True, "settled")
        elif state == "timeout":
            self._end_move(False, move.tracker.timeout_message())

    def _end_move(self, settled: bool, message: str) -> None:
        move, self.move = self.move, None
        if move is None:
            return
        if settled:
            self.counters["moves_settled"] += 1
        move.done.set_result(move.tracker.result(settled, message))

    def _finish(self, goal_handle: ServerGoalHandle, r: MoveResult) -> MoveHub.Result:
        """Fill the action's result from ``r`` and set the goal's terminal state."""
        nan = math.nan
        tip, hub = r.tip, r.hub
        out = MoveHub.Result(
            settled=r.settled,
            message=r.message,
            elapsed_s=r.elapsed_s,
            final_hub_angle_rad=r.final_hub_angle_rad,
            final_tip_deflection_m=r.final_tip_deflection_m,
            settling_time_s=tip.settling_time_s if tip else nan,
            rise_time_s=tip.rise_time_s if tip else nan,
            peak_time_s=tip.peak_time_s if tip else nan,
            overshoot_pct=tip.overshoot_pct if tip else nan,
            steady_state_error_m=tip.steady_state_error if tip else nan,
            hub_settling_time_s=hub.settling_time_s if hub else nan,
            hub_overshoot_pct=hub.overshoot_pct if hub else nan,
        )
        if r.settled:
            goal_handle.succeed()
        elif goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        self.get_logger().info(f"move_hub: {r.message} after {r.elapsed_s:.3f} s")
        return out

    def _publish_diagnostics(self) -> None:
        values: dict[str, Any] = dict(self.counters)
        values["law"] = self.law
        values.update({k: self.values[k] for k in self.gain_names})
        values["theta_d"] = self.theta_d
        values["last_tick"] = self.episode.last_tick
        if self.last_refusal:
            values["last_refusal"] = self.last_refusal
        level, message = DiagnosticStatus.OK, "ok"
        if self.counters["bad_readings"]:
            level = DiagnosticStatus.WARN
            message = f"{self.counters['bad_readings']} non-finite readings answered with 0 V"
        status = diagnostic_status(self.get_fully_qualified_name(), level, message, values)
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.pub_diag.publish(arr)


@dataclass
class _Move:
    """The running move: its goal handle, tracker, and the future its execute callback awaits."""

    handle: ServerGoalHandle
    tracker: MoveTracker
    done: Future
    ticks: int = 0


def main(args: list[str] | None = None) -> int:
    """``ros2 run flexlink_control controller``: run the controller node until Ctrl-C/SIGTERM."""
    return run_nodes([ControllerNode], args)


if __name__ == "__main__":
    sys.exit(main())
