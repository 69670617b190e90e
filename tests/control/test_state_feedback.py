"""The state-feedback law (Quanser 2DSFL): filters' frequency response, the law, batch and reset."""

from __future__ import annotations

import math

import numpy as np
import pytest
from flexlink_control.law import make_controller
from flexlink_control.state_feedback import (
    SecondOrderFilter,
    StateFeedbackController,
    StateFeedbackGains,
)
from flexlink_control.tip_feedback import ControlError

DT = 1e-3


def _response(filt: SecondOrderFilter, f_hz: float, seconds: float) -> tuple[complex, complex]:
    """Steady-state complex gains (value, rate) of the filter at f_hz, by least squares.

    The filter is stepped tick by tick on sin(w t); the last 40 % of the samples, after the
    transient has decayed by more than e^-20, are fitted with a sin + cos pair (exact for a
    linear filter in steady state up to rounding, ~1e-12).
    """
    n = round(seconds / DT)
    t = np.arange(n) * DT
    w = 2 * math.pi * f_hz
    v = np.sin(w * t)
    filt.reset(np.zeros(1))
    out = np.zeros((n, 2))
    for k in range(n):
        a, b = filt.step(v[k : k + 1])
        out[k] = a[0], b[0]
    tail = slice(int(0.6 * n), n)
    basis = np.column_stack([np.sin(w * t[tail]), np.cos(w * t[tail])])
    gains = []
    for col in (0, 1):
        (s, c), *_ = np.linalg.lstsq(basis, out[tail, col], rcond=None)
        gains.append(complex(s, c))  # s sin + c cos = Re((s + j c) e^{jwt}) up to phase sign
    return gains[0], gains[1]


@pytest.mark.parametrize(("f_c", "zeta"), [(2.0, 0.9), (40.0, 0.9), (10.0, 0.3)])
def test_filter_has_the_stated_cutoff_and_damping(f_c: float, zeta: float) -> None:
    # Transients decay like exp(-zeta w t): run long enough for e^-20 before the fitted tail.
    seconds = max(1.0, 20.0 / (zeta * 2 * math.pi * f_c) / 0.6)
    value, rate = _response(SecondOrderFilter(f_c, zeta, DT), f_c, seconds)
    # A second-order low-pass at its natural frequency: gain 1 / (2 zeta), phase -90 deg.
    assert abs(value) == pytest.approx(1 / (2 * zeta), rel=1e-9)
    assert math.degrees(math.atan2(value.imag, value.real)) == pytest.approx(-90.0, abs=1e-7)
    # Its derivative: phase 0, gain w_T / (2 zeta) with Tustin's w_T = (2/T) tan(w T / 2).
    w_t = (2 / DT) * math.tan(math.pi * f_c * DT)
    assert abs(rate) == pytest.approx(w_t / (2 * zeta), rel=1e-9)
    assert math.degrees(math.atan2(rate.imag, rate.real)) == pytest.approx(0.0, abs=1e-7)


def test_filter_passes_dc_and_reads_a_ramp_as_its_slope() -> None:
    f = SecondOrderFilter(40.0, 0.9, DT)
    value, rate = _response(f, 0.05, 60.0)  # 0.05 Hz << 40 Hz
    assert abs(value) == pytest.approx(1.0, abs=1e-5)
    assert abs(rate) == pytest.approx(2 * math.pi * 0.05, rel=1e-4)
    f.reset(np.array([0.0]))
    for k in range(2000):  # a ramp of slope 0.7 rad/s
        _, r = f.step(np.array([0.7 * k * DT]))
    assert r[0] == pytest.approx(0.7, rel=1e-9)


def test_filter_refuses_bad_settings() -> None:
    with pytest.raises(ControlError, match="Nyquist"):
        SecondOrderFilter(500.0, 0.9, DT)
    with pytest.raises(ControlError, match="damping"):
        SecondOrderFilter(2.0, 0.0, DT)
    with pytest.raises(ControlError, match="cut-off"):
        SecondOrderFilter(float("nan"), 0.9, DT)


