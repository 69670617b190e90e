"""AMM and FEM against analytic beam results (clamped-free, tip mass, convergence, static load)."""

from __future__ import annotations

import numpy as np
import pytest
from flexlink_sim.beam import (
    amm_characteristic,
    amm_model,
    fem_element_matrices,
    fem_model,
    solve_amm_modes,
)
from scipy.linalg import eigh
from scipy.optimize import brentq

UNIT = {"length_m": 1.0, "EI": 1.0, "rho_A": 1.0}


def _clamped_tip_mass_root(R: float, lo: float, hi: float) -> float:
    """Closed form for a clamped-free beam with tip mass ratio R = M_L / (rho_A L).

    1 + cos(bL) cosh(bL) + R bL (cos(bL) sinh(bL) - sin(bL) cosh(bL)) = 0
    (Blevins, Formulas for Natural Frequency and Mode Shape, Table 8-8, beam with end mass;
    also the thesis' eq. 3.20 with J_L = 0).
    """

    def f(b: float) -> float:
        return (
            1 + np.cos(b) * np.cosh(b) + R * b * (np.cos(b) * np.sinh(b) - np.sin(b) * np.cosh(b))
        )

    return brentq(f, lo, hi, xtol=1e-14)


def test_clamped_free_roots() -> None:
    modes = solve_amm_modes(3, "clamped", hub_inertia=0.0, tip_mass=0.0, tip_inertia=0.0, **UNIT)
    np.testing.assert_allclose(modes.beta_L, [1.875104, 4.694091, 7.854757], atol=1e-5)
    # many modes, no overflow: cos(bL) = -1/cosh(bL), roots near (j - 1/2) pi
    many = solve_amm_modes(40, "clamped", hub_inertia=0.0, tip_mass=0.0, tip_inertia=0.0, **UNIT)
    exact = [
        brentq(
            lambda b: np.cos(b) + 1 / np.cosh(b),
            (j - 0.5) * np.pi - 0.1,
            (j - 0.5) * np.pi + 0.1,
            xtol=1e-13,
        )
        for j in range(6, 41)
    ]
    np.testing.assert_allclose(many.beta_L[5:], exact, rtol=1e-12)


@pytest.mark.parametrize(
    ("ratio", "published"),
    [(1.0, 1.24792), (0.2, 1.61640), (0.5, None)],
)
def test_tip_mass_roots(ratio: float, published: float | None) -> None:
    modes = solve_amm_modes(1, "clamped", hub_inertia=0.0, tip_mass=ratio, tip_inertia=0.0, **UNIT)
    closed = _clamped_tip_mass_root(ratio, 0.5, 1.8751)
    assert modes.beta_L[0] == pytest.approx(closed, abs=1e-9)
    if published is not None:
        assert modes.beta_L[0] == pytest.approx(published, abs=1e-5)
    else:
        # The brief quoted 1.41951 for ratio 0.5; the closed form gives 1.419964.
        assert closed == pytest.approx(1.419964, abs=1e-6)


def test_thesis_eq_3_20_with_tip_inertia() -> None:
    # eq. 3.20 (clamped root, tip mass M and inertia J) in non-dimensional form
    mu, j = 0.7, 0.05

    def f(b: float) -> float:
        c, s, ch, sh = np.cos(b), np.sin(b), np.cosh(b), np.sinh(b)
        return (
            (1 + c * ch)
            - mu * b * (s * ch - c * sh)
            - j * b**3 * (s * ch + c * sh)
            + mu * j * b**4 * (1 - c * ch)
        )

    grid = np.linspace(0.05, 12, 20000)
    vals = np.array([f(b) for b in grid])
    idx = np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]
    roots = [brentq(f, grid[i], grid[i + 1], xtol=1e-14) for i in idx[:3]]
    modes = solve_amm_modes(3, "clamped", hub_inertia=0.0, tip_mass=mu, tip_inertia=j, **UNIT)
    np.testing.assert_allclose(modes.beta_L, roots, rtol=1e-10)


