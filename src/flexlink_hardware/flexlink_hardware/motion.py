"""The driver's own hub moves: homing on the low limit switch, and the reset move.

Reset on the real arm means "home and wait still". Both are pure state machines stepped once per
control period on the latest :class:`Reading`.

The servo is a hub PD in amplifier-command volts, ``u = kp (r - theta) - kd theta_dot``, with a
reference ``r`` ramped at ``speed_rad_s`` and ``theta_dot`` from the encoder difference through a
first-order filter. It is collocated (hub angle to hub torque), hence stable for any positive
gains on the flexible arm; its gains are not the thesis' tip controller (eq. 4.1), which only runs
in episodes.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from flexlink_hardware.driver_core import DriverError, Reading

__all__ = ["HubMove", "LimitHoming", "MoveSettings"]


@dataclass(frozen=True)
class MoveSettings:
    """Gains and thresholds of the driver's hub moves (SI units)."""

    kp_v_rad: float = 10.0
    kd_v_s_rad: float = 2.0
    speed_rad_s: float = 0.5
    rate_filter_s: float = 0.01
    max_command_v: float = 5.0
    settle_window_s: float = 0.3
    #: how far the hub may move over the settle window and still be still, and how near the
    #: target it must end [rad]: 1.5e-3 rad is one count of a 4096-count encoder at the hub,
    #: the criterion this driver had when the presets put the encoder there; the motor-shaft
    #: encoder resolves 50-100x finer, so the criterion is an angle, not a count (a servo of
    #: kp 10 V/rad does not hold the hub within one 3e-5 rad count)
    still_rad: float = 1.5e-3
    target_tolerance_rad: float = 3.0e-3
    still_deflection_m: float = 5e-4
    timeout_s: float = 30.0


class HubMove:
    """Move the hub to ``target_rad`` along a ramp, then wait until the arm is still.

    Still means: over the last ``settle_window_s`` the encoder moved at most ``still_rad`` (or
    one count, when a count is coarser), the hub is within ``target_tolerance_rad`` (or two
    counts) of the target and the tip deflection stayed within ``still_deflection_m`` of zero
    and of itself.

    Parameters
    ----------
    start_rad, target_rad : float
        Hub angle at the start and at the end [rad].
    settings : MoveSettings
        Gains and thresholds.
    dt_s : float
        Control period [s].
    rad_per_count : float
        Encoder resolution [rad].
    """

    def __init__(
        self,
        start_rad: float,
        target_rad: float,
        settings: MoveSettings,
        dt_s: float,
        rad_per_count: float,
    ) -> None:
        if not (math.isfinite(start_rad) and math.isfinite(target_rad)):
            raise ValueError(f"move from {start_rad!r} to {target_rad!r} rad: not finite")
        self.target_rad = target_rad
        self.settings = settings
        self.dt_s = dt_s
        self.rad_per_count = rad_per_count
        self.ref_rad = start_rad
        self.done = False
        self.elapsed_s = 0.0
        self._rate = 0.0
        self._last_angle: float | None = None
        n = max(1, round(settings.settle_window_s / dt_s))
        self._counts: deque[int] = deque(maxlen=n)
        self._deflection: deque[float] = deque(maxlen=n)

    def _servo(self, reading: Reading) -> float:
        s = self.settings
        if self._last_angle is not None:
            raw = (reading.angle_rad - self._last_angle) / self.dt_s
            a = self.dt_s / (s.rate_filter_s + self.dt_s)
            self._rate += a * (raw - self._rate)
        self._last_angle = reading.angle_rad
        u = s.kp_v_rad * (self.ref_rad - reading.angle_rad) - s.kd_v_s_rad * self._rate
        return max(-s.max_command_v, min(s.max_command_v, u))

    def step(self, reading: Reading) -> float:
        """Advance one period on ``reading``; return the amplifier command [V].

        Raises
        ------
        DriverError
            When the move has not ended within ``timeout_s``.
        """
        s = self.settings
        self.elapsed_s += self.dt_s
        if self.elapsed_s > s.timeout_s:
            raise DriverError(
                f"hub move to {self.target_rad:.4f} rad did not settle within {s.timeout_s} s "
                f"(hub at {reading.angle_rad:.4f} rad, tip deflection "
                f"{reading.tip_deflection_m:.2e} m)"
            )
        step = s.speed_rad_s * self.dt_s
        delta = self.target_rad - self.ref_rad
        self.ref_rad += max(-step, min(step, delta))
        u = self._servo(reading)
        if self.ref_rad == self.target_rad:
            self._counts.append(reading.counts)
            self._deflection.append(reading.tip_deflection_m)
            full = len(self._counts) == self._counts.maxlen
            if full:
                counts_span = max(self._counts) - min(self._counts)
                dmax = max(abs(d) for d in self._deflection)
                dspan = max(self._deflection) - min(self._deflection)
                tol = max(s.target_tolerance_rad, 2.0 * self.rad_per_count)
                on_target = abs(reading.angle_rad - self.target_rad) <= tol
                still = counts_span * self.rad_per_count <= max(s.still_rad, self.rad_per_count)
                self.done = (
                    on_target
                    and still
                    and dmax <= s.still_deflection_m
                    and dspan <= s.still_deflection_m
                )
        return u


