"""Scoring a measured episode: eq. 4.2 on ``p = L theta + y`` plus the unsafe-episode rule.

Both backends end here: the batch backend with the ``(T, B)`` arrays of an offline
``EpisodeRecord``, the graph backend with the per-tick ``encoder`` and ``strain_gauge`` messages
it received (``B = 1``). The same function gives the same number for the same samples.

Unsafe ticks (episode stopped there, :func:`~flexlink_tuning.fitness.penalized_fitness`):

- the measured tip position is not finite (NaN/inf from a diverging simulation or a bad reading);
- a limit switch is active (``limit_low`` or ``limit_high``);
- the amplifier has been saturated (current or voltage limit) for ``current_limit_hold_s``
  without a break: the tick at which the hold completes is the unsafe tick.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from flexlink_tuning.fitness import first_unsafe_tick, penalized_fitness
from flexlink_tuning.settings import FitnessSettings

__all__ = ["held_for", "measured_tip_position", "score_episode", "unsafe_ticks"]


def measured_tip_position(
    hub_angle_rad: ArrayLike, tip_deflection_m: ArrayLike, length_m: float
) -> NDArray[np.float64]:
    """``p(L, t) = L * theta + y(L, t)`` [m] from the encoder angle and strain-gauge deflection."""
    return np.asarray(
        length_m * np.asarray(hub_angle_rad, dtype=np.float64)
        + np.asarray(tip_deflection_m, dtype=np.float64),
        dtype=np.float64,
    )


def held_for(flag: ArrayLike, n_ticks: int) -> NDArray[np.bool_]:
    """Flag the ticks j at which ``flag`` was true on all of ticks ``j-n+1 .. j`` (axis 0).

    Parameters
    ----------
    flag : array_like of bool, shape (T, B)
        Per-tick condition (e.g. amplifier saturated).
    n_ticks : int
        Hold length in ticks (>= 1).

    Returns
    -------
    ndarray of bool, shape (T, B)
    """
    f = np.asarray(flag, dtype=bool)
    n = max(1, int(n_ticks))
    if f.shape[0] == 0:
        return f.copy()
    j = np.arange(f.shape[0]).reshape((-1,) + (1,) * (f.ndim - 1))
    # index of the latest False at or before j (-1 if none): run length = j - that index
    last_false = np.maximum.accumulate(np.where(f, -1, j), axis=0)
    return np.asarray((j - last_false) >= n, dtype=bool)


def unsafe_ticks(
    tip_position_m: ArrayLike,
    *,
    dt_s: float,
    settings: FitnessSettings,
    limit_low: ArrayLike | None = None,
    limit_high: ArrayLike | None = None,
    saturated: ArrayLike | None = None,
) -> NDArray[np.bool_]:
    """Per-tick unsafe flags ``(T, B)`` from the measured signals (see the module docstring)."""
    p = np.asarray(tip_position_m, dtype=np.float64)
    bad = ~np.isfinite(p)
    for lim in (limit_low, limit_high):
        if lim is not None:
            bad |= np.asarray(lim, dtype=bool).reshape(p.shape)
    if saturated is not None:
        hold = round(settings.current_limit_hold_s / dt_s)
        bad |= held_for(np.asarray(saturated, dtype=bool).reshape(p.shape), hold)
    return bad


def score_episode(
    time_s: ArrayLike,
    tip_position_m: ArrayLike,
    target_m: float,
    *,
    duration_s: float,
    dt_s: float,
    settings: FitnessSettings,
    limit_low: ArrayLike | None = None,
    limit_high: ArrayLike | None = None,
    saturated: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Penalised eq. 4.2 fitness of ``B`` measured episodes.

    Parameters
    ----------
    time_s : array_like, shape (T,)
        Tick times [s].
    tip_position_m : array_like, shape (T, B)
        Measured tip position [m].
    target_m : float
        ``L * theta_d`` [m].
    duration_s, dt_s : float
        Episode length T and tick period [s].
    settings : FitnessSettings
        Weights, penalty and hold time.
    limit_low, limit_high, saturated : array_like of bool, shape (T, B), optional
        Limit switches and amplifier saturation per tick.

    Returns
    -------
    ndarray, shape (B,)
        Fitness [m^2 s].
    """
    p = np.asarray(tip_position_m, dtype=np.float64)
    if p.ndim == 1:
        p = p[:, None]
    unsafe = unsafe_ticks(
        p,
        dt_s=dt_s,
        settings=settings,
        limit_low=limit_low,
        limit_high=limit_high,
        saturated=saturated,
    )
    return penalized_fitness(
        time_s,
        p,
        target_m,
        first_unsafe_tick(unsafe),
        duration_s=duration_s,
        penalty_m2s=settings.penalty_m2s,
        overshoot_weight=settings.overshoot_weight,
        undershoot_weight=settings.undershoot_weight,
    )