def test_hub_boundary_limits() -> None:
    # J_h -> infinity: clamped roots; J_h = 0: pinned-free roots (tan bL = tanh bL)
    big = solve_amm_modes(2, "hub", hub_inertia=1e9, tip_mass=0.0, tip_inertia=0.0, **UNIT)
    np.testing.assert_allclose(big.beta_L, [1.875104, 4.694091], atol=1e-5)
    free = solve_amm_modes(2, "hub", hub_inertia=0.0, tip_mass=0.0, tip_inertia=0.0, **UNIT)
    pinned = [
        brentq(lambda b: np.tan(b) - np.tanh(b), k * np.pi + 0.1, k * np.pi + 1.5) for k in (1, 2)
    ]
    np.testing.assert_allclose(free.beta_L, pinned, rtol=1e-10)
    # determinant is finite and scaled for very large beta L (no cosh overflow)
    assert np.isfinite(amm_characteristic(np.array([500.0, 900.0]), "hub", 1.0, 0.1, 2.0)).all()


@pytest.mark.parametrize("boundary", ["hub", "clamped"])
def test_mode_shapes_orthonormal_in_full_mass_operator(boundary: str) -> None:
    L, EI, rho_A, J_h, m_p, J_p = 0.22, 1.345, 0.38, 3.0e-3, 0.105, 2e-5
    modes = solve_amm_modes(
        4,
        boundary,  # type: ignore[arg-type]
        length_m=L,
        EI=EI,
        rho_A=rho_A,
        hub_inertia=J_h,
        tip_mass=m_p,
        tip_inertia=J_p,
    )
    xg, wg = np.polynomial.legendre.leggauss(400)
    x = 0.5 * L * (xg + 1)
    w = 0.5 * L * wg
    phi = modes.shape_matrix(x, 0)
    d2 = modes.shape_matrix(x, 2)
    ends = np.array([0.0, L])
    p_end = modes.shape_matrix(ends, 0)
    s_end = modes.shape_matrix(ends, 1)
    gram = rho_A * phi.T @ (w[:, None] * phi)
    gram += m_p * np.outer(p_end[1], p_end[1]) + J_p * np.outer(s_end[1], s_end[1])
    if boundary == "hub":
        gram += J_h * np.outer(s_end[0], s_end[0])
    np.testing.assert_allclose(gram, np.eye(modes.n_shapes), atol=1e-9)
    stiff = EI * d2.T @ (w[:, None] * d2)
    omega2 = modes.omega_rad_s**2
    expected = np.diag(np.concatenate([[0.0], omega2]) if boundary == "hub" else omega2)
    np.testing.assert_allclose(stiff, expected, rtol=1e-7, atol=1e-6 * omega2.max())


def test_fem_element_matrices_match_quadrature() -> None:
    le, rho_A, EI = 0.07, 0.4, 1.3
    xg, wg = np.polynomial.legendre.leggauss(8)
    s = 0.5 * le * (xg + 1)
    w = 0.5 * le * wg
    sig = s / le
    N = np.stack(
        [
            1 - 3 * sig**2 + 2 * sig**3,
            le * (sig - 2 * sig**2 + sig**3),
            3 * sig**2 - 2 * sig**3,
            le * (-(sig**2) + sig**3),
        ],
        1,
    )
    N2 = np.stack(
        [(-6 + 12 * sig) / le**2, (-4 + 6 * sig) / le, (6 - 12 * sig) / le**2, (-2 + 6 * sig) / le],
        1,
    )
    for i in (1, 2, 5):
        x = (i - 1) * le + s
        Na = np.column_stack([x, N])
        Ka = np.column_stack([np.zeros_like(x), N2])
        Me, Ke = fem_element_matrices(i, le, rho_A, EI)
        np.testing.assert_allclose(Me, rho_A * Na.T @ (w[:, None] * Na), rtol=1e-12, atol=1e-16)
        np.testing.assert_allclose(Ke, EI * Ka.T @ (w[:, None] * Ka), rtol=1e-12, atol=1e-9)


