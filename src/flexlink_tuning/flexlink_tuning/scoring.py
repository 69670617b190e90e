"""Scoring a measured episode: eq. 4.2 on ``p = L theta + y`` plus the unsafe-episode rules.

Both backends end here: the batch backend with the ``(T, B)`` arrays of an offline
``EpisodeRecord``, the graph backend with the per-tick ``encoder``, ``strain_gauge`` and
``motor_drive`` messages it received (``B = 1``). The same function gives the same number and
the same reasons for the same samples. A score cannot reward an unstable loop: every rule below
makes the episode unsafe, scored ``F(0..t_k) + penalty * (1 + (T - t_k) / T)``
(:func:`~flexlink_control.fitness.penalized_fitness`), always worse than any safe episode.

Unsafe at a tick (the episode is stopped there, ``t_k`` = that tick):

- ``not_finite``: the measured tip position is not finite (a diverging simulation, a bad reading);
- ``limit_switch``: a limit switch is active (``limit_low`` or ``limit_high``);
- ``current_limit_held``: the amplifier has been saturated for ``current_limit_hold_s`` without
  a break;
- ``adc_clipping``: the strain-gauge ADC sits at an end of its range (the reading is no longer
  the deflection, the controller is fed a wrong Kf term);
- ``i2t_foldback``: the amplifier's I^2t state exceeds the continuous rating squared (it folds
  the current limit back to the continuous rating; the drive is being overworked).

Unsafe over the episode (``t_k`` = the last tick):

- ``saturation_duty``: the amplifier saturated on more than ``saturation_duty_max`` of the ticks;
- ``late_saturation``: it saturated on more than ``late_saturation_duty_max`` of the ticks of
  the final window (the last ``final_window_fraction`` of the episode): a limit cycle at the
  current limit, which the hold rule misses when the saturated runs are short;
- ``growing_oscillation``: the oscillation of the measured deflection or of the measured hub
  angle (RMS about a straight line fitted to each window) in the final window is larger than
  ``oscillation_floor_m`` (``L theta`` for the hub) and at least ``oscillation_growth_max``
  times that of the window before it: a loop that rings as much at the end as before (growing,
  or a sustained limit cycle) is not converging.

Every rule gives a reason string ``"<code>: <what, with numbers>"``; :func:`unsafe_reasons`
returns them per episode (an empty list when the episode is safe).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from flexlink_control.fitness import penalized_fitness
from flexlink_sim.amplifier import thermal_state
from flexlink_sim.params import AmplifierParams, PlantParams, StrainGaugeParams
from flexlink_sim.sensors import adc_clipped
from numpy.typing import ArrayLike, NDArray

from flexlink_tuning.settings import FitnessSettings

__all__ = [
    "EpisodeScore",
    "held_for",
    "measured_tip_position",
    "score_details",
    "score_episode",
    "score_record",
    "unsafe_reasons",
    "unsafe_ticks",
]

BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.float64]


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


@dataclass(frozen=True)
class EpisodeScore:
    """Score of ``B`` episodes and why.

    Attributes
    ----------
    fitness : ndarray, shape (B,)
        Penalised eq. 4.2 fitness [m^2 s].
    stop_tick : ndarray of int64, shape (B,)
        Tick at which the episode was scored unsafe, ``T`` when safe.
    reasons : list of list of str
        Per episode, the reasons it is unsafe (``"<code>: <detail>"``), empty when safe.
    """

    fitness: FloatArray
    stop_tick: NDArray[np.int64]
    reasons: list[list[str]]

    @property
    def safe(self) -> BoolArray:
        """Episodes without any reason, shape (B,)."""
        return np.array([not r for r in self.reasons], dtype=bool)


def _col(a: ArrayLike | None, shape: tuple[int, ...], dtype: type) -> NDArray[Any] | None:
    if a is None:
        return None
    arr: NDArray[Any] = np.asarray(a, dtype=dtype)
    if arr.size == 0:
        return None
    return arr.reshape(shape)


def _first(flags: BoolArray) -> NDArray[np.int64]:
    any_f = flags.any(axis=0)
    return np.where(any_f, np.argmax(flags, axis=0), flags.shape[0]).astype(np.int64)


def _window_rms(s: FloatArray, lo: int, hi: int) -> FloatArray:
    """RMS about a least-squares straight line of ``s[lo:hi]`` per column, shape (B,)."""
    seg = s[lo:hi]
    n = seg.shape[0]
    if n < 3:
        return np.zeros(s.shape[1])
    t = np.arange(n, dtype=np.float64)
    t -= t.mean()
    mean = seg.mean(axis=0)
    slope = (t @ (seg - mean)) / (t @ t)
    resid = seg - mean - np.outer(t, slope)
    return np.asarray(np.sqrt(np.mean(resid * resid, axis=0)))


def score_details(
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
    bridge_voltage_v: ArrayLike | None = None,
    tip_deflection_m: ArrayLike | None = None,
    hub_angle_rad: ArrayLike | None = None,
    current_a: ArrayLike | None = None,
    gauge: StrainGaugeParams | None = None,
    amplifier: AmplifierParams | None = None,
    length_m: float | None = None,
) -> EpisodeScore:
    """Penalised eq. 4.2 fitness of ``B`` measured episodes, with the reasons (module docstring).

    Parameters
    ----------
    time_s : array_like, shape (T,)
        Tick times [s].
    tip_position_m : array_like, shape (T, B) or (T,)
        Measured tip position ``L theta_enc + y_sg`` [m].
    target_m : float
        ``L * theta_d`` [m].
    duration_s, dt_s : float
        Episode length T and tick period [s].
    settings : FitnessSettings
        Weights, penalty and the unsafe rules' thresholds.
    limit_low, limit_high, saturated : array_like of bool, shape (T, B), optional
        Limit switches and amplifier saturation per tick.
    bridge_voltage_v : array_like, shape (T, B), optional
        Sampled strain-gauge voltage [V] (ADC clipping; needs ``gauge``).
    tip_deflection_m, hub_angle_rad : array_like, shape (T, B), optional
        Measured deflection [m] and encoder angle [rad] (growing oscillation; the hub needs
        ``length_m``).
    current_a : array_like, shape (T, B), optional
        Amplifier current reference [A] (I^2t fold-back; needs ``amplifier``).
    gauge, amplifier : optional
        The preset's strain-gauge/ADC and amplifier parameters.
    length_m : float, optional
        Link length L [m].

    Returns
    -------
    EpisodeScore
    """
    p = np.asarray(tip_position_m, dtype=np.float64)
    if p.ndim == 1:
        p = p[:, None]
    shape = p.shape
    n = shape[0]
    b = shape[1]
    per_tick: list[tuple[str, BoolArray]] = [("not_finite", ~np.isfinite(p))]
    lim = np.zeros(shape, dtype=bool)
    for arr in (limit_low, limit_high):
        a = _col(arr, shape, bool)
        if a is not None:
            lim |= a.astype(bool)
    per_tick.append(("limit_switch", lim))
    sat = _col(saturated, shape, bool)
    if sat is not None:
        sat = sat.astype(bool)
        hold = round(settings.current_limit_hold_s / dt_s)
        per_tick.append(("current_limit_held", held_for(sat, hold)))
    volts = _col(bridge_voltage_v, shape, np.float64)
    if volts is not None and gauge is not None:
        per_tick.append(("adc_clipping", adc_clipped(volts, gauge)))
    cur = _col(current_a, shape, np.float64)
    if cur is not None and amplifier is not None:
        s = thermal_state(cur, amplifier, dt_s)
        per_tick.append(("i2t_foldback", s > amplifier.max_continuous_current_a**2))

    stop = np.full(b, n, dtype=np.int64)
    reasons: list[list[str]] = [[] for _ in range(b)]
    for code, flags in per_tick:
        first = _first(flags)
        count = flags.sum(axis=0)
        for k in np.flatnonzero(first < n):
            reasons[k].append(
                f"{code}: on {100.0 * count[k] / n:.1f} % of the ticks, first at "
                f"t = {first[k] * dt_s:.3f} s"
            )
        stop = np.minimum(stop, first)

    last = n - 1
    w = max(3, round(settings.final_window_fraction * n))
    if sat is not None:
        duty = sat.mean(axis=0)
        late = sat[n - w :].mean(axis=0)
        for k in np.flatnonzero(duty > settings.saturation_duty_max):
            reasons[k].append(
                f"saturation_duty: the amplifier saturated on {100.0 * duty[k]:.1f} % of the "
                f"ticks (more than {100.0 * settings.saturation_duty_max:g} %)"
            )
            stop[k] = min(stop[k], last)
        for k in np.flatnonzero(late > settings.late_saturation_duty_max):
            reasons[k].append(
                f"late_saturation: the amplifier saturated on {100.0 * late[k]:.1f} % of the "
                f"ticks of the last {w * dt_s:.2f} s (more than "
                f"{100.0 * settings.late_saturation_duty_max:g} %): a limit cycle at the "
                "current limit"
            )
            stop[k] = min(stop[k], last)
    signals: list[tuple[str, FloatArray, float]] = []
    y = _col(tip_deflection_m, shape, np.float64)
    if y is not None:
        signals.append(("deflection", y, 1.0))
    th = _col(hub_angle_rad, shape, np.float64)
    if th is not None and length_m is not None:
        signals.append(("hub angle x L", th, float(length_m)))
    if 3 * w <= n:
        for name, sig, scale in signals:
            with np.errstate(invalid="ignore", over="ignore"):
                finite = np.isfinite(sig).all(axis=0)
                clean = np.where(np.isfinite(sig), sig, 0.0) * scale
                before = _window_rms(clean, n - 2 * w, n - w)
                end = _window_rms(clean, n - w, n)
            grow = (
                finite
                & (end > settings.oscillation_floor_m)
                & (end >= settings.oscillation_growth_max * before)
            )
            for k in np.flatnonzero(grow):
                reasons[k].append(
                    f"growing_oscillation: {name} oscillates {1e3 * end[k]:.2f} mm RMS over the "
                    f"last {w * dt_s:.2f} s, {end[k] / max(before[k], 1e-300):.2f} x the "
                    f"{w * dt_s:.2f} s before"
                )
                stop[k] = min(stop[k], last)
    fitness = penalized_fitness(
        time_s,
        p,
        target_m,
        stop,
        duration_s=duration_s,
        penalty_m2s=settings.penalty_m2s,
        overshoot_weight=settings.overshoot_weight,
        undershoot_weight=settings.undershoot_weight,
    )
    return EpisodeScore(fitness=fitness, stop_tick=stop, reasons=reasons)


def unsafe_ticks(
    tip_position_m: ArrayLike,
    *,
    dt_s: float,
    settings: FitnessSettings,
    limit_low: ArrayLike | None = None,
    limit_high: ArrayLike | None = None,
    saturated: ArrayLike | None = None,
) -> NDArray[np.bool_]:
    """Per-tick unsafe flags ``(T, B)`` of ``not_finite``, ``limit_switch``, ``current_limit_held``.

    The ADC, I^2t and episode rules need more signals and the preset: :func:`score_details`.
    """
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
    time_s: ArrayLike, tip_position_m: ArrayLike, target_m: float, **kwargs: Any
) -> NDArray[np.float64]:
    """Penalised eq. 4.2 fitness ``(B,)`` [m^2 s]: :func:`score_details` ``.fitness``."""
    return score_details(time_s, tip_position_m, target_m, **kwargs).fitness


def score_record(
    record: Any,
    target_m: float,
    *,
    duration_s: float,
    dt_s: float,
    settings: FitnessSettings,
    params: PlantParams,
) -> EpisodeScore:
    """:func:`score_details` of an offline ``EpisodeRecord`` (``flexlink_control.episode``).

    Reads what the graph backend reads from the messages: encoder angle, strain-gauge voltage
    and deflection, the amplifier's current reference and saturation flag, and the limit
    switches (the record's ``SCORING_FIELDS``); a field the record lacks skips its rule.
    The batch backend, the scenario backend and ``flexlink analyze`` all score through it.

    Parameters
    ----------
    record : EpisodeRecord
        Arrays ``(T, B)`` of the simulated episodes.
    target_m : float
        ``L * theta_d`` [m].
    duration_s, dt_s : float
        Episode length and tick period [s].
    settings : FitnessSettings
        Weights, penalty and the unsafe rules' thresholds.
    params : PlantParams
        The preset the episodes ran on (strain gauge/ADC, amplifier, link length).
    """
    t = np.asarray(record.time_s, dtype=np.float64).reshape(-1)
    return score_details(
        t,
        record.measured_tip_position_m,
        target_m,
        duration_s=duration_s,
        dt_s=dt_s,
        settings=settings,
        limit_low=getattr(record, "limit_low", None),
        limit_high=getattr(record, "limit_high", None),
        saturated=getattr(record, "saturated", None),
        bridge_voltage_v=getattr(record, "bridge_voltage_v", None),
        tip_deflection_m=getattr(record, "sg_tip_deflection_m", None),
        hub_angle_rad=getattr(record, "encoder_angle_rad", None),
        current_a=getattr(record, "drive", None),
        gauge=params.strain_gauge,
        amplifier=params.amplifier,
        length_m=params.link.length_m,
    )


def unsafe_reasons(
    time_s: ArrayLike, tip_position_m: ArrayLike, target_m: float, **kwargs: Any
) -> list[list[str]]:
    """Per episode, why it is unsafe (``"<code>: <detail>"``), ``[]`` when safe.

    The arguments of :func:`score_details`; ``unsafe_reasons(...)[0]`` for one episode is the
    list ``flexlink analyze`` reports as ``unsafe``.
    """
    return score_details(time_s, tip_position_m, target_m, **kwargs).reasons