class LimitHoming:
    """Find the encoder zero: creep towards the low limit switch, load the counter there.

    Phase ``seek``: the reference ramps down from the start angle at ``speed_rad_s`` until the
    low limit line is active; the hub is then at ``limit_low_rad`` and the caller loads the
    encoder with that angle (:attr:`found` turns True once; see the driver). Phase ``return``: a
    :class:`HubMove` back to ``home_rad`` that ends when the arm is still.

    Parameters
    ----------
    start_rad : float
        Hub angle as read at the start (encoder zero still unknown) [rad].
    limit_low_rad, limit_high_rad : float
        Hub angles of the switches [rad]; the seek gives up after travelling their distance plus
        10 %.
    home_rad : float
        Where to leave the hub [rad].
    """

    def __init__(
        self,
        start_rad: float,
        *,
        limit_low_rad: float,
        limit_high_rad: float,
        home_rad: float,
        settings: MoveSettings,
        dt_s: float,
        rad_per_count: float,
    ) -> None:
        self.settings = settings
        self.dt_s = dt_s
        self.rad_per_count = rad_per_count
        self.limit_low_rad = limit_low_rad
        self.home_rad = home_rad
        self.phase = "seek"
        self.found = False
        self.done = False
        self.travel_rad = 1.1 * (limit_high_rad - limit_low_rad)
        self._seek = HubMove(start_rad, start_rad - self.travel_rad, settings, dt_s, rad_per_count)
        self._return: HubMove | None = None

    def step(self, reading: Reading) -> float:
        """Advance one period; return the amplifier command [V].

        After the step that sets :attr:`found`, the caller must load the encoder with
        ``limit_low_rad`` before the next reading.

        Raises
        ------
        DriverError
            When the switch is not found, or the high switch trips during the seek.
        """
        if self.phase == "seek":
            if reading.limit_high:
                raise DriverError("homing: the high limit switch tripped while seeking the low one")
            if reading.limit_low:
                self.found = True
                self.phase = "return"
                self._return = HubMove(
                    self.limit_low_rad, self.home_rad, self.settings, self.dt_s, self.rad_per_count
                )
                return 0.0
            u = self._seek.step(reading)
            if self._seek.ref_rad == self._seek.target_rad:
                raise DriverError(
                    "homing: the low limit switch did not trip after travelling "
                    f"{self.travel_rad:.3f} rad; check its wiring"
                )
            return u
        if self._return is None:  # pragma: no cover - phase and move are set together
            raise DriverError("homing: internal state lost")
        u = self._return.step(reading)
        self.done = self._return.done
        return u
