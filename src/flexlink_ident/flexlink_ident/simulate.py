"""Simulate a record's outputs with the flexlink_sim plant (the model the plant node runs).

:func:`simulate_record` steps :class:`flexlink_sim.plant.Plant` (exact ZOH, voltage compliance,
hard stops at the preset's limit switches) through the record's input from rest at the first
measured hub angle and returns what the sensors would read without their quantization and
noise: the hub angle and the eq. 3.41 tip deflection computed from the root strain
(:attr:`flexlink_sim.plant.Plant.reading_rows`, the linear part of :meth:`Plant.sense`), so a
fit compares the model with the measurement through the same sensor chain. Leaving the
quantization out keeps the fit's residual smooth in the parameters (the encoder's and ADC's
steps are far smaller than the signals a fit uses); only the mean of a ``floor`` encoder,
half a count below the angle, is kept.

The states come from the plant's own ZOH recursion ``x_{k+1} = Phi x_k + Gamma d_k`` evaluated
block-wise (exact up to rounding, ~10x faster than a Python loop) when the record never reaches
the plant's nonlinear parts (hard stops, voltage compliance), else from :meth:`Plant.step`
tick by tick.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PlantParams
from flexlink_sim.plant import Plant
from numpy.typing import NDArray

__all__ = ["ModelChoice", "SimulatedOutputs", "model_config", "simulate_record"]

FloatArray = NDArray[np.float64]

_BLOCK = 64


def _stepped_states(plant: Plant, x0: FloatArray, u: FloatArray) -> FloatArray:
    """States ``x_0 .. x_{T-1}`` by :meth:`Plant.step`, tick by tick; shape (T, n)."""
    states = np.empty((u.size, plant.n_states))
    x = x0
    step = plant.step
    for k in range(u.size):
        states[k] = x[0]
        x = step(x, u[k : k + 1])
    return states


def _linear_states(plant: Plant, x0: FloatArray, u: FloatArray) -> FloatArray:
    """Return the states of the plant's own ZOH recursion ``x_{k+1} = Phi x_k + Gamma u_k``.

    Evaluated block-wise: within a block of ``N`` samples
    ``x_{k0+j} = Phi^j x_{k0} + sum_{i<j} Phi^(j-1-i) Gamma u_{k0+i}``. Exact up to rounding
    for a record that never reaches the plant's nonlinear parts (:func:`_stays_linear`).
    """
    Phi, Gamma = plant.discrete.Phi, plant.discrete.Gamma
    n, T = plant.n_states, u.size
    N = min(_BLOCK, max(T, 1))
    powers = np.empty((N + 1, n, n))
    powers[0] = np.eye(n)
    for j in range(1, N + 1):
        powers[j] = Phi @ powers[j - 1]
    # H[j, i] = Phi^(j-1-i) Gamma for i < j (response at j of an input at i), shape (N, N, n)
    pg = powers[:N] @ Gamma  # (N, n): Phi^m Gamma
    H = np.zeros((N, N, n))
    for j in range(1, N):
        H[j, :j] = pg[j - 1 :: -1][:j]
    states = np.empty((T, n))
    x = np.asarray(x0, dtype=np.float64)
    PN, GN = powers[N], pg[::-1]  # x_{k0+N} = Phi^N x + sum_i Phi^(N-1-i) Gamma u_i
    for k0 in range(0, T, N):
        ub = u[k0 : k0 + N]
        m = ub.size
        states[k0 : k0 + m] = powers[:m] @ x + np.einsum("jik,i->jk", H[:m, :m], ub)
        x = (PN @ x + GN.T @ ub) if m == N else states[k0 + m - 1]
    return states


def _stays_linear(plant: Plant, states: FloatArray, u: FloatArray) -> bool:
    """Whether :meth:`Plant.step` would have applied no nonlinear part along ``states``.

    The hub stays strictly inside the hard stops, (current drive) the voltage compliance never
    clips: ``|u_k + K_b N_r theta_dot_k / R_a| <= V_max / R_a``, and the preset has no Coulomb
    hub friction (a ``hub.coulomb_friction_nm`` field, when flexlink_sim has one, above 0).
    """
    m = plant.model
    p = plant.params
    if getattr(p.hub, "coulomb_friction_nm", 0.0) > 0.0:  # a stick/slip rule in Plant.step
        return False
    theta = states @ m.hub_angle_row
    if plant.hard_stops and (
        np.any(theta >= p.limits.high_rad) or np.any(theta <= p.limits.low_rad)
    ):
        return False
    if plant.config.drive == "current":
        ra = p.motor.armature_resistance_ohm
        emf = (states @ m.hub_rate_row) * (m.back_emf_v_s / ra)
        if np.any(np.abs(u + emf) > p.amplifier.max_voltage_v / ra):
            return False
    return True


@dataclass(frozen=True)
class ModelChoice:
    """Beam model used by a fit: ``amm`` with ``n_modes`` or ``fem`` with ``n_elements``."""

    model: str = "amm"
    n_modes: int = 2
    n_elements: int = 1


@dataclass(frozen=True)
class SimulatedOutputs:
    """Model outputs at ``t_k``; shape ``(T,)``: hub angle [rad], eq. 3.41 deflection [m]."""

    hub_angle_rad: FloatArray
    tip_deflection_m: FloatArray


def model_config(choice: ModelChoice, drive: str) -> ModelConfig:
    """Return the flexlink_sim configuration of a fit (hub boundary, payload, the drive)."""
    return ModelConfig(
        model=choice.model,  # type: ignore[arg-type]
        n_modes=choice.n_modes,
        n_elements=choice.n_elements,
        boundary="hub",
        payload=True,
        drive=drive,  # type: ignore[arg-type]
    )


def simulate_record(
    params: PlantParams,
    choice: ModelChoice,
    drive: str,
    input_: FloatArray,
    dt_s: float,
    *,
    initial_hub_angle_rad: float = 0.0,
) -> SimulatedOutputs:
    """Step the plant through ``input_`` (held over each period) and return its outputs.

    Parameters
    ----------
    params : PlantParams
        Preset (possibly with fitted values written in).
    choice : ModelChoice
        Beam model.
    drive : {"current", "voltage"}
        The record's input kind.
    input_ : ndarray, shape (T,)
        Input held over ``[t_k, t_k+1)`` [A or V].
    dt_s : float
        Sample period [s].
    initial_hub_angle_rad : float
        Start at rest, undeflected, at this angle [rad] (clipped into the limits).

    Returns
    -------
    SimulatedOutputs
    """
    plant = Plant(params, model_config(choice, drive), dt_s=dt_s, batch=1, hard_stops=True)
    lim = params.limits
    theta0 = min(max(float(initial_hub_angle_rad), lim.low_rad), lim.high_rad)
    x0 = plant.initial_state(theta0)
    u = np.ascontiguousarray(input_, dtype=np.float64)
    states = _linear_states(plant, x0[0], u)
    if not _stays_linear(plant, states, u):
        states = _stepped_states(plant, x0, u)
    readings = states @ plant.reading_rows  # encoder angle, eq. 3.41 deflection (unquantized)
    theta = readings[:, 0]
    enc = params.encoder
    if enc.quantization == "floor":  # the counter's mean reading is half a count low
        theta = theta - 0.5 * enc.resolution_rad
    y = readings[:, 1]
    return SimulatedOutputs(hub_angle_rad=np.asarray(theta), tip_deflection_m=np.asarray(y))
