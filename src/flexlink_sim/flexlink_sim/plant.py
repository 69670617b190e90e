"""The simulated arm: batch of plants stepped together with the exact ZOH model.

``Plant.step`` advances every plant of the batch by one sample period with the drive held
constant (zero-order hold), then applies the nonlinear parts a real arm has:

* current drive: voltage compliance of the amplifier, evaluated once per tick: the current
  reference is clipped so that ``R_a i_ref + K_b N_r theta_dot`` (theta_dot at the start of the
  tick) stays within ``+-amplifier.max_voltage_v``;
* Coulomb friction of the drive (``hub.coulomb_friction_nm`` = F_c > 0), a stick/slip rule
  per tick (:func:`coulomb_stick_slip`): the friction torque ``tau_f`` is held over the tick like
  the drive and chosen so that ``|tau_f| <= F_c`` and ``tau_f`` opposes the hub rate at the
  tick's end, ``w = w_0 + g tau_f`` (``w_0`` the end rate without friction, ``g`` the end rate
  per unit hub torque of the exact discretization): ``tau_f = clip(-w_0 / g, -F_c, F_c)``. When
  ``|w_0| <= g F_c`` the hub sticks (ends the tick at rest) and stays stuck while the other
  torques need less than F_c; otherwise it slips against F_c. This is the implicit
  (time-stepping) treatment of the set-valued friction law, so it does not chatter at 1 kHz;
* hard stops / limit switches at ``limits.low_rad`` / ``limits.high_rad``: a hub that reaches a
  stop is held there, inelastically: the hub-rate component is removed with the impulse
  projection ``dq_dot = -M^-1 a (a^T q_dot) / (a^T M^-1 a)`` (``a = d theta / d q``) and the
  position is projected back onto the stop the same way; the flexible part keeps vibrating.

Sensors (:meth:`Plant.sense`) have the real resolution, see :mod:`flexlink_sim.sensors`;
:meth:`Plant.truth` returns what only a simulation knows.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import cast, overload

import numpy as np
from numpy.typing import NDArray

from flexlink_sim import sensors
from flexlink_sim.model import (
    ContinuousModel,
    DiscreteModel,
    ModelConfig,
    build_continuous_model,
    discretize,
)
from flexlink_sim.params import PlantParams

__all__ = ["GroundTruth", "Plant", "PlantError", "SensorReadings", "coulomb_stick_slip"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_STOP_TOL_RAD = 1e-12


class PlantError(ValueError):
    """Bad plant input: wrong shape, NaN/inf drive or state, initial angle beyond a stop."""


def coulomb_stick_slip(
    free_rate_rad_s: FloatArray, rate_per_torque: float, coulomb_nm: float
) -> FloatArray:
    """Coulomb friction torque held over one tick, by the stick/slip rule [N m].

    Solves ``w = w_0 + g tau``, ``tau in -F_c Sign(w)`` (the friction law at the tick's end):
    ``tau = clip(-w_0 / g, -F_c, F_c)``. ``|w_0| <= g F_c``: stick, ``w = 0``; otherwise slip,
    ``tau = -F_c sign(w_0)``.

    Parameters
    ----------
    free_rate_rad_s : ndarray, shape (B,)
        ``w_0``: hub rate at the end of the tick without friction [rad/s].
    rate_per_torque : float
        ``g > 0``: hub rate at the end of the tick per unit hub torque held over it
        [rad/s per N m] (``hub_rate_row @ DiscreteModel.Gamma_hub_torque``).
    coulomb_nm : float
        ``F_c >= 0`` [N m].

    Returns
    -------
    ndarray, shape (B,)
        ``tau`` [N m].
    """
    return np.clip(-free_rate_rad_s / rate_per_torque, -coulomb_nm, coulomb_nm)


@dataclass(frozen=True)
class SensorReadings:
    """What the arm's sensors report at one sample; every field has shape (B,).

    Attributes
    ----------
    encoder_counts : ndarray of int64
        Quadrature counts [counts].
    encoder_angle_rad : ndarray
        ``counts * 2 pi / counts_per_rev`` [rad].
    bridge_voltage_v : ndarray
        Amplified strain-gauge bridge output as sampled by the ADC [V].
    tip_deflection_m : ndarray
        Calibrated tip deflection of eq. 3.41 from the sampled voltage [m].
    """

    encoder_counts: NDArray[np.int64]
    encoder_angle_rad: FloatArray
    bridge_voltage_v: FloatArray
    tip_deflection_m: FloatArray


@dataclass(frozen=True)
class GroundTruth:
    """The simulated state in physical terms; fields (B,) unless stated.

    Attributes
    ----------
    hub_angle_rad, hub_rate_rad_s : ndarray
        theta [rad], theta_dot [rad/s].
    coordinates, coordinate_rates : ndarray, shape (B, ndof)
        Generalized coordinates (modal for AMM, nodal for FEM) and their rates.
    tip_deflection_m : ndarray
        y(L, t) relative to the hub's rigid line [m].
    tip_position_m : ndarray
        p(L, t) = L theta + y(L, t) [m].
    armature_current_a : ndarray
        i_a [A] (0 for the torque drive).
    hub_torque_nm : ndarray
        Motor torque at the hub N_r K_t i_a [N m]; for the torque drive the ``drive`` passed to
        :meth:`Plant.truth` (NaN when none was given).
    limit_low, limit_high : ndarray of bool
        Hub at (or beyond) a limit switch.
    """

    hub_angle_rad: FloatArray
    hub_rate_rad_s: FloatArray
    coordinates: FloatArray
    coordinate_rates: FloatArray
    tip_deflection_m: FloatArray
    tip_position_m: FloatArray
    armature_current_a: FloatArray
    hub_torque_nm: FloatArray
    limit_low: BoolArray
    limit_high: BoolArray


class Plant:
    """A batch of ``B`` identical arms stepped at ``dt_s`` (exact ZOH).

    Parameters
    ----------
    params : PlantParams
        Validated preset (:func:`flexlink_sim.params.load_preset`).
    config : ModelConfig
        Beam model, counts, boundary, payload and drive.
    dt_s : float
        Sample period [s] (1 kHz: 1e-3).
    batch : int
        Number of plants ``B``.
    noise_seed : int or None
        ``None``: noise-free sensors. An int seeds ``numpy.random.default_rng`` for the
        strain-gauge noise (``strain_gauge.noise_std_v``), drawn once per :meth:`sense` call as
        ``B`` standard normals, so seeded runs are reproducible sample for sample.
    hard_stops : bool
        Apply the limit-switch hard stops (default). ``False`` gives the purely linear model.

    Attributes
    ----------
    n_states : int
    state_names : tuple of str
    dt_s : float
    batch : int
    model : ContinuousModel
    discrete : DiscreteModel
    compliance_limited : ndarray of bool, shape (B,)
        Current drive: the last :meth:`step` clipped the reference at the voltage compliance.
    friction_torque_nm : ndarray, shape (B,)
        Coulomb friction torque of the last :meth:`step` [N m] (zeros when F_c = 0).
    """

    def __init__(
        self,
        params: PlantParams,
        config: ModelConfig = ModelConfig(),  # noqa: B008 (frozen dataclass, immutable)
        dt_s: float = 1e-3,
        batch: int = 1,
        noise_seed: int | None = None,
        *,
        hard_stops: bool = True,
    ) -> None:
        if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
            raise PlantError(f"batch must be an integer >= 1, got {batch!r}")
        self.params = params
        self.config = config
        self.model: ContinuousModel = build_continuous_model(params, config)
        self.discrete: DiscreteModel = discretize(self.model, dt_s)
        self.dt_s = self.discrete.dt_s
        self.batch = int(batch)
        self.n_states = self.model.n_states
        self.state_names = self.model.state_names
        self.ndof = self.model.ndof
        self.length_m = params.link.length_m
        self._shape = (self.batch, self.n_states)
        m = self.model
        mot = params.motor
        # x @ W = [Phi x | K_b N_r theta_dot / R_a | theta(Phi x)]
        self._W = np.ascontiguousarray(
            np.column_stack(
                [
                    self.discrete.Phi.T,
                    m.hub_rate_row * (m.back_emf_v_s / mot.armature_resistance_ohm)
                    if config.drive == "current"
                    else np.zeros(self.n_states),
                    self.discrete.Phi.T @ m.hub_angle_row,
                ]
            )
        )
        self._Gamma = self.discrete.Gamma.copy()
        self._gamma_theta = float(self._Gamma @ m.hub_angle_row)
        self._theta_row = m.hub_angle_row
        self._rate_row = m.hub_rate_row
        self.hard_stops = bool(hard_stops)
        self._low = params.limits.low_rad if hard_stops else -math.inf
        self._high = params.limits.high_rad if hard_stops else math.inf
        # hard-stop projections in state space
        beam = m.beam
        minv_a = np.linalg.solve(beam.M, beam.hub_angle_map)
        denom = float(beam.hub_angle_map @ minv_a)
        nd = self.ndof
        self._pos_proj = np.zeros(self.n_states)
        self._pos_proj[:nd] = minv_a / denom
        self._vel_proj = np.zeros(self.n_states)
        self._vel_proj[nd : 2 * nd] = minv_a / denom
        # sensors
        sg = params.strain_gauge
        # the bridge's actual output (measurement_gain x nominal); read back with the nominal
        self._volt_row = m.curvature_row * (
            0.5 * params.link.thickness_m * sg.bridge_volts_per_strain
        )
        self._sense_cols = np.ascontiguousarray(np.column_stack([m.hub_angle_row, self._volt_row]))
        self._truth_cols = np.ascontiguousarray(
            np.column_stack(
                [
                    m.hub_angle_row,
                    m.hub_rate_row,
                    m.tip_deflection_row,
                    m.tip_position_row,
                    m.current_row,
                ]
            )
        )
        self._noise_std = sg.noise_std_v
        self._rng = np.random.default_rng(noise_seed) if noise_seed is not None else None
        self._gauge_to_tip = params.link.length_m - sg.position_m
        enc = params.encoder
        self._sense_consts = (
            enc.resolution_rad,
            enc.quantization == "floor",
            sg.adc_lsb_v,
            2 ** (sg.adc_bits - 1),
            sg.volts_per_strain,  # strain_from_bridge: v / volts_per_strain
            # deflection_from_strain: strain * (2 L_b^2 / (3 T))
            2.0 * self._gauge_to_tip**2 / (3.0 * params.link.thickness_m),
        )
        # voltage compliance: |R_a i_ref + K_b N_r theta_dot| <= V_max
        self._current = config.drive == "current"
        self._torque = config.drive == "torque"
        self._imax = (
            params.amplifier.max_voltage_v / mot.armature_resistance_ohm if self._current else 0.0
        )
        self.compliance_limited = np.zeros(self.batch, dtype=bool)
        # Coulomb friction (stick/slip per tick): end rate per unit hub torque
        self._coulomb = params.hub.coulomb_friction_nm
        self._Gamma_tau = self.discrete.Gamma_hub_torque.copy()
        self._g_tau = float(self._Gamma_tau @ m.hub_rate_row)
        self._gamma_tau_theta = float(self._Gamma_tau @ m.hub_angle_row)
        self.friction_torque_nm = np.zeros(self.batch)

    def step_constants(self) -> dict[str, FloatArray | float | bool]:
        """Return the constants of :meth:`step`, :meth:`sense` and :meth:`truth_outputs`.

        For a compiled episode loop (``flexlink_tuning.kernel``) that must run this plant's
        rules with this plant's numbers: it takes them from here rather than rebuilding them.
        Arrays are read-only views; ``n = n_states``.

        Returns
        -------
        dict
            ``phi_t`` (n, n) ``Phi^T`` (``x @ phi_t = Phi x``); ``emf_col`` (n,) back-EMF
            current ``K_b N_r theta_dot / R_a`` of ``x`` [A]; ``theta_col`` (n,) hub angle of
            ``Phi x`` [rad]; ``gamma`` (n,) ``Gamma``; ``gamma_theta`` hub angle of ``Gamma``;
            ``pos_proj``, ``vel_proj`` (n,) hard-stop projections; ``rate_row`` (n,) hub rate;
            ``low_rad``, ``high_rad`` stop angles (+-inf without hard stops); ``current``
            (current drive: voltage compliance applies) and ``imax_a`` (its current bound
            ``V_max / R_a``); ``sense_cols`` (n, 2) hub angle and bridge voltage;
            ``resolution_rad``, ``floor`` (encoder rule), ``adc_lsb_v``, ``adc_half``
            (``2**(bits-1)``), ``volts_per_strain``, ``deflection_per_strain`` (eq. 3.41),
            ``noise_std_v``; ``truth_cols`` (n, 5) the :attr:`TRUTH_OUTPUTS`; Coulomb friction
            (:func:`coulomb_stick_slip`): ``coulomb_nm`` F_c, ``gamma_tau`` (n,) the ZOH column
            of a hub torque, ``g_tau`` its end hub rate, ``gamma_tau_theta`` its hub angle.
        """
        n = self.n_states
        res, floor, lsb, half, vps, k_defl = self._sense_consts

        def ro(a: FloatArray) -> FloatArray:
            v = a.view()
            v.flags.writeable = False
            return v

        return {
            "phi_t": ro(self._W[:, :n]),
            "emf_col": ro(self._W[:, n]),
            "theta_col": ro(self._W[:, n + 1]),
            "gamma": ro(self._Gamma),
            "gamma_theta": self._gamma_theta,
            "pos_proj": ro(self._pos_proj),
            "vel_proj": ro(self._vel_proj),
            "rate_row": ro(self._rate_row),
            "low_rad": float(self._low),
            "high_rad": float(self._high),
            "current": self._current,
            "imax_a": float(self._imax),
            "sense_cols": ro(self._sense_cols),
            "resolution_rad": float(res),
            "floor": bool(floor),
            "adc_lsb_v": float(lsb),
            "adc_half": float(half),
            "volts_per_strain": float(vps),
            "deflection_per_strain": float(k_defl),
            "noise_std_v": float(self._noise_std),
            "truth_cols": ro(self._truth_cols),
            "coulomb_nm": float(self._coulomb),
            "gamma_tau": ro(self._Gamma_tau),
            "g_tau": self._g_tau,
            "gamma_tau_theta": self._gamma_tau_theta,
        }

    def noise_generator(self) -> np.random.Generator | None:
        """Return the generator :meth:`sense` draws the gauge noise from (None: noise-free).

        :meth:`sense` draws ``B`` standard normals per call when ``noise_std_v > 0``; a caller
        that simulates ``T`` ticks elsewhere draws ``standard_normal((T, B))`` from it, the same
        numbers in the same order.
        """
        return self._rng if self._noise_std > 0.0 else None

    # -----------------------------------------------------------------------------------------
    def initial_state(self, hub_angle_rad: float | FloatArray = 0.0) -> FloatArray:
        """States at rest and undeflected at the given hub angle(s).

        Parameters
        ----------
        hub_angle_rad : float or ndarray, shape (B,)
            Initial hub angle [rad], within the limits.

        Returns
        -------
        ndarray, shape (B, n_states)
        """
        angle = np.broadcast_to(np.asarray(hub_angle_rad, dtype=float), (self.batch,))
        if not np.all(np.isfinite(angle)):
            raise PlantError(f"initial hub_angle_rad must be finite, got {hub_angle_rad!r}")
        if np.any(angle < self._low) or np.any(angle > self._high):
            raise PlantError(
                f"initial hub_angle_rad {hub_angle_rad!r} is beyond the limits "
                f"[{self._low}, {self._high}] rad"
            )
        x = np.zeros(self._shape)
        x[:, : self.ndof] = angle[:, None] * self.model.beam.rigid_shape[None, :]
        return x

    def step(self, x: FloatArray, drive: FloatArray | float) -> FloatArray:
        """Advance one sample period with the drive held constant.

        Parameters
        ----------
        x : ndarray, shape (B, n_states)
            States at t_k.
        drive : ndarray, shape (B,) or float
            Input over [t_k, t_k+1) in the units of ``config.drive``: hub torque [N m],
            armature voltage [V] or current reference [A].

        Returns
        -------
        ndarray, shape (B, n_states)
            States at t_k+1 (a new array).
        """
        if x.__class__ is not np.ndarray or x.shape != self._shape:
            raise PlantError(
                f"x must be an ndarray of shape {self._shape}, got "
                f"{getattr(x, 'shape', type(x).__name__)}"
            )
        n = self.n_states
        # one product gives Phi x, the back-EMF current (K_b N_r theta_dot / R_a) and theta
        # of Phi x: the hot path for B = 1 then works on Python floats.
        xr = x @ self._W
        if self.batch == 1 and self._coulomb == 0.0:
            dv = float(drive[0]) if drive.__class__ is np.ndarray and drive.shape == (1,) else None
            if dv is None:
                dv = float(self._drive_array(drive)[0])
            if not math.isfinite(dv):
                raise PlantError(f"drive must be finite, got {drive!r}")
            if self._current:
                i_emf = float(xr[0, n])
                total = dv + i_emf
                limited = total > self._imax or total < -self._imax
                if limited:
                    dv = math.copysign(self._imax, total) - i_emf
                self.compliance_limited[0] = limited
            x_next = xr[:, :n] + dv * self._Gamma
            theta = float(xr[0, n + 1]) + dv * self._gamma_theta
            if theta > self._high or theta < self._low:
                limit, outward = (self._high, 1.0) if theta > self._high else (self._low, -1.0)
                row = x_next[0]
                row -= (theta - limit) * self._pos_proj
                rate = float(row @ self._rate_row)
                if outward * rate > 0.0:
                    row -= rate * self._vel_proj
            return x_next
        d = self._drive_array(drive)
        if not np.isfinite(d).all():
            raise PlantError(f"drive must be finite, got {d}")
        return self.step_batch(x, d, xr)

    def step_batch(self, x: FloatArray, d: FloatArray, xr: FloatArray | None = None) -> FloatArray:
        """:meth:`step` without its checks: ``x`` (B, n_states) and a finite drive ``d`` (B,).

        Public for callers that validate their inputs once for a whole episode (the episode loop
        of :func:`flexlink_control.episode.simulate_episode`): ``x`` must be an ndarray of shape
        (B, n_states) and ``d`` a finite float array of shape (B,), in the units of
        ``config.drive``; nothing is checked here. Returns the states at t_k+1 (a new array).

        The one implementation behind :meth:`step` for B > 1, and for B = 1 when the preset has
        Coulomb friction (one implementation of the stick/slip rule for every batch size).
        ``xr`` is ``x @ self._W`` when the caller has it (internal to :meth:`step`).
        """
        n = self.n_states
        if xr is None:
            xr = x @ self._W
        if self._current:
            emf_b = xr[:, n]
            total_b = d + emf_b
            limited_b = np.greater(np.abs(total_b), self._imax, out=self.compliance_limited)
            if limited_b.any():
                d = np.where(limited_b, np.copysign(self._imax, total_b) - emf_b, d)
        x_next = d[:, None] * self._Gamma
        x_next += xr[:, :n]
        theta_b = d * self._gamma_theta
        theta_b += xr[:, n + 1]
        if self._coulomb > 0.0:
            tau = coulomb_stick_slip(x_next @ self._rate_row, self._g_tau, self._coulomb)
            x_next += tau[:, None] * self._Gamma_tau
            theta_b += tau * self._gamma_tau_theta
            self.friction_torque_nm[:] = tau
        over = theta_b > self._high
        under = theta_b < self._low
        if (over | under).any():
            self._stop(x_next, theta_b, over, self._high, 1.0)
            self._stop(x_next, theta_b, under, self._low, -1.0)
        return x_next

    def _drive_array(self, drive: FloatArray | float) -> FloatArray:
        d = np.asarray(drive, dtype=float)
        if d.shape != (self.batch,):
            if d.size == 1:
                return np.full(self.batch, float(d.reshape(-1)[0]))
            raise PlantError(f"drive must have shape ({self.batch},), got {d.shape}")
        return d

    def _stop(
        self, x: FloatArray, theta: FloatArray, hit: BoolArray, limit: float, outward: float
    ) -> None:
        if not hit.any():
            return
        rows = np.nonzero(hit)[0]
        x[rows] -= np.outer(theta[rows] - limit, self._pos_proj)
        rate = x[rows] @ self._rate_row
        moving_out = outward * rate > 0.0
        x[rows] -= np.outer(np.where(moving_out, rate, 0.0), self._vel_proj)

    @property
    def reading_rows(self) -> FloatArray:
        """Linear part of :meth:`sense`: readings ``= x @ reading_rows``, shape (n_states, 2).

        Columns: the encoder angle [rad] and the calibrated strain-gauge tip deflection of
        eq. 3.41 [m] as :meth:`sense` computes them before quantization, ADC clipping and noise
        (the linearized sensors of :mod:`flexlink_control.analysis`).
        """
        vps, k_defl = self._sense_consts[4], self._sense_consts[5]
        return np.column_stack([self._sense_cols[:, 0], (self._sense_cols[:, 1] / vps) * k_defl])

    # -----------------------------------------------------------------------------------------
    def sense(self, x: FloatArray) -> SensorReadings:
        """Sample the sensors at state ``x``; draws the noise of this tick when seeded.

        Parameters
        ----------
        x : ndarray, shape (B, n_states)
            States at the sample time.

        Returns
        -------
        SensorReadings
        """
        counts, angle, sampled, defl = self.sense_arrays(x)
        return SensorReadings(
            encoder_counts=counts,
            encoder_angle_rad=angle,
            bridge_voltage_v=sampled,
            tip_deflection_m=defl,
        )

    def sense_arrays(
        self, x: FloatArray
    ) -> tuple[NDArray[np.int64], FloatArray, FloatArray, FloatArray]:
        """:meth:`sense` as plain arrays, without its wrapping: the unchecked core.

        Public for callers that validate ``x`` once for a whole episode (the episode loop of
        :func:`flexlink_control.episode.simulate_episode`): ``x`` must be an ndarray of shape
        (B, n_states). Draws this tick's noise like :meth:`sense`. Returns (encoder counts
        (B,) int64, encoder angle [rad], sampled bridge voltage [V], calibrated tip deflection
        y(L) [m] of eq. 3.41), each of shape (B,).
        """
        # the sensors module's functions (encoder_counts, adc_quantize, strain_from_bridge,
        # deflection_from_strain) with their constants computed once in __init__
        res, floor, lsb, half, vps, k_defl = self._sense_consts
        theta, volts = (x @ self._sense_cols).T
        counts = sensors._counts(theta, res, floor=floor)
        if self._rng is not None and self._noise_std > 0.0:
            volts = volts + self._noise_std * self._rng.standard_normal(self.batch)
        sampled = sensors._adc(volts, lsb, half)
        defl = cast(FloatArray, (sampled / vps) * k_defl)
        angle = cast(FloatArray, counts * res)  # int64 * float: float64
        return counts, angle, sampled, defl

    def sense_one(self, x: FloatArray) -> tuple[int, float, float, float, float]:
        """:meth:`sense` for one arm (B = 1) on Python floats: the plant node's hot path.

        The same IEEE operations in the same order as :meth:`sense_arrays` (bit-identical,
        signed zeros included) and the same noise draw, without the per-call cost of numpy on
        1-element arrays. A non-finite state takes the array path.

        Parameters
        ----------
        x : ndarray, shape (1, n_states)
            State at the sample time (not checked).

        Returns
        -------
        tuple
            (encoder counts, encoder angle [rad], sampled bridge voltage [V], calibrated tip
            deflection y(L) [m] (eq. 3.41), hub angle theta [rad] of the state (not quantized)).
        """
        res, floor, lsb, half, vps, k_defl = self._sense_consts
        theta, volts = (x @ self._sense_cols)[0].tolist()
        if not (math.isfinite(theta) and math.isfinite(volts)):
            counts_a, angle_a, sampled_a, defl_a = self.sense_arrays(x)
            return int(counts_a[0]), float(angle_a[0]), float(sampled_a[0]), float(defl_a[0]), theta
        ratio = theta / res
        counts = math.floor(ratio) if floor else round(ratio)  # np.rint: half to even, as round
        if self._rng is not None and self._noise_std > 0.0:
            volts = volts + self._noise_std * float(self._rng.standard_normal(1)[0])
        code = volts / lsb
        if math.isfinite(code):
            # np.rint keeps the sign of a zero (rint(-0.3) = -0.0): copysign does the same
            code = math.copysign(float(round(code)), code)
        code = min(max(code, -half), half - 1)  # NaN-free here: the order of np.maximum/minimum
        sampled = code * lsb
        defl = (sampled / vps) * k_defl
        return counts, counts * res, sampled, defl, theta

    def truth(self, x: FloatArray, drive: FloatArray | float | None = None) -> GroundTruth:
        """Ground truth at state ``x`` (pure: no noise drawn).

        Parameters
        ----------
        x : ndarray, shape (B, n_states)
            States at the sample time.
        drive : ndarray (B,) or float, optional
            Torque drive only: the hub torque acting now [N m], reported as ``hub_torque_nm``.

        Returns
        -------
        GroundTruth
        """
        m = self.model
        nd = self.ndof
        theta, rate, tip_def, tip_pos, current = (x @ self._truth_cols).T.copy()
        if self._torque:
            torque = (
                np.full(self.batch, np.nan)
                if drive is None
                else np.broadcast_to(np.asarray(drive, dtype=float), (self.batch,)).copy()
            )
        else:
            torque = m.torque_per_amp * current
        return GroundTruth(
            hub_angle_rad=theta,
            hub_rate_rad_s=rate,
            coordinates=x[:, :nd].copy(),
            coordinate_rates=x[:, nd : 2 * nd].copy(),
            tip_deflection_m=tip_def,
            tip_position_m=tip_pos,
            armature_current_a=current,
            hub_torque_nm=torque,
            limit_low=theta <= self._low + _STOP_TOL_RAD,  # = at_low_limit(theta), inlined
            limit_high=theta >= self._high - _STOP_TOL_RAD,  # = at_high_limit(theta)
        )

    TRUTH_OUTPUTS = (
        "hub_angle_rad",
        "hub_rate_rad_s",
        "tip_deflection_m",
        "tip_position_m",
        "armature_current_a",
    )
    """Columns of :meth:`truth_outputs`, in order."""

    def truth_outputs(self, x: FloatArray, out: FloatArray | None = None) -> FloatArray:
        """Return the linear ground-truth outputs of :attr:`TRUTH_OUTPUTS` at ``x`` (pure).

        Parameters
        ----------
        x : ndarray, shape (..., n_states)
            States (a batch (B, n) or a whole episode (T, B, n)).
        out : ndarray, shape (..., 5), optional
            Written in place when given.

        Returns
        -------
        ndarray, shape (..., 5)
            theta [rad], theta_dot [rad/s], y(L) [m], p(L) [m], i_a [A].
        """
        if out is None:
            return x @ self._truth_cols  # the same product as in truth()
        return np.matmul(x, self._truth_cols, out=out)

    @overload
    def at_low_limit(self, hub_angle_rad: float) -> bool: ...
    @overload
    def at_low_limit(self, hub_angle_rad: FloatArray) -> BoolArray: ...
    def at_low_limit(self, hub_angle_rad: FloatArray | float) -> BoolArray | bool:
        """Hub at (or beyond) the low limit switch, elementwise on angles [rad] of any shape."""
        return hub_angle_rad <= self._low + _STOP_TOL_RAD

    @overload
    def at_high_limit(self, hub_angle_rad: float) -> bool: ...
    @overload
    def at_high_limit(self, hub_angle_rad: FloatArray) -> BoolArray: ...
    def at_high_limit(self, hub_angle_rad: FloatArray | float) -> BoolArray | bool:
        """Hub at (or beyond) the high limit switch, elementwise on angles [rad] of any shape."""
        return hub_angle_rad >= self._high - _STOP_TOL_RAD

    def with_batch(self, batch: int, noise_seed: int | None = None) -> Plant:
        """Return a plant of the same model with ``batch`` arms (no model rebuild).

        Parameters
        ----------
        batch : int
            Number of plants ``B`` (>= 1).
        noise_seed : int, optional
            ``None``: noise-free sensors; an int: a fresh generator seeded with it (as the
            constructor's ``noise_seed``).

        Returns
        -------
        Plant
            Shares the (read-only) model and discrete matrices with this plant.
        """
        if isinstance(batch, bool) or not isinstance(batch, int | np.integer) or batch < 1:
            raise PlantError(f"batch must be an integer >= 1, got {batch!r}")
        new = copy.copy(self)
        new.batch = int(batch)
        new._shape = (new.batch, self.n_states)
        new._rng = np.random.default_rng(noise_seed) if noise_seed is not None else None
        new.compliance_limited = np.zeros(new.batch, dtype=bool)
        new.friction_torque_nm = np.zeros(new.batch)
        return new
