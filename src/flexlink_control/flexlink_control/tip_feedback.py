"""Tip feedback controller of thesis eq. 4.1, batch-first and pure (no ROS).

``u = -Kp (theta - theta_des) - Kd theta_dot - Kf y_dot``, clipped to ``+-output_limit_v``.

The rates come from first-order derivative filters ``D(s) = s w_c / (s + w_c)`` on the encoder
angle and on the calibrated strain-gauge deflection (``w_c = 2 pi derivative_cutoff_hz``).
Each filter is written as ``D(s) = w_c - w_c^2 / (s + w_c)``: a low-pass state ``z`` with
``z_dot = w_c (v - z)``, discretized exactly with a zero-order hold on the input
(``z_{k+1} = a z_k + (1 - a) v_k``, ``a = exp(-w_c dt)``), and the rate output
``w_c (v_k - z_k)``. So ``D(z) = w_c (z - 1) / (z - a)``; for a step input the output samples
are exactly ``w_c exp(-w_c t_k)``, the continuous step response.

Array layout: every per-plant quantity has shape ``(B,)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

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
        self._wc = 2.0 * math.pi * self.derivative_cutoff_hz
        self._a = math.exp(-self._wc * self.dt_s)
        self._z_theta = np.zeros(self.batch)
        self._z_y = np.zeros(self.batch)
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

    def reset(
        self, hub_angle_rad: float | FloatArray = 0.0, tip_deflection_m: float | FloatArray = 0.0
    ) -> None:
        """Set the filters to rest at the given readings (zero rates, no derivative kick)."""
        theta = np.broadcast_to(np.asarray(hub_angle_rad, dtype=float), (self.batch,))
        y = np.broadcast_to(np.asarray(tip_deflection_m, dtype=float), (self.batch,))
        _finite("hub_angle_rad", theta)
        _finite("tip_deflection_m", y)
        self._z_theta[:] = theta
        self._z_y[:] = y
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
        if not (np.isfinite(theta).all() and np.isfinite(y).all() and np.isfinite(sp).all()):
            _finite("hub_angle_rad", theta)
            _finite("tip_deflection_m", y)
            _finite("setpoint_rad", sp)
        wc = self._wc
        np.multiply(wc, theta - self._z_theta, out=self.hub_rate_rad_s)
        np.multiply(wc, y - self._z_y, out=self.tip_rate_m_s)
        u = -self._kp * (theta - sp) - self._kd * self.hub_rate_rad_s
        u -= self._kf * self.tip_rate_m_s
        a = self._a
        self._z_theta *= a
        self._z_theta += (1.0 - a) * theta
        self._z_y *= a
        self._z_y += (1.0 - a) * y
        lim = self.output_limit_v
        return np.clip(u, -lim, lim)
