"""Eq. 4.1 controller: analytic responses of the law and its derivative filters."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
import pytest
from flexlink_control.tip_feedback import ControlError, TipFeedbackController, TipFeedbackGains
from hypothesis import given, settings
from hypothesis import strategies as st


def test_pure_p_on_known_signal() -> None:
    c = TipFeedbackController(TipFeedbackGains(2.0, 0.0, 0.0), output_limit_v=100.0, batch=3)
    theta = np.array([0.0, 0.25, -1.0])
    u = c.step(theta, np.zeros(3), 0.5)
    np.testing.assert_allclose(u, -2.0 * (theta - 0.5))
    # a sinusoid: u follows -Kp (theta - theta_d) exactly, sample by sample
    t = np.arange(200) * 1e-3
    for tk in t:
        th = np.full(3, math.sin(7 * tk))
        np.testing.assert_allclose(c.step(th, np.zeros(3), 0.1), -2.0 * (th - 0.1))


@pytest.mark.parametrize("cutoff_hz", [20.0, 50.0])
def test_zoh_derivative_filter_step_response_is_exact(cutoff_hz: float) -> None:
    # D(s) = s wc / (s + wc), step invariant: output samples = wc exp(-wc t_k) for a unit step
    wc = 2 * math.pi * cutoff_hz
    kd = 1.0
    c = TipFeedbackController(
        TipFeedbackGains(0.0, kd, 0.0),
        derivative_cutoff_hz=cutoff_hz,
        output_limit_v=1e6,
        discretization="zoh",
    )
    c.reset(0.0, 0.0)
    u = np.array([c.step(np.ones(1), np.zeros(1), 0.0)[0] for _ in range(100)])
    t = np.arange(100) * 1e-3
    np.testing.assert_allclose(-u / kd, wc * np.exp(-wc * t), rtol=1e-12, atol=1e-12 * wc)
    # same filter on the strain-gauge channel with Kf
    c2 = TipFeedbackController(
        TipFeedbackGains(0.0, 0.0, 3.0),
        derivative_cutoff_hz=cutoff_hz,
        output_limit_v=1e6,
        discretization="zoh",
    )
    u2 = np.array([c2.step(np.zeros(1), np.full(1, 0.01), 0.0)[0] for _ in range(50)])
    np.testing.assert_allclose(
        -u2 / 3.0, 0.01 * wc * np.exp(-wc * t[:50]), rtol=1e-12, atol=1e-14 * wc
    )


def test_tustin_step_response_closed_form() -> None:
    # bilinear: y_k = b0 p^k with b0 = wc (2/T)/(2/T + wc), p = (2/T - wc)/(2/T + wc)
    wc, T = 2 * math.pi * 50.0, 1e-3
    k2 = 2 / T
    b0, p = wc * k2 / (k2 + wc), (k2 - wc) / (k2 + wc)
    c = TipFeedbackController(TipFeedbackGains(0.0, 1.0, 0.0), output_limit_v=1e6)
    r = np.array([-c.step(np.ones(1), np.zeros(1), 0.0)[0] for _ in range(60)])
    np.testing.assert_allclose(r, b0 * p ** np.arange(60), rtol=1e-12, atol=1e-12 * wc)
    # the continuous step response integrates to 1; so does the discrete one: b0 T / (1 - p) = 1
    assert np.sum(r) * T == pytest.approx(1.0, abs=1e-7)


@pytest.mark.parametrize(("method", "gain"), [("tustin", 1.0), ("zoh", None)])
def test_derivative_of_ramp(method: Literal["tustin", "zoh"], gain: float | None) -> None:
    c = TipFeedbackController(
        TipFeedbackGains(0.0, 1.0, 0.0), output_limit_v=1e6, discretization=method
    )
    slope = 2.5
    for k in range(400):
        c.step(np.array([slope * k * 1e-3]), np.zeros(1), 0.0)
    wcT = 2 * math.pi * 50.0 * 1e-3
    expected = gain if gain is not None else wcT / (1 - math.exp(-wcT))
    assert c.hub_rate_rad_s[0] == pytest.approx(slope * expected, rel=1e-9)


def test_full_law_sign_and_clip() -> None:
    g = TipFeedbackGains(np.array([10.0, 10.0]), np.array([1.0, 1.0]), np.array([5.0, -5.0]))
    c = TipFeedbackController(g, batch=2, output_limit_v=10.0)
    c.reset(np.array([0.1, 0.1]), np.array([0.0, 0.0]))
    u = c.step(np.array([0.1, 0.1]), np.array([0.001, 0.001]), 0.2)
    wc, k2 = 2 * math.pi * 50.0, 2 / 1e-3
    b0 = wc * k2 / (k2 + wc)  # first Tustin sample of the rate for a step
    expected = -10.0 * (0.1 - 0.2) - 1.0 * 0.0 - np.array([5.0, -5.0]) * b0 * 0.001
    np.testing.assert_allclose(u, expected)
    big = c.step(np.array([-5.0, 5.0]), np.zeros(2), 0.0)
    np.testing.assert_array_equal(np.abs(big), [10.0, 10.0])


def test_set_gains_between_steps() -> None:
    c = TipFeedbackController(TipFeedbackGains(1.0, 0.0, 0.0))
    assert c.step(np.array([1.0]), np.zeros(1), 0.0)[0] == -1.0
    c.set_gains(TipFeedbackGains(3.0, 0.0, 0.0))
    assert c.step(np.array([1.0]), np.zeros(1), 0.0)[0] == -3.0
    np.testing.assert_array_equal(c.gains.kp, [3.0])


def test_bad_inputs_raise_with_the_value() -> None:
    c = TipFeedbackController(TipFeedbackGains(1.0, 1.0, 1.0), batch=2)
    with pytest.raises(
        ControlError, match=r"hub_angle_rad must be finite, got \[nan\] at index \[1\]"
    ):
        c.step(np.array([0.0, np.nan]), np.zeros(2), 0.0)
    with pytest.raises(ControlError, match="tip_deflection_m"):
        c.step(np.zeros(2), np.array([np.inf, 0.0]), 0.0)
    with pytest.raises(ControlError, match="setpoint_rad"):
        c.step(np.zeros(2), np.zeros(2), math.nan)
    with pytest.raises(ControlError, match="shape"):
        c.step(np.zeros(3), np.zeros(3), 0.0)
    with pytest.raises(ControlError, match="gain kd"):
        c.set_gains(TipFeedbackGains(1.0, math.nan, 1.0))
    with pytest.raises(ControlError, match="dt_s"):
        TipFeedbackController(TipFeedbackGains(1.0, 1.0, 1.0), dt_s=-1.0)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-3.0, 3.0),
            st.floats(-0.05, 0.05),
        ),
        min_size=1,
        max_size=40,
    ),
    st.floats(0.0, 50.0),
    st.floats(-20.0, 20.0),
)
def test_one_arm_float_path_is_bit_identical_to_the_batch_path(
    readings: list[tuple[float, float]], kd: float, kf: float
) -> None:
    """B = 1 runs on Python floats (step and step_one); commands and filter states equal a
    batch's bit for bit."""
    gains = TipFeedbackGains(17.9569, kd, kf)
    one = TipFeedbackController(gains, dt_s=1e-3, derivative_cutoff_hz=50.0, batch=1)
    many = TipFeedbackController(gains, dt_s=1e-3, derivative_cutoff_hz=50.0, batch=3)
    twin = TipFeedbackController(gains, dt_s=1e-3, derivative_cutoff_hz=50.0, batch=1)
    one.reset(0.1, 0.0)
    twin.reset(0.1, 0.0)
    many.reset(0.1, 0.0)
    for theta, y in readings:
        u1 = one.step(np.array([theta]), np.array([y]), 0.5)
        u_one = twin.step_one(theta, y, 0.5)
        u3 = many.step(np.full(3, theta), np.full(3, y), 0.5)
        assert u1.shape == (1,) and isinstance(u_one, float)
        assert u1[0] == u3[0] or (np.isnan(u1[0]) and np.isnan(u3[0]))
        assert np.float64(u_one).tobytes() == u1[0].tobytes()
        assert one.hub_rate_rad_s[0] == many.hub_rate_rad_s[0]
        assert one.tip_rate_m_s[0] == many.tip_rate_m_s[0]


def test_step_one_refuses_non_finite_readings_and_a_batch() -> None:
    c = TipFeedbackController(TipFeedbackGains(1.0, 1.0, 1.0), batch=1)
    with pytest.raises(ControlError, match="tip_deflection_m must be finite"):
        c.step_one(0.0, math.inf, 0.0)
    with pytest.raises(ControlError, match="needs a controller of batch 1"):
        TipFeedbackController(TipFeedbackGains(1.0, 1.0, 1.0), batch=2).step_one(0.0, 0.0, 0.0)
