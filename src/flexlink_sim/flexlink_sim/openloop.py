"""Open-loop runs of the plant, e.g. the thesis' bang-bang validation test (section 3.5).

The bang-bang input (Fig. 3.15) is a hub torque of +0.5 N m for 0-0.3 s and -0.5 N m for
0.3-0.6 s, then 0. With the torque drive and a sample period dividing the switch times, the
zero-order hold reproduces it exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from flexlink_sim.plant import Plant, PlantError

__all__ = ["OpenLoopRecord", "bangbang_drive", "simulate_open_loop"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class OpenLoopRecord:
    """Samples ``j = 0..T`` of an open-loop run; per-sample arrays have shape (T+1, B).

    Attributes
    ----------
    time_s : ndarray, shape (T+1,)
        ``t_j = j dt`` [s].
    drive : ndarray, shape (T, B)
        Input held over ``[t_j, t_j+1)`` (units of the plant's drive).
    states : ndarray, shape (T+1, B, n_states)
    hub_angle_rad, hub_rate_rad_s, tip_deflection_m, tip_position_m, armature_current_a
        Ground truth at ``t_j`` [rad, rad/s, m, m, A].
    """

    time_s: FloatArray
    drive: FloatArray
    states: FloatArray
    hub_angle_rad: FloatArray
    hub_rate_rad_s: FloatArray
    tip_deflection_m: FloatArray
    tip_position_m: FloatArray
    armature_current_a: FloatArray


def bangbang_drive(
    duration_s: float,
    dt_s: float,
    *,
    amplitude: float = 0.5,
    switch_s: float = 0.3,
    end_s: float = 0.6,
) -> FloatArray:
    """Bang-bang input sampled for the zero-order hold (Fig. 3.15).

    Parameters
    ----------
    duration_s, dt_s : float
        Run length and sample period [s]; ``T = round(duration / dt)`` samples.
    amplitude : float
        Input level (thesis: 0.5 N m of hub torque).
    switch_s, end_s : float
        Sign change and end of the pulse [s], rounded to whole samples.

    Returns
    -------
    ndarray, shape (T,)
        ``+amplitude`` for samples before ``switch``, ``-amplitude`` until ``end``, then 0.
    """
    T = round(duration_s / dt_s)
    n1 = round(switch_s / dt_s)
    n2 = round(end_s / dt_s)
    d = np.zeros(T)
    d[: min(n1, T)] = amplitude
    d[min(n1, T) : min(n2, T)] = -amplitude
    return d


def simulate_open_loop(
    plant: Plant, drive: FloatArray, initial_hub_angle_rad: float | FloatArray = 0.0
) -> OpenLoopRecord:
    """Step the plant through a drive sequence from rest.

    Parameters
    ----------
    plant : Plant
        Any drive; for the thesis test use ``ModelConfig(drive="torque")``.
    drive : ndarray, shape (T,) or (T, B)
        Input per sample (a 1-D sequence is shared by the whole batch).
    initial_hub_angle_rad : float or ndarray, shape (B,)
        Start angle [rad], at rest and undeflected.

    Returns
    -------
    OpenLoopRecord
    """
    d = np.asarray(drive, dtype=float)
    if d.ndim == 1:
        d = np.repeat(d[:, None], plant.batch, axis=1)
    if d.ndim != 2 or d.shape[1] != plant.batch:
        raise PlantError(f"drive must have shape (T,) or (T, {plant.batch}), got {d.shape}")
    T = d.shape[0]
    states = np.zeros((T + 1, plant.batch, plant.n_states))
    x = plant.initial_state(initial_hub_angle_rad)
    states[0] = x
    for j in range(T):
        x = plant.step(x, d[j])
        states[j + 1] = x
    m = plant.model
    return OpenLoopRecord(
        time_s=np.arange(T + 1, dtype=np.float64) * plant.dt_s,
        drive=d,
        states=states,
        hub_angle_rad=states @ m.hub_angle_row,
        hub_rate_rad_s=states @ m.hub_rate_row,
        tip_deflection_m=states @ m.tip_deflection_row,
        tip_position_m=states @ m.tip_position_row,
        armature_current_a=states @ m.current_row,
    )
