"""The move tracker of the move_hub action: settling check, timeout, metrics = step_metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flexlink_control.metrics import step_metrics
from flexlink_control.move import (
    DEFAULT_TOLERANCE_FLOOR_RAD,
    SETTLE_HOLD_S,
    MoveTracker,
    resolve_goal,
)

COUNT = 2 * math.pi / 4096
L = 0.22


def _response(n: int, theta0: float, target: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A damped second-order step (wn 8 rad/s, zeta 0.5) plus a decaying tip vibration."""
    t = np.arange(n) * 1e-3
    wn, zeta = 8.0, 0.5
    wd = wn * math.sqrt(1 - zeta**2)
    s = 1 - np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    theta = theta0 + (target - theta0) * s
    y = 0.004 * np.exp(-4.0 * t) * np.sin(2 * np.pi * 9.0 * t)
    return t, theta, y


def test_goal_defaults_and_bad_values() -> None:
    g = resolve_goal(0.5, 0.0, 0.0, 0.1, resolution_rad=COUNT)
    assert g.tolerance_rad == pytest.approx(0.02 * 0.4)
    assert g.timeout_s == 10.0
    tiny = resolve_goal(0.1001, 0.0, 3.0, 0.1, resolution_rad=COUNT)
    assert tiny.tolerance_rad == DEFAULT_TOLERANCE_FLOOR_RAD  # what the arm holds, not 2e-6
    asked = resolve_goal(0.1001, 1e-6, 3.0, 0.1, resolution_rad=COUNT)
    assert asked.tolerance_rad == COUNT  # an asked tolerance: never finer than a count
    assert resolve_goal(0.2, 2e-3, 3.0, 0.1, resolution_rad=COUNT).tolerance_rad == 2e-3
    with pytest.raises(ValueError, match="target_angle_rad=nan"):
        resolve_goal(math.nan, 0.0, 0.0, 0.0, resolution_rad=COUNT)


def test_settles_after_the_hold_and_reports_step_metrics() -> None:
    t, theta, y = _response(4000, 0.1, 0.5)
    goal = resolve_goal(0.5, 0.0, 10.0, 0.1, resolution_rad=COUNT)
    tracker = MoveTracker(goal, L)
    states = []
    for a, b, c in zip(t, theta, y, strict=True):
        states.append(tracker.add(float(a), float(b), float(c)))
        if states[-1] != "moving":
            break  # the action ends the move here
    k = states.index("settled")
    tip = L * theta + y
    inside = (np.abs(theta - 0.5) <= goal.tolerance_rad) & (
        np.abs(tip - L * 0.5) <= goal.tolerance_rad * L
    )
    # the first sample from which it stays inside for the hold (computed independently)
    first = next(i for i in range(len(t)) if inside[i : i + round(SETTLE_HOLD_S / 1e-3) + 1].all())
    assert t[k] - t[first] == pytest.approx(SETTLE_HOLD_S, abs=1.5e-3)
    r = tracker.result(True, "settled")
    n = k + 1
    want_tip = step_metrics(t[:n], L * theta[:n] + y[:n], L * 0.5)
    want_hub = step_metrics(t[:n], theta[:n], 0.5)
    assert r.tip is not None and r.hub is not None
    assert r.tip.as_dict() == pytest.approx(want_tip.as_dict(), nan_ok=True)
    # settled = the tip in Table 4.1's 2 % band for the hold: its settling time is in the record
    assert 0 < r.tip.settling_time_s <= t[k] - SETTLE_HOLD_S + 1.5e-3
    assert r.hub.as_dict() == pytest.approx(want_hub.as_dict(), nan_ok=True)
    assert r.settled and r.final_hub_angle_rad == theta[k]
    assert r.elapsed_s == pytest.approx(t[k])


def test_times_out_and_a_zero_step_has_no_metrics() -> None:
    goal = resolve_goal(0.5, 0.001, 0.5, 0.0, resolution_rad=COUNT)
    tracker = MoveTracker(goal, L)
    states = [tracker.add(j * 1e-3, 0.2, 0.0) for j in range(600)]
    assert "settled" not in states and states[-1] == "timeout"
    assert states.index("timeout") == 500
    still = MoveTracker(resolve_goal(0.2, 0.0, 1.0, 0.2, resolution_rad=COUNT), L)
    for j in range(200):
        state = still.add(j * 1e-3, 0.2, 0.0)
    assert state == "settled"
    r = still.result(True, "settled")
    assert r.tip is None and r.hub is None


def test_a_move_to_where_the_hub_is_settles_despite_friction_and_count_hunting() -> None:
    # The launched graph's retried goal of issue 20: start at the target; the hub stuck 1.7e-4
    # rad off by friction and hunting by a count, the tip a few um: settled with the default
    # tolerance (it timed out "still moving" when 2 % of the zero step was one count).
    fine = 2 * math.pi / (4096 * 50)  # the motor-shaft encoder at the hub
    goal = resolve_goal(0.5, 0.0, 5.0, 0.49999, resolution_rad=fine)
    tracker = MoveTracker(goal, L)
    rng = np.random.default_rng(0)
    for j in range(400):
        theta = 0.5 - 1.7e-4 + fine * float(rng.integers(-1, 2))
        state = tracker.add(j * 1e-3, theta, 5e-6 * float(rng.standard_normal()))
        if state != "moving":
            break
    assert state == "settled"


def test_a_timeout_says_whether_the_hub_moved() -> None:
    goal = resolve_goal(0.5, 0.0, 2.0, 0.3, resolution_rad=COUNT)
    stuck = MoveTracker(goal, L)  # the amplifier disabled: the hub stays at the start
    states = [stuck.add(j * 1e-3, 0.3, 0.0) for j in range(2001)]
    assert states[-1] == "timeout"
    msg = stuck.timeout_message()
    assert msg.startswith("not settled within 2.0 s: the hub stood still at 0.30000 rad")
    assert "-0.20000 rad from the target" in msg and "amplifier" in msg
    swinging = MoveTracker(goal, L)  # a sustained oscillation about the target
    for j in range(2001):
        swinging.add(j * 1e-3, 0.5 + 0.05 * math.sin(2 * math.pi * 2.0 * j * 1e-3), 0.0)
    assert swinging.timeout_message() == "not settled within 2.0 s (still moving)"
