"""Thrust allocation: generalized force tau = [X, Y, N] to thrusts, angles and shaft speeds.

Pure numpy/scipy (plus the QP solver libraries through :mod:`marine_gnc.allocation.qp`).

The problem is posed on the *extended thrust* vector f (Handbook Section 12.3, Sordalen 1997):
a tunnel or main thruster gives one component, an azimuth two (Fx, Fy), so tau = B f with a
constant 3 x n_ext matrix B (:attr:`ThrusterLayout.B_ext`; T in (13.137)).

Two methods:

* :func:`generalized_inverse` / :meth:`ThrustAllocator.pinv`: the weighted generalized inverse
  f = W^-1 B^T (B W^-1 B^T)^-1 tau (T_w^dagger of (13.140), MSS ``alloc.m``), unconstrained.
* :meth:`ThrustAllocator.allocate`: a QP on f and a slack s in R^3,

      min  f^T W f + s^T Q s    s.t.  B f = tau + s,  f in F(previous, dt, failed)

  with Q >> W, so tau is met whenever it is feasible and approximated in the Q-weighted
  least-squares sense otherwise. The problem is solved in scaled variables
  (f_j / max_thrust_j, tau_i / capability_i, so that forces of 1e5 N and moments of 1e7 N m
  meet a well-conditioned problem), whitened to an identity Hessian for the solver.
  The penalty leaves a residual of order multiplier / Q (about 1e-8 relative inside the
  capability, more near its boundary); when that residual is small but not negligible, a
  second QP with B f = tau as a hard constraint (the limit Q -> inf) removes it, and is
  discarded if infeasible (not solved when the first QP's cost already proves that).

The constraint set F, per healthy actuator
------------------------------------------
* Magnitude: tunnel and main |f| <= max_thrust; azimuth (Fx, Fy) inside the regular polygon
  with ``polygon_sides`` vertices on the circle of radius max_thrust (inscribed, so the
  thrust magnitude never exceeds max_thrust).
* Only with ``previous`` and ``dt`` (the command of the last period): tunnel and main
  |f - f_prev| <= rate_limit dt. For an azimuth at previous thrust T_p and angle a_p, with
  delta = max_angle_rate dt < pi/2:

  - slew sector: two half-planes through the origin keep the direction in
    [a_p - delta, a_p + delta] (convex since 2 delta < pi; thrust >= 0 follows);
  - thrust rate: T_p - rate_limit dt <= d_p . f <= (T_p + rate_limit dt) cos(delta), with
    d_p = (cos a_p, sin a_p). Inside the sector this bounds the magnitude:
    |f| >= d_p . f and |f| = d_p . f / cos(angle change) <= T_p + rate_limit dt. It is the
    plant's own limit (thrust magnitude rate, :class:`ThrusterDynamics`) without the
    coupling of turning to thrust rate that a box on (Fx, Fy) would add.

  When delta >= pi/2 (very long dt) the sector becomes one half-plane (delta < pi) or
  nothing, and the thrust rate a box |Fx - Fx_p|, |Fy - Fy_p| <= rate_limit dt / sqrt(2)
  (which bounds the magnitude rate by rate_limit). The same box is used if the radial band
  above were empty.
* ``previous`` is first projected into the magnitude limits (radially for an azimuth, which
  keeps its angle), so F always contains the projected previous command: with rate limits the
  set of feasible tau depends on the previous command, but the QP is never infeasible.
* A failed actuator's columns are removed; it is commanded zero thrust and keeps its angle.
* An azimuth left at zero thrust is turned at its slew rate towards the direction it has in
  the magnitude-limited optimum, so that the sector cannot park it for good where it is of
  no use (:meth:`ThrustAllocator._turn_idle`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from operator import gt, mul
import warnings

import numpy as np

from marine_gnc.allocation import qp as qpmod
# the unconstrained method; re-exported here, where the allocation API is
from marine_gnc.allocation.pinv import generalized_inverse  # noqa: F401
from marine_gnc.core.kinematics import ssa
from marine_gnc.models.thrusters import ThrusterLayout

# Solver choice by bench/bench_allocation.py (supply vessel: 9 variables, 3 equalities, 32
# polygon + up to 8 rate/slew rows; 200 random tau; best of 5 interleaved passes; 2 cores):
# per QP solve daqp 17 µs, quadprog 24-28 µs, scipy SLSQP 690-1100 µs (and SLSQP failed on
# 15 of the 200); whole allocate() call 81-93 / 85-131 / 790-1200 µs. daqp is the fastest,
# agrees with quadprog to 1e-12 and takes simple bounds natively, so it is the default;
# quadprog is the fallback. The set-up around the solve (issue 17: the stacked constraint
# matrix filled in place, the residual and shaft speeds in floats, the same floats as
# before) took the whole call on the dp_demo sequence of 3000 allocations from 117-119 us
# to 77-85 us (min of 12 interleaved passes, 2 cores; the solve is about 17 us of it).
# In the DP loop (bench_allocation.py --dp-demo 600: dp_demo in process, caches as cold as
# the loop leaves them), the bounds, rows and results in floats from per-structure templates
# and the phase-2 infeasibility test took AllocationLoop.on_tau from 65 to 47 us per period
# and allocate from 50 to 38 us per call (medians of 8 interleaved runs, 2 busy cores);
# daqp.solve itself is about 7 us of a call there, 2.5 us of it inside the solver.
# Issue 29: one buffer per pattern of rate/slew rows filled by one indexed assignment, daqp
# given H = I and f = 0 as None (its LDP form, 1 us less a solve) and the residual in floats
# took a replay of dp_demo's 3000 periods from 44 to 39 us per on_tau and from 36 to 31 us
# per allocate (min of 6 interleaved runs on 2 loaded cores; the same floats throughout).
# What is left is about a third each: the Python set-up, daqp.solve (its wrapper's buffer
# and result handling is 3.5 of its 5.5 us) and the result.
# Issue 29, round 2: _turn_idle's magnitude-limited allocation computed only for the thrusts
# and angles it reads (_free), clamps as conditionals, the result's dataclass made
# positionally took the replay from 26.6-27.5 to 24.5-25.0 us per allocate (min of 9
# interleaved runs, 2 loaded cores; the same floats). daqp's Model (a workspace set up
# once, updated per call) gives the same bits but was 0.5 us slower a solve than solve().
DEFAULT_SOLVER = 'daqp'

#: Weighted residual (scaled units, 1 = capability) below which tau counts as achieved.
FEASIBLE_TOL = 1e-6
#: A phase-1 residual above PHASE2_REL x |tau| (weighted) and below PHASE2_ABS (fraction of
#: capability) triggers the hard-equality phase 2 (see allocate()). Inside the capability the
#: penalty's relative residual is about 1e-8, so phase 2 runs only near the boundary.
PHASE2_REL = 1e-7
PHASE2_ABS = 1e-2


@dataclass
class ActuatorState:
    """Per-actuator thrust (N, signed for tunnel/main, >= 0 for azimuths) and angle (rad).

    :class:`AllocationResult` and :class:`marine_gnc.models.thrusters.ThrusterDynamics` have
    the same two attributes, so either can be passed as ``previous``.
    """

    thrust: np.ndarray
    angle: np.ndarray


@dataclass
class AllocationResult:
    """Outcome of one allocation.

    Attributes
    ----------
    f_ext : numpy.ndarray
        Extended thrust vector (n_ext), N.
    thrust, angle, shaft_speed : numpy.ndarray
        Per actuator (layout order): thrust (N), angle (rad), shaft speed (rad/s).
    tau_requested, tau_achieved : numpy.ndarray
        [X, Y, N]; tau_achieved = B f_ext.
    residual : numpy.ndarray
        tau_achieved - tau_requested.
    residual_norm : float
        Residual in the QP's weighting: sqrt(sum dof_weights_i (residual_i / tau_scale_i)^2).
    feasible : bool
        residual_norm <= FEASIBLE_TOL.
    failed : numpy.ndarray
        Boolean mask of the actuators left out.
    method : str
        ``qp`` or ``pinv``; solver names the QP solver that produced the point.
    """

    f_ext: np.ndarray
    thrust: np.ndarray
    angle: np.ndarray
    shaft_speed: np.ndarray
    tau_requested: np.ndarray
    tau_achieved: np.ndarray
    residual: np.ndarray
    residual_norm: float
    feasible: bool
    failed: np.ndarray
    method: str
    solver: str = ''


@dataclass
class _Structure:
    """Index bookkeeping for one set of healthy actuators (cached per failure mask)."""

    cols: np.ndarray           # healthy extended columns
    Bn: np.ndarray             # scaled B on those columns (3 x m)
    h: np.ndarray              # cost diagonal in x (m + 3)
    sqrt_h: np.ndarray
    A_eq: np.ndarray           # [Bn, -I]
    poly_A: np.ndarray         # polygon rows (scaled) for healthy azimuths, m + 3 columns
    poly_b: np.ndarray
    fixed: list = field(default_factory=list)   # (actuator, local column)
    azi: list = field(default_factory=list)     # (actuator, local x column, local y column)
    # the rows in whitened variables (divided by sqrt_h), built once: they do not change
    A_eq_w: np.ndarray | None = None
    poly_A_w: np.ndarray | None = None
    # [A_eq_w; poly_A_w]: the constant top of the solver's stacked constraint matrix
    A_top: np.ndarray | None = None
    ones: np.ndarray | None = None      # the whitened Hessian's diagonal (read-only)
    H: np.ndarray | None = None         # diag(ones), for the solvers
    H_hard: np.ndarray | None = None    # the phase-2 Hessian (no slack columns)
    thrust_cost: float = 0.0            # sum of h over the thrust columns (y^T y at |x| = 1)
    # per-call set-up in floats: sqrt(h); the healthy columns and their max thrust (f =
    # scale x); the healthy azimuths (index, zero-thrust threshold); the failed ones
    w: list = field(default_factory=list)
    col_list: list = field(default_factory=list)
    scale: list = field(default_factory=list)
    azimuths: list = field(default_factory=list)
    failed: list = field(default_factory=list)
    # daqp's stacked matrix and bounds [ub; b_eq; b_in] and [lb; b_eq; -inf]: the constant
    # rows, polygon right-hand side and -inf, with room for the most rate and slew rows
    # (zero; read-only)
    A0: np.ndarray | None = None
    bu0: np.ndarray | None = None
    bl0: np.ndarray | None = None
    # per pattern of rate and slew rows (the row count after each azimuth): A, bu and bl
    # in one buffer, its constant part, and where the per-call values go (_template)
    templates: dict = field(default_factory=dict)
    # st.fixed and st.azi with what _build reads of each (limits, sqrt(h) of the columns)
    fixed_limits: list = field(default_factory=list)
    azi_limits: list = field(default_factory=list)
    all_cols: bool = False      # col_list is every extended column (none failed)


class ThrustAllocator:
    """Allocation for one :class:`ThrusterLayout` (3 DOF).

    Parameters
    ----------
    layout : ThrusterLayout
        The actuators.
    weights : array_like, optional
        Per-actuator cost weight on the squared normalized thrust (f / max_thrust)^2, default 1
        (equal utilization; W = diag(w / max_thrust^2) in SI units).
    slack_weight : float
        Q relative to the thrust cost, in scaled units (residual as a fraction of the
        capability). 1e8 leaves about 1e-8 relative on a feasible tau, which the phase-2
        solve then removes near the capability boundary (see :meth:`allocate`).
    dof_weights : array_like
        Relative weights of the X, Y, N residuals when tau cannot be met (Q = slack_weight
        diag(dof_weights)); raise N to keep heading before position under saturation.
    polygon_sides : int
        Sides of the regular polygon inscribed in an azimuth's thrust circle (>= 8).
    solver : str
        ``daqp`` (default, fastest by benchmark), ``quadprog`` or ``scipy``.
    """

    def __init__(self, layout: ThrusterLayout, weights=None, slack_weight: float = 1e8,
                 dof_weights=(1.0, 1.0, 1.0), polygon_sides: int = 16,
                 solver: str = DEFAULT_SOLVER):
        self.layout = layout
        self.n = layout.n
        self.n_ext = layout.n_ext
        self.B = layout.B_ext
        self.max_thrust = np.array([t.max_thrust for t in layout.thrusters])
        w = np.ones(self.n) if weights is None else np.asarray(weights, dtype=float)
        if w.shape != (self.n,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ValueError(f'weights must be {self.n} positive finite numbers, got {weights}')
        self.weights = w
        if not (math.isfinite(slack_weight) and slack_weight > 0):
            raise ValueError(f'slack_weight must be > 0, got {slack_weight}')
        self.slack_weight = float(slack_weight)
        dw = np.asarray(dof_weights, dtype=float)
        if dw.shape != (3,) or not np.all(np.isfinite(dw)) or np.any(dw <= 0):
            raise ValueError(f'dof_weights must be 3 positive numbers, got {dof_weights}')
        self.dof_weights = dw
        if int(polygon_sides) != polygon_sides or polygon_sides < 8:
            raise ValueError(f'polygon_sides must be an integer >= 8, got {polygon_sides}')
        self.polygon_sides = int(polygon_sides)
        if solver not in qpmod.SOLVERS:
            raise ValueError(f'unknown solver "{solver}"; choose one of {qpmod.SOLVERS}')
        if not qpmod.available(solver):
            # e.g. a rosdep install without daqp (it has no rosdep key): say so and go on.
            alt = next(s for s in qpmod.SOLVERS if qpmod.available(s))
            warnings.warn(f'QP solver "{solver}" is not installed; using "{alt}"',
                          RuntimeWarning, stacklevel=2)
            solver = alt
        self.solver = solver
        self._act = np.array([i for i, _ in layout.columns])
        self._cols_of = [[j for j, (ii, _) in enumerate(layout.columns) if ii == i]
                         for i in range(self.n)]
        self._is_azi = np.array([t.kind == 'azimuth' for t in layout.thrusters])
        self._min_thrust = np.where(self._is_azi, 0.0, -self.max_thrust)
        self._col_scale = self.max_thrust[self._act]          # f_j = col_scale_j * x_j
        #: W in SI units (n_ext x n_ext), used by the generalized inverse too.
        self.W = np.diag(self.weights[self._act] / self._col_scale ** 2)
        phi = 2.0 * math.pi * (np.arange(self.polygon_sides) + 0.5) / self.polygon_sides
        self._poly_n = np.column_stack((np.cos(phi), np.sin(phi)))
        self._poly_c = math.cos(math.pi / self.polygon_sides)
        self._sector = 2.0 * math.pi / self.polygon_sides      # between polygon normals
        # Per actuator, in Python floats for the per-call loops (numpy indexing of single
        # elements costs more than their arithmetic): (min thrust, max thrust,
        # max thrust * cos(pi / sides) for an azimuth or None).
        self._limits = [(float(lo), float(hi), float(hi) * self._poly_c if azi else None)
                        for lo, hi, azi in zip(self._min_thrust, self.max_thrust,
                                               self._is_azi)]
        self._max_thrust = [hi for _, hi, _ in self._limits]
        self._cache: dict = {}
        self._per_dt: dict = {}
        self._cap_cache: dict = {}
        self.tau_scale = np.ones(3)
        cap = self.capability()[1]
        # Residuals are measured as fractions of the pure capability; an unactuated DOF keeps 1.
        self.tau_scale = np.where(cap > 1e-9, cap, 1.0)
        self._cache.clear()     # structures built above used the provisional scale
        # the residual weighting in floats for the per-call path (weighted_residual)
        self._scale = self.tau_scale.tolist()
        self._dof_w = self.dof_weights.tolist()

    # ----------------------------------------------------------------- input checks
    def failed_mask(self, failed=None) -> np.ndarray:
        """Boolean mask (n) from None, a mask, or an iterable of actuator names/indices."""
        if isinstance(failed, np.ndarray) and failed.dtype == bool:
            if failed.shape != (self.n,):
                raise ValueError(f'failed mask must have {self.n} entries, got {failed.shape}')
            return failed.copy()
        mask = np.zeros(self.n, dtype=bool)
        if failed is None:
            return mask
        for item in failed:
            if isinstance(item, str):
                try:
                    mask[self.layout.index(item)] = True
                except KeyError:
                    raise ValueError(f'unknown actuator "{item}"; known: '
                                     f'{", ".join(self.layout.names)}') from None
            elif isinstance(item, (int, np.integer)) and not isinstance(item, bool):
                if not 0 <= item < self.n:
                    raise ValueError(f'actuator index {item} out of range 0..{self.n - 1}')
                mask[item] = True
            else:
                raise ValueError(f'failed entries must be names or indices, got {item!r}')
        return mask

    @staticmethod
    def _tau(tau) -> np.ndarray:
        if type(tau) is np.ndarray and tau.dtype == np.float64 and tau.shape == (3,):
            t0, t1, t2 = tau.tolist()
            if math.isfinite(t0) and math.isfinite(t1) and math.isfinite(t2):
                return tau
        t = np.asarray(tau, dtype=float)
        if t.shape != (3,):
            raise ValueError(f'tau must be [X, Y, N] (3 values), got shape {t.shape}')
        if not np.isfinite(t).all():
            raise ValueError(f'tau must be finite, got {t}')
        return t

    def _previous(self, previous) -> tuple[list, list]:
        """Previous thrust/angle per actuator, checked, as lists of floats."""
        try:
            T, a = previous.thrust, previous.angle
        except AttributeError:
            raise ValueError('previous must have per-actuator thrust and angle arrays') from None
        # (float arrays, as the loop passes them, as they are: asarray costs 0.1 us each)
        if type(T) is not np.ndarray or T.dtype != np.float64:
            T = np.asarray(T, dtype=float)
        if type(a) is not np.ndarray or a.dtype != np.float64:
            a = np.asarray(a, dtype=float)
        if T.shape != (self.n,) or a.shape != (self.n,):
            raise ValueError(f'previous thrust and angle must have {self.n} entries')
        Tl, al = T.tolist(), a.tolist()
        if not all(map(math.isfinite, Tl + al)):
            raise ValueError('previous thrust and angle must be finite')
        return Tl, al

    # ----------------------------------------------------------------- problem set-up
    def _structure(self, failed: np.ndarray) -> _Structure:
        key = failed.tobytes()
        st = self._cache.get(key)
        if st is not None:
            return st
        healthy_cols = [j for j, (i, _) in enumerate(self.layout.columns) if not failed[i]]
        cols = np.array(healthy_cols, dtype=int)
        m = cols.size
        Bn = (self.B[:, cols] * self._col_scale[cols]) / self.tau_scale[:, None]
        h = np.concatenate((self.weights[self._act[cols]],
                            self.slack_weight * self.dof_weights))
        A_eq = np.hstack((Bn, -np.eye(3)))
        local = {int(c): k for k, c in enumerate(cols)}
        fixed, azi = [], []
        rows = []
        for i, t in enumerate(self.layout.thrusters):
            if failed[i]:
                continue
            js = [local[j] for j, (ii, _) in enumerate(self.layout.columns) if ii == i]
            if t.kind == 'azimuth':
                jx, jy = js
                azi.append((i, jx, jy))
                block = np.zeros((self.polygon_sides, m + 3))
                block[:, jx] = self._poly_n[:, 0]
                block[:, jy] = self._poly_n[:, 1]
                rows.append(block)
            else:
                fixed.append((i, js[0]))
        poly_A = np.vstack(rows) if rows else np.zeros((0, m + 3))
        poly_b = np.full(poly_A.shape[0], self._poly_c)
        st = _Structure(cols, Bn, h, np.sqrt(h), A_eq, poly_A, poly_b, fixed, azi)
        st.A_eq_w, st.poly_A_w = st.A_eq / st.sqrt_h, st.poly_A / st.sqrt_h
        st.A_top = np.vstack((st.A_eq_w, st.poly_A_w))
        st.ones = np.ones(m + 3)
        st.H = np.diag(st.ones)      # writable: daqp takes no read-only buffer (nor writes it)
        st.H_hard = np.diag(st.ones[:m])
        st.thrust_cost = float(h[:m].sum())
        st.w, st.col_list = st.sqrt_h.tolist(), cols.tolist()
        st.all_cols = st.col_list == list(range(self.n_ext))
        st.scale = self._col_scale[cols].astype(float).tolist()
        st.azimuths = [(i, 1e-6 * self._limits[i][1]) for i, _, _ in azi]
        st.failed = np.flatnonzero(failed).tolist()
        st.fixed_limits = [(i, j) + self._limits[i][:2] for i, j in fixed]
        st.azi_limits = [(i, jx, jy) + self._limits[i] + (st.w[jx], st.w[jy])
                         for i, jx, jy in azi]
        # at most four rate and slew rows per azimuth (two sector rays, two radial rows)
        room = np.zeros(4 * len(azi))
        st.A0 = np.vstack((st.A_top, np.zeros((room.size, m + 3))))
        st.bu0 = np.concatenate((np.zeros(m + 3), poly_b, room))
        st.bl0 = np.concatenate((np.zeros(m + 3), np.full(poly_b.size + room.size,
                                                          -qpmod.DAQP_INF)))
        for a in (st.ones, st.A0, st.bu0, st.bl0):
            a.setflags(write=False)
        self._cache[key] = st
        return st

    def build_qp(self, tau, previous=None, dt: float | None = None, failed=None):
        """The scaled QP of :meth:`allocate` (for tests and benchmarks).

        Returns
        -------
        (qp.QP, _Structure, numpy.ndarray)
            Problem, index structure, and the failure mask. The variables are
            y = sqrt(h) x with x = [f_healthy / max_thrust, s / tau_scale] and h the diagonal
            of the cost (weights, then slack_weight * dof_weights); the Hessian is I.
        """
        problem, st, mask = self._build(tau, previous, dt, failed)[:3]
        # the fields of QP, and copies: the problem is the caller's (the per-call one may
        # hold views into buffers)
        A, bu, bl = problem.A_stack.copy(), problem.bu.copy(), problem.bl.copy()
        nb, me = problem.nb, problem.m_eq
        return (qpmod.QP(problem.h, A[:me], bu[nb:nb + me], A[me:], bu[nb + me:], bl[:nb],
                         bu[:nb], A_stack=A, H=problem.H, bu=bu, bl=bl), st, mask)

    def _build(self, tau, previous, dt, failed):
        tau = self._tau(tau)
        mask = self.failed_mask(failed)
        st = self._structure(mask)
        m = st.cols.size
        prev = None
        lb, ub = [-1.0] * m, [1.0] * m
        # rate and slew rows, whitened: two entries each, right-hand sides; the row count
        # after each azimuth (the rows' pattern)
        coef: list = []
        rhs: list = []
        ends = []
        if previous is not None:
            if dt is None or not (math.isfinite(dt) and dt > 0):
                raise ValueError(f'dt must be a positive number with previous, got {dt}')
            Tl, al = prev = self._previous(previous)
            per = self._dt_limits(dt)
            # Each previous thrust projected into the magnitude limits first, in floats: the
            # operations of the array form (clip; mod, cos, minimum for an azimuth). The
            # min/max calls written as conditionals, which give the same floats (lo <= hi;
            # NaN and -0.0 too: the value of min(max(x, lo), hi) is x unless x < lo or
            # x > hi, that of max(-1.0, v) is v unless not v > -1.0) at a tenth of the cost.
            for i, j, lo, hi in st.fixed_limits:
                T, d = Tl[i], per[i][0]
                T = lo if T < lo else (hi if T > hi else T)
                v = (T - d) / hi
                lb[j] = v if v > -1.0 else -1.0
                v = (T + d) / hi
                ub[j] = v if v < 1.0 else 1.0
            sector, half = self._sector, 0.5 * self._sector
            for i, jx, jy, lo, hi, hi_c, wx, wy in st.azi_limits:
                # Radially into the inscribed polygon (angle, and so the sector, kept): its
                # support in direction a is cos(pi/N) / cos(angle to the nearest facet normal,
                # the normals at (k + 1/2) sector).
                a, T = al[i], Tl[i]
                T = lo if T < lo else (hi if T > hi else T)
                c = hi_c / math.cos(abs(a % sector - half))
                T = c if c < T else T               # min(T, c)
                self._azimuth_rows(T / hi, a, per[i], wx, wy, jx, jy, lb, ub, coef, rhs)
                ends.append(len(rhs))
        problem, tau_f = self._stack(st, tau, lb, ub, coef, rhs, tuple(ends))
        return problem, st, mask, prev, tau_f

    def _stack(self, st: _Structure, tau: np.ndarray, lb: list, ub: list, coef: list,
               rhs: list, ends: tuple) -> tuple[qpmod.StackedQP, list]:
        """The whitened QP, stacked as daqp takes it, and tau as the QP has it (b_eq
        tau_scale, elementwise in floats as numpy does).

        Whitened variables y = sqrt(h) x give the solvers an identity Hessian: with h
        spanning 1..1e8 (thrust vs slack), quadprog returned suboptimal points otherwise.
        [A_eq; A_in] and daqp's stacked bounds are one buffer (:meth:`_template` of the rows'
        pattern ``ends``): its constant part is copied and the per-call values put in with
        one indexed assignment (each numpy call costs more than the arithmetic of these 40
        values): the rate/slew rows' entries ``coef`` (already divided by sqrt(h)) and
        right-hand sides ``rhs``, the bounds multiplied by sqrt(h) and tau divided by
        tau_scale in floats, as the former array form did (the same floats).
        """
        w, (s0, s1, s2) = st.w, self._scale
        t0, t1, t2 = tau.tolist()
        b_eq = [t0 / s0, t1 / s1, t2 / s2]
        tpl = st.templates.get(ends)
        if tpl is None:
            tpl = self._template(st, ends)
        buf0, idx, K, n, sense = tpl
        buf = buf0.copy()
        buf[idx] = list(map(mul, ub, w)) + b_eq + rhs + list(map(mul, lb, w)) + b_eq + coef
        ncol = len(w)
        k = K * ncol
        tau_f = [b_eq[0] * s0, b_eq[1] * s1, b_eq[2] * s2]
        return qpmod.StackedQP(st.ones, st.H, buf[:k].reshape(K, ncol), buf[k:k + n],
                               buf[k + n:], len(lb), 3, True, sense), tau_f

    def _template(self, st: _Structure, ends: tuple) -> tuple:
        """:meth:`_stack`'s buffer [A.ravel(); bu; bl] for one pattern of rate and slew rows
        (``ends``: the row count after each azimuth of st.azi, whose columns they use): its
        constant part (read-only), where the values go in the order _stack lists them (bu's
        bounds and b_eq, bu's rate/slew rows, bl's bounds and b_eq, the rows' two entries
        each), the rows of A, the length of bu and daqp's constraint types."""
        m, ncol, k0 = st.cols.size, st.cols.size + 3, st.A_top.shape[0]
        ne = ends[-1] if ends else 0
        K, n = k0 + ne, m + k0 + ne
        buf0 = np.concatenate((st.A0[:K].ravel(), st.bu0[:n], st.bl0[:n]))
        buf0.setflags(write=False)
        b = K * ncol
        idx = (list(range(b, b + m + 3)) + list(range(b + m + k0, b + n))
               + list(range(b + n, b + n + m + 3)))
        start = 0
        for (_, jx, jy), end in zip(st.azi, ends):
            for k in range(k0 + start, k0 + end):
                idx += [k * ncol + jx, k * ncol + jy]
            start = end
        if len(st.templates) >= 64:
            st.templates.clear()
        tpl = st.templates[ends] = (buf0, np.array(idx, dtype=np.intp), K, n,
                                    qpmod.daqp_sense(m, 3, K - 3))
        return tpl

    def build_qp_reference(self, tau, previous=None, dt: float | None = None, failed=None):
        """:meth:`build_qp` on arrays, the oracle of its float bookkeeping (issue 23).

        The previous thrusts projected into the magnitude limits with ``clip`` and
        ``minimum`` (azimuths radially into the polygon inscribed in the thrust circle), the
        rate limits of fixed-axis thrusters as bounds, each azimuth's slew and rate rows
        (:meth:`_azimuth_rows`), and the whitened problem y = sqrt(h) x stacked row by row:
        A = [A_eq; A_poly; A_rate] / sqrt(h).
        """
        tau = np.asarray(tau, dtype=float)
        st = self._structure(self.failed_mask(failed))
        m = st.cols.size
        lb, ub = -np.ones(m), np.ones(m)
        rows, rhs = [], []
        if previous is not None:
            T = np.clip(np.asarray(previous.thrust, float), self._min_thrust, self.max_thrust)
            a = np.asarray(previous.angle, float)
            sector = 2.0 * math.pi / self.polygon_sides
            support = self.max_thrust * self._poly_c / np.cos(np.abs(a % sector - 0.5 * sector))
            T = np.where(self._is_azi, np.minimum(T, support), T)
            thr = self.layout.thrusters
            for i, j in st.fixed:
                d = thr[i].rate_limit * dt
                lb[j] = max(-1.0, (T[i] - d) / thr[i].max_thrust)
                ub[j] = min(1.0, (T[i] + d) / thr[i].max_thrust)
            for i, jx, jy in st.azi:
                coef: list = []
                self._azimuth_rows(float(T[i]) / thr[i].max_thrust, float(a[i]),
                                   self._period_limits(thr[i], dt), 1.0, 1.0, jx, jy, lb, ub,
                                   coef, rhs)
                for k in range(0, len(coef), 2):
                    row = np.zeros(m + 3)
                    row[jx], row[jy] = coef[k], coef[k + 1]
                    rows.append(row)
        A_in = np.vstack([st.poly_A] + [r[None, :] for r in rows]) / st.sqrt_h
        b_in = np.concatenate((st.poly_b, rhs))
        w = st.sqrt_h[:m]
        return qpmod.QP(np.ones(m + 3), st.A_eq / st.sqrt_h, tau / self.tau_scale, A_in, b_in,
                        lb * w, ub * w)

    @staticmethod
    def _period_limits(t, dt: float) -> tuple[float, float, float, float]:
        """One actuator's limits over a period dt: the thrust step rate_limit dt (N), the slew
        step delta = max_angle_rate dt (rad), the thrust step / max_thrust and cos(delta)."""
        delta = t.max_angle_rate * dt
        return t.rate_limit * dt, delta, t.rate_limit * dt / t.max_thrust, math.cos(delta)

    def _dt_limits(self, dt: float) -> list:
        """:meth:`_period_limits` of every actuator, cached per dt (the dt of tau stamps takes
        a handful of values; a bounded cache, as in ThrusterDynamics)."""
        per = self._per_dt.get(dt)
        if per is None:
            if len(self._per_dt) >= 32:
                self._per_dt.clear()
            per = self._per_dt[dt] = [self._period_limits(t, dt) for t in self.layout.thrusters]
        return per

    @staticmethod
    def _azimuth_rows(Tn: float, a_p: float, limits: tuple, wx: float, wy: float, jx: int,
                      jy: int, lb: list, ub: list, coef: list, rhs: list) -> None:
        """Slew-sector and thrust-rate rows of one azimuth at previous thrust Tn (as a
        fraction of max thrust) and angle a_p, over the period ``limits``
        (:meth:`_period_limits`): cx x_jx + cy x_jy <= rhs, the two entries of each row
        divided by sqrt(h) of its columns (wx, wy: 1.0 for the unwhitened rows of
        :meth:`build_qp_reference`) appended to ``coef``, its right-hand side to ``rhs``; may
        tighten lb/ub (a box on the force) instead."""
        _, delta, d, cos_delta = limits
        ca, sa = math.cos(a_p), math.sin(a_p)
        radial = False
        if delta < 0.5 * math.pi:
            lo, hi = a_p - delta, a_p + delta
            coef += (math.sin(lo) / wx, -math.cos(lo) / wy,         # left of the lower ray
                     -math.sin(hi) / wx, math.cos(hi) / wy)         # right of the upper ray
            rhs += (0.0, 0.0)
            radial = Tn - d <= (Tn + d) * cos_delta
        elif delta < math.pi:
            coef += (-ca / wx, -sa / wy)                            # d_p . f >= 0
            rhs.append(0.0)
        if radial:
            coef += (ca / wx, sa / wy)
            rhs.append((Tn + d) * cos_delta)
            if Tn - d > 0.0:
                coef += (-ca / wx, -sa / wy)
                rhs.append(-(Tn - d))
        else:
            # Box on (Fx, Fy): |dF| <= d bounds the magnitude rate by rate_limit.
            e = d / math.sqrt(2.0)
            fx, fy = Tn * ca, Tn * sa
            lb[jx], ub[jx] = max(-1.0, fx - e), min(1.0, fx + e)
            lb[jy], ub[jy] = max(-1.0, fy - e), min(1.0, fy + e)

    # ----------------------------------------------------------------- methods
    def allocate(self, tau, previous=None, dt: float | None = None,
                 failed=None) -> AllocationResult:
        """Constrained allocation (QP of the module docstring).

        Parameters
        ----------
        tau : array_like
            Requested [X, Y, N] (N, N, N m) in ``base_link_frd``.
        previous : ActuatorState or AllocationResult or ThrusterDynamics, optional
            The command (or actuator state) of the last period; enables rate and slew limits
            and keeps azimuth angles at zero thrust. None: magnitude limits only.
        dt : float, optional
            Allocation period (s); required with ``previous``.
        failed : iterable of names/indices or bool mask, optional
            Actuators to leave out (commanded zero).

        Raises
        ------
        ValueError
            Bad shapes, non-finite input, unknown actuator, missing dt.
        qp.QPError
            Neither the chosen solver nor the fallback returned a solution.
        """
        problem, st, mask, prev, tau_f = self._build(tau, previous, dt, failed)
        x, used = self._solve(problem)
        prev_angle = None if prev is None else prev[1]
        tau = np.array(tau_f)
        res = self._result(self._f(x, st), tau, st.failed, mask, prev_angle, 'qp', used, tau_f)
        if PHASE2_REL * self._norm(tau_f) < res.residual_norm < PHASE2_ABS:
            res = self._hard(problem, st, res, x, prev_angle, used, tau_f)
        if prev is not None:
            self._turn_idle(res, tau, st, mask, prev[1], dt)
        return res

    def _hard(self, problem, st, res, x, prev_angle, used, tau_f) -> AllocationResult:
        """Phase 2: B f = tau as a hard constraint; phase 1 kept if that is infeasible.

        Nearly met: the penalty leaves a residual of order (multiplier / Q), which grows near
        the capability boundary. The limit Q -> inf drops the slack columns.

        Not solved when the phase-1 optimum x proves it infeasible: a point of the hard
        problem is a phase-1 point with zero slack, of cost y^T y <= the sum of the thrust
        weights (|x_j| <= 1), so the phase-1 cost bounds it. Above twice that sum, every point
        of the hard constraint set misses tau by at least sqrt(sum / slack_weight) (2e-4 of
        the capability with unit weights), far beyond any solver tolerance: the solve could
        only end in QPError, and phase 1 is kept as it would be then.
        """
        hard = self._phase2(problem, st, x)
        if hard is None:
            return res
        try:
            x2 = qpmod.solve(hard, used)
        except qpmod.QPError:
            return res
        res2 = self._result(self._f(x2, st), res.tau_requested, st.failed, res.failed,
                            prev_angle, 'qp', used, tau_f)
        return res2 if res2.residual_norm < res.residual_norm else res

    @staticmethod
    def _phase2(problem: qpmod.StackedQP, st: _Structure, x: np.ndarray
                ) -> qpmod.StackedQP | None:
        """Phase 2's QP (see :meth:`_hard`): the phase-1 bounds and rows without the slack
        columns (daqp's stacked bounds and constraint types are the phase-1 ones: the bounds
        are on the thrust columns in both); None when the phase-1 optimum x proves it
        infeasible."""
        if float(x @ x) > 2.0 * st.thrust_cost:
            return None
        m = st.cols.size
        return qpmod.StackedQP(problem.h[:m], st.H_hard, problem.A_stack[:, :m], problem.bu,
                               problem.bl, m, 3, sense=problem.sense)

    def _turn_idle(self, res: AllocationResult, tau: np.ndarray, st: _Structure,
                   mask: np.ndarray, a_prev: list, dt: float) -> None:
        """Turn idle azimuths (zero thrust) towards where the unlimited allocation wants them.

        Under the slew sector an azimuth with zero thrust could only turn by producing force
        near its present direction; when that force is of no use it stays parked there for
        good. With zero thrust its angle is free to change, so it turns at its slew rate
        towards the direction of the magnitude-limited optimum, and the QP can use it once it
        points somewhere useful. The thrust (zero) and so tau_achieved are unchanged.
        """
        th = res.thrust.tolist()
        idle = [(i, tiny) for i, tiny in st.azimuths if th[i] <= tiny]
        if not idle:
            return
        try:
            free_thrust, free_angle = self._free(tau, st)
        except qpmod.QPError:
            return
        per = self._dt_limits(dt)
        turned = False
        for i, tiny in idle:
            if free_thrust[i] <= tiny:
                continue
            step = per[i][1]
            # min(max(x, -step), step) as conditionals (the same float, NaN and -0.0 too)
            turn = ssa(free_angle[i] - a_prev[i])
            turn = -step if turn < -step else (step if turn > step else turn)
            res.angle[i] = ssa(a_prev[i] + turn)
            # Exactly zero, so that thrust, angle and tau_achieved stay consistent (element
            # by element: an index list costs more than the two assignments).
            for j in self._cols_of[i]:
                res.f_ext[j] = 0.0
            res.thrust[i] = res.shaft_speed[i] = 0.0
            turned = True
        if turned:
            res.tau_achieved, r, res.residual_norm = self._residual(res.f_ext, tau.tolist())
            res.residual = np.array(r)
            res.feasible = res.residual_norm <= FEASIBLE_TOL

    def _solve(self, problem) -> tuple[np.ndarray, str]:
        """The QP's solution and the solver that gave it: :attr:`solver`, else the other one
        (quadprog or daqp) when it fails and the other is installed; qp.QPError otherwise."""
        try:
            return qpmod.solve(problem, self.solver), self.solver
        except qpmod.QPError:
            used = 'quadprog' if self.solver != 'quadprog' else 'daqp'
            if not qpmod.available(used):
                raise
            return qpmod.solve(problem, used), used

    def _free(self, tau: np.ndarray, st: _Structure) -> tuple[list, list]:
        """Thrusts and angles of ``allocate(tau, failed=mask)`` (magnitude limits only; st:
        the structure of mask), as lists of floats: the same steps (the solver fallback, the
        phase-2 test and solve) without what _turn_idle does not read (the result's arrays,
        shaft speeds, the failed mask's copy and checks of tau, which the caller has made).

        Raises
        ------
        qp.QPError
            As :meth:`allocate`.
        """
        m = st.cols.size
        problem, tau_f = self._stack(st, tau, [-1.0] * m, [1.0] * m, [], [], ())
        x, used = self._solve(problem)
        thrust, angle, rn = self._point(x, st, tau_f)
        # _hard's steps: the test of x, the solve, the smaller residual kept
        hard = (self._phase2(problem, st, x)
                if PHASE2_REL * self._norm(tau_f) < rn < PHASE2_ABS else None)
        if hard is not None:
            try:
                x2 = qpmod.solve(hard, used)
            except qpmod.QPError:
                return thrust, angle
            thrust2, angle2, rn2 = self._point(x2, st, tau_f)
            if rn2 < rn:
                return thrust2, angle2
        return thrust, angle

    def _point(self, x: np.ndarray, st: _Structure, tau_f: list) -> tuple[list, list, float]:
        """Thrusts, angles (zero where idle) and residual norm of a QP point x, as
        :meth:`_result` computes them for it."""
        f = self._f(x, st)
        thrust, angle = self._clamped(f, None, 'qp', st.failed)
        return thrust, angle, self._residual(np.array(f), tau_f)[2]

    def _residual(self, f_ext: np.ndarray, tau_f: list) -> tuple[np.ndarray, list, float]:
        """tau_achieved = B f_ext, the residual tau_achieved - tau in floats (the same
        differences as the array form) and its :meth:`weighted_residual`."""
        # B.dot: the product of B @ f (the same BLAS call, the same floats) at 0.4 us less
        achieved = self.B.dot(f_ext)
        (a0, a1, a2), (t0, t1, t2) = achieved.tolist(), tau_f
        r = [a0 - t0, a1 - t1, a2 - t2]
        return achieved, r, self._norm(r)

    def _f(self, x: np.ndarray, st: _Structure) -> list:
        """Extended thrust (SI, all columns) from whitened QP variables, in floats:
        f = x / sqrt(h) * max_thrust on the healthy columns as the array form did."""
        if st.all_cols:
            # every column healthy: the list made at once (zip stops at the thrust columns)
            return [xj / w * scale for xj, w, scale in zip(x.tolist(), st.w, st.scale)]
        f = [0.0] * self.n_ext
        for j, xj, w, scale in zip(st.col_list, x.tolist(), st.w, st.scale):
            f[j] = xj / w * scale
        return f

    def pinv(self, tau, failed=None, previous=None, saturate: bool = False,
             uniform: bool = False) -> AllocationResult:
        """Weighted generalized inverse over the healthy actuators (unconstrained).

        f = W^-1/2 (B W^-1/2)^+ tau, which is :func:`generalized_inverse` when B has full row
        rank and the least-squares minimum-norm solution otherwise (e.g. after failures).
        With ``saturate`` each actuator's thrust is then clipped to its magnitude limit
        (direction kept), and tau_achieved says what that costs. With ``uniform`` every
        thrust is scaled by one factor instead, until the most loaded actuator is at its
        limit: tau_achieved is then the demanded tau scaled (its direction kept, where the
        generalized inverse meets tau). ``previous`` only supplies the angles kept by
        azimuths with zero thrust.
        """
        tau = self._tau(tau)
        mask = self.failed_mask(failed)
        cols = np.array([j for j, (i, _) in enumerate(self.layout.columns) if not mask[i]],
                        dtype=int)
        f = np.zeros(self.n_ext)
        if cols.size:
            wi = 1.0 / np.sqrt(np.diag(self.W)[cols])
            f[cols] = wi * (np.linalg.pinv(self.B[:, cols] * wi) @ tau)
        if uniform:
            k = 1.0
            for i, t in enumerate(self.layout.thrusters):
                mag = float(np.linalg.norm(f[self._cols_of[i]]))
                if mag > t.max_thrust:
                    k = min(k, t.max_thrust / mag)
            f = f * k
        elif saturate:
            for i, t in enumerate(self.layout.thrusters):
                js = self._cols_of[i]
                mag = float(np.linalg.norm(f[js]))
                if mag > t.max_thrust:
                    f[js] *= t.max_thrust / mag
        prev_angle = None if previous is None else self._previous(previous)[1]
        return self._result(f.tolist(), tau, np.flatnonzero(mask).tolist(), mask, prev_angle,
                            'pinv', '')

    def _result(self, f: list, tau: np.ndarray, failed: list, mask: np.ndarray,
                prev_angle: list | None, method: str, solver: str,
                tau_f: list | None = None) -> AllocationResult:
        """The result of extended thrust f (SI, floats) for ``tau`` (``tau_f``: its floats
        when the caller has them); ``failed``: the indices of ``mask``. Thrusts, angles,
        shaft speeds and the residual in floats (the same operations as on arrays), made
        arrays once."""
        thrust, angle = self._clamped(f, prev_angle, method, failed)
        f_ext = np.array(f)
        achieved, r, rn = self._residual(f_ext, tau.tolist() if tau_f is None else tau_f)
        # positional, in the order of the fields (keywords cost 0.3 us more a call):
        # f_ext, thrust, angle, shaft_speed, tau_requested, tau_achieved, residual,
        # residual_norm, feasible, failed, method, solver
        return AllocationResult(f_ext, np.array(thrust), np.array(angle),
                                np.array(self.layout.shaft_speeds(thrust)), tau, achieved,
                                np.array(r), rn, rn <= FEASIBLE_TOL, mask, method, solver)

    def _clamped(self, f: list, prev_angle: list | None, method: str, failed: list
                 ) -> tuple[list, list]:
        """Thrusts and angles of f (scaled into the magnitude limits in place for a QP
        point), zero thrust for the ``failed`` indices."""
        thrust, angle = self.layout.thrust_angle_floats(f, prev_angle)
        # Solver round-off (~1e-12 relative) must not show as a limit violation (rare: one
        # test of all thrusts first).
        if method == 'qp' and any(map(gt, map(abs, thrust), self._max_thrust)):
            for i, (T, (_, hi, _)) in enumerate(zip(thrust, self._limits)):
                if abs(T) > hi:
                    k = hi / abs(T)
                    for j in self._cols_of[i]:
                        f[j] *= k
                    thrust[i] *= k
        for i in failed:
            thrust[i] = 0.0
        return thrust, angle

    def weighted_residual(self, residual) -> float:
        """Residual norm in the QP's weighting (see :attr:`AllocationResult.residual_norm`).

        In floats: the same operations in the same order as the array form
        sqrt(sum(w (r / s)**2)) (a 3-element sum adds left to right), at a fifth of the
        cost of five numpy calls on 3-vectors.
        """
        r = np.asarray(residual, dtype=float)
        if r.shape != (3,):
            raise ValueError(f'residual must be [X, Y, N], got shape {r.shape}')
        return self._norm(r.tolist())

    def _norm(self, residual: list) -> float:
        """:meth:`weighted_residual` of three floats (no checks)."""
        (r0, r1, r2), (w0, w1, w2), (s0, s1, s2) = residual, self._dof_w, self._scale
        q0, q1, q2 = r0 / s0, r1 / s1, r2 / s2       # squared as numpy does, q * q
        return math.sqrt(w0 * (q0 * q0) + w1 * (q1 * q1) + w2 * (q2 * q2))

    def weighted_residual_reference(self, residual) -> float:
        """:meth:`weighted_residual` on arrays: sqrt(sum(w (r / s)^2)) (the oracle)."""
        q = np.asarray(residual, dtype=float) / self.tau_scale
        return float(np.sqrt(np.sum(self.dof_weights * q ** 2)))

    def capability(self, failed=None, pure: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Smallest and largest achievable tau per DOF (magnitude limits only), by LP.

        Parameters
        ----------
        failed : optional
            As in :meth:`allocate`.
        pure : bool
            True: the other two DOF held at zero (a force the controller can ask for alone);
            False: the other DOF free.

        Returns
        -------
        (tau_min, tau_max) : tuple of numpy.ndarray
            Each [X, Y, N]; a controller saturating each DOF to [tau_min, tau_max] of the pure
            capability asks for something the thrusters can give in that DOF.
        """
        from scipy.optimize import linprog  # lazy: scipy.optimize, 0.1 s at start-up
        mask = self.failed_mask(failed)
        key = (mask.tobytes(), pure)
        if key in self._cap_cache:
            lo, hi = self._cap_cache[key]
            return lo.copy(), hi.copy()
        st = self._structure(mask)
        m = st.cols.size
        Bs = self.B[:, st.cols] * self._col_scale[st.cols]      # SI tau per scaled variable
        A_ub = st.poly_A[:, :m] if st.poly_A.size else None
        b_ub = st.poly_b if st.poly_A.size else None
        lo, hi = np.zeros(3), np.zeros(3)
        for dof in range(3):
            others = [k for k in range(3) if k != dof]
            A_eq = Bs[others] / self.tau_scale[others, None] if pure else None
            b_eq = np.zeros(2) if pure else None
            for sign, out in ((1.0, hi), (-1.0, lo)):
                if m == 0:
                    continue
                res = linprog(-sign * Bs[dof] / self.tau_scale[dof], A_ub=A_ub, b_ub=b_ub,
                              A_eq=A_eq, b_eq=b_eq, bounds=[(-1.0, 1.0)] * m, method='highs')
                if res.status == 0:
                    out[dof] = float(Bs[dof] @ res.x)
        self._cap_cache[key] = (lo, hi)
        return lo.copy(), hi.copy()


def dof_capability(layout) -> np.ndarray:
    """Largest |X|, |Y|, |N| the thrusters can produce, one DOF at a time.

    The pure per-DOF capability of the constrained allocation (an LP per DOF with the other
    two DOF at zero, :meth:`ThrustAllocator.capability`), made symmetric with the smaller of
    the two directions: a per-DOF saturation of the controller that the thrusters can meet in
    each DOF alone. (Summing |B_ext| f_max would count each azimuth at full thrust on both of
    its axes and overstate the yaw capability by about 40 %.)
    """
    lo, hi = ThrustAllocator(layout).capability(pure=True)
    return np.minimum(-lo, hi)
