"""Rounding-error bounds that tests derive their tolerances from (IEEE 754 binary64).

Bitwise equality holds for the same operations on the same data in the same order: in one
process, with the same array shapes. It does not hold across batch rows, batch sizes, the B = 1
float path against the batch path, processes or machines whenever a reduction is involved: a
matrix product's summation order is the BLAS kernel's, and the kernel OpenBLAS picks depends on
the CPU (Intel/AMD), on the shapes and on where in its block a row falls; numpy sums a
contiguous axis pairwise and a strided one in sequence. Elementwise +, -, *, / and sqrt are
correctly rounded, so they give the same bits everywhere on the same operands.

The bounds are the standard a priori ones (N. J. Higham, *Accuracy and Stability of Numerical
Algorithms*, 2nd ed., 2002, Lemma 3.1 and eqs. 3.4-3.5): with the unit roundoff u = 2^-53 and
gamma(n) = n u / (1 - n u), a sum or dot product of n terms evaluated in ANY order is within
gamma(n) * sum_i |x_i w_i| of the exact value, so two evaluations in two orders are within
twice that of each other.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

U = 2.0**-53  # unit roundoff of binary64 (round to nearest)


def gamma(n: int) -> float:
    """Higham's gamma_n = n u / (1 - n u): relative error bound of an n-term sum, any order."""
    if not 0 <= n * U < 1:
        raise ValueError(f"gamma({n}) is undefined")
    return n * U / (1.0 - n * U)


def sum_order_rtol(n_terms: int) -> float:
    """Relative distance of two sums of the same ``n_terms`` non-negative terms, any two orders.

    Each is within gamma(n - 1) * sum of the exact sum (the terms being >= 0, sum |terms| is the
    sum itself), so they are within 2 gamma(n - 1) of each other, relative to either (to first
    order in u).
    """
    return 2.0 * gamma(max(n_terms - 1, 1)) * (1.0 + 4.0 * U)


def fd_jacobian(
    step: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    x: NDArray[np.float64],
    scale: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Jacobian ``J`` (row convention: ``step(x + dx) ~ step(x) + dx @ J``) by central differences.

    For a piecewise-affine step (a plant with its hard stops and compliance limit) this is the
    matrix of the branch taken at ``x``, to ~u |step(x)| / h per entry: ``h = 1e-6 scale``.
    """
    n = x.shape[-1]
    J = np.empty((n, n))
    for i in range(n):
        h = 1e-6 * float(scale[i])
        e = np.zeros_like(x)
        e[..., i] = h
        J[i] = ((step(x + e) - step(x - e)) / (2.0 * h)).reshape(-1)
    return J


def propagated_bound(
    local: NDArray[np.float64], jacobians: Sequence[NDArray[np.float64]]
) -> NDArray[np.float64]:
    """``sum_k local[k] @ |J[k+1] ... J[K-1]|``, doubled: where step k's rounding ends up at K.

    ``local[k]`` bounds the difference two evaluations of step k add (rounding of different
    summation orders), ``jacobians[k]`` is step k's matrix (row convention). The doubling covers
    the rounding of the products formed here and of the difference quotients.
    """
    n = local.shape[1]
    total = np.zeros(n)
    power = np.eye(n)
    for k in range(local.shape[0] - 1, -1, -1):
        total += local[k] @ np.abs(power)
        power = jacobians[k] @ power
    return 2.0 * total


def assert_same_quantization(
    got: NDArray[np.float64],
    want: NDArray[np.float64],
    value: NDArray[np.float64],
    step: float,
    value_err: float | NDArray[np.float64],
    *,
    offset: float = 0.0,
) -> None:
    """Quantized readings of two computations of ``value`` that agree to ``value_err``.

    ``got`` and ``want`` (in the reading's units, multiples of ``step``) must be equal wherever
    ``value`` lies farther than ``value_err`` from a quantization boundary (``offset`` + k
    ``step``: 0 for floor, 0.5 for round to nearest), and within one ``step`` elsewhere.
    """
    got, want, value = np.asarray(got), np.asarray(want), np.asarray(value, dtype=np.float64)
    frac = value / step - offset
    near = np.abs(frac - np.round(frac)) * step <= np.asarray(value_err)
    diff = np.abs(np.asarray(got, dtype=np.float64) - np.asarray(want, dtype=np.float64))
    assert np.all(diff[~near] == 0.0), f"readings differ away from a boundary: {diff[~near].max()}"
    assert np.all(diff[near] <= step * (1.0 + 1e-12)), f"readings differ by {diff.max()} > {step}"