def test_fem_converges_at_order_h4() -> None:
    # omega_j = (beta_j L)^2 for EI = rho_A = L = 1; Hermite cubics: error in omega ~ h^4
    exact = np.array([1.8751040687119611, 4.6940911329741745, 7.854757438237613]) ** 2
    ns = np.array([4, 8, 16, 32])
    errors = []
    for n in ns:
        f = fem_model(
            int(n),
            "clamped",
            hub_inertia=0.0,
            tip_mass=0.0,
            tip_inertia=0.0,
            modal_zeta=0.0,
            **UNIT,
        ).frequencies_hz[:3]
        errors.append(np.abs(2 * np.pi * f - exact) / exact)
    errors_arr = np.array(errors)
    # fit on the asymptotic range of each mode (mode 1 reaches round-off beyond 16 elements)
    for k, rows in ((0, slice(0, 3)), (1, slice(0, 4)), (2, slice(1, 4))):
        order = -np.polyfit(np.log(ns[rows]), np.log(errors_arr[rows, k]), 1)[0]
        assert 3.8 < order < 4.2, f"mode {k + 1}: observed order {order:.2f}"


@pytest.mark.parametrize("boundary", ["hub", "clamped"])
def test_fem_agrees_with_amm_with_payload(boundary: str) -> None:
    kw = {
        "length_m": 0.22,
        "EI": 1.345,
        "rho_A": 0.38,
        "hub_inertia": 3.0e-3,
        "tip_mass": 0.105,
        "tip_inertia": 1e-5,
    }
    amm = amm_model(3, boundary, modal_zeta=0.0, **kw)  # type: ignore[arg-type]
    fem = fem_model(24, boundary, modal_zeta=0.0, **kw)  # type: ignore[arg-type]
    np.testing.assert_allclose(fem.frequencies_hz[:3], amm.frequencies_hz, rtol=1e-5)


def test_clamped_mode_model_converges_to_hub_model() -> None:
    kw = {
        "length_m": 0.22,
        "EI": 1.345,
        "rho_A": 0.38,
        "hub_inertia": 3.0e-3,
        "tip_mass": 0.105,
        "tip_inertia": 0.0,
    }
    hub = amm_model(2, "hub", modal_zeta=0.0, **kw)
    errs = []
    for n in (2, 8, 32):
        cl = amm_model(n, "clamped", modal_zeta=0.0, **kw)
        w2 = np.sort(eigh(cl.K, cl.M, eigvals_only=True))[1:3]
        errs.append(abs(np.sqrt(w2[0]) / (2 * np.pi) - hub.frequencies_hz[0]))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] / hub.frequencies_hz[0] < 1e-4


def test_static_tip_force() -> None:
    F, L, EI = 0.7, 0.22, 1.345
    exact = F * L**3 / (3 * EI)
    common = {
        "length_m": L,
        "EI": EI,
        "rho_A": 0.38,
        "hub_inertia": 0.0,
        "tip_mass": 0.0,
        "tip_inertia": 0.0,
    }
    for n in (1, 2, 5):
        fem = fem_model(n, "clamped", modal_zeta=0.0, **common)
        q = np.linalg.solve(fem.K[1:, 1:], F * fem.tip_force_input[1:])
        assert fem.tip_deflection_map[1:] @ q == pytest.approx(exact, rel=1e-12)
        # curvature at the root is exact too (cubic solution): y''(0) = F L / EI
        assert fem.curvature_map(0.0)[1:] @ q == pytest.approx(F * L / EI, rel=1e-10)
    errors = []
    for n in (1, 2, 4, 8):
        amm = amm_model(n, "clamped", modal_zeta=0.0, **common)
        q = np.linalg.solve(amm.K[1:, 1:], F * amm.tip_force_input[1:])
        errors.append(abs(amm.tip_deflection_map[1:] @ q - exact) / exact)
    assert errors == sorted(errors, reverse=True)
    assert errors[0] < 0.03 and errors[-1] < 1e-4
