"""Tip feedback controller of thesis eq. 4.1, batch-first and pure (no ROS).

``u = -Kp (theta - theta_des) - Kd theta_dot - Kf y_dot``, clipped to ``+-output_limit_v``.

The rates come from first-order derivative filters ``D(s) = s w_c / (s + w_c)`` on the encoder
angle and on the calibrated strain-gauge deflection (``w_c = 2 pi derivative_cutoff_hz``),
each a first-order recursion ``r_k = b0 v_k + b1 v_{k-1} - a1 r_{k-1}``:

* ``discretization="tustin"`` (default): bilinear transform ``s = (2/T)(z-1)/(z+1)``,
  ``b0 = -b1 = w_c (2/T) / (2/T + w_c)``, ``a1 = -(2/T - w_c) / (2/T + w_c)``. Its rate gain at
  low frequency is exactly 1 (a ramp of slope s reads s in steady state), so ``Kd`` and ``Kf``
  mean what they mean in continuous time.
* ``discretization="zoh"``: step invariant (zero-order hold on the input),
  ``D(z) = w_c (z - 1) / (z - a)``, ``a = exp(-w_c T)``: a step gives exactly the samples
  ``w_c exp(-w_c t_k)``, but a ramp of slope s reads ``s w_c T / (1 - a)`` (1.165 s at 50 Hz,
  1 kHz).

Array layout: every per-plant quantity has shape ``(B,)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from flexlink_control.law import LinearController

__all__ = ["ControlError", "TipFeedbackController", "TipFeedbackGains"]

FloatArray = NDArray[np.float64]


class ControlError(ValueError):
    """Bad controller input or setting (NaN, inf, wrong shape, non-positive period)."""


@dataclass(frozen=True)
class TipFeedbackGains:
    """Gains of eq. 4.1, scalars or arrays of shape (B,).

    Attributes
    ----------
    kp : float or ndarray
        Proportional gain on the hub angle error [V/rad].
    kd : float or ndarray
        Gain on the hub rate [V s/rad].
    kf : float or ndarray
        Gain on the tip-deflection rate [V s/m].
    """

    kp: float | FloatArray
    kd: float | FloatArray
    kf: float | FloatArray


def _finite(name: str, value: FloatArray) -> None:
    if not np.all(np.isfinite(value)):
        bad = np.nonzero(~np.isfinite(np.atleast_1d(value)))[0]
        raise ControlError(
            f"{name} must be finite, got {np.atleast_1d(value)[bad].tolist()} at index "
            f"{bad.tolist()}"
        )


class TipFeedbackController:
    """Discrete tip feedback controller (eq. 4.1) for a batch of ``B`` plants.

    Parameters
    ----------
    gains : TipFeedbackGains
        Scalars (shared) or arrays of shape (B,).
    dt_s : float
        Sample period [s].
    derivative_cutoff_hz : float
        Cut-off of the derivative filters [Hz].
    output_limit_v : float
        Output clip ``+-limit`` [V] (the Q8 DAC range, 10 V).
    batch : int
        Number of plants ``B``.
    discretization : {"tustin", "zoh"}
        Derivative-filter discretization (module docstring).

    Attributes
    ----------
    hub_rate_rad_s, tip_rate_m_s : ndarray, shape (B,)
        The filtered rates used by the last :meth:`step`.
    """

    def __init__(
        self,
        gains: TipFeedbackGains,
        dt_s: float = 1e-3,
        derivative_cutoff_hz: float = 50.0,
        output_limit_v: float = 10.0,
        batch: int = 1,
        *,
        discretization: Literal["tustin", "zoh"] = "tustin",
    ) -> None:
        if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
            raise ControlError(f"batch must be an integer >= 1, got {batch!r}")
        for name, value in (
            ("dt_s", dt_s),
            ("derivative_cutoff_hz", derivative_cutoff_hz),
            ("output_limit_v", output_limit_v),
        ):
            if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise ControlError(f"{name} must be a finite number > 0, got {value!r}")
        self.batch = int(batch)
        self.dt_s = float(dt_s)
        self.derivative_cutoff_hz = float(derivative_cutoff_hz)
        self.output_limit_v = float(output_limit_v)
        if discretization not in ("tustin", "zoh"):
            raise ControlError(f"discretization must be 'tustin' or 'zoh', got {discretization!r}")
        self.discretization = discretization
        wc = 2.0 * math.pi * self.derivative_cutoff_hz
        if discretization == "zoh":
            self._b0 = wc
            self._a1 = -math.exp(-wc * self.dt_s)
        else:
            k = 2.0 / self.dt_s
            self._b0 = wc * k / (k + wc)
            self._a1 = -(k - wc) / (k + wc)
        self._prev_theta = np.zeros(self.batch)
        self._prev_y = np.zeros(self.batch)
        self.hub_rate_rad_s = np.zeros(self.batch)
        self.tip_rate_m_s = np.zeros(self.batch)
        self.set_gains(gains)

    @property
    def gains(self) -> TipFeedbackGains:
        """Current gains, as arrays of shape (B,)."""
        return TipFeedbackGains(self._kp.copy(), self._kd.copy(), self._kf.copy())

    def set_gains(self, gains: TipFeedbackGains) -> None:
        """Change the gains (takes effect at the next :meth:`step`; filters keep their state)."""
        arrays = []
        for name in ("kp", "kd", "kf"):
            value = np.asarray(getattr(gains, name), dtype=float)
            try:
                value = np.broadcast_to(value, (self.batch,)).copy()
            except ValueError as exc:
                raise ControlError(
                    f"gain {name} must be a scalar or shape ({self.batch},), got {value.shape}"
                ) from exc
            _finite(f"gain {name}", value)
            arrays.append(value)
        self._kp, self._kd, self._kf = arrays
        self._neg_kp = -self._kp  # -kp * e, as eq. 4.1 is written (negation is exact)

    def step_constants(self) -> dict[str, FloatArray | float]:
        """Return the numbers :meth:`step` uses, for a compiled loop that runs the same rule.

        Returns
        -------
        dict
            ``b0``, ``a1`` (filter recursion ``r_k = b0 (v_k - v_{k-1}) - a1 r_{k-1}``),
            ``output_limit_v`` [V], and ``neg_kp``, ``kd``, ``kf`` (copies, shape (B,)).
        """
        return {
            "b0": self._b0,
            "a1": self._a1,
            "output_limit_v": self.output_limit_v,
            "neg_kp": self._neg_kp.copy(),
            "kd": self._kd.copy(),
            "kf": self._kf.copy(),
        }

    def filter_state(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Return the live filter state (B,): hub rate, tip rate, last angle, last deflection.

        Writable views of the controller's own state, so a compiled loop that ran the filters
        elsewhere leaves the controller where :meth:`step` would have.
        """
        return self.hub_rate_rad_s, self.tip_rate_m_s, self._prev_theta, self._prev_y

    def reset(
        self, hub_angle_rad: float | FloatArray = 0.0, tip_deflection_m: float | FloatArray = 0.0
    ) -> None:
        """Set the filters to rest at the given readings (zero rates, no derivative kick).

        Parameters
        ----------
        hub_angle_rad : float or ndarray, shape (B,)
            Reading the hub-angle filter rests on [rad].
        tip_deflection_m : float or ndarray, shape (B,)
            Reading the tip-deflection filter rests on [m].
        """
        theta = np.broadcast_to(np.asarray(hub_angle_rad, dtype=float), (self.batch,))
        y = np.broadcast_to(np.asarray(tip_deflection_m, dtype=float), (self.batch,))
        _finite("hub_angle_rad", theta)
        _finite("tip_deflection_m", y)
        self._prev_theta[:] = theta
        self._prev_y[:] = y
        self.hub_rate_rad_s[:] = 0.0
        self.tip_rate_m_s[:] = 0.0

    def step(
        self,
        hub_angle_rad: FloatArray,
        tip_deflection_m: FloatArray,
        setpoint_rad: FloatArray | float,
    ) -> FloatArray:
        """Compute the command for one tick and step the derivative filters once.

        Parameters
        ----------
        hub_angle_rad : ndarray, shape (B,)
            Measured hub angle theta (encoder) [rad].
        tip_deflection_m : ndarray, shape (B,)
            Measured tip deflection y(L) (strain gauge, eq. 3.41) [m].
        setpoint_rad : ndarray (B,) or float
            theta_des [rad].

        Returns
        -------
        ndarray, shape (B,)
            Command voltage u [V].
        """
        theta = np.asarray(hub_angle_rad, dtype=float)
        y = np.asarray(tip_deflection_m, dtype=float)
        sp = np.asarray(setpoint_rad, dtype=float)
        if theta.shape != (self.batch,) or y.shape != (self.batch,):
            raise ControlError(
                f"readings must have shape ({self.batch},), got {theta.shape} and {y.shape}"
            )
        # a finite sum means every value is finite (any NaN/inf makes the sum NaN/inf); an
        # overflowing sum of finite values only takes the elementwise check below
        if not math.isfinite(float(theta.sum()) + float(y.sum()) + float(sp.sum())):
            _finite("hub_angle_rad", theta)
            _finite("tip_deflection_m", y)
            _finite("setpoint_rad", sp)
        return self._step_core(theta, y, sp)

    def step_readings(
        self, hub_angle_rad: FloatArray, tip_deflection_m: FloatArray, setpoint_rad: FloatArray
    ) -> FloatArray:
        """Lean :meth:`step` for the closed-loop hot path (same arithmetic and state update).

        Checks only that the tip deflection is finite (the encoder angle is counts times the
        resolution, always finite); shapes and the setpoint are the caller's to validate once.

        Parameters
        ----------
        hub_angle_rad, tip_deflection_m : ndarray, shape (B,)
            Readings [rad], [m].
        setpoint_rad : ndarray, shape (B,)
            theta_des [rad], finite.

        Returns
        -------
        ndarray, shape (B,)
            Command voltage u [V].
        """
        if not math.isfinite(tip_deflection_m.sum()):  # NaN/inf (or an overflowing sum)
            return self.step(hub_angle_rad, tip_deflection_m, setpoint_rad)
        return self._step_core(hub_angle_rad, tip_deflection_m, setpoint_rad)

    def _step_core(self, theta: FloatArray, y: FloatArray, sp: FloatArray) -> FloatArray:
        if self.batch == 1:
            u1 = self._step_one(float(theta[0]), float(y[0]), float(sp.reshape(-1)[0]))
            return np.array([u1])
        b0, a1 = self._b0, self._a1
        # r_k = b0 (v_k - v_{k-1}) - a1 r_{k-1}
        self.hub_rate_rad_s *= -a1
        self.hub_rate_rad_s += b0 * (theta - self._prev_theta)
        self.tip_rate_m_s *= -a1
        self.tip_rate_m_s += b0 * (y - self._prev_y)
        self._prev_theta[:] = theta
        self._prev_y[:] = y
        u = self._neg_kp * (theta - sp) - self._kd * self.hub_rate_rad_s
        u -= self._kf * self.tip_rate_m_s
        # clip to +-lim (maximum/minimum: the values of np.clip, NaN kept, less overhead)
        np.maximum(u, -self.output_limit_v, out=u)
        return np.minimum(u, self.output_limit_v, out=u)

    def state(self, index: int = 0) -> FloatArray:
        """Return the filter state of arm ``index`` (the layout of :meth:`linear_model`).

        ``[theta_{k-1}, y_{k-1}, r_theta, r_y]`` [rad, m, rad/s, m/s].
        """
        return np.array(
            [
                self._prev_theta[index],
                self._prev_y[index],
                self.hub_rate_rad_s[index],
                self.tip_rate_m_s[index],
            ]
        )

    def set_state(self, state: FloatArray, index: int = 0) -> None:
        """Overwrite the filter state of arm ``index`` (layout of :meth:`state`)."""
        v = np.asarray(state, dtype=float)
        if v.shape != (4,):
            raise ControlError(f"state must have shape (4,), got {v.shape}")
        _finite("state", v)
        self._prev_theta[index], self._prev_y[index] = v[0], v[1]
        self.hub_rate_rad_s[index], self.tip_rate_m_s[index] = v[2], v[3]

    def linear_model(self, index: int = 0) -> LinearController:
        """Exact one-tick map of arm ``index`` without the clip (:class:`LinearController`).

        ``r' = -a1 r + b0 (v - v_prev)`` for both filters and eq. 4.1 on the new rates:
        ``u = -kp theta + kp theta_d - kd r_theta' - kf r_y'``.
        """
        b0, a1 = self._b0, self._a1
        kp, kd, kf = float(self._kp[index]), float(self._kd[index]), float(self._kf[index])
        A = np.array(
            [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [-b0, 0.0, -a1, 0.0], [0.0, -b0, 0.0, -a1]]
        )
        B = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [b0, 0.0, 0.0], [0.0, b0, 0.0]])
        C = np.array([kd * b0, kf * b0, kd * a1, kf * a1])
        D = np.array([-kp - kd * b0, -kf * b0, kp])
        return LinearController(
            A, B, C, D, ("theta_prev", "y_prev", "hub_rate_filter", "tip_rate_filter")
        )

    def step_one(self, hub_angle_rad: float, tip_deflection_m: float, setpoint_rad: float) -> float:
        """:meth:`step` for one arm (B = 1) on Python floats: the controller node's hot path.

        The same IEEE operations in the same order as the batch path (bit-identical), without
        the per-call cost of numpy on 1-element arrays.

        Parameters
        ----------
        hub_angle_rad, tip_deflection_m, setpoint_rad : float
            theta [rad], y(L) [m] and theta_des [rad], finite.

        Returns
        -------
        float
            Command voltage u [V].

        Raises
        ------
        ControlError
            When the controller has B > 1, or a value is not finite.
        """
        if self.batch != 1:
            raise ControlError(f"step_one needs a controller of batch 1, this one has {self.batch}")
        if not math.isfinite(hub_angle_rad + tip_deflection_m + setpoint_rad):
            _finite("hub_angle_rad", np.array([hub_angle_rad]))
            _finite("tip_deflection_m", np.array([tip_deflection_m]))
            _finite("setpoint_rad", np.array([setpoint_rad]))
        return self._step_one(hub_angle_rad, tip_deflection_m, setpoint_rad)

    def _step_one(self, theta: float, y: float, sp: float) -> float:
        """Eq. 4.1 and the filter update of :meth:`_step_core` for B = 1 on Python floats."""
        b0, minus_a1 = self._b0, -self._a1
        rate = float(self.hub_rate_rad_s[0]) * minus_a1 + b0 * (theta - float(self._prev_theta[0]))
        tip_rate = float(self.tip_rate_m_s[0]) * minus_a1 + b0 * (y - float(self._prev_y[0]))
        self.hub_rate_rad_s[0] = rate
        self.tip_rate_m_s[0] = tip_rate
        self._prev_theta[0] = theta
        self._prev_y[0] = y
        u = float(self._neg_kp[0]) * (theta - sp) - float(self._kd[0]) * rate
        u -= float(self._kf[0]) * tip_rate
        lim = self.output_limit_v
        if u < -lim:  # a NaN compares false both ways and is kept, as np.maximum/minimum do
            u = -lim
        elif u > lim:
            u = lim
        return u
