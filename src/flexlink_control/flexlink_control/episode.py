"""Offline closed-loop simulator: plant, tip feedback controller and amplifier in the graph's order.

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

from dataclasses import dataclass

import numpy as np
from flexlink_sim.amplifier import Amplifier
from flexlink_sim.plant import Plant
from flexlink_sim.sensors import encoder_counts
from numpy.typing import NDArray

from flexlink_control.tip_feedback import ControlError, TipFeedbackController

__all__ = ["EpisodeRecord", "simulate_episode"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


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
    controller: TipFeedbackController,
    amplifier: Amplifier,
    setpoint_rad: float | FloatArray,
    duration_s: float,
    *,
    initial_hub_angle_rad: float | FloatArray = 0.0,
    zero_delay: bool = False,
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
    controller : TipFeedbackController
        Eq. 4.1 controller, same batch size.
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

    Returns
    -------
    EpisodeRecord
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
    x = plant.initial_state(initial_hub_angle_rad)
    amplifier.reset()
    # Filters at rest on the noise-free readings of the rest state: the quantized initial
    # angle and zero deflection (no noise is drawn here, so seeded runs match the graph).
    enc = plant.params.encoder
    theta0 = np.broadcast_to(np.asarray(initial_hub_angle_rad, dtype=float), (B,))
    controller.reset(np.asarray(encoder_counts(theta0, enc) * enc.resolution_rad, float), 0.0)
    f = np.zeros((T, B))
    rec = {
        k: f.copy()
        for k in (
            "encoder_angle_rad",
            "bridge_voltage_v",
            "sg_tip_deflection_m",
            "command_v",
            "drive",
            "hub_angle_rad",
            "hub_rate_rad_s",
            "tip_deflection_m",
            "tip_position_m",
            "armature_current_a",
        )
    }
    counts = np.zeros((T, B), dtype=np.int64)
    flags = {k: np.zeros((T, B), dtype=bool) for k in ("saturated", "limit_low", "limit_high")}
    d_prev = np.zeros(B)
    for j in range(T):
        s = plant.sense(x)
        tr = plant.truth(x)
        u = controller.step(s.encoder_angle_rad, s.tip_deflection_m, sp)
        out = amplifier.apply(u)
        counts[j] = s.encoder_counts
        rec["encoder_angle_rad"][j] = s.encoder_angle_rad
        rec["bridge_voltage_v"][j] = s.bridge_voltage_v
        rec["sg_tip_deflection_m"][j] = s.tip_deflection_m
        rec["command_v"][j] = u
        rec["drive"][j] = out.drive
        rec["hub_angle_rad"][j] = tr.hub_angle_rad
        rec["hub_rate_rad_s"][j] = tr.hub_rate_rad_s
        rec["tip_deflection_m"][j] = tr.tip_deflection_m
        rec["tip_position_m"][j] = tr.tip_position_m
        rec["armature_current_a"][j] = tr.armature_current_a
        flags["saturated"][j] = out.saturated
        flags["limit_low"][j] = tr.limit_low
        flags["limit_high"][j] = tr.limit_high
        x = plant.step(x, out.drive if zero_delay else d_prev)
        d_prev = out.drive
    return EpisodeRecord(
        time_s=np.arange(T, dtype=np.float64) * plant.dt_s,
        setpoint_rad=sp,
        length_m=plant.length_m,
        encoder_angle_rad=rec["encoder_angle_rad"],
        encoder_counts=counts,
        bridge_voltage_v=rec["bridge_voltage_v"],
        sg_tip_deflection_m=rec["sg_tip_deflection_m"],
        command_v=rec["command_v"],
        drive=rec["drive"],
        saturated=flags["saturated"],
        hub_angle_rad=rec["hub_angle_rad"],
        hub_rate_rad_s=rec["hub_rate_rad_s"],
        tip_deflection_m=rec["tip_deflection_m"],
        tip_position_m=rec["tip_position_m"],
        armature_current_a=rec["armature_current_a"],
        limit_low=flags["limit_low"],
        limit_high=flags["limit_high"],
    )
