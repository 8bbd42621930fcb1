"""Small dense convex QPs with a diagonal Hessian, behind one interface and three solvers.

    minimize    0.5 x^T diag(h) x
    subject to  A_eq x = b_eq,   A_in x <= b_in,   lb <= x[:nb] <= ub

The first ``nb`` variables carry simple bounds (the thrusts), the rest are free (the slacks of
the allocation problem). Pure numpy; the solver libraries are imported on first use.

Solvers
-------
``daqp``
    Dual active-set method (Arnstrom, Bemporad & Axehill 2022), simple bounds native.
``quadprog``
    Goldfarb-Idnani dual method (1983); bounds become two inequality rows each.
``scipy``
    ``scipy.optimize.minimize(method='SLSQP')`` with exact gradients and Jacobians: the
    general-purpose baseline that the benchmark measures the QP solvers against.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SOLVERS = ('daqp', 'quadprog', 'scipy')

#: What daqp takes as "no bound".
DAQP_INF = 1e30
#: the daqp module once imported (solve_daqp: an import statement costs 0.1 us a call)
_daqp = None
#: daqp's constraint types (equality rows 5) per problem size (:func:`daqp_sense`), built
#: once: the allocation solves problems of a handful of sizes every period
_daqp_args: dict = {}


class QPError(RuntimeError):
    """The QP solver did not return an optimal point."""


@dataclass
class QP:
    """Data of one problem (see the module docstring)."""

    h: np.ndarray
    A_eq: np.ndarray
    b_eq: np.ndarray
    A_in: np.ndarray
    b_in: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    #: [A_eq; A_in] when the caller built it so (rows A_eq then A_in): saves the stacking
    A_stack: np.ndarray | None = None
    #: diag(h) when the caller has it (a constant Hessian, built once)
    H: np.ndarray | None = None
    #: daqp's stacked bounds [ub; b_eq; b_in] and [lb; b_eq; -DAQP_INF] when the caller built
    #: them so (ub, b_eq, b_in and lb may be views into them): saves the concatenations
    bu: np.ndarray | None = None
    bl: np.ndarray | None = None

    @property
    def n(self) -> int:
        """Number of variables."""
        return self.h.size

    def violation(self, x: np.ndarray) -> float:
        """Largest violation of any constraint at x (0 when feasible)."""
        nb = self.lb.size
        v = [np.abs(self.A_eq @ x - self.b_eq).max(initial=0.0),
             (self.A_in @ x - self.b_in).max(initial=0.0),
             (self.lb - x[:nb]).max(initial=0.0), (x[:nb] - self.ub).max(initial=0.0)]
        return float(max(0.0, *v))


class StackedQP:
    """A :class:`QP` held as daqp takes it, for the allocation's per-call path.

    The stacked matrix A = [A_eq; A_in] and the stacked bounds bu = [ub; b_eq; b_in] and
    bl = [lb; b_eq; -DAQP_INF] are the data; the Hessian is the identity (whitened
    variables, ``h`` its diagonal of ones) unless ``H`` is another one. The fields of
    :class:`QP` (A_eq, b_eq, A_in, b_in, lb, ub) are views into them, made when read: a
    period reads none of them in the usual case, and six views and a dataclass cost about
    as much as the arithmetic that fills the data.
    """

    __slots__ = ('h', 'H', 'A_stack', 'bu', 'bl', 'nb', 'm_eq', 'unit', 'sense')

    def __init__(self, h: np.ndarray, H: np.ndarray, A_stack: np.ndarray, bu: np.ndarray,
                 bl: np.ndarray, nb: int, m_eq: int, unit: bool = True,
                 sense: np.ndarray | None = None):
        self.h, self.H, self.A_stack, self.bu, self.bl = h, H, A_stack, bu, bl
        #: simple bounds (the first nb variables) and equality rows (the first of A)
        self.nb, self.m_eq = nb, m_eq
        #: True: H is the identity (daqp then takes the problem as its LDP form)
        self.unit = unit
        #: :func:`daqp_sense` of the problem when the caller has it
        self.sense = sense

    @property
    def n(self) -> int:
        """Number of variables."""
        return self.h.size

    @property
    def A_eq(self) -> np.ndarray:
        return self.A_stack[:self.m_eq]

    @property
    def A_in(self) -> np.ndarray:
        return self.A_stack[self.m_eq:]

    @property
    def b_eq(self) -> np.ndarray:
        return self.bu[self.nb:self.nb + self.m_eq]

    @property
    def b_in(self) -> np.ndarray:
        return self.bu[self.nb + self.m_eq:]

    @property
    def lb(self) -> np.ndarray:
        return self.bl[:self.nb]

    @property
    def ub(self) -> np.ndarray:
        return self.bu[:self.nb]

    violation = QP.violation


def daqp_sense(nb: int, m_eq: int, m_in: int) -> np.ndarray:
    """daqp's constraint types of a problem with ``nb`` simple bounds, then ``m_eq`` equality
    rows (5) and ``m_in`` inequality rows (0), built once per size (read-only)."""
    args = _daqp_args.get((nb, m_eq, m_in))
    if args is None:
        if len(_daqp_args) >= 64:
            _daqp_args.clear()
        args = np.zeros(nb + m_eq + m_in, dtype=np.int32)
        args[nb:nb + m_eq] = 5
        args.setflags(write=False)
        _daqp_args[nb, m_eq, m_in] = args
    return args


def solve_daqp(qp: QP | StackedQP, tol: float = 1e-10) -> np.ndarray:
    """Solve with daqp; simple bounds on the first variables, equality rows by ``sense``."""
    global _daqp
    daqp = _daqp
    if daqp is None:
        import daqp  # lazy: an optional solver (available() tells)
        _daqp = daqp
    # (a copy of sense each call: daqp marks its active set in it, a warm start if reused)
    if type(qp) is StackedQP and qp.unit:
        A = qp.A_stack
        sense = qp.sense
        if sense is None:
            sense = daqp_sense(qp.nb, qp.m_eq, A.shape[0] - qp.m_eq)
        # H = I and f = 0 passed as None: daqp's LDP form (min 0.5 |x|^2) without factoring
        # the identity, the same floats (its Cholesky factor and inverse are exactly I) at
        # 1 us less a call
        x, _, flag, _ = daqp.solve(None, None, A, qp.bu, qp.bl, sense.copy(), primal_tol=tol)
    else:
        nb, m_eq, m_in, n = qp.lb.size, qp.b_eq.size, qp.b_in.size, qp.n
        A = np.vstack((qp.A_eq, qp.A_in)) if qp.A_stack is None else qp.A_stack
        bu, bl = qp.bu, qp.bl           # daqp reads them, does not write them
        if bu is None:
            bu = np.concatenate((qp.ub, qp.b_eq, qp.b_in))
            bl = np.concatenate((qp.lb, qp.b_eq, np.full(m_in, -DAQP_INF)))
        H = np.diag(qp.h) if qp.H is None else qp.H    # daqp reads H and f, does not write
        x, _, flag, _ = daqp.solve(H, np.zeros(n), A, bu, bl, daqp_sense(nb, m_eq, m_in).copy(),
                                   primal_tol=tol)
    if flag not in (1, 2):
        raise QPError(f'daqp exit flag {flag}')
    return x        # a new float64 array (daqp's own)


def solve_quadprog(qp: QP) -> np.ndarray:
    """Solve with quadprog (constraints as C^T x >= b, equalities first)."""
    import quadprog  # lazy: an optional solver (available() tells)
    nb = qp.lb.size
    n = qp.n
    eye = np.eye(nb, n)
    C = np.vstack((qp.A_eq, -qp.A_in, eye, -eye)).T
    b = np.concatenate((qp.b_eq, -qp.b_in, qp.lb, -qp.ub))
    # factorized=True takes R^-1 with H = R^T R; for a diagonal H that is exact and cheap.
    try:
        x = quadprog.solve_qp(np.diag(1.0 / np.sqrt(qp.h)), np.zeros(n), C, b,
                              qp.b_eq.size, factorized=True)[0]
    except ValueError as exc:  # quadprog reports infeasibility as ValueError
        raise QPError(f'quadprog: {exc}') from exc
    return np.asarray(x, dtype=float)


def solve_scipy(qp: QP, x0: np.ndarray | None = None, tol: float = 1e-8) -> np.ndarray:
    """Solve with SLSQP (general-purpose SQP) using exact derivatives.

    SLSQP's stopping test is absolute on the objective, so the objective is divided by its
    value at the minimum-norm point of the equality constraints (a lower bound of the
    optimum); that point is also the default start.
    """
    from scipy.optimize import minimize  # lazy: scipy.optimize, 0.1 s at start-up
    nb = qp.lb.size
    y_eq = np.linalg.lstsq(qp.A_eq, qp.b_eq, rcond=None)[0] if qp.b_eq.size else np.zeros(qp.n)
    scale = max(float(y_eq @ (qp.h * y_eq)), 1e-12)
    h = qp.h / scale
    bounds = [(lo, hi) for lo, hi in zip(qp.lb, qp.ub)] + [(None, None)] * (qp.n - nb)
    cons = [{'type': 'eq', 'fun': lambda x: qp.A_eq @ x - qp.b_eq, 'jac': lambda x: qp.A_eq},
            {'type': 'ineq', 'fun': lambda x: qp.b_in - qp.A_in @ x,
             'jac': lambda x: -qp.A_in}]
    if x0 is None:
        x0 = y_eq
    res = minimize(lambda x: 0.5 * x @ (h * x), x0, jac=lambda x: h * x, method='SLSQP',
                   bounds=bounds, constraints=cons, options={'ftol': tol, 'maxiter': 500})
    # Exit mode 8 (positive directional derivative in the line search) is SLSQP running out
    # of precision at the optimum; accept it when the point is feasible.
    if not res.success and not (res.status == 8 and qp.violation(res.x) <= 1e-7):
        raise QPError(f'SLSQP: {res.message}')
    return np.asarray(res.x, dtype=float)


def available(solver: str) -> bool:
    """True when the solver's library can be imported (scipy always can)."""
    if solver not in SOLVERS:
        return False
    if solver == 'scipy':
        return True
    try:
        __import__(solver)
    except ImportError:
        return False
    return True


def solve(qp: QP, solver: str = 'daqp') -> np.ndarray:
    """Solve ``qp`` with the named solver (one of :data:`SOLVERS`)."""
    if solver == 'daqp':
        return solve_daqp(qp)
    if solver == 'quadprog':
        return solve_quadprog(qp)
    if solver == 'scipy':
        return solve_scipy(qp)
    raise ValueError(f'unknown QP solver "{solver}"; choose one of {", ".join(SOLVERS)}')
