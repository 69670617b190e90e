"""Full-state feedback of Quanser's 2DSFL position control, batch-first and pure (no ROS).

``u = k_theta (theta_d - theta) - k_alpha alpha_f - k_theta_dot theta_dot_f - k_alpha_dot
alpha_dot_f``, clipped to ``+-output_limit_v``: the law ``u = K (r - x)`` on
``x = (theta, alpha, theta_dot, alpha_dot)`` with ``r = (theta_d, 0, 0, 0)``, where

* ``theta`` is the encoder angle [rad], used as read;
* ``alpha = y(L) / L`` is the link's deflection angle [rad] from the strain-gauge tip deflection
  of eq. 3.41; it passes the second-order low-pass
  ``H(s) = w^2 / (s^2 + 2 zeta w s + w^2)`` (``alpha_filter_hz``, ``alpha_filter_zeta``;
  Quanser: 2 Hz, 0.9) before feedback, and ``alpha_dot`` is the derivative of that filtered
  deflection, ``s H(s) alpha`` (the filter's second state);
* ``theta_dot`` comes from the second-order derivative filter ``s H(s)`` on theta
  (``rate_filter_hz``, ``rate_filter_zeta``; Quanser: 40 Hz, 0.9).

Gains are in volts of the command (the amplifier makes ``0.5 A/V`` of it): ``k_theta``,
``k_alpha`` [V/rad], ``k_theta_dot``, ``k_alpha_dot`` [V s/rad]. Quanser's gains are in A/rad and
A s/rad: divide them by the amplifier's 0.5 A/V. The clip ``output_limit_v`` is the current
saturation divided by the same gain (10 V = 5 A). A partial-state law is this one with
``k_alpha = k_alpha_dot = 0``.

Each filter is the continuous system with state ``(p, p_dot)`` (outputs both), discretized by
Tustin's rule with the cut-off prewarped, ``w -> (2/T) tan(w T / 2)``, so that the discrete
filter has exactly the continuous gain ``1/(2 zeta)`` and phase -90 deg at the stated cut-off;
the DC gain is 1 and a ramp of slope s reads s in steady state. One tick is
``out_k = C_d s_k + D_d v_k``, ``s_{k+1} = A_d s_k + B_d v_k`` (the reading of tick k enters
the command of tick k). Array layout: every per-plant quantity has shape ``(B,)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import cont2discrete

from flexlink_control.law import LinearController
from flexlink_control.tip_feedback import ControlError

__all__ = [
    "QUANSER_ALPHA_FILTER",
    "QUANSER_RATE_FILTER",
    "QUANSER_STAGE2_K",
    "SecondOrderFilter",
    "StateFeedbackController",
    "StateFeedbackGains",
]

FloatArray = NDArray[np.float64]

#: Quanser's 2DSFL stage-2 design, Q = diag(2500, 1, 1, 50), R = 10 on its lumped model:
#: K [A/rad, A/rad, A s/rad, A s/rad] on (theta, alpha, theta_dot, alpha_dot).
QUANSER_STAGE2_K = (15.81, -40.33, 0.424, -0.711)
#: Quanser 2DSFL: the deflection angle's low-pass (cut-off [Hz], damping ratio).
QUANSER_ALPHA_FILTER = (2.0, 0.9)
#: Quanser 2DSFL: the hub-rate derivative filter (cut-off [Hz], damping ratio).
QUANSER_RATE_FILTER = (40.0, 0.9)


def _positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ControlError(f"{name} must be a finite number > 0, got {value!r}")
    if value <= 0:
        raise ControlError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


class SecondOrderFilter:
    """``H(s) = w^2 / (s^2 + 2 zeta w s + w^2)`` with outputs ``(H v, s H v)``, Tustin, prewarped.

    Parameters
    ----------
    cutoff_hz : float
        Natural frequency f = w / 2 pi [Hz], below the Nyquist frequency ``1 / (2 dt_s)``.
    zeta : float
        Damping ratio (> 0).
    dt_s : float
        Sample period [s].
    batch : int
        Number of channels ``B``.

    Attributes
    ----------
    Ad : ndarray, shape (2, 2)
    Bd : ndarray, shape (2,)
    Cd : ndarray, shape (2, 2)
        Rows: the filtered value ``H v`` and its derivative ``s H v``.
    Dd : ndarray, shape (2,)
    s : ndarray, shape (B, 2)
        Discrete state.
    """

    def __init__(self, cutoff_hz: float, zeta: float, dt_s: float, batch: int = 1) -> None:
        f = _positive("filter cut-off [Hz]", cutoff_hz)
        z = _positive("filter damping ratio", zeta)
        dt = _positive("dt_s", dt_s)
        if f >= 0.5 / dt:
            raise ControlError(
                f"filter cut-off {f} Hz must be below the Nyquist frequency {0.5 / dt} Hz"
            )
        self.cutoff_hz, self.zeta, self.dt_s, self.batch = f, z, dt, int(batch)
        w = (2.0 / dt) * math.tan(math.pi * f * dt)  # prewarped: exact at the cut-off
        A = np.array([[0.0, 1.0], [-w * w, -2.0 * z * w]])
        B = np.array([[0.0], [w * w]])
        Ad, Bd, Cd, Dd, _ = cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), dt, "bilinear")
        self.Ad = np.asarray(Ad, dtype=float)
        self.Bd = np.asarray(Bd, dtype=float).reshape(2)
        self.Cd = np.asarray(Cd, dtype=float)
        self.Dd = np.asarray(Dd, dtype=float).reshape(2)
        # the state at rest on a constant input v is rest * v
        self.rest = np.linalg.solve(np.eye(2) - self.Ad, self.Bd)
        self.s = np.zeros((self.batch, 2))
        (self._a00, self._a01), (self._a10, self._a11) = self.Ad.tolist()
        self._b0, self._b1 = self.Bd.tolist()
        (self._c00, self._c01), (self._c10, self._c11) = self.Cd.tolist()
        self._d0, self._d1 = self.Dd.tolist()

    def reset(self, value: FloatArray) -> None:
        """Rest on a constant input ``value`` (B,): output ``value``, derivative ~0."""
        self.s[:] = np.asarray(value, dtype=float)[:, None] * self.rest[None, :]

    def step(self, v: FloatArray) -> tuple[FloatArray, FloatArray]:
        """One tick on input ``v`` (B,): return ``(H v, s H v)`` of this tick, then advance."""
        s0, s1 = self.s[:, 0].copy(), self.s[:, 1].copy()
        # elementwise (no matmul): the same IEEE operations for every batch size
        value = self._c00 * s0 + self._c01 * s1 + self._d0 * v
        rate = self._c10 * s0 + self._c11 * s1 + self._d1 * v
        self.s[:, 0] = self._a00 * s0 + self._a01 * s1 + self._b0 * v
        self.s[:, 1] = self._a10 * s0 + self._a11 * s1 + self._b1 * v
        return value, rate


@dataclass(frozen=True)
class StateFeedbackGains:
    """Gains of ``u = K (r - x)``, scalars or arrays of shape (B,).

    Attributes
    ----------
    k_theta : float or ndarray
        On the hub angle error [V/rad].
    k_alpha : float or ndarray
        On the (filtered) deflection angle alpha = y(L)/L [V/rad].
    k_theta_dot : float or ndarray
        On the (filtered) hub rate [V s/rad].
    k_alpha_dot : float or ndarray
        On the rate of the filtered deflection angle [V s/rad].
    """

    k_theta: float | FloatArray
    k_alpha: float | FloatArray
    k_theta_dot: float | FloatArray
    k_alpha_dot: float | FloatArray


_GAIN_NAMES = ("k_theta", "k_alpha", "k_theta_dot", "k_alpha_dot")


class StateFeedbackController:
    """Discrete state feedback (Quanser 2DSFL) for a batch of ``B`` arms.

    Parameters
    ----------
    gains : StateFeedbackGains
        Scalars (shared) or arrays of shape (B,) [V/rad, V s/rad].
    length_m : float
        Link length L [m]: ``alpha = y(L) / L``.
    dt_s : float
        Sample period [s].
    alpha_filter_hz, alpha_filter_zeta : float
        Low-pass on alpha (Quanser: 2 Hz, 0.9).
    rate_filter_hz, rate_filter_zeta : float
        Derivative filter on theta (Quanser: 40 Hz, 0.9).
    output_limit_v : float
        Output clip ``+-limit`` [V].
    batch : int
        Number of arms ``B``.

    Attributes
    ----------
    hub_rate_rad_s, alpha_rad, alpha_rate_rad_s : ndarray, shape (B,)
        The filtered signals used by the last step.
    """

    def __init__(
        self,
        gains: StateFeedbackGains,
        length_m: float,
        dt_s: float = 1e-3,
        *,
        alpha_filter_hz: float = QUANSER_ALPHA_FILTER[0],
        alpha_filter_zeta: float = QUANSER_ALPHA_FILTER[1],
        rate_filter_hz: float = QUANSER_RATE_FILTER[0],
        rate_filter_zeta: float = QUANSER_RATE_FILTER[1],
        output_limit_v: float = 10.0,
        batch: int = 1,
    ) -> None:
        if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
            raise ControlError(f"batch must be an integer >= 1, got {batch!r}")
        self.batch = int(batch)
        self.dt_s = _positive("dt_s", dt_s)
        self.length_m = _positive("length_m", length_m)
        self.output_limit_v = _positive("output_limit_v", output_limit_v)
        self.rate_filter = SecondOrderFilter(rate_filter_hz, rate_filter_zeta, dt_s, self.batch)
        self.alpha_filter = SecondOrderFilter(alpha_filter_hz, alpha_filter_zeta, dt_s, self.batch)
        self.hub_rate_rad_s = np.zeros(self.batch)
        self.alpha_rad = np.zeros(self.batch)
        self.alpha_rate_rad_s = np.zeros(self.batch)
        self.set_gains(gains)

    @property
    def gains(self) -> StateFeedbackGains:
        """Current gains, as arrays of shape (B,)."""
        return StateFeedbackGains(*(g.copy() for g in self._k))

    def set_gains(self, gains: StateFeedbackGains) -> None:
        """Change the gains (takes effect at the next step; filters keep their state)."""
        arrays = []
        for name in _GAIN_NAMES:
            value = np.asarray(getattr(gains, name), dtype=float)
            try:
                value = np.broadcast_to(value, (self.batch,)).copy()
            except ValueError as exc:
                raise ControlError(
                    f"gain {name} must be a scalar or shape ({self.batch},), got {value.shape}"
                ) from exc
            if not np.all(np.isfinite(value)):
                raise ControlError(f"gain {name} must be finite, got {value.tolist()}")
            arrays.append(value)
        self._k = tuple(arrays)

    def reset(
        self, hub_angle_rad: float | FloatArray = 0.0, tip_deflection_m: float | FloatArray = 0.0
    ) -> None:
        """Put both filters at rest on the given readings (no derivative kick).

        Parameters
        ----------
        hub_angle_rad : float or ndarray, shape (B,)
            Reading the rate filter rests on [rad].
        tip_deflection_m : float or ndarray, shape (B,)
            Reading the deflection filter rests on [m].
        """
        theta = np.broadcast_to(np.asarray(hub_angle_rad, dtype=float), (self.batch,))
        y = np.broadcast_to(np.asarray(tip_deflection_m, dtype=float), (self.batch,))
        for name, v in (("hub_angle_rad", theta), ("tip_deflection_m", y)):
            if not np.all(np.isfinite(v)):
                raise ControlError(f"{name} must be finite, got {v.tolist()}")
        self.rate_filter.reset(theta)
        self.alpha_filter.reset(y / self.length_m)
        self.hub_rate_rad_s[:] = 0.0
        self.alpha_rad[:] = y / self.length_m
        self.alpha_rate_rad_s[:] = 0.0

    def step(
        self,
        hub_angle_rad: FloatArray,
        tip_deflection_m: FloatArray,
        setpoint_rad: FloatArray | float,
    ) -> FloatArray:
        """Compute the command of one tick and step the filters once.

        Parameters
        ----------
        hub_angle_rad : ndarray, shape (B,)
            Encoder angle theta [rad].
        tip_deflection_m : ndarray, shape (B,)
            Strain-gauge tip deflection y(L) (eq. 3.41) [m].
        setpoint_rad : ndarray (B,) or float
            theta_d [rad].

        Returns
        -------
        ndarray, shape (B,)
            Command voltage u [V].
        """
        theta = np.asarray(hub_angle_rad, dtype=float)
        y = np.asarray(tip_deflection_m, dtype=float)
        sp = np.broadcast_to(np.asarray(setpoint_rad, dtype=float), (self.batch,))
        if theta.shape != (self.batch,) or y.shape != (self.batch,):
            raise ControlError(
                f"readings must have shape ({self.batch},), got {theta.shape} and {y.shape}"
            )
        for name, v in (("hub_angle_rad", theta), ("tip_deflection_m", y), ("setpoint_rad", sp)):
            if not np.all(np.isfinite(v)):
                bad = np.nonzero(~np.isfinite(v))[0]
                raise ControlError(
                    f"{name} must be finite, got {v[bad].tolist()} at index {bad.tolist()}"
                )
        return self._step_core(theta, y, sp)

    def step_readings(
        self, hub_angle_rad: FloatArray, tip_deflection_m: FloatArray, setpoint_rad: FloatArray
    ) -> FloatArray:
        """Lean :meth:`step` for the closed-loop hot path (same arithmetic and state update).

        Checks only that the tip deflection is finite (the encoder angle is counts times the
        resolution, always finite); shapes and the setpoint are the caller's to validate once.
        """
        if not math.isfinite(tip_deflection_m.sum()):
            return self.step(hub_angle_rad, tip_deflection_m, setpoint_rad)
        return self._step_core(hub_angle_rad, tip_deflection_m, setpoint_rad)

    def step_one(self, hub_angle_rad: float, tip_deflection_m: float, setpoint_rad: float) -> float:
        """:meth:`step` for one arm (B = 1): the controller node's call, same arithmetic.

        Raises
        ------
        ControlError
            When the controller has B > 1, or a value is not finite.
        """
        if self.batch != 1:
            raise ControlError(f"step_one needs a controller of batch 1, this one has {self.batch}")
        return float(
            self.step(np.array([hub_angle_rad]), np.array([tip_deflection_m]), setpoint_rad)[0]
        )

    def _step_core(self, theta: FloatArray, y: FloatArray, sp: FloatArray) -> FloatArray:
        _, rate = self.rate_filter.step(theta)
        alpha, alpha_rate = self.alpha_filter.step(y / self.length_m)
        self.hub_rate_rad_s[:] = rate
        self.alpha_rad[:] = alpha
        self.alpha_rate_rad_s[:] = alpha_rate
        k_th, k_a, k_thd, k_ad = self._k
        u = k_th * (sp - theta) - k_a * alpha - k_thd * rate - k_ad * alpha_rate
        np.maximum(u, -self.output_limit_v, out=u)
        return np.minimum(u, self.output_limit_v, out=u)

    def state(self, index: int = 0) -> FloatArray:
        """Filter state of arm ``index``: ``[rate filter (2), deflection filter (2)]``."""
        return np.concatenate([self.rate_filter.s[index], self.alpha_filter.s[index]])

    def set_state(self, state: FloatArray, index: int = 0) -> None:
        """Overwrite the filter state of arm ``index`` (layout of :meth:`state`)."""
        v = np.asarray(state, dtype=float)
        if v.shape != (4,) or not np.all(np.isfinite(v)):
            raise ControlError(f"state must be 4 finite values, got {v.tolist()}")
        self.rate_filter.s[index] = v[:2]
        self.alpha_filter.s[index] = v[2:]

    def linear_model(self, index: int = 0) -> LinearController:
        """Exact one-tick map of arm ``index`` without the clip (:class:`LinearController`)."""
        k_th, k_a, k_thd, k_ad = (float(k[index]) for k in self._k)
        r, a = self.rate_filter, self.alpha_filter
        inv_l = 1.0 / self.length_m
        A = np.zeros((4, 4))
        A[:2, :2] = r.Ad
        A[2:, 2:] = a.Ad
        B = np.zeros((4, 3))
        B[:2, 0] = r.Bd
        B[2:, 1] = a.Bd * inv_l
        C = np.concatenate([-k_thd * r.Cd[1], -(k_a * a.Cd[0] + k_ad * a.Cd[1])])
        D = np.array([-k_th - k_thd * r.Dd[1], -(k_a * a.Dd[0] + k_ad * a.Dd[1]) * inv_l, k_th])
        return LinearController(
            A, B, C, D, ("rate_filter_0", "rate_filter_1", "alpha_filter_0", "alpha_filter_1")
        )
