"""State-space model of the arm (eq. 3.39-3.40): beam (AMM or FEM) + DC motor + drive.

Array layout (the whole package): a state vector is ``x = [q, q_dot, e]`` with ``q`` the
``ndof`` generalized coordinates of the beam model, ``q_dot`` their rates and ``e`` the
electrical states of the selected drive (none, ``[i_a]`` or ``[i_a, v_int]``). Batched states
have shape ``(B, n_states)``: batch first, one row per plant.

Drive selection (``ModelConfig.drive``):

* ``"torque"``: input = hub torque [N m]; mechanical states only (the thesis' bang-bang test).
* ``"voltage"``: input = armature voltage u [V]; eq. 3.1
  ``L_a di/dt = u - R_a i - K_b N_r theta_dot``, hub torque ``eta N_r K_t i`` (eq. 3.6 with the
  harmonic drive's torque efficiency ``eta = motor.gear_efficiency``; Quanser: 0.75).
* ``"current"``: input = current reference i_ref [A] of the linear current amplifier (Table
  3.4). Its analog loop is modelled inside the continuous model:
  ``v_a = K_c (i_ref - i) + v_int``, ``dv_int/dt = K_i (i_ref - i)`` with
  ``K_c = 2 pi f_bw L_a`` and ``K_i = K_c R_a / L_a`` (PI zero cancels the electrical pole, so
  ``i / i_ref = w_c / (s + w_c)``, ``w_c = 2 pi f_bw``, DC gain 1); with
  ``amplifier.current_loop_integral: false`` ``K_i = 0`` (P-only loop, DC gain
  ``K_c / (K_c + R_a)``).

The continuous model is discretized exactly (zero-order hold) with the matrix exponential of
the augmented matrix ``[[A, B], [0, 0]] dt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from flexlink_sim.beam import BeamModel, amm_model, fem_model
from flexlink_sim.params import PlantParams

__all__ = [
    "ContinuousModel",
    "DiscreteModel",
    "ModelConfig",
    "ModelError",
    "build_continuous_model",
    "discretize",
]

FloatArray = NDArray[np.float64]


class ModelError(ValueError):
    """Invalid model configuration (model kind, counts, boundary, drive, sample period)."""


@dataclass(frozen=True)
class ModelConfig:
    """Which model to build.

    Attributes
    ----------
    model : {"amm", "fem"}
    n_modes : int
        AMM flexible modes (thesis: 2).
    n_elements : int
        FEM elements (thesis: 1).
    boundary : {"hub", "clamped"}
        AMM mode family (``hub``: unconstrained modes with hub inertia; ``clamped``: the thesis'
        clamped-with-tip-mass modes). FEM: only which frequencies are reported.
    payload : bool
        Include the tip mass and inertia of the preset.
    drive : {"torque", "voltage", "current"}
        Input of the model, see the module docstring.
    """

    model: Literal["amm", "fem"] = "amm"
    n_modes: int = 2
    n_elements: int = 1
    boundary: Literal["hub", "clamped"] = "hub"
    payload: bool = True
    drive: Literal["torque", "voltage", "current"] = "current"

    def __post_init__(self) -> None:
        if self.model not in ("amm", "fem"):
            raise ModelError(f"model must be 'amm' or 'fem', got {self.model!r}")
        if self.boundary not in ("hub", "clamped"):
            raise ModelError(f"boundary must be 'hub' or 'clamped', got {self.boundary!r}")
        if self.drive not in ("torque", "voltage", "current"):
            raise ModelError(f"drive must be 'torque', 'voltage' or 'current', got {self.drive!r}")
        for name in ("n_modes", "n_elements"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ModelError(f"{name} must be an integer >= 1, got {value!r}")


@dataclass(frozen=True)
class ContinuousModel:
    """``x_dot = A x + B d`` with the output rows of the package's state layout.

    Attributes
    ----------
    params : PlantParams
    config : ModelConfig
    beam : BeamModel
        Mechanical matrices M, D, K and the coordinate maps.
    A : ndarray, shape (n, n)
    B : ndarray, shape (n,)
        Input column for the scalar drive (units of ``config.drive``).
    B_hub_torque : ndarray, shape (n,)
        Input column of an external torque on the hub [N m] (``M^-1 a`` in the rate rows): how
        the plant applies Coulomb friction.
    state_names : tuple of str, length n
    ndof : int
        Number of generalized coordinates; ``q = x[:ndof]``, ``q_dot = x[ndof:2*ndof]``.
    hub_angle_row, hub_rate_row, tip_deflection_row, tip_position_row, curvature_row : ndarray
        Shape (n,): ``theta = row @ x`` [rad], ``theta_dot`` [rad/s], ``y(L)`` [m], ``p(L)``
        [m], ``y''(x_g)`` at the strain gauge [1/m].
    current_row : ndarray, shape (n,)
        ``i_a = row @ x`` [A] (all zeros for the torque drive).
    torque_per_amp : float
        ``eta N_r K_t`` [N m / A] (``eta = motor.gear_efficiency``, the drive's torque
        efficiency).
    back_emf_v_s : float
        ``K_b N_r`` [V s / rad] at the hub.
    current_loop_kc, current_loop_ki : float
        Current-loop gains [V/A], [V/(A s)] (current drive; else 0).
    """

    params: PlantParams
    config: ModelConfig
    beam: BeamModel
    A: FloatArray
    B: FloatArray
    B_hub_torque: FloatArray
    state_names: tuple[str, ...]
    ndof: int
    hub_angle_row: FloatArray
    hub_rate_row: FloatArray
    tip_deflection_row: FloatArray
    tip_position_row: FloatArray
    curvature_row: FloatArray
    current_row: FloatArray
    torque_per_amp: float
    back_emf_v_s: float
    current_loop_kc: float
    current_loop_ki: float
    tip_mass_kg: float
    tip_inertia_kg_m2: float

    @property
    def n_states(self) -> int:
        """Length of the state vector."""
        return len(self.state_names)

    def rest_state(self, hub_angle_rad: float = 0.0) -> FloatArray:
        """State at rest, undeflected, at a hub angle [rad]; shape (n,)."""
        x = np.zeros(self.n_states)
        x[: self.ndof] = hub_angle_rad * self.beam.rigid_shape
        return x

    def energy(self, x: FloatArray) -> FloatArray:
        """Return the stored energy ``1/2 q_dot^T M q_dot + 1/2 q^T K q + 1/2 L_a i^2`` [J].

        Parameters
        ----------
        x : ndarray, shape (..., n)
            States.

        Returns
        -------
        ndarray, shape (...)
            Kinetic (hub, link, payload) + strain + magnetic energy. The current-loop integrator
            state stores no energy.
        """
        x = np.asarray(x, dtype=float)
        nd = self.ndof
        q = x[..., :nd]
        qd = x[..., nd : 2 * nd]
        M, K = self.beam.M, self.beam.K
        e = 0.5 * np.einsum("...i,ij,...j->...", qd, M, qd)
        e = e + 0.5 * np.einsum("...i,ij,...j->...", q, K, q)
        i = x @ self.current_row
        return np.asarray(e + 0.5 * self.params.motor.armature_inductance_h * i**2)


@dataclass(frozen=True)
class DiscreteModel:
    """Exact zero-order-hold discretization ``x_{k+1} = Phi x_k + Gamma d_k``.

    Attributes
    ----------
    continuous : ContinuousModel
    dt_s : float
        Sample period [s].
    Phi : ndarray, shape (n, n)
    Gamma : ndarray, shape (n,)
    Gamma_hub_torque : ndarray, shape (n,)
        Exact response over one period to a unit hub torque held over it (``B_hub_torque``
        discretized with the same matrix exponential).
    """

    continuous: ContinuousModel
    dt_s: float
    Phi: FloatArray
    Gamma: FloatArray
    Gamma_hub_torque: FloatArray


def build_beam(params: PlantParams, config: ModelConfig) -> BeamModel:
    """Beam model (AMM or FEM) of a preset for a configuration; see :mod:`flexlink_sim.beam`."""
    link = params.link
    m_p = params.payload.tip_mass_kg if config.payload else 0.0
    J_p = params.payload.tip_inertia_kg_m2 if config.payload else 0.0
    J_h = params.hub_inertia_kg_m2
    b_h = params.hub.viscous_friction_nm_s_rad
    if config.model == "amm":
        return amm_model(
            config.n_modes,
            config.boundary,
            length_m=link.length_m,
            EI=link.EI,
            rho_A=link.rho_A,
            hub_inertia=J_h,
            tip_mass=m_p,
            tip_inertia=J_p,
            modal_zeta=params.damping.mode_zetas,
            hub_friction=b_h,
            root_compliance=link.root_compliance_rad_nm,
        )
    return fem_model(
        config.n_elements,
        config.boundary,
        length_m=link.length_m,
        EI=link.EI,
        rho_A=link.rho_A,
        hub_inertia=J_h,
        tip_mass=m_p,
        tip_inertia=J_p,
        modal_zeta=params.damping.mode_zetas,
        hub_friction=b_h,
        root_compliance=link.root_compliance_rad_nm,
    )


def build_continuous_model(
    params: PlantParams, config: ModelConfig | None = None
) -> ContinuousModel:
    """Assemble the continuous state-space model (eq. 3.39 AMM, 3.40 FEM).

    Parameters
    ----------
    params : PlantParams
        Validated preset.
    config : ModelConfig, optional
        Model selection; default ``ModelConfig()``.

    Returns
    -------
    ContinuousModel
    """
    config = config or ModelConfig()
    beam = build_beam(params, config)
    nd = beam.ndof
    motor = params.motor
    La, Ra = motor.armature_inductance_h, motor.armature_resistance_ohm
    tpa = motor.gear_efficiency * motor.gear_ratio * motor.torque_constant_nm_a
    kbn = motor.gear_ratio * motor.back_emf_constant_v_s_rad
    n_e = {"torque": 0, "voltage": 1, "current": 2}[config.drive]
    n = 2 * nd + n_e
    Minv = np.linalg.inv(beam.M)
    b = beam.torque_input
    a = beam.hub_angle_map
    A = np.zeros((n, n))
    B = np.zeros(n)
    B_tau = np.zeros(n)
    B_tau[nd : 2 * nd] = Minv @ b
    A[:nd, nd : 2 * nd] = np.eye(nd)
    A[nd : 2 * nd, :nd] = -Minv @ beam.K
    A[nd : 2 * nd, nd : 2 * nd] = -Minv @ beam.D
    kc = ki = 0.0
    ia = 2 * nd
    if config.drive == "torque":
        B[nd : 2 * nd] = Minv @ b
    else:
        A[nd : 2 * nd, ia] = Minv @ b * tpa
        A[ia, nd : 2 * nd] = -kbn * a / La
        if config.drive == "voltage":
            A[ia, ia] = -Ra / La
            B[ia] = 1.0 / La
        else:
            kc = 2.0 * math.pi * params.amplifier.bandwidth_hz * La
            ki = kc * Ra / La if params.amplifier.current_loop_integral else 0.0
            A[ia, ia] = -(kc + Ra) / La
            A[ia, ia + 1] = 1.0 / La
            B[ia] = kc / La
            A[ia + 1, ia] = -ki
            B[ia + 1] = ki
    names_q = beam.coordinate_names
    elec = {"torque": (), "voltage": ("i_a",), "current": ("i_a", "v_int")}[config.drive]
    state_names = (*names_q, *(f"{s}_dot" for s in names_q), *elec)

    def row(mech: FloatArray, rate: bool = False) -> FloatArray:
        r = np.zeros(n)
        if rate:
            r[nd : 2 * nd] = mech
        else:
            r[:nd] = mech
        return r

    current_row = np.zeros(n)
    if n_e:
        current_row[ia] = 1.0
    x_g = params.strain_gauge.position_m
    return ContinuousModel(
        params=params,
        config=config,
        beam=beam,
        A=A,
        B=B,
        B_hub_torque=B_tau,
        state_names=state_names,
        ndof=nd,
        hub_angle_row=row(a),
        hub_rate_row=row(a, rate=True),
        tip_deflection_row=row(beam.tip_deflection_map),
        tip_position_row=row(beam.tip_position_map),
        curvature_row=row(beam.curvature_map(x_g)),
        current_row=current_row,
        torque_per_amp=tpa,
        back_emf_v_s=kbn,
        current_loop_kc=kc,
        current_loop_ki=ki,
        tip_mass_kg=params.payload.tip_mass_kg if config.payload else 0.0,
        tip_inertia_kg_m2=params.payload.tip_inertia_kg_m2 if config.payload else 0.0,
    )


def discretize(model: ContinuousModel, dt_s: float) -> DiscreteModel:
    """Exact zero-order-hold discretization at the sample period.

    ``expm([[A, B, B_tau], [0, 0, 0], [0, 0, 0]] dt) = [[Phi, Gamma, Gamma_tau], [0, 1, 0],
    [0, 0, 1]]``: exact for a drive (and a hub torque) held constant over each period, stable for
    the stiff electrical pole (explicit Euler is not).

    Parameters
    ----------
    model : ContinuousModel
        The continuous model.
    dt_s : float
        Sample period [s], finite and > 0.

    Returns
    -------
    DiscreteModel
    """
    if not isinstance(dt_s, int | float) or not math.isfinite(dt_s) or dt_s <= 0.0:
        raise ModelError(f"dt_s must be a finite number > 0, got {dt_s!r}")
    n = model.n_states
    aug = np.zeros((n + 2, n + 2))
    aug[:n, :n] = model.A
    aug[:n, n] = model.B
    aug[:n, n + 1] = model.B_hub_torque
    E = expm(aug * float(dt_s))
    return DiscreteModel(
        continuous=model,
        dt_s=float(dt_s),
        Phi=E[:n, :n].copy(),
        Gamma=E[:n, n].copy(),
        Gamma_hub_torque=E[:n, n + 1].copy(),
    )
