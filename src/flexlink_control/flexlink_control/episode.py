"""Offline closed-loop simulator: plant, controller and amplifier in the graph's order.

The controller is either law of the controller node (:class:`flexlink_control.law.Controller`:
tip feedback eq. 4.1 or state feedback).

Tick ``j`` (time ``t_j = j dt``), identical to the node graph (docs/DESIGN.md "One tick"):

1. the plant samples its sensors from ``x_j`` (noise drawn here when seeded);
2. the controller computes ``u_j`` from those readings (filters stepped once);
3. the amplifier turns ``u_j`` into the drive ``d_j``;
4. the plant advances ``x_{j+1} = step(x_j, d_{j-1})`` with ``d_{-1} = 0``: a command acts one
   sample after the readings it answers. ``zero_delay=True`` uses ``d_j`` instead (for
   comparison with continuous-time results; not available in the graph).

All arrays are batch-first per tick: shape ``(T, B)`` with ``T = round(duration / dt)``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.plant import Plant
from flexlink_sim.sensors import encoder_counts
from numpy.typing import NDArray

from flexlink_control.excitation import Excitation
from flexlink_control.law import Controller
from flexlink_control.tip_feedback import ControlError

__all__ = [
    "RECORD_FIELDS",
    "SCORING_FIELDS",
    "EpisodeRecord",
    "prepare_episode",
    "resolve_fields",
    "simulate_episode",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

RECORD_FIELDS = frozenset(
    {
        "encoder_angle_rad",
        "encoder_counts",
        "bridge_voltage_v",
        "sg_tip_deflection_m",
        "command_v",
        "drive",
        "saturated",
        "hub_angle_rad",
        "hub_rate_rad_s",
        "tip_deflection_m",
        "tip_position_m",
        "armature_current_a",
        "limit_low",
        "limit_high",
    }
)
"""Names of the per-tick (T, B) fields of :class:`EpisodeRecord`."""

SCORING_FIELDS = frozenset(
    {
        "encoder_angle_rad",
        "sg_tip_deflection_m",
        "bridge_voltage_v",
        "drive",
        "saturated",
        "limit_low",
        "limit_high",
    }
)
"""What the eq. 4.2 fitness and the unsafe-episode rules read (measured signals, drive, flags)."""


@dataclass(frozen=True)
class EpisodeRecord:
    """Samples of one closed-loop episode; per-tick arrays have shape (T, B).

    Attributes
    ----------
    time_s : ndarray, shape (T,)
        ``t_j = j dt`` [s].
    setpoint_rad : ndarray, shape (B,)
        theta_des [rad].
    length_m : float
        Link length L [m].
    encoder_angle_rad, encoder_counts, bridge_voltage_v, sg_tip_deflection_m
        Sensor readings at tick j [rad, counts, V, m].
    command_v : ndarray
        Controller output u_j [V].
    drive : ndarray
        Amplifier output d_j (units of the plant's drive).
    saturated : ndarray of bool
        Amplifier clipped u_j.
    hub_angle_rad, hub_rate_rad_s, tip_deflection_m, tip_position_m, armature_current_a
        Ground truth at tick j [rad, rad/s, m, m, A].
    limit_low, limit_high : ndarray of bool
        Hub at a limit switch at tick j.
    """

    time_s: FloatArray
    setpoint_rad: FloatArray
    length_m: float
    encoder_angle_rad: FloatArray
    encoder_counts: NDArray[np.int64]
    bridge_voltage_v: FloatArray
    sg_tip_deflection_m: FloatArray
    command_v: FloatArray
    drive: FloatArray
    saturated: BoolArray
    hub_angle_rad: FloatArray
    hub_rate_rad_s: FloatArray
    tip_deflection_m: FloatArray
    tip_position_m: FloatArray
    armature_current_a: FloatArray
    limit_low: BoolArray
    limit_high: BoolArray

    @property
    def measured_tip_position_m(self) -> FloatArray:
        """``L * encoder_angle + sg_tip_deflection`` [m], shape (T, B)."""
        return self.length_m * self.encoder_angle_rad + self.sg_tip_deflection_m


def simulate_episode(
    plant: Plant,
    controller: Controller,
    amplifier: Amplifier,
    setpoint_rad: float | FloatArray,
    duration_s: float,
    *,
    initial_hub_angle_rad: float | FloatArray = 0.0,
    zero_delay: bool = False,
    command_delay_ticks: int = 0,
    fields: Iterable[str] | None = None,
    excitation: Excitation | None = None,
) -> EpisodeRecord:
    """Run one regulation episode of the closed loop (eq. 4.1 on the plant of chapter 3).

    The controller and amplifier are reset first (filters at rest on the noise-free readings
    of the rest state: quantized initial angle and zero deflection; thermal state and counters
    zeroed); the plant starts at rest, undeflected, at
    ``initial_hub_angle_rad``.

    Parameters
    ----------
    plant : Plant
        With ``config.drive`` matching ``amplifier.mode`` ("current" or "voltage").
    controller : Controller
        Tip feedback (eq. 4.1) or state feedback, same batch size.
    amplifier : Amplifier
        Same batch size as the plant and controller.
    setpoint_rad : float or ndarray, shape (B,)
        theta_des [rad].
    duration_s : float
        Episode length [s]; ``T = round(duration_s / dt)`` ticks.
    initial_hub_angle_rad : float or ndarray, shape (B,)
        Hub angle at t = 0 [rad].
    zero_delay : bool
        Apply d_j during [t_j, t_j+1) instead of d_{j-1}.
    command_delay_ticks : int
        Extra whole ticks of command delay (a slower board or link): the plant applies
        ``d_{j-1-k}`` (``d_{j-k}`` with ``zero_delay``), drives before t = 0 being 0.
    fields : iterable of str, optional
        Per-tick fields of :class:`EpisodeRecord` to record (names in :data:`RECORD_FIELDS`);
        ``None`` records all. A field left out has shape ``(0, B)``; leaving out the ground
        truth skips its per-tick product (the batch tuner records only what eq. 4.2 and the
        unsafe rule read: :data:`SCORING_FIELDS`). The recorded values do not depend on it.
    excitation : Excitation, optional
        An identification excitation applied at the controller's output on every tick
        (added to it, or replacing it in open loop, with its safety trip), exactly as the
        controller node applies it; reset at the start. Same batch size.

    Notes
    -----
    The loop calls the unchecked cores of :meth:`Plant.sense`, :meth:`Plant.step`,
    :meth:`Controller.step_readings` and :meth:`Amplifier.drive_of` (the same
    arithmetic as the public methods) once the inputs are validated here, and computes the
    limit-switch flags for the whole episode after the loop from the recorded hub angle.

    Returns
    -------
    EpisodeRecord
    """
    x, sp, T, lag = prepare_episode(
        plant,
        controller,
        amplifier,
        setpoint_rad,
        duration_s,
        initial_hub_angle_rad=initial_hub_angle_rad,
        zero_delay=zero_delay,
        command_delay_ticks=command_delay_ticks,
    )
    B = plant.batch
    want = resolve_fields(fields)
    # the ground truth of a whole episode as (T, B, 5) when any of it is wanted; for the limit
    # flags alone one (B, 5) product per tick, its hub angle kept; flags after the loop
    want_truth = any(k in want for k in Plant.TRUTH_OUTPUTS)
    flags_only = not want_truth and bool(want & {"limit_low", "limit_high"})

    def buf(name: str, dtype: type = np.float64) -> NDArray[Any]:
        return np.zeros((T, B) if name in want else (0, B), dtype=dtype)

    enc_angle = buf("encoder_angle_rad")
    volts = buf("bridge_voltage_v")
    sg_defl = buf("sg_tip_deflection_m")
    command = buf("command_v")
    drive = buf("drive")
    counts = buf("encoder_counts", np.int64)
    saturated = buf("saturated", np.bool_)
    n_truth = len(Plant.TRUTH_OUTPUTS)
    truth = np.zeros((T, B, n_truth) if want_truth else (0, B, n_truth))
    scratch = np.zeros((B, n_truth))
    theta_true = np.zeros((T, B) if flags_only else (0, B))  # true hub angle, for the flags
    limit_low = buf("limit_low", np.bool_)
    limit_high = buf("limit_high", np.bool_)
    at_low, at_high = plant.at_low_limit, plant.at_high_limit
    rec_lo, rec_hi = len(limit_low) > 0, len(limit_high) > 0
    record_x = len(enc_angle) > 0
    rec_v, rec_d, rec_c = len(volts) > 0, len(drive) > 0, len(counts) > 0
    rec_u, rec_sat, rec_y = len(command) > 0, len(saturated) > 0, len(sg_defl) > 0
    sense = plant.sense_arrays  # unchecked cores: inputs validated above
    step = plant.step if B == 1 else plant.step_batch
    truth_out = plant.truth_outputs
    ctrl = controller.step_readings
    amp = amplifier.drive_of
    d_prev = np.zeros(B)
    pending = [d_prev] * lag
    if excitation is not None:
        if excitation.batch != B:
            raise ControlError(f"excitation batch {excitation.batch} differs from plant's {B}")
        excitation.reset()
    excite = excitation.apply if excitation is not None else None
    for j in range(T):
        c, theta_m, v, y = sense(x)
        if want_truth:
            truth_out(x, out=truth[j])
        elif flags_only:
            theta_true[j] = truth_out(x, out=scratch)[:, 0]
        u = ctrl(theta_m, y, sp)
        if excite is not None:
            u = excite(j, u, theta_m, y)
        d, sat = amp(u)
        if record_x:
            enc_angle[j] = theta_m
        if rec_c:
            counts[j] = c
        if rec_v:
            volts[j] = v
        if rec_y:
            sg_defl[j] = y
        if rec_u:
            command[j] = u
        if rec_d:
            drive[j] = d
        if rec_sat:
            saturated[j] = sat
        if lag == 1:
            x = step(x, d_prev)
            d_prev = d
        elif lag == 0:
            x = step(x, d)
        else:  # ring buffer of the last `lag` drives: slot j % lag holds d_{j-lag}
            slot = j % lag
            x = step(x, pending[slot])
            pending[slot] = d
    tr = {
        k: np.ascontiguousarray(truth[:, :, i]) if k in want else np.zeros((0, B))
        for i, k in enumerate(Plant.TRUTH_OUTPUTS)
    }
    theta_all = truth[:, :, 0] if want_truth else theta_true
    if rec_lo:
        limit_low = at_low(theta_all)
    if rec_hi:
        limit_high = at_high(theta_all)
    return EpisodeRecord(
        time_s=np.arange(T, dtype=np.float64) * plant.dt_s,
        setpoint_rad=sp,
        length_m=plant.length_m,
        encoder_angle_rad=enc_angle,
        encoder_counts=counts,
        bridge_voltage_v=volts,
        sg_tip_deflection_m=sg_defl,
        command_v=command,
        drive=drive,
        saturated=saturated,
        hub_angle_rad=tr["hub_angle_rad"],
        hub_rate_rad_s=tr["hub_rate_rad_s"],
        tip_deflection_m=tr["tip_deflection_m"],
        tip_position_m=tr["tip_position_m"],
        armature_current_a=tr["armature_current_a"],
        limit_low=limit_low,
        limit_high=limit_high,
    )


def prepare_episode(
    plant: Plant,
    controller: Controller,
    amplifier: Amplifier,
    setpoint_rad: float | FloatArray,
    duration_s: float,
    *,
    initial_hub_angle_rad: float | FloatArray = 0.0,
    zero_delay: bool = False,
    command_delay_ticks: int = 0,
) -> tuple[FloatArray, FloatArray, int, int]:
    """Validate an episode's inputs and reset the controller and amplifier for it.

    The one definition of how an episode starts, shared by :func:`simulate_episode` and any
    compiled loop that runs the same episode (``flexlink_tuning.kernel``).

    Returns
    -------
    tuple
        ``(x0 (B, n_states), setpoint (B,) [rad], T ticks, lag)``: the plant applies
        ``d_{j-lag}`` at tick ``j`` (``lag = 1 + command_delay_ticks``, one less with
        ``zero_delay``).
    """
    B = plant.batch
    if controller.batch != B or amplifier.batch != B:
        raise ControlError(
            f"batch sizes differ: plant {B}, controller {controller.batch}, "
            f"amplifier {amplifier.batch}"
        )
    if plant.config.drive != amplifier.mode:
        raise ControlError(
            f"plant drive {plant.config.drive!r} does not match amplifier mode {amplifier.mode!r}"
        )
    if abs(controller.dt_s - plant.dt_s) > 1e-12 or abs(amplifier.dt_s - plant.dt_s) > 1e-12:
        raise ControlError(
            f"sample periods differ: plant {plant.dt_s}, controller {controller.dt_s}, "
            f"amplifier {amplifier.dt_s}"
        )
    duration = float(duration_s)
    if not np.isfinite(duration) or duration <= 0:
        raise ControlError(f"duration_s must be a finite number > 0, got {duration_s!r}")
    sp = np.broadcast_to(np.asarray(setpoint_rad, dtype=float), (B,)).copy()
    if not np.isfinite(sp).all():
        raise ControlError(f"setpoint_rad must be finite, got {setpoint_rad!r}")
    T = round(duration / plant.dt_s)
    k = command_delay_ticks
    if isinstance(k, bool) or not isinstance(k, int | np.integer) or not 0 <= k <= 1000:
        raise ControlError(f"command_delay_ticks must be an integer in [0, 1000], got {k!r}")
    lag = int(k) + (0 if zero_delay else 1)
    x = plant.initial_state(initial_hub_angle_rad)
    amplifier.reset()
    # Filters at rest on the noise-free readings of the rest state: the quantized initial
    # angle and zero deflection (no noise is drawn here, so seeded runs match the graph).
    enc = plant.params.encoder
    theta0 = np.broadcast_to(np.asarray(initial_hub_angle_rad, dtype=float), (B,))
    controller.reset(np.asarray(encoder_counts(theta0, enc) * enc.resolution_rad, float), 0.0)
    return x, sp, T, lag


def resolve_fields(fields: Iterable[str] | None) -> frozenset[str]:
    """Check a field selection against :data:`RECORD_FIELDS` (None: all of them)."""
    if fields is None:
        return RECORD_FIELDS
    want = frozenset(fields)
    unknown = sorted(want - RECORD_FIELDS)
    if unknown:
        raise ControlError(f"unknown record fields {unknown}; known: {sorted(RECORD_FIELDS)}")
    return want
