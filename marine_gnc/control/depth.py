"""Pitch and depth autopilot for underwater vehicles: sliding-mode control, §13.4.4.

Model (13.615)-(13.616), x = [w, q, theta, d] (d depth, positive down), u = delta_s::

    x_dot = A x + b delta_s + f(x, t)

Control law (13.620)-(13.621) with the eigenvalue decomposition of §13.4.2::

    delta_s = -k^T x + u_o
    u_o     = (h^T b)^-1 [h^T x_d_dot - h^T f_hat - eta sat(s / phi)]
    s       = h^T (x - x_d)                                                  (13.619)

k places the poles of A_c = A - b k^T at three chosen values and one at zero, and h is the
eigenvector of A_c^T for the zero eigenvalue (13.594)-(13.598), so h^T A_c = 0 and
s_dot = -eta sat(s/phi) + h^T Delta f (13.599).

**Which gain is zero.** The pure integrator of (13.616) is the depth d (its column of A is
zero and b_4 = 0). Placing one pole at zero therefore gives k_4 = 0 and leaves k_3 (pitch)
free: the same rule as (13.596) for the heading case, where the gain on the integrated state
psi is zero. The text after (13.621) (k_3 = 0, and the -k_4 d of (13.622)) does not make A_c
singular for this A when k_4 != 0 (no h with h^T A_c = 0 exists); this module follows the
construction (13.594)-(13.598), which does, and (13.622) is used in its general form
h^T x_d_dot (with theta_d_dot = q_d, d_d_dot from the reference model) rather than the
printed one.

**Desired state.** The depth setpoint z_d goes through a third-order reference model (13.210)
giving d_d and its first three derivatives; the rest of x_d follows from the kinematics
(13.618) with w_d = 0 (as v_d = 0 in the heading case): theta_d = -d_d_dot / U,
q_d = theta_d_dot = -d_d_ddot / U, q_d_dot = -d_d_dddot / U. f_hat = 0.

Also :class:`DepthPID`, a cascaded depth-to-pitch PID for comparison. Pure numpy/scipy.

The depth laws the autopilot builds are registered in :data:`DEPTH_LAWS` (a
:class:`marine_gnc.core.params.Registry`): each declares its parameters as ``PARAMS`` and is built
by ``from_params(design, values)`` from a
:class:`marine_gnc.control.heading.design.AutopilotDesign` (craft and design speed).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import scipy.linalg

from marine_gnc.control.pole_placement import acker
from marine_gnc.control.reference import third_order
from marine_gnc.core.params import ParamSpec, Registry
from marine_gnc.core.validation import number

#: The depth laws by name (the autopilot's depth mode runs :data:`DEPTH_LAW`).
DEPTH_LAWS = Registry('depth')
#: The law of the autopilot's depth mode (no parameter selects another one yet).
DEPTH_LAW = 'sliding_mode'

#: Boundary-layer functions replacing sgn(s) (13.604): sat(s/phi) or tanh(s/phi).
BOUNDARY_LAYERS: dict[str, Callable[[float], float]] = {
    'sat': lambda x: float(np.clip(x, -1.0, 1.0)),
    'tanh': lambda x: float(np.tanh(x)),
}


def _check_poles(poles, n: int) -> np.ndarray:
    """n stable poles, complex ones in conjugate pairs (else ValueError with the reason)."""
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if p.shape != (n,):
        raise ValueError(f'expected {n} poles, got {p.size}')
    if not np.all(np.isfinite(p)):
        raise ValueError(f'poles must be finite, got {p}')
    if np.any(p.real >= 0.0):
        raise ValueError(f'poles must have negative real parts (the zero pole of the depth '
                         f'integrator is added by the design), got {p}')
    if not np.allclose(np.sort_complex(p), np.sort_complex(p.conj())):
        raise ValueError(f'complex poles must come in conjugate pairs, got {p}')
    return p


class DepthReference:
    """Third-order depth reference model (13.210): d_d/z_ref = wn^3/((s+wn)(s^2+2 zeta wn s+wn^2)).

    State [d_d, d_d_dot, d_d_ddot], stepped exactly (zero-order hold of z_ref, matrix
    exponential cached per dt). Written here rather than reusing ReferenceModel3 because the
    depth law needs the third derivative (q_d_dot).
    """

    def __init__(self, wn: float = 0.1, zeta: float = 1.0):
        self.wn = number('wn', wn, 0, lo_open=True)
        self.zeta = number('zeta', zeta, 0, lo_open=True)
        self.A, self.B = third_order(self.wn, self.zeta)
        self._Phi: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self.x = np.zeros(3)

    def reset(self, depth: float) -> None:
        """At rest at ``depth``."""
        self.x = np.array([number('depth', depth), 0.0, 0.0])

    def jerk(self, z_ref: float) -> float:
        """d_d_dddot of the current state for input ``z_ref``."""
        return float(self.A[2] @ self.x + self.B[2] * z_ref)

    def step(self, z_ref: float, dt: float) -> None:
        """Advance by ``dt`` with ``z_ref`` held."""
        if dt not in self._Phi:
            M = np.zeros((4, 4))
            M[:3, :3] = self.A * dt
            M[:3, 3] = self.B * dt
            E = scipy.linalg.expm(M)
            if len(self._Phi) > 16:
                self._Phi.clear()
            self._Phi[dt] = (E[:3, :3], E[:3, 3])
        Phi, Gam = self._Phi[dt]
        self.x = Phi @ self.x + Gam * z_ref


@DEPTH_LAWS.register
class DepthSlidingMode:
    """Pitch-and-depth sliding-mode autopilot (13.613)-(13.621) with stern planes.

    Parameters
    ----------
    A : (4, 4) array_like
        Pitch-and-diving model (13.616), x = [w, q, theta, d]; A[:, 3] and b[2:] must be zero
        (depth is the pure integrator, pitch rate integrates to pitch).
    b : (4,) array_like
        Stern-plane input vector [b1, b2, 0, 0].
    U0 : float
        Design forward speed (m/s), the u_0 of (13.614).
    poles : sequence of 3
        Closed-loop poles of the [w, q, theta] loop (rad/s, negative real parts); the fourth
        pole, zero, belongs to depth (13.598).
    eta : float
        Switching gain eta > 0 (13.621), in units of s per second (s has the unit of h^T x).
    phi : float
        Boundary-layer thickness phi > 0 (13.604).
    boundary : {'sat', 'tanh'}
        Boundary-layer function replacing sgn(s).
    delta_max : float
        Stern-plane magnitude limit (rad); the command is saturated to it.
    wn_ref, zeta_ref : float
        Depth reference model (13.210).
    u_min_ratio : float
        Below ``u_min_ratio * U0`` the measured surge speed is not trusted for the pitch
        command theta_d = -d_d_dot / u and U0 is used.

    Raises
    ------
    ValueError
        Bad shapes, non-finite numbers, uncontrollable pitch loop, poles not stable, or
        h^T b = 0 (the sliding surface cannot be steered), with the reason.

    Examples
    --------
    >>> from marine_gnc.models.craft import load_craft
    >>> auv = load_craft('auv')
    >>> A, b = auv.pitch_depth_model(1.5)
    >>> ctrl = DepthSlidingMode(A, b, U0=1.5)
    >>> delta_s = ctrl.update(z=0.0, theta=0.0, q=0.0, w=0.0, u=1.5, z_d=10.0, dt=0.05)
    """

    name = 'sliding_mode'
    #: the autopilot's ``depth.*`` parameters (fixed after start-up)
    PARAMS = (
        ParamSpec('depth.poles', [-0.4, -0.5, -0.6], 'depth SMC: poles of the [w, q, theta] '
                  'loop (rad/s)', 'rad/s',
                  validator=lambda v: None if len(v) == 3 else 'needs 3 values',
                  read_only=True),
        ParamSpec('depth.eta', 0.1, 'depth SMC switching gain eta', lo=1e-6, hi=100.0,
                  read_only=True),
        ParamSpec('depth.phi', 0.1, 'depth SMC boundary layer phi', lo=1e-6, hi=100.0,
                  read_only=True),
        ParamSpec('depth.reference_wn', 0.1, 'depth reference natural frequency (rad/s)',
                  'rad/s', lo=1e-4, hi=10.0, read_only=True),
    )

    def __init__(self, A, b, U0: float, poles=(-0.4, -0.5, -0.6), eta: float = 0.1,
                 phi: float = 0.1, boundary: str = 'sat', delta_max: float = math.radians(20),
                 wn_ref: float = 0.1, zeta_ref: float = 1.0, u_min_ratio: float = 0.2):
        A = np.asarray(A, dtype=float)
        b = np.asarray(b, dtype=float).reshape(-1)
        if A.shape != (4, 4) or b.shape != (4,):
            raise ValueError(f'A must be 4x4 and b of length 4, got {A.shape}, {b.shape}')
        if not (np.all(np.isfinite(A)) and np.all(np.isfinite(b))):
            raise ValueError('A and b must be finite')
        if np.any(A[:, 3] != 0.0) or np.any(b[2:] != 0.0):
            raise ValueError('A[:, 3] and b[2:] must be zero: depth is the pure integrator '
                             'of (13.616) and the planes act on w and q only')
        if boundary not in BOUNDARY_LAYERS:
            raise ValueError(f'boundary must be one of {sorted(BOUNDARY_LAYERS)}, '
                             f'got {boundary!r}')
        self.A, self.b = A, b
        self.U0 = number('U0', U0, 0, lo_open=True)
        self.eta = number('eta', eta, 0, lo_open=True)
        self.phi = number('phi', phi, 0, lo_open=True)
        self.delta_max = number('delta_max', delta_max, 0, lo_open=True)
        self.u_min_ratio = number('u_min_ratio', u_min_ratio)
        self.boundary = boundary
        self._sat = BOUNDARY_LAYERS[boundary]
        self.poles = _check_poles(poles, 3)
        C4 = np.column_stack([np.linalg.matrix_power(A, i) @ b for i in range(4)])
        sv = np.linalg.svd(C4, compute_uv=False)
        if sv[-1] <= 1e-9 * max(sv[0], 1e-300):
            raise ValueError('(A, b) is not controllable: the planes cannot steer the depth '
                             f'(controllability singular values {sv})')
        # (13.596) analogue: no feedback from the integrator d, poles of the [w, q, theta] loop
        k3 = acker(A[:3, :3], b[:3], self.poles)
        self.k = np.append(k3, 0.0)
        self.Ac = A - np.outer(b, self.k)
        self.h = self._surface_vector(self.Ac)
        self.hb = float(self.h @ b)
        if abs(self.hb) < 1e-9 * np.linalg.norm(b):
            raise ValueError(f'h^T b = {self.hb:.3g}: the sliding surface cannot be steered by '
                             'the planes (13.591)')
        self.ref = DepthReference(wn_ref, zeta_ref)
        self.s = 0.0
        self.x_d = np.zeros(4)
        self._started = False

    @classmethod
    def from_craft(cls, craft, U0: float, **kw) -> 'DepthSlidingMode':
        """Design on ``craft.pitch_depth_model(U0)``; plane limit from its ``stern_plane``."""
        A, b = craft.pitch_depth_model(U0)
        if 'delta_max' not in kw:
            spec = craft.actuators[craft.actuator_index('stern_plane')]
            kw['delta_max'] = min(abs(spec.min), abs(spec.max))
        return cls(A, b, U0, **kw)

    @classmethod
    def from_params(cls, context, values: dict) -> 'DepthSlidingMode':
        """Design on ``context.craft`` at ``context.design_speed`` from ``depth.*`` values
        (ValueError with the reason when it fails)."""
        return cls.from_craft(context.craft, U0=context.design_speed,
                              poles=tuple(values['depth.poles']), eta=values['depth.eta'],
                              phi=values['depth.phi'], wn_ref=values['depth.reference_wn'])

    def continue_from(self, previous) -> None:
        """Take over from another depth law: the reference restarts at the next depth."""
        self.reset()

    @staticmethod
    def _surface_vector(Ac: np.ndarray) -> np.ndarray:
        """h with A_c^T h = 0 (13.598): the eigenvector of A_c^T for the zero eigenvalue,
        normalized to unit length with h_4 > 0 (the sign is free: s and eta sat(s) flip
        together)."""
        lam, V = np.linalg.eig(Ac.T)
        i = int(np.argmin(np.abs(lam)))
        if abs(lam[i]) > 1e-8 * max(1.0, np.abs(lam).max()):
            raise ValueError(f'A_c has no zero eigenvalue (smallest {lam[i]:.3g})')
        h = np.real(V[:, i])
        h = h / np.linalg.norm(h)
        return h if h[3] >= 0.0 else -h

    def reset(self) -> None:
        """Forget the reference state; the next update starts the reference at the depth."""
        self._started = False
        self.s = 0.0
        self.x_d = np.zeros(4)

    def update(self, z: float, theta: float, q: float, w: float, u: float, z_d: float,
               dt: float) -> float:
        """Stern-plane command (rad, within +-delta_max) for one control step.

        Parameters
        ----------
        z : float
            Depth (m, positive down; position.z in ``map_ned``).
        theta, q : float
            Pitch angle (rad) and pitch rate (rad/s).
        w, u : float
            Heave and surge velocity (m/s, body).
        z_d : float
            Depth setpoint (m).
        dt : float
            Time since the last update (s), > 0.
        """
        z, theta, q, w, u, z_d = (number(n, v) for n, v in
                                  (('z', z), ('theta', theta), ('q', q), ('w', w), ('u', u),
                                   ('z_d', z_d)))
        dt = number('dt', dt, 0, lo_open=True)
        if not self._started:
            self.ref.reset(z)
            self._started = True
        d_d, dd_d, ddd_d = self.ref.x
        dddd_d = self.ref.jerk(z_d)
        U = u if u > self.u_min_ratio * self.U0 else self.U0
        # desired state from the kinematics (13.617)-(13.618), w_d = 0
        theta_d, q_d, q_d_dot = -dd_d / U, -ddd_d / U, -dddd_d / U
        self.x_d = np.array([0.0, q_d, theta_d, d_d])
        x_d_dot = np.array([0.0, q_d_dot, q_d, dd_d])
        x = np.array([w, q, theta, z])
        self.s = float(self.h @ (x - self.x_d))                                  # (13.619)
        u_o = (self.h @ x_d_dot - self.eta * self._sat(self.s / self.phi)) / self.hb  # (13.621)
        delta = float(-self.k @ x + u_o)                                          # (13.620)
        self.ref.step(z_d, dt)
        return float(np.clip(delta, -self.delta_max, self.delta_max))


class DepthPID:
    """Cascaded depth autopilot for comparison: depth PI(D) to a pitch command, PD on pitch.

    theta_c = -clip(Kp_z e + Ki_z int e - Kd_z w_z, +-theta_max), e = z_d - z,
    w_z = d_dot ~ w - u theta (13.618); delta_s = Kp_theta (theta - theta_c) + Kd_theta q.
    Positive planes pitch the bow down (NPS AUV II: Zds, Mds < 0), hence the signs. The
    integrator runs only within ``int_band`` of the setpoint and while neither the planes nor
    the pitch command saturate (anti-windup: integrating the whole of a 10 m step winds it up
    and overshoots).
    """

    def __init__(self, Kp_z: float = 0.06, Ki_z: float = 2e-4, Kd_z: float = 0.5,
                 Kp_theta: float = 1.0, Kd_theta: float = 3.0,
                 theta_max: float = math.radians(15), delta_max: float = math.radians(20),
                 int_band: float = 1.0):
        self.Kp_z = number('Kp_z', Kp_z)
        self.Ki_z = number('Ki_z', Ki_z)
        self.Kd_z = number('Kd_z', Kd_z)
        self.Kp_theta = number('Kp_theta', Kp_theta)
        self.Kd_theta = number('Kd_theta', Kd_theta)
        if min(self.Kp_z, self.Ki_z, self.Kd_z, self.Kp_theta, self.Kd_theta) < 0.0:
            raise ValueError('PID gains must be >= 0')
        self.theta_max = number('theta_max', theta_max, 0, lo_open=True)
        self.delta_max = number('delta_max', delta_max, 0, lo_open=True)
        self.int_band = number('int_band', int_band, 0, lo_open=True)
        self.reset()

    def reset(self) -> None:
        """Zero the integrator."""
        self.integral = 0.0

    def update(self, z: float, theta: float, q: float, w: float, u: float, z_d: float,
               dt: float) -> float:
        """Stern-plane command (rad, saturated); same signature as DepthSlidingMode."""
        z, theta, q, w, u, z_d = (number(n, v) for n, v in
                                  (('z', z), ('theta', theta), ('q', q), ('w', w), ('u', u),
                                   ('z_d', z_d)))
        dt = number('dt', dt, 0, lo_open=True)
        e = z_d - z
        z_dot = w * math.cos(theta) - u * math.sin(theta)
        raw = self.Kp_z * e + self.Ki_z * self.integral - self.Kd_z * z_dot
        pitch_cmd = -float(np.clip(raw, -self.theta_max, self.theta_max))
        delta = self.Kp_theta * (theta - pitch_cmd) + self.Kd_theta * q
        saturated = abs(raw) > self.theta_max or abs(delta) > self.delta_max
        if abs(e) < self.int_band and (not saturated or e * self.integral < 0.0):
            self.integral += e * dt
        return float(np.clip(delta, -self.delta_max, self.delta_max))
