"""One commanded move of the hub in continuous mode: when it has settled, and its Table 4.1 metrics.

The controller's ``move_hub`` action (flexlink_msgs/action/MoveHub) feeds every answered tick's
measured hub angle ``theta`` [rad] (encoder) and tip deflection ``y(L, t)`` [m] (strain gauge,
eq. 3.41) into a :class:`MoveTracker`. A move has *settled* once both the hub angle and the
tip position ``p(L, t) = L theta + y`` have stayed within the band of the target (``tolerance_rad``
on the hub, ``L * tolerance_rad`` on the tip: Table 4.1's 2 % band with the default tolerance)
for :data:`SETTLE_HOLD_S`; it has *timed out* after ``timeout_s``. (The tip criterion was
``|y| / L <= tolerance`` before: up to twice the band on the tip, so a settled move could have no
Table 4.1 tip settling time within its record.) Its metrics are
:func:`flexlink_control.metrics.step_metrics` of the tip position ``p(L, t) = L theta + y``
(thesis eq. 3.1 at x = L) towards ``L theta_d`` and of the hub angle towards ``theta_d``, from
the move's first sample, exactly as ``flexlink report`` computes them from a bag. Pure Python and
numpy, no ROS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from flexlink_control.metrics import MetricsError, StepMetrics, step_metrics

__all__ = [
    "DEFAULT_TIMEOUT_S",
    "DEFAULT_TOLERANCE_FLOOR_RAD",
    "SETTLE_HOLD_S",
    "STALL_WINDOW_S",
    "MoveGoal",
    "MoveResult",
    "MoveTracker",
    "resolve_goal",
]

#: How long hub and tip must stay within the tolerance before a move counts as settled [s].
#: ASSUMED (the thesis defines settling only by the 2 % band of Table 4.1): 0.1 s, about one
#: period of the link's first flexible mode, so a tip swinging through the band does not count.
SETTLE_HOLD_S = 0.1

#: A goal's timeout when it gives none (``timeout_s <= 0``) [s].
DEFAULT_TIMEOUT_S = 10.0

#: A goal's tolerance when it gives none: this fraction of the step size [-] (Table 4.1's 2 %).
DEFAULT_BAND = 0.02

#: The least default tolerance [rad] (the controller's ``move_tolerance_floor_rad``).
#: ASSUMED: 3 mrad, the hub tolerance of the driver's own servo moves
#: (``flexlink_hardware.motion.MoveSettings.target_tolerance_rad``). 2 % of a small step (a
#: move to where the hub already is: a retried goal, a hold) came down to one encoder count
#: (3e-5 rad on the motor-shaft encoder), which the arm does not hold: Coulomb friction leaves
#: the hub ~1e-4 rad off with the rig gains, and such moves timed out "still moving" at the
#: target (issue 20). Steps above 0.15 rad keep their 2 % band.
DEFAULT_TOLERANCE_FLOOR_RAD = 3.0e-3

#: The last stretch of a timed-out move [s] over which a hub that moved less than the
#: tolerance, outside it, is reported as stalled, not as still moving.
STALL_WINDOW_S = 1.0


@dataclass(frozen=True)
class MoveGoal:
    """A move as the tracker runs it (units SI).

    Attributes
    ----------
    target_rad : float
        theta_d of the move [rad].
    tolerance_rad : float
        Settling tolerance on the hub angle [rad]; ``L`` times it on the tip position [m].
    timeout_s : float
        Give up after this long [s].
    start_angle_rad : float
        Hub angle when the move began [rad].
    """

    target_rad: float
    tolerance_rad: float
    timeout_s: float
    start_angle_rad: float


def resolve_goal(
    target_rad: float,
    tolerance_rad: float,
    timeout_s: float,
    start_angle_rad: float,
    *,
    resolution_rad: float,
    floor_rad: float = DEFAULT_TOLERANCE_FLOOR_RAD,
) -> MoveGoal:
    """Fill a goal's defaults: tolerance 2 % of the step (at least ``floor_rad``), timeout 10 s.

    ``resolution_rad`` is the encoder's count (2 pi / counts per revolution): a tolerance finer
    than the sensor can resolve could never be met on purpose, so any tolerance is raised to
    one count. ``floor_rad`` bounds the *default* tolerance only (a goal that names its own
    tolerance gets it): what the arm holds, see :data:`DEFAULT_TOLERANCE_FLOOR_RAD`.

    Raises
    ------
    ValueError
        When a value is not finite, naming it.
    """
    for name, value in (
        ("target_angle_rad", target_rad),
        ("tolerance_rad", tolerance_rad),
        ("timeout_s", timeout_s),
        ("start_angle_rad", start_angle_rad),
    ):
        if not math.isfinite(value):
            raise ValueError(f"{name}={value!r} is not a finite number")
    if tolerance_rad > 0:
        tol = tolerance_rad
    else:
        tol = max(DEFAULT_BAND * abs(target_rad - start_angle_rad), floor_rad)
    tol = max(tol, resolution_rad)
    timeout = timeout_s if timeout_s > 0 else DEFAULT_TIMEOUT_S
    return MoveGoal(float(target_rad), float(tol), float(timeout), float(start_angle_rad))


@dataclass
class MoveResult:
    """The end of a move: whether it settled, and the Table 4.1 metrics of tip and hub.

    ``tip``/``hub`` are None when the step was too small to measure (less than ``tolerance``)
    or had fewer than two samples.
    """

    settled: bool
    message: str
    elapsed_s: float
    final_hub_angle_rad: float
    final_tip_deflection_m: float
    tip: StepMetrics | None = None
    hub: StepMetrics | None = None


@dataclass
class MoveTracker:
    """Samples of one move and its settling check; see the module docstring.

    Parameters
    ----------
    goal : MoveGoal
        The resolved goal.
    link_length_m : float
        L [m], for the tip position ``L theta + y``.
    hold_s : float, optional
        Time within tolerance that counts as settled [s] (default :data:`SETTLE_HOLD_S`).
    """

    goal: MoveGoal
    link_length_m: float
    hold_s: float = SETTLE_HOLD_S
    _t: list[float] = field(default_factory=list)
    _theta: list[float] = field(default_factory=list)
    _y: list[float] = field(default_factory=list)
    _inside_since: float | None = None

    def add(
        self, t_s: float, theta_rad: float, y_m: float
    ) -> Literal["moving", "settled", "timeout"]:
        """Add one tick's readings (time [s], angle [rad], tip deflection [m]); return the state.

        ``settled`` once hub and tip position have been within the band for ``hold_s``, ``timeout``
        once ``timeout_s`` has passed since the first sample, else ``moving``.
        """
        if self._t and t_s <= self._t[-1]:
            return "moving"  # a repeated or reordered tick: its time is already covered
        self._t.append(t_s)
        self._theta.append(theta_rad)
        self._y.append(y_m)
        tol = self.goal.tolerance_rad
        length = self.link_length_m
        inside = (
            abs(theta_rad - self.goal.target_rad) <= tol
            and abs(length * theta_rad + y_m - length * self.goal.target_rad) <= tol * length
        )
        if not inside:
            self._inside_since = None
        elif self._inside_since is None:
            self._inside_since = t_s
        if self._inside_since is not None and t_s - self._inside_since >= self.hold_s:
            return "settled"
        if t_s - self._t[0] >= self.goal.timeout_s:
            return "timeout"
        return "moving"

    def timeout_message(self) -> str:
        """Why a timed-out move did not settle: still moving, or stalled off the target.

        Stalled: over the last :data:`STALL_WINDOW_S` the hub moved less than the tolerance
        while outside it (an amplifier that is disabled or latched a fault, or friction).
        """
        head = f"not settled within {self.goal.timeout_s} s"
        t = np.asarray(self._t)
        recent = np.asarray(self._theta)[t >= t[-1] - STALL_WINDOW_S] if t.size else t
        tol = self.goal.tolerance_rad
        if recent.size >= 2 and float(np.ptp(recent)) < tol:
            off = float(recent[-1]) - self.goal.target_rad
            if abs(off) > tol:
                return (
                    f"{head}: the hub stood still at {recent[-1]:.5f} rad, {off:+.5f} rad from "
                    f"the target (tolerance {tol:.3g} rad) for the last {STALL_WINDOW_S} s: is "
                    "the amplifier enabled and without a latched fault (its diagnostics)?"
                )
            return f"{head}: the hub is within the tolerance, the tip deflection is not"
        return f"{head} (still moving)"

    @property
    def elapsed_s(self) -> float:
        """Time from the first sample to the newest [s] (0 before two samples)."""
        return self._t[-1] - self._t[0] if self._t else 0.0

    def result(self, settled: bool, message: str) -> MoveResult:
        """Return the move's result with its metrics (None when the step cannot be measured)."""
        theta = self._theta[-1] if self._theta else math.nan
        y = self._y[-1] if self._y else math.nan
        out = MoveResult(settled, message, self.elapsed_s, theta, y)
        if len(self._t) < 2:
            return out
        t = np.asarray(self._t)
        th = np.asarray(self._theta)
        tip = self.link_length_m * th + np.asarray(self._y)
        target = self.goal.target_rad
        if abs(target - th[0]) < self.goal.tolerance_rad:
            return out  # a step smaller than the tolerance has no rise or settling to speak of
        try:
            out.tip = step_metrics(t, tip, self.link_length_m * target)
            out.hub = step_metrics(t, th, target)
        except MetricsError:
            out.tip = out.hub = None
        return out
