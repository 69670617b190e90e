"""Eq. 4.2 against closed-form integrals, batching, and the unsafe-episode penalty."""

from __future__ import annotations

import numpy as np
import pytest
from flexlink_control.fitness import (
    FitnessError,
    first_unsafe_tick,
    mise_fitness,
    penalized_fitness,
)
from numpy.testing import assert_allclose


def test_first_order_response_closed_form() -> None:
    # p = a (1 - exp(-t/tau)) stays below a: F = a^2 tau/2 (1 - exp(-2T/tau))
    a, tau, T = 0.11, 0.2, 2.0
    t = np.linspace(0, T, 20_001)
    f = mise_fitness(t, a * (1 - np.exp(-t / tau)), a)
    assert_allclose(f, a**2 * tau / 2 * (1 - np.exp(-2 * T / tau)), rtol=1e-7)


def test_overshoot_weighs_ten_times() -> None:
    t = np.linspace(0, 2, 2001)
    below = mise_fitness(t, np.full_like(t, 0.10), 0.11)
    above = mise_fitness(t, np.full_like(t, 0.12), 0.11)
    assert_allclose(below, 0.01**2 * 2, rtol=1e-12)
    assert_allclose(above, 10 * 0.01**2 * 2, rtol=1e-12)


def test_batch_axes_agree_with_single() -> None:
    rng = np.random.default_rng(3)
    t = np.linspace(0, 2, 501)
    P = rng.normal(0.1, 0.02, size=(501, 7))
    targets = rng.uniform(0.05, 0.15, size=7)
    singles = np.array([mise_fitness(t, P[:, b], targets[b]) for b in range(7)])
    assert_allclose(mise_fitness(t, P, targets), singles, rtol=1e-12)
    assert_allclose(mise_fitness(t, P.T, targets, axis=-1), singles, rtol=1e-12)


def test_penalty_orders_failures_and_leaves_safe_episodes_alone() -> None:
    t = np.arange(2001) * 1e-3
    P = np.full((2001, 3), 0.1)
    P[500:, 1] = np.nan
    P[1500:, 2] = np.inf
    unsafe = ~np.isfinite(P)
    stop = first_unsafe_tick(unsafe)
    assert stop.tolist() == [2001, 500, 1500]
    f = penalized_fitness(t, P, 0.11, stop, penalty_m2s=1.0)
    assert_allclose(f[0], mise_fitness(t, P[:, 0], 0.11), rtol=1e-12)
    assert np.all(np.isfinite(f))
    assert f[1] > f[2] > 1.0 > f[0]
    assert_allclose(f[1], 0.01**2 * 0.499 + 1.0 * (1 + 1.5 / 2.0), rtol=1e-9)


def test_bad_input() -> None:
    t = np.linspace(0, 1, 11)
    with pytest.raises(FitnessError, match="samples"):
        mise_fitness(t, np.zeros(12), 0.1)
    with pytest.raises(FitnessError, match="target_m"):
        mise_fitness(t, np.zeros(11), float("nan"))
    with pytest.raises(FitnessError, match="increasing"):
        mise_fitness(t[::-1], np.zeros(11), 0.1)
