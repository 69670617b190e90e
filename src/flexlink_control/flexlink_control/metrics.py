"""Step-response metrics of the thesis' Table 4.1 from a measured trajectory.

Rise time (10-90 %), settling time (2 % band), peak time, overshoot and steady-state error of a
step response ``signal(t)`` towards ``target``. Pure numpy, one trajectory per call.

Conventions (stated once, used by every field of :class:`StepMetrics`):

- The step is measured from the initial value ``y0 = signal[0]`` to ``target``; the span is
  ``A = target - y0`` (either sign). Levels are ``y0 + f * A``.
- Crossing times are interpolated linearly between samples.
- Rise time is ``t(90 %) - t(10 %)``, each the first time the signal reaches that level in the
  step's direction (an initial undershoot of a non-minimum-phase tip does not count).
- Settling time is the first time after which the signal stays within ``band * |A|`` of
  ``target`` until the end (``band = 0.02``); it is measured from ``time_s[0]``.
- Overshoot is ``100 * max(0, (peak - target) / A)`` percent, where peak is the extreme value in
  the step's direction. Peak time is the time of that extreme, or NaN when the signal never passes
  the target (no overshoot: a monotone response has no peak).
- Steady-state error is ``target - final_value``, with ``final_value`` the mean over the last
  ``final_window`` fraction of the samples (default 2 %, at least one sample).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["MetricsError", "StepMetrics", "step_metrics"]


class MetricsError(ValueError):
    """Bad input to :func:`step_metrics` (shapes, NaN, a zero-size step)."""


@dataclass(frozen=True)
class StepMetrics:
    """Step-response metrics (Table 4.1). Times in s from ``time_s[0]``, values in signal units.

    Attributes
    ----------
    rise_time_s : float
        10-90 % rise time [s]; NaN if the 90 % level is never reached.
    settling_time_s : float
        Time to enter the 2 % band for good [s]; NaN if the last sample is outside the band.
    peak_time_s : float
        Time of the peak beyond the target [s]; NaN if there is no overshoot.
    overshoot_pct : float
        Overshoot beyond the target in percent of the step size [%].
    steady_state_error : float
        ``target - final_value`` [signal units].
    final_value : float
        Mean of the last ``final_window`` of samples [signal units].
    peak_value : float
        Extreme value in the step's direction [signal units].
    undershoot_pct : float
        Largest excursion against the step's direction, percent of the step size [%].
    target : float
        The target the metrics refer to [signal units].
    """

    rise_time_s: float
    settling_time_s: float
    peak_time_s: float
    overshoot_pct: float
    steady_state_error: float
    final_value: float
    peak_value: float
    undershoot_pct: float
    target: float

    def as_dict(self) -> dict[str, float]:
        """Return the fields as a plain ``dict`` (JSON-ready floats; NaN stays NaN)."""
        return {k: float(v) for k, v in asdict(self).items()}


def _first_crossing(t: NDArray[np.float64], s: NDArray[np.float64], level: float) -> float:
    """First time the normalised signal ``s`` (rising) reaches ``level``, interpolated."""
    above = np.flatnonzero(s >= level)
    if above.size == 0:
        return float("nan")
    k = int(above[0])
    if k == 0:
        return float(t[0])
    s0, s1 = s[k - 1], s[k]
    frac = (level - s0) / (s1 - s0) if s1 != s0 else 1.0
    return float(t[k - 1] + frac * (t[k] - t[k - 1]))


def step_metrics(
    time_s: ArrayLike,
    signal: ArrayLike,
    target: float,
    *,
    band: float = 0.02,
    final_window: float = 0.02,
) -> StepMetrics:
    """Compute the Table 4.1 metrics of one step response.

    Parameters
    ----------
    time_s : array_like, shape (T,)
        Sample times [s], strictly increasing.
    signal : array_like, shape (T,)
        Measured response (e.g. tip position [m] or hub angle [rad]).
    target : float
        Final value the step aims at (e.g. ``L * theta_d`` [m]); must differ from ``signal[0]``.
    band : float, optional
        Settling band as a fraction of the step size (default 0.02, the thesis' 2 %).
    final_window : float, optional
        Fraction of the samples at the end averaged into ``final_value`` (default 0.02).

    Returns
    -------
    StepMetrics
        The metrics; see the module docstring for the exact definitions.

    Raises
    ------
    MetricsError
        On mismatched or too short arrays, non-finite values, non-increasing time or a step of
        zero size.
    """
    t = np.asarray(time_s, dtype=np.float64)
    y = np.asarray(signal, dtype=np.float64)
    if t.ndim != 1 or y.shape != t.shape:
        raise MetricsError(
            f"time_s and signal must be 1-D of equal length, got {t.shape}, {y.shape}"
        )
    if t.size < 2:
        raise MetricsError(f"need at least 2 samples, got {t.size}")
    if not np.all(np.isfinite(t)) or not np.all(np.isfinite(y)):
        bad = int(np.flatnonzero(~(np.isfinite(t) & np.isfinite(y)))[0])
        raise MetricsError(f"non-finite sample at index {bad}: t={t[bad]}, signal={y[bad]}")
    if np.any(np.diff(t) <= 0):
        raise MetricsError("time_s must be strictly increasing")
    target = float(target)
    if not np.isfinite(target):
        raise MetricsError(f"target must be finite, got {target}")
    if not 0.0 < band < 1.0:
        raise MetricsError(f"band must be in (0, 1), got {band}")
    if not 0.0 < final_window <= 1.0:
        raise MetricsError(f"final_window must be in (0, 1], got {final_window}")
    y0 = float(y[0])
    span = target - y0
    if span == 0.0:
        raise MetricsError(f"step of zero size: signal[0] == target == {target}")

    s = (y - y0) / span  # normalised: 0 at start, 1 at target, rising
    t_rel = t - t[0]
    t10 = _first_crossing(t_rel, s, 0.1)
    t90 = _first_crossing(t_rel, s, 0.9)
    rise = t90 - t10

    outside = np.flatnonzero(np.abs(s - 1.0) > band)
    if outside.size == 0:
        settling = 0.0
    elif int(outside[-1]) == s.size - 1:
        settling = float("nan")
    else:
        k = int(outside[-1])  # last sample outside; k+1 is inside
        e0, e1 = abs(s[k] - 1.0), abs(s[k + 1] - 1.0)
        frac = (e0 - band) / (e0 - e1) if e0 != e1 else 1.0
        settling = float(t_rel[k] + frac * (t_rel[k + 1] - t_rel[k]))

    k_peak = int(np.argmax(s))
    s_peak = float(s[k_peak])
    overshoot = max(0.0, s_peak - 1.0) * 100.0
    peak_time = float(t_rel[k_peak]) if s_peak > 1.0 else float("nan")
    undershoot = max(0.0, -float(np.min(s))) * 100.0

    n_final = max(1, round(final_window * y.size))
    final_value = float(np.mean(y[-n_final:]))
    return StepMetrics(
        rise_time_s=float(rise),
        settling_time_s=settling,
        peak_time_s=peak_time,
        overshoot_pct=overshoot,
        steady_state_error=target - final_value,
        final_value=final_value,
        peak_value=float(y[k_peak]),
        undershoot_pct=undershoot,
        target=target,
    )
