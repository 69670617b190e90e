"""Beam models of the link: assumed modes (AMM, eq. 3.7-3.21) and finite elements (FEM, 3.22-3.38).

Both produce the linear mechanical model ``M q_ddot + D q_dot + K q = b_tau tau`` of the slewing
link in generalized coordinates ``q`` (shape ``(ndof,)``), together with the linear maps from
``q`` to the hub angle, the tip deflection ``y(L)`` (relative to the hub's rigid line), the tip
position ``p = L theta + y(L)`` and the curvature ``y''(x)``. Small deflections: the centrifugal
and Coriolis terms ``h`` of eq. 3.21 are neglected (linearized about rest, as eq. 3.39 does).

Non-dimensional beam quantities: ``xi = x / L``, ``lambda = beta L`` with
``beta^4 = omega^2 rho_A / EI``; payload ratios ``mu = m_p / (rho_A L)``,
``j = J_p / (rho_A L^3)``, hub ratio ``h = J_h / (rho_A L^3)``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import eigh
from scipy.optimize import brentq

__all__ = [
    "AmmModes",
    "BeamError",
    "BeamModel",
    "amm_characteristic",
    "amm_model",
    "fem_element_matrices",
    "fem_model",
    "modal_damping",
    "mode_ratios",
    "solve_amm_modes",
    "static_tip_stiffness",
]

FloatArray = NDArray[np.float64]

_LAMBDA_MIN = 0.02  # smallest beta*L searched (a flexible root below it needs mu > ~2e7)
_GRID_STEP = 0.01
_GAUSS_POINTS = 256


class BeamError(ValueError):
    """Invalid beam-model input (number of modes or elements, boundary, positions)."""


@dataclass(frozen=True)
class BeamModel:
    """Linear mechanical model of the link in generalized coordinates.

    Attributes
    ----------
    coordinate_names : tuple of str, length ndof
    M, D, K : ndarray, shape (ndof, ndof)
        Mass [kg m^2 or kg], damping and stiffness matrices (coordinates in SI or modal units).
    torque_input : ndarray, shape (ndof,)
        Generalized force per unit hub torque [1/N m units of q].
    tip_force_input : ndarray, shape (ndof,)
        Generalized force per unit transverse tip force (= d w(L) / d q).
    hub_angle_map : ndarray, shape (ndof,)
        ``theta = hub_angle_map @ q`` [rad].
    tip_deflection_map, tip_position_map : ndarray, shape (ndof,)
        ``y(L) = tip_deflection_map @ q``, ``p(L) = tip_position_map @ q`` [m].
    rigid_shape : ndarray, shape (ndof,)
        ``q`` of a rigid rotation by 1 rad with zero deflection.
    frequencies_hz : ndarray, shape (n,)
        Flexible natural frequencies of the chosen ``boundary`` (see :func:`amm_model`,
        :func:`fem_model`).
    beta_L : ndarray or None
        AMM only: the roots ``beta_j L`` of the chosen boundary.
    """

    model: Literal["amm", "fem"]
    boundary: Literal["hub", "clamped"]
    coordinate_names: tuple[str, ...]
    M: FloatArray
    D: FloatArray
    K: FloatArray
    torque_input: FloatArray
    tip_force_input: FloatArray
    hub_angle_map: FloatArray
    tip_deflection_map: FloatArray
    tip_position_map: FloatArray
    rigid_shape: FloatArray
    frequencies_hz: FloatArray
    beta_L: FloatArray | None  # noqa: N815 (the thesis symbol)
    length_m: float
    _amm: AmmModes | None = None
    _fem_elements: int = 0
    _fem_root_spring: bool = False

    @property
    def ndof(self) -> int:
        """Number of generalized coordinates."""
        return len(self.coordinate_names)

    def curvature_map(self, x_m: float) -> FloatArray:
        """Row ``c`` with ``y''(x) = c @ q`` [1/m per unit q] (for the strain gauge)."""
        return self.deflection_matrix(np.array([x_m]), derivative=2)[0]

    def deflection_matrix(self, x_m: FloatArray, derivative: int = 0) -> FloatArray:
        """Matrix ``Y`` with ``d^k y / dx^k (x_i) = Y[i] @ q``.

        Parameters
        ----------
        x_m : ndarray, shape (P,)
            Positions along the link, ``0 <= x <= L`` [m].
        derivative : int
            0 deflection [m], 1 slope [rad], 2 curvature [1/m].

        Returns
        -------
        ndarray, shape (P, ndof)
        """
        x = np.asarray(x_m, dtype=float).reshape(-1)
        L = self.length_m
        if np.any(~np.isfinite(x)) or np.any(x < 0.0) or np.any(x > L * (1 + 1e-12)):
            raise BeamError(f"positions must lie in [0, {L}] m, got {x}")
        if self._amm is not None:
            modes = self._amm
            Y = modes.shape_matrix(x, derivative)  # (P, nmodes) w-shapes (hub) or y-shapes
            if self.boundary == "hub":
                # y = w - x theta, theta = sum Theta_i q_i (Theta_i = phi_i'(0) without root spring)
                hub = modes.hub_angles
                if derivative == 0:
                    Y = Y - np.outer(x, hub)
                elif derivative == 1:
                    Y = Y - hub[None, :]
                return Y
            return np.hstack([np.zeros((len(x), 1)), Y])
        return _fem_deflection_matrix(
            self._fem_elements, L, x, derivative, root_spring=self._fem_root_spring
        )


# ---------------------------------------------------------------------------------------------
# AMM
# ---------------------------------------------------------------------------------------------


def _basis(lam: FloatArray | float, xi: FloatArray | float, k: int) -> FloatArray:
    """k-th xi-derivative of the basis, divided by lambda^k; shape (..., 4).

    Basis: sin(lam xi), cos(lam xi), exp(-lam xi), exp(lam (xi - 1)): bounded for any lambda,
    so no cosh overflow.
    """
    lam = np.asarray(lam, dtype=float)
    arg = lam * xi + k * np.pi / 2.0
    return np.stack(
        [
            np.sin(arg),
            np.cos(arg),
            (-1.0) ** k * np.exp(-lam * xi),
            np.exp(lam * (xi - 1.0)),
        ],
        axis=-1,
    )


def _bc_matrix(  # noqa: PLR0917 (the thesis' ratios, positional as before)
    lam: FloatArray, boundary: str, h: float, mu: float, j: float, cr: float = 0.0
) -> FloatArray:
    """Boundary-condition matrix (..., 4, 4), or (..., 5, 5) for the hub with a root spring.

    Its determinant vanishes at the roots. Root, clamped: phi(0) = 0, phi'(0) = 0. Root, hub:
    phi(0) = 0, phi''(0) + h lam^4 phi'(0) = 0 (EI w''(0) = -J_h omega^2 w'(0)).
    Tip: phi''(1) - j lam^4 phi'(1) = 0, phi'''(1) + mu lam^4 phi(1) = 0 (xi-derivatives).

    A torsional spring of compliance c between hub and beam root, ``cr = c EI / L > 0``:
    clamped: ``phi'(0) - cr phi''(0) = 0`` (EI w''(0) = k_r w'(0)); hub: a fifth unknown, the
    hub angle Theta (scaled like phi'(0)), with ``phi''(0) + h lam^4 Theta = 0``
    (EI w''(0) = -J_h omega^2 Theta) and ``phi'(0) - (1 - cr h lam^4) Theta = 0`` (the spring:
    Theta - w'(0) = c J_h omega^2 Theta). Every row is scaled to unit max-norm (a positive
    continuous factor).
    """
    lam = np.asarray(lam, dtype=float)
    l3 = lam[..., None] ** 3
    l1 = lam[..., None]
    r0 = _basis(lam, 0.0, 0)
    r2 = _basis(lam, 1.0, 2) - j * l3 * _basis(lam, 1.0, 1)
    r3 = _basis(lam, 1.0, 3) + mu * l1 * _basis(lam, 1.0, 0)
    if cr > 0.0 and boundary == "hub":
        zero = np.zeros((*lam.shape, 1))
        rows = [
            np.concatenate([r0, zero], axis=-1),
            np.concatenate([_basis(lam, 0.0, 2), h * l3], axis=-1),
            np.concatenate([_basis(lam, 0.0, 1), -(1.0 - cr * h * l1**4)], axis=-1),
            np.concatenate([r2, zero], axis=-1),
            np.concatenate([r3, zero], axis=-1),
        ]
        mat = np.stack(rows, axis=-2)
        return mat / np.max(np.abs(mat), axis=-1, keepdims=True)
    if boundary == "clamped":
        r1 = _basis(lam, 0.0, 1)
        if cr > 0.0:
            r1 = r1 - cr * l1 * _basis(lam, 0.0, 2)
    else:
        r1 = _basis(lam, 0.0, 2) + h * l3 * _basis(lam, 0.0, 1)
    mat = np.stack([r0, r1, r2, r3], axis=-2)
    return mat / np.max(np.abs(mat), axis=-1, keepdims=True)


def amm_characteristic(  # noqa: PLR0917 (public signature kept, ratio appended)
    beta_L: FloatArray | float,
    boundary: Literal["hub", "clamped"] = "clamped",
    mass_ratio: float = 0.0,
    inertia_ratio: float = 0.0,
    hub_ratio: float = 0.0,
    root_compliance_ratio: float = 0.0,
) -> FloatArray:
    """Scaled determinant of the AMM boundary conditions; zero at the roots beta_j L.

    Parameters
    ----------
    beta_L : float or ndarray
        lambda = beta L > 0.
    boundary : {"hub", "clamped"}
        Root condition (clamped: eq. 3.12; hub: inertia J_h at the root).
    mass_ratio, inertia_ratio, hub_ratio : float
        mu = m_p / (rho_A L), j = J_p / (rho_A L^3), h = J_h / (rho_A L^3).
    root_compliance_ratio : float
        ``c EI / L`` of a torsional spring at the root in series with the beam (0: none).

    Returns
    -------
    ndarray
        det of the row-scaled 4x4 matrix, same shape as ``beta_L``. For the clamped boundary its
        roots are those of eq. 3.20.
    """
    lam = np.asarray(beta_L, dtype=float)
    return np.asarray(
        np.linalg.det(
            _bc_matrix(lam, boundary, hub_ratio, mass_ratio, inertia_ratio, root_compliance_ratio)
        )
    )


@dataclass(frozen=True)
class AmmModes:
    """Mode shapes of the link, normalized to unit modal mass.

    ``phi_i(x) = scale_i * sum_k coeff[i, k] * basis_k(beta_i x)`` with the bounded basis of
    :func:`_basis`. For ``boundary="hub"`` mode 0 is the rigid mode ``x / sqrt(J_total)``.
    ``hub_angles[i]`` is the hub angle of shape i (``phi_i'(0)`` without a root spring; with
    one, the hub turns by more than the beam root); all zeros for the clamped boundary.
    """

    boundary: str
    length_m: float
    beta_L: FloatArray  # noqa: N815 (n_flex,) roots beta_j L
    omega_rad_s: FloatArray  # (n_flex,)
    coeff: FloatArray  # (n_flex, 4), including the normalization
    rigid_scale: float  # hub only: 1/sqrt(J_total), else 0
    hub_angles: FloatArray  # (n_shapes,)

    @property
    def n_shapes(self) -> int:
        """Number of shape functions (rigid mode included for the hub boundary)."""
        return len(self.beta_L) + (1 if self.boundary == "hub" else 0)

    def shape_matrix(self, x_m: FloatArray, derivative: int = 0) -> FloatArray:
        """``d^k phi_i / dx^k`` at positions x; shape (P, n_shapes)."""
        L = self.length_m
        xi = np.asarray(x_m, dtype=float).reshape(-1) / L
        cols = []
        if self.boundary == "hub":
            if derivative == 0:
                cols.append(self.rigid_scale * xi * L)
            elif derivative == 1:
                cols.append(np.full_like(xi, self.rigid_scale))
            else:
                cols.append(np.zeros_like(xi))
        for lam, c in zip(self.beta_L, self.coeff, strict=True):
            g = _basis(float(lam), xi, derivative)  # (P, 4)
            cols.append((lam / L) ** derivative * (g @ c))
        return np.stack(cols, axis=1)


def _find_roots(fun_grid, fun, n: int) -> FloatArray:  # type: ignore[no-untyped-def]
    roots: list[float] = []
    start = _LAMBDA_MIN
    while len(roots) < n:
        stop = start + max(4.0 * np.pi, (n - len(roots) + 1) * np.pi)
        grid = np.arange(start, stop + _GRID_STEP, _GRID_STEP)
        vals = fun_grid(grid)
        idx = np.nonzero(np.sign(vals[:-1]) * np.sign(vals[1:]) < 0)[0]
        for i in idx:
            roots.append(brentq(fun, grid[i], grid[i + 1], xtol=1e-14, rtol=1e-15, maxiter=200))
            if len(roots) == n:
                break
        start = grid[-1]
        if start > 1e4:
            raise BeamError(f"found only {len(roots)} of {n} AMM roots below beta L = 1e4")
    return np.array(roots)


def solve_amm_modes(
    n_modes: int,
    boundary: Literal["hub", "clamped"],
    *,
    length_m: float,
    EI: float,
    rho_A: float,
    hub_inertia: float,
    tip_mass: float,
    tip_inertia: float,
    root_compliance: float = 0.0,
) -> AmmModes:
    """Solve the AMM characteristic equation and build normalized mode shapes.

    Parameters
    ----------
    n_modes : int
        Number of flexible modes (>= 1).
    boundary : {"hub", "clamped"}
        ``clamped``: clamped-with-tip-mass modes of eq. 3.19-3.20 (theta fixed).
        ``hub``: unconstrained modes of the slewing link with hub inertia at the root.
    length_m, EI, rho_A : float
        L [m], E I [N m^2], mass per length [kg/m].
    hub_inertia, tip_mass, tip_inertia : float
        J_h [kg m^2] (hub boundary only), m_p [kg], J_p [kg m^2].
    root_compliance : float
        c [rad/(N m)] of a torsional spring at the clamp in series with the beam (0: rigid).

    Returns
    -------
    AmmModes
        Shapes orthonormal in the full mass inner product ``<f, g> = int rho_A f g dx +
        J_h Theta_f Theta_g [hub] + m_p f(L) g(L) + J_p f'(L) g'(L)`` (``Theta`` the hub angle
        of a shape: ``f'(0)`` without a root spring).
    """
    if not isinstance(n_modes, int | np.integer) or n_modes < 1:
        raise BeamError(f"n_modes must be an integer >= 1, got {n_modes!r}")
    if boundary not in ("hub", "clamped"):
        raise BeamError(f"boundary must be 'hub' or 'clamped', got {boundary!r}")
    L = length_m
    mu = tip_mass / (rho_A * L)
    jr = tip_inertia / (rho_A * L**3)
    h = hub_inertia / (rho_A * L**3)
    if not (np.isfinite(root_compliance) and root_compliance >= 0.0):
        raise BeamError(f"root_compliance must be finite and >= 0, got {root_compliance!r}")
    cr = float(root_compliance) * EI / L
    spring_hub = cr > 0.0 and boundary == "hub"

    def grid_fun(lam: FloatArray) -> FloatArray:
        return amm_characteristic(lam, boundary, mu, jr, h, cr)

    def fun(lam: float) -> float:
        return float(amm_characteristic(lam, boundary, mu, jr, h, cr))

    lams = _find_roots(grid_fun, fun, int(n_modes))
    xg, wg = np.polynomial.legendre.leggauss(_GAUSS_POINTS)
    xi = 0.5 * (xg + 1.0)
    wq = 0.5 * wg
    coeffs = []
    hub_flex = []
    for lam in lams:
        mat = _bc_matrix(np.array(lam), boundary, h, mu, jr, cr)
        c = np.linalg.svd(mat)[2][-1]
        theta_hat = float(c[4]) if spring_hub else 0.0
        c = c[:4]
        # unnormalized shape and its end values
        phi = _basis(float(lam), xi, 0) @ c
        d1_0 = (lam / L) * (_basis(np.array(lam), 0.0, 1) @ c)
        d0_1 = _basis(np.array(lam), 1.0, 0) @ c
        d1_1 = (lam / L) * (_basis(np.array(lam), 1.0, 1) @ c)
        hub = (lam / L) * theta_hat if spring_hub else d1_0
        norm2 = rho_A * L * float(wq @ phi**2) + tip_mass * d0_1**2 + tip_inertia * d1_1**2
        if boundary == "hub":
            norm2 += hub_inertia * hub**2
        c = c / np.sqrt(norm2)
        hub = hub / np.sqrt(norm2)
        # sign convention: positive tip deflection of the shape
        if _basis(np.array(lam), 1.0, 0) @ c < 0:
            c, hub = -c, -hub
        coeffs.append(c)
        hub_flex.append(float(hub))
    omega = (lams / L) ** 2 * np.sqrt(EI / rho_A)
    J_total = hub_inertia + rho_A * L**3 / 3.0 + tip_mass * L**2 + tip_inertia
    modes = AmmModes(
        boundary=boundary,
        length_m=L,
        beta_L=lams,
        omega_rad_s=omega,
        coeff=np.array(coeffs),
        rigid_scale=1.0 / np.sqrt(J_total) if boundary == "hub" else 0.0,
        hub_angles=np.zeros(len(lams) + (1 if boundary == "hub" else 0)),
    )
    if boundary == "hub":
        # the hub angle of every shape: its root slope without a root spring (as before)
        hub_angles = (
            np.concatenate([[modes.rigid_scale], hub_flex])
            if spring_hub
            else modes.shape_matrix(np.array([0.0]), 1)[0]
        )
        modes = dataclasses.replace(modes, hub_angles=hub_angles)
    return modes


def amm_model(
    n_modes: int,
    boundary: Literal["hub", "clamped"],
    *,
    length_m: float,
    EI: float,
    rho_A: float,
    hub_inertia: float,
    tip_mass: float,
    tip_inertia: float,
    modal_zeta: float | Sequence[float],
    hub_friction: float = 0.0,
    root_compliance: float = 0.0,
) -> BeamModel:
    """Assumed-modes model of the slewing link (eq. 3.13-3.21, linearized).

    Parameters
    ----------
    n_modes : int
        Flexible modes (default of the thesis: 2).
    boundary : {"hub", "clamped"}
        ``clamped``: the thesis' model, coordinates ``[theta, delta_1..n]`` with clamped modes:
        ``M = [[J_h + rho_A L^3/3 + m_p L^2 + J_p, B_td], [B_td^T, I]]``,
        ``B_td_j = rho_A int x phi_j dx + m_p L phi_j(L) + J_p phi_j'(L)``,
        ``K = diag(0, omega_j^2)``. ``hub``: coordinates ``q_0..q_n`` of the unconstrained
        modes (``q_0`` rigid), ``M = I``, ``K = diag(0, omega_j^2)``,
        ``theta = sum phi_i'(0) q_i``, ``y(x) = w(x) - x theta``.
    length_m, EI, rho_A, hub_inertia, tip_mass, tip_inertia : float
        SI values, see :func:`solve_amm_modes`.
    modal_zeta : float or sequence of float
        Damping ratio of every flexible mode: ``D = diag(0, 2 zeta_j omega_j)`` in modal units;
        a float for every mode, or the ratios of modes 1, 2, ... in ascending frequency, the
        last repeated for the higher modes (:func:`mode_ratios`).
    hub_friction : float
        Viscous hub friction [N m s/rad], adds ``b a a^T`` with ``theta = a @ q``.
    root_compliance : float
        Torsional spring at the clamp in series with the beam [rad/(N m)] (0: rigid), see
        :func:`solve_amm_modes`.

    Returns
    -------
    BeamModel
    """
    modes = solve_amm_modes(
        n_modes,
        boundary,
        length_m=length_m,
        EI=EI,
        rho_A=rho_A,
        hub_inertia=hub_inertia,
        tip_mass=tip_mass,
        tip_inertia=tip_inertia,
        root_compliance=root_compliance,
    )
    L = length_m
    n = len(modes.beta_L)
    w2 = modes.omega_rad_s**2
    damp = 2.0 * mode_ratios(modal_zeta, n) * modes.omega_rad_s
    ends = np.array([0.0, L])
    phi_end = modes.shape_matrix(ends, 0)  # (2, n_shapes)
    dphi_end = modes.shape_matrix(ends, 1)
    if boundary == "hub":
        nd = n + 1
        names = tuple(f"q{i}" for i in range(nd))
        M = np.eye(nd)
        K = np.diag(np.concatenate([[0.0], w2]))
        D = np.diag(np.concatenate([[0.0], damp]))
        a = modes.hub_angles.copy()
        tip_pos = phi_end[1].copy()
        tip_def = tip_pos - L * a
        rigid = np.zeros(nd)
        rigid[0] = 1.0 / a[0]
    else:
        nd = n + 1
        names = ("theta", *(f"delta{i + 1}" for i in range(n)))
        xg, wg = np.polynomial.legendre.leggauss(_GAUSS_POINTS)
        xq = 0.5 * L * (xg + 1.0)
        wq = 0.5 * L * wg
        phi_q = modes.shape_matrix(xq, 0)
        B_td = rho_A * (wq * xq) @ phi_q + tip_mass * L * phi_end[1] + tip_inertia * dphi_end[1]
        J_total = hub_inertia + rho_A * L**3 / 3.0 + tip_mass * L**2 + tip_inertia
        M = np.eye(nd)
        M[0, 0] = J_total
        M[0, 1:] = B_td
        M[1:, 0] = B_td
        K = np.diag(np.concatenate([[0.0], w2]))
        D = np.diag(np.concatenate([[0.0], damp]))
        a = np.zeros(nd)
        a[0] = 1.0
        tip_def = np.concatenate([[0.0], phi_end[1]])
        tip_pos = tip_def + L * a
        rigid = a.copy()
    D = D + hub_friction * np.outer(a, a)
    return BeamModel(
        model="amm",
        boundary=boundary,
        coordinate_names=names,
        M=M,
        D=D,
        K=K,
        torque_input=a.copy(),
        tip_force_input=tip_pos.copy(),
        hub_angle_map=a,
        tip_deflection_map=tip_def,
        tip_position_map=tip_pos,
        rigid_shape=rigid,
        frequencies_hz=modes.omega_rad_s / (2.0 * np.pi),
        beta_L=modes.beta_L.copy(),
        length_m=L,
        _amm=modes,
    )


# ---------------------------------------------------------------------------------------------
# FEM
# ---------------------------------------------------------------------------------------------


def fem_element_matrices(
    i: int,
    l: float,  # noqa: E741 (the thesis' element length)
    rho_A: float,
    EI: float,
) -> tuple[FloatArray, FloatArray]:
    """Element matrices of eq. 3.33 and 3.34 for element ``i`` (1-based) of length ``l``.

    Local coordinates ``[theta, v_i, s_i, v_{i+1}, s_{i+1}]``; the first row/column is the
    coupling of the rigid rotation ``x theta`` (``x = (i-1) l + s``, eq. 3.22-3.23) with the
    Hermite cubic shape functions (eq. 3.25, with the thesis' typo ``s^3/l^3`` in the second
    function corrected to ``s^3/l^2``).

    Returns
    -------
    M, K : ndarray, shape (5, 5)
    """
    m = np.array(
        [
            [
                140 * l**2 * (3 * i * i - 3 * i + 1),
                21 * l * (10 * i - 7),
                7 * l**2 * (5 * i - 3),
                21 * l * (10 * i - 3),
                -7 * l**2 * (5 * i - 2),
            ],
            [0, 156, 22 * l, 54, -13 * l],
            [0, 0, 4 * l**2, 13 * l, -3 * l**2],
            [0, 0, 0, 156, -22 * l],
            [0, 0, 0, 0, 4 * l**2],
        ],
        dtype=float,
    )
    m = np.triu(m) + np.triu(m, 1).T
    k = np.array(
        [
            [0, 0, 0, 0, 0],
            [0, 12, 6 * l, -12, 6 * l],
            [0, 6 * l, 4 * l**2, -6 * l, 2 * l**2],
            [0, -12, -6 * l, 12, -6 * l],
            [0, 6 * l, 2 * l**2, -6 * l, 4 * l**2],
        ],
        dtype=float,
    )
    return rho_A * l / 420.0 * m, EI / l**3 * k


def _hermite(sigma: FloatArray, l: float, derivative: int) -> FloatArray:  # noqa: E741
    s = np.asarray(sigma, dtype=float)
    if derivative == 0:
        return np.stack(
            [
                1 - 3 * s**2 + 2 * s**3,
                l * (s - 2 * s**2 + s**3),
                3 * s**2 - 2 * s**3,
                l * (-(s**2) + s**3),
            ],
            axis=-1,
        )
    if derivative == 1:
        return np.stack(
            [
                (-6 * s + 6 * s**2) / l,
                1 - 4 * s + 3 * s**2,
                (6 * s - 6 * s**2) / l,
                -2 * s + 3 * s**2,
            ],
            axis=-1,
        )
    if derivative == 2:
        return np.stack(
            [(-6 + 12 * s) / l**2, (-4 + 6 * s) / l, (6 - 12 * s) / l**2, (-2 + 6 * s) / l], axis=-1
        )
    raise BeamError(f"derivative must be 0, 1 or 2, got {derivative}")


def _fem_deflection_matrix(
    n: int, L: float, x: FloatArray, derivative: int, *, root_spring: bool = False
) -> FloatArray:
    l = L / n  # noqa: E741
    off = 1 if root_spring else 0  # s_1 (root slope) is coordinate 1 with a root spring
    nd = 1 + 2 * n + off
    out = np.zeros((len(x), nd))
    elem = np.minimum((x / l).astype(int), n - 1)  # 0-based element
    sigma = x / l - elem
    H = _hermite(sigma, l, derivative)  # (P, 4)
    for p, e in enumerate(elem):
        # global indices of [v_i, s_i, v_{i+1}, s_{i+1}] for 0-based element e (node e+1, e+2)
        for k in range(4):
            node = e + (k // 2)  # 0-based node index; node 0 is the clamped root
            if node == 0:
                if off and k % 2 == 1:
                    out[p, 1] += H[p, k]
                continue
            out[p, 1 + off + 2 * (node - 1) + (k % 2)] += H[p, k]
    return out


def fem_model(
    n_elements: int,
    boundary: Literal["hub", "clamped"],
    *,
    length_m: float,
    EI: float,
    rho_A: float,
    hub_inertia: float,
    tip_mass: float,
    tip_inertia: float,
    modal_zeta: float | Sequence[float],
    hub_friction: float = 0.0,
    root_compliance: float = 0.0,
) -> BeamModel:
    """Finite-element model of the slewing link (eq. 3.22-3.38).

    Coordinates ``[theta, v_2, s_2, ..., v_{n+1}, s_{n+1}]`` (root clamped in the rotating frame,
    ``v_1 = s_1 = 0``); ``J_h`` added to ``M[0, 0]``; tip mass and inertia couple to theta
    (``M[0,0] += m_p L^2 + J_p``, ``M[0, v_tip] += m_p L``, ``M[0, s_tip] += J_p``,
    ``M[v_tip, v_tip] += m_p``, ``M[s_tip, s_tip] += J_p``). Damping: modal, built from the
    model's own modes (the same model as the AMM's, in place of eq. 3.37's Rayleigh
    ``alpha M + beta K``): with the mass-normalized modes ``Phi`` of the free (hub) system,
    ``K Phi = M Phi Omega^2``, ``Phi^T M Phi = I``, ``C = M Phi_f diag(2 zeta omega_f)
    Phi_f^T M`` over the flexible modes (the rigid mode undamped), so every flexible mode has
    the ratio ``zeta`` (or mode ``j`` the ratio ``zeta_j``, :func:`mode_ratios`); plus hub
    friction ``b a a^T``.

    Parameters
    ----------
    n_elements : int
        Number of elements (the thesis: 1).
    boundary : {"hub", "clamped"}
        Only changes ``frequencies_hz``: ``clamped`` = theta fixed (row/column 0 dropped),
        ``hub`` = theta free (frequencies of the whole system without the rigid zero).
    length_m, EI, rho_A, hub_inertia, tip_mass, tip_inertia : float
        SI values.
    modal_zeta : float or sequence of float
        Damping ratio of every flexible mode, or of modes 1, 2, ... (as :func:`amm_model`).
    hub_friction : float
        Viscous hub friction [N m s/rad].
    root_compliance : float
        Torsional spring at the clamp in series with the beam [rad/(N m)]; when > 0 the root
        slope ``s_1`` becomes coordinate 1 with stiffness ``1 / c`` (0: rigid clamp,
        ``s_1 = 0``).

    Returns
    -------
    BeamModel
    """
    if not isinstance(n_elements, int | np.integer) or n_elements < 1:
        raise BeamError(f"n_elements must be an integer >= 1, got {n_elements!r}")
    if boundary not in ("hub", "clamped"):
        raise BeamError(f"boundary must be 'hub' or 'clamped', got {boundary!r}")
    if not (np.isfinite(root_compliance) and root_compliance >= 0.0):
        raise BeamError(f"root_compliance must be finite and >= 0, got {root_compliance!r}")
    n = int(n_elements)
    L = length_m
    l = L / n  # noqa: E741
    off = 1 if root_compliance > 0.0 else 0
    nd = 1 + 2 * n + off
    M = np.zeros((nd, nd))
    K = np.zeros((nd, nd))
    for i in range(1, n + 1):
        Me, Ke = fem_element_matrices(i, l, rho_A, EI)
        idx = [
            0,
            off + 1 + 2 * (i - 2),
            off + 2 + 2 * (i - 2),
            off + 1 + 2 * (i - 1),
            off + 2 + 2 * (i - 1),
        ]
        if i == 1:
            idx[2] = 1  # s_1 (only used with a root spring)
        keep = ([0, 2, 3, 4] if off else [0, 3, 4]) if i == 1 else [0, 1, 2, 3, 4]
        for a_ in keep:
            for b_ in keep:
                M[idx[a_], idx[b_]] += Me[a_, b_]
                K[idx[a_], idx[b_]] += Ke[a_, b_]
    vt, st = nd - 2, nd - 1
    M[0, 0] += hub_inertia + tip_mass * L**2 + tip_inertia
    M[0, vt] += tip_mass * L
    M[vt, 0] += tip_mass * L
    M[0, st] += tip_inertia
    M[st, 0] += tip_inertia
    M[vt, vt] += tip_mass
    M[st, st] += tip_inertia
    if off:
        K[1, 1] += 1.0 / root_compliance
    a = np.zeros(nd)
    a[0] = 1.0
    D = modal_damping(M, K, modal_zeta) + hub_friction * np.outer(a, a)
    tip_def = np.zeros(nd)
    tip_def[vt] = 1.0
    tip_pos = tip_def + L * a
    if boundary == "clamped":
        w2 = _generalized_eigvals(K[1:, 1:], M[1:, 1:])
    else:
        w2 = _generalized_eigvals(K, M)[1:]
    names = (
        "theta",
        *(("s1",) if off else ()),
        *[f"{kind}{k}" for k in range(2, n + 2) for kind in ("v", "s")],
    )
    return BeamModel(
        model="fem",
        boundary=boundary,
        coordinate_names=names,
        M=M,
        D=D,
        K=K,
        torque_input=a.copy(),
        tip_force_input=tip_pos.copy(),
        hub_angle_map=a,
        tip_deflection_map=tip_def,
        tip_position_map=tip_pos,
        rigid_shape=a.copy(),
        frequencies_hz=np.sqrt(np.maximum(w2, 0.0)) / (2.0 * np.pi),
        beta_L=None,
        length_m=L,
        _fem_elements=n,
        _fem_root_spring=bool(off),
    )


def mode_ratios(zeta: float | Sequence[float], n: int) -> FloatArray | float:
    """Damping ratios of ``n`` flexible modes (ascending frequency) from a float or a sequence.

    A float is returned as it is (every mode that ratio: the arithmetic of a single ratio stays
    the same); a sequence ``(zeta_1, zeta_2, ...)`` becomes an array of length ``n``, its last
    value repeated for the modes it does not name. Every ratio must be finite and >= 0.
    """
    if isinstance(zeta, int | float | np.floating):
        return float(zeta)
    z = np.asarray(zeta, dtype=float)
    if z.ndim != 1 or z.size == 0 or not np.all(np.isfinite(z)) or np.any(z < 0.0):
        raise BeamError(f"modal damping ratios must be finite and >= 0, got {zeta!r}")
    if z.size >= n:
        return z[:n].copy()
    return np.concatenate([z, np.full(n - z.size, z[-1])])


def modal_damping(M: FloatArray, K: FloatArray, zeta: float | Sequence[float]) -> FloatArray:
    """Damping matrix giving every flexible mode of ``(M, K)`` the ratio ``zeta``.

    ``zeta`` may be a sequence: mode ``j`` (ascending frequency) gets ``zeta_j``, the last
    ratio repeated for the higher modes (:func:`mode_ratios`).
    ``C = M Phi_f diag(2 zeta omega_f) Phi_f^T M`` with the mass-normalized eigenvectors of
    ``K phi = omega^2 M phi`` (``Phi^T M Phi = I``, so ``Phi^T C Phi = diag(2 zeta omega)``);
    modes with ``omega^2 <= 1e-9 max(omega^2)`` (the rigid hub rotation) get no damping.

    Parameters
    ----------
    M, K : ndarray, shape (n, n)
        Symmetric mass (positive definite) and stiffness (positive semi-definite) matrices.
    zeta : float or sequence of float
        Modal damping ratio (>= 0), or the ratios of flexible modes 1, 2, ...

    Returns
    -------
    ndarray, shape (n, n)
        Symmetric damping matrix.
    """
    if isinstance(zeta, int | float | np.floating) and zeta == 0.0:
        return np.zeros_like(M)
    w2, phi = eigh(K, M)
    flex = w2 > 1e-9 * max(float(np.max(w2)), 1e-300)
    w = np.sqrt(w2[flex])
    Mphi = M @ phi[:, flex]
    C = (Mphi * (2.0 * mode_ratios(zeta, int(w.size)) * w)) @ Mphi.T
    return np.asarray(0.5 * (C + C.T))


def _generalized_eigvals(K: FloatArray, M: FloatArray) -> FloatArray:
    """Sorted eigenvalues omega^2 of ``K v = omega^2 M v`` (M symmetric positive definite)."""
    return np.sort(eigh(K, M, eigvals_only=True))


def static_tip_stiffness(beam: BeamModel) -> float:
    """Return the static hub-to-tip stiffness of a beam model, ``F L^2 / y(L)`` [N m/rad].

    The hub is held (``theta = 0``, a Lagrange multiplier on ``hub_angle_map``) and a
    transverse force ``F`` acts at the tip; ``y(L)`` is the tip deflection relative to the hub's
    line. For a cantilever this is ``3 EI / L``; a root spring of compliance c in series gives
    ``1 / (L / (3 EI) + c)``. Exact for the FEM (cubic elements, any number); the AMM converges
    with the number of modes.
    """
    a = beam.hub_angle_map
    n = beam.ndof
    kkt = np.zeros((n + 1, n + 1))
    kkt[:n, :n] = beam.K
    kkt[:n, n] = a
    kkt[n, :n] = a
    rhs = np.concatenate([beam.tip_force_input, [0.0]])
    q = np.linalg.solve(kkt, rhs)[:n]
    return float(beam.length_m**2 / (beam.tip_deflection_map @ q))