def test_law_is_k_times_error_on_the_filtered_states() -> None:
    L = 0.22
    g = StateFeedbackGains(30.0, -80.0, 0.8, -1.4)
    c = StateFeedbackController(g, L, DT, output_limit_v=1e9)
    c.reset(0.1, 0.0)
    rng = np.random.default_rng(3)
    rate_f = SecondOrderFilter(40.0, 0.9, DT)
    alpha_f = SecondOrderFilter(2.0, 0.9, DT)
    rate_f.reset(np.array([0.1]))
    alpha_f.reset(np.array([0.0]))
    for _ in range(300):
        th, y = 0.1 + 0.01 * rng.standard_normal(), 1e-3 * rng.standard_normal()
        u = c.step(np.array([th]), np.array([y]), 0.5)[0]
        _, thd = rate_f.step(np.array([th]))
        a, ad = alpha_f.step(np.array([y / L]))
        want = 30.0 * (0.5 - th) + 80.0 * a[0] - 0.8 * thd[0] + 1.4 * ad[0]
        assert u == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_rest_reset_gives_no_kick_and_the_clip_holds() -> None:
    c = StateFeedbackController(StateFeedbackGains(30.0, -80.0, 0.8, -1.4), 0.22, DT)
    c.reset(0.3, 0.0)
    u = c.step(np.array([0.3]), np.array([0.0]), 0.3)
    assert abs(u[0]) < 1e-12  # at rest on the setpoint: no derivative kick
    u = c.step(np.array([0.3]), np.array([0.0]), 1.5)
    assert u[0] == 10.0  # 30 V/rad * 1.2 rad clipped to +10 V


def test_batch_rows_equal_single_runs_and_step_one_equals_step() -> None:
    gains = StateFeedbackGains(
        np.array([30.0, 10.0, 5.0]), np.array([-80.0, 0.0, 20.0]), 0.8, np.array([-1.4, 0.0, 1.0])
    )
    many = StateFeedbackController(gains, 0.22, DT, batch=3)
    singles = [
        StateFeedbackController(
            StateFeedbackGains(
                *(float(np.broadcast_to(getattr(gains, n), (3,))[i]) for n in gains.__annotations__)
            ),
            0.22,
            DT,
        )
        for i in range(3)
    ]
    twin = StateFeedbackController(singles[0].gains, 0.22, DT)
    rng = np.random.default_rng(0)
    for _ in range(200):
        th, y = rng.standard_normal(3) * 0.1, rng.standard_normal(3) * 1e-3
        u = many.step(th, y, 0.5)
        for i, s in enumerate(singles):
            # elementwise arithmetic only: bit-identical for any batch size
            assert s.step(th[i : i + 1], y[i : i + 1], 0.5)[0] == u[i]
        assert twin.step_one(float(th[0]), float(y[0]), 0.5) == u[0]


def test_make_controller_builds_either_law_and_names_a_missing_parameter() -> None:
    base = {"output_limit_v": 10.0, "derivative_cutoff_hz": 50.0, "kp": 1.0, "kd": 0.1, "kf": 0.0}
    sf = {
        "law": "state_feedback",
        "output_limit_v": 10.0,
        "k_theta": 30.0,
        "k_alpha": -80.0,
        "k_theta_dot": 0.8,
        "k_alpha_dot": -1.4,
        "alpha_filter_hz": 2.0,
        "alpha_filter_zeta": 0.9,
        "rate_filter_hz": 40.0,
        "rate_filter_zeta": 0.9,
    }
    assert type(make_controller(base, dt_s=DT, length_m=0.22)).__name__ == "TipFeedbackController"
    assert isinstance(make_controller(sf, dt_s=DT, length_m=0.22), StateFeedbackController)
    with pytest.raises(ControlError, match="k_alpha_dot"):
        make_controller({k: v for k, v in sf.items() if k != "k_alpha_dot"}, dt_s=DT, length_m=1)
    with pytest.raises(ControlError, match="law must be one of"):
        make_controller({**sf, "law": "pid"}, dt_s=DT, length_m=0.22)


def test_bad_readings_are_refused_with_the_value() -> None:
    c = StateFeedbackController(StateFeedbackGains(1.0, 0.0, 0.0, 0.0), 0.22, DT, batch=2)
    with pytest.raises(ControlError, match=r"tip_deflection_m must be finite.*index \[1\]"):
        c.step(np.zeros(2), np.array([0.0, np.nan]), 0.0)
    with pytest.raises(ControlError, match="length_m"):
        StateFeedbackController(StateFeedbackGains(1.0, 0.0, 0.0, 0.0), -1.0, DT)
