"""Linearization of a craft model about an operating point, and straight-ahead trim.

``linearize`` differentiates ``craft.derivatives`` numerically (central differences): the
container ship model is full of products and saturating rudder terms, and a hand-written
Jacobian would be one more place for the errors that (13.134) already shows (see
:func:`marine_gnc.models.container.linear_d13_model`).
"""

from __future__ import annotations

import numpy as np

from marine_gnc.models import container as cs
from marine_gnc.models.craft import Craft


def linearize(craft: Craft, x0: np.ndarray, u0: np.ndarray, v_c: np.ndarray | None = None,
              eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians A = df/dx, B = df/du of ``craft.derivatives`` at (x0, u0).

    Central differences with a step ``eps * max(1, |x_i|)`` per component (truncation error
    O(eps^2), round-off O(1e-16/eps)).

    Parameters
    ----------
    craft : Craft
    x0, u0 : array_like
        Operating point (state, actual actuator values).
    v_c : array_like, optional
        NED current (m/s), default none.
    eps : float
        Relative step.

    Returns
    -------
    A : (nx, nx) ndarray
    B : (nx, nu) ndarray
    """
    x0 = np.asarray(x0, dtype=float)
    u0 = np.asarray(u0, dtype=float)
    if x0.ndim != 1 or u0.ndim != 1:
        raise ValueError('x0 and u0 must be 1-D')
    if not (np.all(np.isfinite(x0)) and np.all(np.isfinite(u0))):
        raise ValueError('x0 and u0 must be finite')
    if not eps > 0.0:
        raise ValueError('eps must be > 0')
    v_c = np.zeros(3) if v_c is None else np.asarray(v_c, dtype=float)
    tau = np.zeros(6)

    def f(x, u):
        return craft.derivatives(x, u, v_c, tau)

    A = np.empty((x0.size, x0.size))
    for i in range(x0.size):
        h = eps * max(1.0, abs(x0[i]))
        dx = np.zeros_like(x0)
        dx[i] = h
        A[:, i] = (f(x0 + dx, u0) - f(x0 - dx, u0)) / (2.0 * h)
    B = np.empty((x0.size, u0.size))
    for j in range(u0.size):
        h = eps * max(1.0, abs(u0[j]))
        du = np.zeros_like(u0)
        du[j] = h
        B[:, j] = (f(x0, u0 + du) - f(x0, u0 - du)) / (2.0 * h)
    return A, B


def trim(craft: Craft, U0: float) -> tuple[np.ndarray, np.ndarray]:
    """Straight-ahead equilibrium at speed U0 (m/s) in calm water with the rudder amidships.

    The craft must provide ``trim_shaft_speed(U0)`` and ``initial_state(eta, nu, n)``
    (the container ship does).

    Returns
    -------
    x0 : ndarray
        State at heading 0, origin, u = U0, shaft speed at trim.
    u0 : ndarray
        [delta = 0, n = trim shaft speed (rad/s)].
    """
    n = craft.trim_shaft_speed(U0)
    nu = np.zeros(6)
    nu[0] = U0
    x0 = craft.initial_state(np.zeros(6), nu, n)
    u0 = np.zeros(len(craft.actuators))
    u0[1] = n
    return x0, u0


def rrd_form(craft: Craft, U0: float, eps: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """The container ship's own linearization at U0 in the form (13.134).

    States x = [v, p, r, phi, psi], input delta (rad); from :func:`linearize` at
    :func:`trim` (surge, position and shaft rows dropped: they decouple at the trim point to
    first order).
    """
    x0, u0 = trim(craft, U0)
    A, B = linearize(craft, x0, u0, eps=eps)
    idx = [cs.IV, cs.IP, cs.IR, cs.IPHI, cs.IPSI]
    return A[np.ix_(idx, idx)], B[idx][:, [cs.IDELTA]]
