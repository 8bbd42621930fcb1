"""The weighted generalized inverse (Handbook Section 12.3, (13.140), MSS ``alloc.m``).

Pure numpy. One implementation for the thrust allocation (:mod:`marine_gnc.allocation.
thrust_allocation`) and the energy-optimal fin + rudder design
(:func:`marine_gnc.control.rrd.force_lq`).
"""

from __future__ import annotations

import numpy as np


def generalized_inverse(B: np.ndarray, W: np.ndarray | None = None) -> np.ndarray:
    """Weighted generalized inverse B_w^dagger = W^-1 B^T (B W^-1 B^T)^-1 ((13.140), alloc.m).

    It minimizes f^T W f subject to B f = tau (Handbook Section 12.3).

    Parameters
    ----------
    B : numpy.ndarray
        r x n configuration matrix with full row rank r <= n.
    W : numpy.ndarray, optional
        n x n symmetric positive definite weight (default identity).

    Returns
    -------
    numpy.ndarray
        n x r matrix; f = B_w^dagger tau.

    Raises
    ------
    ValueError
        Wrong sizes, non-finite entries, B without full row rank, or a W that is not
        symmetric (to 1e-12 of its largest entry) or not positive definite (its smallest
        eigenvalue is given): the minimum of f^T W f under B f = tau is then not the formula
        (or does not exist).
    """
    B = np.asarray(B, dtype=float)
    if B.ndim != 2 or B.shape[0] > B.shape[1]:
        raise ValueError(f'B must be r x n with r <= n, got shape {B.shape}')
    n = B.shape[1]
    W = np.eye(n) if W is None else np.asarray(W, dtype=float)
    if W.shape != (n, n):
        raise ValueError(f'W must be {n} x {n}, got {W.shape}')
    if not (np.all(np.isfinite(B)) and np.all(np.isfinite(W))):
        raise ValueError('B and W must be finite')
    w_max = np.abs(W).max()
    asym = np.abs(W - W.T).max()
    if asym > 1e-12 * w_max:
        raise ValueError(f'W must be symmetric: max |W - W^T| = {asym:.3g} '
                         f'(max |W| = {w_max:.3g})')
    lam = np.linalg.eigvalsh(0.5 * (W + W.T))
    if not lam[0] > 1e-12 * max(lam[-1], 0.0):
        raise ValueError(f'W must be positive definite: smallest eigenvalue {lam[0]:.3g} '
                         f'(largest {lam[-1]:.3g})')
    WinvBT = np.linalg.solve(W, B.T)
    BWB = B @ WinvBT
    if np.linalg.matrix_rank(BWB) < B.shape[0]:
        raise ValueError('B W^-1 B^T is singular: B must have full row rank')
    return WinvBT @ np.linalg.inv(BWB)
