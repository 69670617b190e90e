r"""The tuning fitness: modified integral square error (MISE), thesis eq. 4.2.

It scores an episode for the tuner (``flexlink_tuning`` re-exports this module as
``flexlink_tuning.fitness``) and a recorded one for ``flexlink report``: like the step metrics
(:mod:`flexlink_control.metrics`) it belongs with the controller's library, below both.

.. math:: F = \int_0^T K\,(p(L,t) - L\theta_d)^2\,dt, \quad
          K = 1 \text{ if } p \le L\theta_d, \; K = 10 \text{ if } p > L\theta_d

``p(L, t)`` is the *measured* tip position ``L * theta_encoder + y_strain_gauge`` [m], so the
same function scores a simulated and a real episode. ``F`` is in m^2 s.

Quadrature: the integrand is evaluated on the samples and integrated with the trapezoidal rule
over ``time_s`` (for the 1 kHz ticks ``0 .. N-1`` of an episode of ``N`` ticks).

Unsafe episodes (thesis: none; our documented rule, see :func:`penalized_fitness`): an episode
that goes non-finite, hits a limit switch or holds the current limit is stopped at the first
unsafe tick ``k`` and scored as ``F(0..t_k) + penalty * (1 + (T - t_k) / T)``: always worse than
the penalty itself, and worse the earlier it failed, so the optimizer still sees a slope.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "OVERSHOOT_WEIGHT",
    "UNDERSHOOT_WEIGHT",
    "FitnessError",
    "first_unsafe_tick",
    "mise_fitness",
    "penalized_fitness",
]

#: K of eq. 4.2 above the target (overshoot) and below it.
OVERSHOOT_WEIGHT = 10.0
UNDERSHOOT_WEIGHT = 1.0


class FitnessError(ValueError):
    """Bad input to a fitness function (shapes, non-finite time or target)."""


def _check_time(time_s: ArrayLike) -> NDArray[np.float64]:
    t = np.asarray(time_s, dtype=np.float64)
    if t.ndim != 1 or t.size < 2:
        raise FitnessError(f"time_s must be 1-D with at least 2 samples, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise FitnessError("time_s must be finite and strictly increasing")
    return t


def _integrand(
    tip: NDArray[np.float64], target: NDArray[np.float64], over: float, under: float
) -> NDArray[np.float64]:
    err = tip - target
    return np.where(err > 0.0, over, under) * err * err


def mise_fitness(
    time_s: ArrayLike,
    tip_position_m: ArrayLike,
    target_m: float | ArrayLike,
    *,
    axis: int = 0,
    overshoot_weight: float = OVERSHOOT_WEIGHT,
    undershoot_weight: float = UNDERSHOOT_WEIGHT,
) -> float | NDArray[np.float64]:
    """Eq. 4.2 over the whole trajectory.

    Parameters
    ----------
    time_s : array_like, shape (T,)
        Sample times [s], strictly increasing.
    tip_position_m : array_like, shape (T,) or (T, B) (``axis=0``) or (B, T) (``axis=-1``)
        Measured tip position ``p(L, t)`` [m]; ``axis`` is the time axis.
    target_m : float or array_like, shape (B,)
        ``L * theta_d`` [m], one per trajectory or shared.
    axis : int, optional
        Time axis of ``tip_position_m`` (0: time-major ``(T, B)`` as in ``EpisodeRecord``,
        -1 or 1: batch-major ``(B, T)``).
    overshoot_weight, undershoot_weight : float, optional
        ``K`` above / below the target (thesis: 10 and 1).

    Returns
    -------
    float or ndarray, shape (B,)
        ``F`` [m^2 s]; a float for a 1-D trajectory. Non-finite samples give NaN (use
        :func:`penalized_fitness` for episodes that can diverge).
    """
    t = _check_time(time_s)
    p = np.asarray(tip_position_m, dtype=np.float64)
    if p.ndim not in (1, 2):
        raise FitnessError(f"tip_position_m must be 1-D or 2-D, got shape {p.shape}")
    p = np.moveaxis(p, axis, 0)
    if p.shape[0] != t.size:
        raise FitnessError(f"time axis has {p.shape[0]} samples but time_s has {t.size}")
    target = np.asarray(target_m, dtype=np.float64)
    if not np.all(np.isfinite(target)):
        raise FitnessError(f"target_m must be finite, got {target_m!r}")
    g = _integrand(p, target, overshoot_weight, undershoot_weight)
    f = np.trapezoid(g, t, axis=0)
    return float(f) if np.ndim(f) == 0 else np.asarray(f, dtype=np.float64)


def first_unsafe_tick(unsafe: ArrayLike) -> NDArray[np.int64]:
    """Index of the first ``True`` along axis 0, or ``T`` (no unsafe tick).

    Parameters
    ----------
    unsafe : array_like of bool, shape (T, B)
        Per-tick unsafe flags (non-finite, limit switch, current limit held).

    Returns
    -------
    ndarray of int64, shape (B,)
        First unsafe tick per trajectory; ``T`` where the episode stayed safe.
    """
    u = np.asarray(unsafe, dtype=bool)
    if u.ndim != 2:
        raise FitnessError(f"unsafe must be (T, B), got shape {u.shape}")
    any_u = u.any(axis=0)
    return np.where(any_u, np.argmax(u, axis=0), u.shape[0]).astype(np.int64)


def penalized_fitness(
    time_s: ArrayLike,
    tip_position_m: ArrayLike,
    target_m: float | ArrayLike,
    stop_tick: ArrayLike,
    *,
    duration_s: float | None = None,
    penalty_m2s: float = 1.0,
    overshoot_weight: float = OVERSHOOT_WEIGHT,
    undershoot_weight: float = UNDERSHOOT_WEIGHT,
) -> NDArray[np.float64]:
    """Eq. 4.2 with the documented penalty for episodes stopped early.

    Parameters
    ----------
    time_s : array_like, shape (T,)
        Sample times [s].
    tip_position_m : array_like, shape (T, B)
        Measured tip position [m], time-major. Samples at and after ``stop_tick`` are ignored
        (they may be NaN or garbage).
    target_m : float or array_like, shape (B,)
        ``L * theta_d`` [m].
    stop_tick : array_like of int, shape (B,)
        First unsafe tick per episode (``T`` or more: the episode ran to the end, no penalty).
    duration_s : float, optional
        Episode length ``T`` [s] for the penalty's remaining-time term; default
        ``time_s[-1] - time_s[0]``.
    penalty_m2s : float, optional
        Penalty [m^2 s] added to a stopped episode (default 1.0, about 40x the fitness of an
        arm that never moves on link2 with ``theta_d = 0.5``).
    overshoot_weight, undershoot_weight : float, optional
        ``K`` of eq. 4.2.

    Returns
    -------
    ndarray, shape (B,)
        ``F(0..t_k) + penalty * (1 + (T - t_k) / T)`` for stopped episodes, plain ``F`` otherwise
        [m^2 s].
    """
    t = _check_time(time_s)
    p = np.asarray(tip_position_m, dtype=np.float64)
    if p.ndim != 2 or p.shape[0] != t.size:
        raise FitnessError(f"tip_position_m must be (T={t.size}, B), got shape {p.shape}")
    stop = np.asarray(stop_tick, dtype=np.int64).reshape(-1)
    if stop.shape != (p.shape[1],):
        raise FitnessError(f"stop_tick must have shape ({p.shape[1]},), got {stop.shape}")
    target = np.broadcast_to(np.asarray(target_m, dtype=np.float64), (p.shape[1],))
    if not np.all(np.isfinite(target)):
        raise FitnessError(f"target_m must be finite, got {target_m!r}")
    T = float(t[-1] - t[0]) if duration_s is None else float(duration_s)
    if not T > 0:
        raise FitnessError(f"duration_s must be > 0, got {duration_s}")
    n = t.size
    valid = np.arange(n)[:, None] < stop[None, :]
    g = np.where(
        valid, _integrand(np.where(valid, p, 0.0), target, overshoot_weight, undershoot_weight), 0.0
    )
    # trapezoid over the valid prefix: segment i..i+1 counts only if both ends are valid
    dt = np.diff(t)[:, None]
    seg_ok = valid[1:] & valid[:-1]
    f = np.sum(np.where(seg_ok, 0.5 * (g[1:] + g[:-1]) * dt, 0.0), axis=0)
    stopped = stop < n
    t_stop = t[np.clip(stop, 0, n - 1)] - t[0]
    pen = penalty_m2s * (1.0 + np.clip(T - t_stop, 0.0, None) / T)
    return np.asarray(np.where(stopped, f + pen, f), dtype=np.float64)
