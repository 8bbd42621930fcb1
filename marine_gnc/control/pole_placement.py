"""Single-input pole placement by Ackermann's formula (pure numpy).

The one implementation of the package: the depth autopilot's pitch loop
(:class:`marine_gnc.control.depth.DepthSlidingMode`, (13.596) analogue) and the heading
sliding mode by eigenvalue decomposition (:class:`marine_gnc.control.heading.sliding_mode.
SlidingModeEigenLaw`, (13.596)-(13.597)) both place their poles with :func:`acker`.
"""

from __future__ import annotations

import numpy as np


def acker(A: np.ndarray, b: np.ndarray, poles) -> np.ndarray:
    """State-feedback gain k (A - b k^T has ``poles``) by Ackermann's formula.

    Hand-written rather than scipy.signal.place_poles because that refuses a pole of
    multiplicity larger than the number of inputs (the example of (13.609) places a double
    pole); the systems here are 2nd and 3rd order, so the formula is well conditioned
    enough.

    Parameters
    ----------
    A : (n, n) array_like
        System matrix.
    b : (n,) array_like
        Input vector.
    poles : sequence of n
        Desired closed-loop poles (complex ones in conjugate pairs).

    Returns
    -------
    (n,) ndarray
        The gain k.

    Raises
    ------
    ValueError
        When (A, b) is not controllable.
    """
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float).reshape(-1)
    n = A.shape[0]
    C = np.column_stack([np.linalg.matrix_power(A, i) @ b for i in range(n)])
    sv = np.linalg.svd(C, compute_uv=False)
    if sv[-1] <= 1e-9 * max(sv[0], 1e-300):
        raise ValueError(f'(A, b) is not controllable: controllability matrix singular '
                         f'values {sv}')
    coeffs = np.real(np.poly(np.asarray(poles, dtype=complex)))   # desired char. polynomial
    phiA = sum(c * np.linalg.matrix_power(A, n - i) for i, c in enumerate(coeffs))
    en = np.zeros(n)
    en[-1] = 1.0
    return en @ np.linalg.solve(C, phiA)
