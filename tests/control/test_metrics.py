"""Step metrics against closed-form first- and second-order step responses."""

from __future__ import annotations

import numpy as np
import pytest
from flexlink_control.metrics import MetricsError, step_metrics
from numpy.testing import assert_allclose
from scipy.optimize import brentq


def first_order(t, tau, gain=1.0):
    return gain * (1.0 - np.exp(-t / tau))


def second_order(t, zeta, wn):
    wd = wn * np.sqrt(1 - zeta**2)
    phi = np.arccos(zeta)
    return 1.0 - np.exp(-zeta * wn * t) / np.sqrt(1 - zeta**2) * np.sin(wd * t + phi)


@pytest.mark.parametrize("tau", [0.05, 0.2, 0.7])
def test_first_order_closed_forms(tau: float) -> None:
    t = np.linspace(0.0, 12 * tau, 200_001)
    m = step_metrics(t, first_order(t, tau), 1.0)
    # 10 %: t = tau ln(10/9); 90 %: tau ln 10  -> rise = tau ln 9; 2 % band: tau ln 50
    assert_allclose(m.rise_time_s, tau * np.log(9.0), rtol=1e-6)
    assert_allclose(m.settling_time_s, tau * np.log(50.0), rtol=1e-6)
    assert m.overshoot_pct == 0.0
    assert np.isnan(m.peak_time_s)
    assert_allclose(m.steady_state_error, np.exp(-12), atol=1e-4)


def test_first_order_steady_state_error_and_scaling() -> None:
    t = np.linspace(0.0, 3.0, 30_001)
    y = first_order(t, 0.1, gain=0.9 * 0.11)  # settles at 90 % of a 0.11 m target
    m = step_metrics(t, y, 0.11)
    assert_allclose(m.steady_state_error, 0.011, rtol=1e-6)
    assert np.isnan(m.settling_time_s)  # never inside the 2 % band of the target


@pytest.mark.parametrize(("zeta", "wn"), [(0.2, 10.0), (0.5, 4.0), (0.7, 25.0)])
def test_second_order_closed_forms(zeta: float, wn: float) -> None:
    wd = wn * np.sqrt(1 - zeta**2)
    t = np.linspace(0.0, 12.0 / (zeta * wn), 400_001)
    y = second_order(t, zeta, wn)
    m = step_metrics(t, y, 1.0)
    assert_allclose(m.overshoot_pct, 100 * np.exp(-zeta * np.pi / np.sqrt(1 - zeta**2)), rtol=1e-6)
    assert_allclose(m.peak_time_s, np.pi / wd, rtol=1e-4)
    t10 = brentq(lambda s: second_order(s, zeta, wn) - 0.1, 0.0, np.pi / wd)
    t90 = brentq(lambda s: second_order(s, zeta, wn) - 0.9, 0.0, np.pi / wd)
    assert_allclose(m.rise_time_s, t90 - t10, rtol=1e-5)
    # last band crossing: scan the closed form on a much finer grid, then root-find
    fine = np.linspace(0, t[-1], 2_000_001)
    out = np.flatnonzero(np.abs(second_order(fine, zeta, wn) - 1) > 0.02)
    k = out[-1]
    sign = np.sign(second_order(fine[k], zeta, wn) - 1)
    ts = brentq(lambda s: second_order(s, zeta, wn) - 1 - sign * 0.02, fine[k], fine[k + 1])
    assert_allclose(m.settling_time_s, ts, rtol=1e-5)
    assert_allclose(m.final_value, 1.0, atol=1e-4)


def test_negative_step_and_undershoot() -> None:
    t = np.linspace(0.0, 5.0, 50_001)
    y = 1.0 - second_order(t, 0.4, 5.0)  # from 1 down to 0
    m = step_metrics(t, y, 0.0)
    assert_allclose(m.overshoot_pct, 100 * np.exp(-0.4 * np.pi / np.sqrt(1 - 0.16)), rtol=1e-6)
    # non-minimum-phase-like dip first: rise is measured from the first 10 % crossing
    t2 = np.linspace(0, 2, 20_001)
    dip = -0.3 * np.sin(np.pi * t2 / 0.2) * (t2 < 0.2)
    ramp = first_order(np.clip(t2 - 0.2, 0, None), 0.1)
    m2 = step_metrics(t2, dip + ramp, 1.0)
    assert_allclose(m2.undershoot_pct, 30.0, rtol=1e-4)
    assert_allclose(m2.rise_time_s, 0.1 * np.log(9.0), rtol=1e-4)


def test_bad_input_is_named() -> None:
    t = np.linspace(0, 1, 11)
    with pytest.raises(MetricsError, match="index 3"):
        y = np.ones(11)
        y[3] = np.nan
        step_metrics(t, y, 2.0)
    with pytest.raises(MetricsError, match="zero size"):
        step_metrics(t, np.zeros(11), 0.0)
    with pytest.raises(MetricsError, match="equal length"):
        step_metrics(t, np.zeros(10), 1.0)
    with pytest.raises(MetricsError, match="increasing"):
        step_metrics(t[::-1], np.zeros(11), 1.0)
