"""LQR design of the state-feedback gains on the project's own linearized model (Quanser's way).

Quanser designs the 2DSFL state feedback by continuous LQR on a lumped two-inertia model with
states ``x = (theta, alpha, theta_dot, alpha_dot)`` and the motor current [A] as input. This
module does the same on flexlink's model of a preset:

* the AMM model of the preset with ONE flexible mode (hub boundary, payload), the same
  :func:`flexlink_sim.model.build_continuous_model` the plant uses (``drive="torque"``), its
  torque column times ``N_r K_t`` [N m/A] so the input is the current: the 10 kHz current loop
  is taken as ideal (it makes the current, back EMF does not enter);
* the coordinates changed from the modal ``(q_0, q_1)`` to what the controller reads: the hub
  angle and ``alpha = y_sg / L`` with ``y_sg`` the strain-gauge deflection of eq. 3.41
  (``Plant.reading_rows``), so the gains apply to the law's own signals;
* ``control.lqr(A, B, diag(Q), R)``: ``i = -K x``, K in A/rad and A s/rad; the law's gains are
  ``K / 0.5 A/V`` (the amplifier's gain of the preset) in V/rad, V s/rad.

The second flexible mode, the filters, the sampling and the one-tick delay are not in the design
model: check the result with :mod:`flexlink_control.analysis` (``flexlink analyze``).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from flexlink_sim.model import ModelConfig
from flexlink_sim.params import PlantParams
from flexlink_sim.plant import Plant
from numpy.typing import NDArray

from flexlink_control.state_feedback import QUANSER_STAGE2_K
from flexlink_control.tip_feedback import ControlError

__all__ = ["QUANSER_STAGE2_K", "LqrDesign", "design_lqr", "lqr_model"]

FloatArray = NDArray[np.float64]

STATE_NAMES = ("theta", "alpha", "theta_dot", "alpha_dot")


@dataclass(frozen=True)
class LqrDesign:
    """Result of :func:`design_lqr`.

    Attributes
    ----------
    K_a : ndarray, shape (4,)
        ``i = -K_a x`` [A/rad, A/rad, A s/rad, A s/rad].
    K_v : ndarray, shape (4,)
        The law's gains ``k_theta, k_alpha, k_theta_dot, k_alpha_dot`` [V/rad, V s/rad].
    A, B : ndarray
        The 4-state design model (input current [A]).
    poles : ndarray of complex
        Continuous closed-loop poles of ``A - B K_a`` [1/s].
    open_loop_hz : float
        Flexible-mode frequency of the design model [Hz].
    q, r : tuple of float, float
        The weights used.
    amplifier_gain_a_v : float
    """

    K_a: FloatArray
    K_v: FloatArray
    A: FloatArray
    B: FloatArray
    poles: NDArray[np.complex128]
    open_loop_hz: float
    q: tuple[float, ...]
    r: float
    amplifier_gain_a_v: float


def lqr_model(params: PlantParams) -> tuple[FloatArray, FloatArray]:
    """Return the design model ``x_dot = A x + B i`` on (theta, alpha, theta_dot, alpha_dot).

    Returns
    -------
    A : ndarray, shape (4, 4)
    B : ndarray, shape (4,)
        Per ampere of motor current.
    """
    plant = Plant(params, ModelConfig(model="amm", n_modes=1, drive="torque"), hard_stops=False)
    m = plant.model
    R = plant.reading_rows  # (4, 2): rows q0, q1, q0_dot, q1_dot
    T = np.vstack([R[:2, 0], R[:2, 1] / plant.length_m])  # (theta, alpha) from (q0, q1)
    Tb = np.zeros((4, 4))
    Tb[:2, :2] = T
    Tb[2:, 2:] = T
    A = Tb @ m.A @ np.linalg.inv(Tb)
    B = Tb @ (m.B * m.torque_per_amp)
    return A, B


def design_lqr(params: PlantParams, q: tuple[float, ...], r: float) -> LqrDesign:
    """Continuous LQR ``min int x^T diag(q) x + r i^2 dt`` on :func:`lqr_model`.

    Parameters
    ----------
    params : PlantParams
        Preset.
    q : tuple of 4 floats
        Diagonal of Q on (theta, alpha, theta_dot, alpha_dot), >= 0.
    r : float
        Weight on the current command [1/A^2], > 0.
    """
    qv = tuple(float(v) for v in q)
    if len(qv) != 4 or not all(np.isfinite(qv)) or min(qv) < 0:
        raise ControlError(f"q must be 4 finite values >= 0, got {q!r}")
    if not np.isfinite(r) or r <= 0:
        raise ControlError(f"r must be a finite number > 0, got {r!r}")
    A, B = lqr_model(params)
    K, _S, poles = control.lqr(A, B.reshape(4, 1), np.diag(qv), np.array([[float(r)]]))
    K_a = np.asarray(K, dtype=float).reshape(4)
    gain = params.amplifier.current_gain_a_v
    flex = np.linalg.eigvals(A)
    open_hz = float(np.max(np.abs(flex)) / (2 * np.pi))
    return LqrDesign(
        K_a=K_a,
        K_v=K_a / gain,
        A=A,
        B=B,
        poles=np.asarray(poles),
        open_loop_hz=open_hz,
        q=qv,
        r=float(r),
        amplifier_gain_a_v=gain,
    )
