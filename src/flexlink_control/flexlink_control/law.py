"""What every control law of the controller node offers: the step interface and its linear map.

A law (:class:`~flexlink_control.tip_feedback.TipFeedbackController`,
:class:`~flexlink_control.state_feedback.StateFeedbackController`) is a batch-first discrete
system driven once per tick by the readings of that tick, the encoder angle theta [rad] and the
strain-gauge tip deflection y(L) [m] (eq. 3.41), and the setpoint theta_d [rad]; its output is
the command voltage u [V], clipped to ``+-output_limit_v``. Apart from the clip it is linear:
:meth:`Controller.linear_model` gives its exact one-tick map for one arm of the batch,

``c_{k+1} = A c_k + B w_k``, ``u_k = C c_k + D w_k``, ``w_k = [theta_k, y_k, theta_d]``,

with the internal state ``c`` laid out as :meth:`Controller.state` returns it. The linear
analysis (:mod:`flexlink_control.analysis`) composes it with the plant's ZOH matrices.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ["LAWS", "READING_INPUTS", "Controller", "LinearController", "make_controller"]

FloatArray = NDArray[np.float64]

#: Inputs ``w`` of :class:`LinearController`, in order.
READING_INPUTS = ("hub_angle_rad", "tip_deflection_m", "setpoint_rad")


@dataclass(frozen=True)
class LinearController:
    """Exact one-tick linear map of a control law (one arm), without the output clip.

    Attributes
    ----------
    A : ndarray, shape (nc, nc)
    B : ndarray, shape (nc, 3)
        Columns: theta [rad], y(L) [m], theta_d [rad] (:data:`READING_INPUTS`).
    C : ndarray, shape (nc,)
        Output row: u [V] from the state.
    D : ndarray, shape (3,)
        Direct feedthrough of the inputs to u [V/rad, V/m, V/rad].
    state_names : tuple of str, length nc
    """

    A: FloatArray
    B: FloatArray
    C: FloatArray
    D: FloatArray
    state_names: tuple[str, ...]

    @property
    def n_states(self) -> int:
        """Number of internal states nc."""
        return len(self.state_names)


class Controller(Protocol):
    """The interface the offline episode, the batch tuner, the node and the analysis use."""

    batch: int
    dt_s: float
    output_limit_v: float

    def reset(
        self, hub_angle_rad: float | FloatArray = 0.0, tip_deflection_m: float | FloatArray = 0.0
    ) -> None:
        """Put the filters at rest on the given readings."""

    def step(
        self, hub_angle_rad: FloatArray, tip_deflection_m: FloatArray, setpoint_rad: FloatArray
    ) -> FloatArray:
        """Return the command u [V], shape (B,), of a checked step of the batch."""
        ...

    def step_readings(
        self, hub_angle_rad: FloatArray, tip_deflection_m: FloatArray, setpoint_rad: FloatArray
    ) -> FloatArray:
        """Return the command of a lean step (hot path; same arithmetic as :meth:`step`)."""
        ...

    def step_one(self, hub_angle_rad: float, tip_deflection_m: float, setpoint_rad: float) -> float:
        """Return the command of one arm (B = 1) on floats: the controller node's hot path."""
        ...

    def state(self, index: int = 0) -> FloatArray:
        """Return the internal state of arm ``index`` (the layout of :meth:`linear_model`)."""
        ...

    def set_state(self, state: FloatArray, index: int = 0) -> None:
        """Overwrite the internal state of arm ``index`` (layout of :meth:`linear_model`)."""

    def linear_model(self, index: int = 0) -> LinearController:
        """Return the exact linear one-tick map of arm ``index`` (no clip)."""
        ...


#: Values of the controller node's ``law`` parameter.
LAWS = ("tip_feedback", "state_feedback")


def make_controller(
    values: Mapping[str, Any], *, dt_s: float, length_m: float, batch: int = 1
) -> Controller:
    """Build the law a set of controller parameters selects (the node's and a gains file's names).

    Parameters
    ----------
    values : mapping
        Controller node parameters: ``law`` (default ``tip_feedback``), then for
        ``tip_feedback`` ``kp``, ``kd``, ``kf``, ``derivative_cutoff_hz``; for
        ``state_feedback`` ``k_theta``, ``k_alpha``, ``k_theta_dot``, ``k_alpha_dot``,
        ``alpha_filter_hz``, ``alpha_filter_zeta``, ``rate_filter_hz``, ``rate_filter_zeta``;
        and ``output_limit_v`` for both. Gains may be arrays of shape (B,).
    dt_s : float
        Sample period [s].
    length_m : float
        Link length L [m] (state feedback: ``alpha = y(L) / L``).
    batch : int
        Number of arms ``B``.

    Raises
    ------
    ControlError
        Unknown law or a missing parameter (named).
    """
    from flexlink_control.state_feedback import (  # noqa: PLC0415 (they import this module)
        StateFeedbackController,
        StateFeedbackGains,
    )
    from flexlink_control.tip_feedback import (  # noqa: PLC0415
        ControlError,
        TipFeedbackController,
        TipFeedbackGains,
    )

    law = str(values.get("law", "tip_feedback"))

    def need(name: str) -> Any:
        if name not in values:
            raise ControlError(f"controller law {law!r} needs parameter {name!r}")
        return values[name]

    if law == "tip_feedback":
        return TipFeedbackController(
            TipFeedbackGains(need("kp"), need("kd"), need("kf")),
            dt_s=dt_s,
            derivative_cutoff_hz=float(need("derivative_cutoff_hz")),
            output_limit_v=float(need("output_limit_v")),
            batch=batch,
        )
    if law == "state_feedback":
        return StateFeedbackController(
            StateFeedbackGains(
                need("k_theta"), need("k_alpha"), need("k_theta_dot"), need("k_alpha_dot")
            ),
            length_m,
            dt_s,
            alpha_filter_hz=float(need("alpha_filter_hz")),
            alpha_filter_zeta=float(need("alpha_filter_zeta")),
            rate_filter_hz=float(need("rate_filter_hz")),
            rate_filter_zeta=float(need("rate_filter_zeta")),
            output_limit_v=float(need("output_limit_v")),
            batch=batch,
        )
    raise ControlError(f"law must be one of {', '.join(LAWS)}, got {law!r}")
