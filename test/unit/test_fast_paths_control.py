"""The DP controller's float paths against their matrix-form references (issue 29).

The ``pid`` law on Python floats (:meth:`PIDLaw._law_floats`, with its cached gain rows and
the inputs checked in one go, :func:`_input_floats`) against :meth:`PIDLaw._law_reference`,
the class docstring's law in matrix form, over thousands of random designs, states, limits
and steps, through the saturation, anti-windup and integral-clamp branches; the refusals of
the quick input path against those of the checks it short-cuts; and the reference model's
per-DOF parameters, cached where its limits change, against :meth:`update_reference`.
Relative to the scale of the sums (the magnitudes of their terms), 1e-12.
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from marine_gnc.control.dp.base import DPLaw, _input_floats
from marine_gnc.control.dp.nonlinear import PDBiasLaw
from marine_gnc.control.dp.pid import PIDLaw
from marine_gnc.control.dp.wohc import WOHCLaw
from marine_gnc.control.reference import ReferenceModel3
from marine_gnc.core.kinematics import Rz, ssa
from marine_gnc.models.vessel import load_vessel

V = load_vessel('supply_vessel')
REL = 1e-12


def _random_law(rng, cls=PIDLaw):
    """A random stable design (pole placement, or explicit full gains), limits and
    feedforward; None when the random design is unstable (refused)."""
    kw = dict(tau_max=None if rng.random() < 0.15 else rng.uniform(2e4, 2e6, 3)
              * [1, 1, 50], feedforward=bool(rng.random() < 0.8))
    try:
        if cls is PIDLaw and rng.random() < 0.3:
            law = PIDLaw(V.M, V.D, wn=0.08)
            Kp, Kd, Ki = (K * (1 + 0.05 * rng.normal(size=(3, 3))) for K in
                          (law.Kp, law.Kd + 0.1 * V.D, law.Ki))
            return PIDLaw(V.M, V.D, Kp=Kp, Kd=Kd, Ki=Ki, **kw)
        if cls is not PDBiasLaw:                # pd_bias: no integral action
            kw['ki_ratio'] = float(rng.uniform(0.0, 0.3))
        return cls(V.M, V.D, wn=rng.uniform(0.02, 0.2, 3), zeta=rng.uniform(0.6, 1.5, 3),
                   **kw)
    except ValueError:
        return None


def _random_inputs(rng):
    eta, nu = rng.normal(0, [10, 10, 3]), rng.normal(0, [0.5, 0.5, 0.02])
    eta_d = eta + rng.normal(0, [10, 10, 2]) * rng.choice([0.01, 1.0])
    dd = None if rng.random() < 0.1 else rng.normal(0, 0.2, 3)
    ddd = None if rng.random() < 0.1 else rng.normal(0, 0.02, 3)
    bias = None if rng.random() < 0.3 else rng.normal(0, 2e5, 3)
    tau_wind = None if rng.random() < 0.7 else rng.normal(0, 5e4, 3)
    tau_ff = None if rng.random() < 0.8 else rng.normal(0, 5e4, 3)
    dt = float(rng.choice([0.05, 0.1, 0.5, 2.0]))
    return eta, nu, eta_d, dd, ddd, dt, bias, tau_wind, tau_ff


def _tau_scale(law, args) -> np.ndarray:
    """Per DOF the sum of the magnitudes of the terms of tau (the round-off scale)."""
    eta, nu, eta_d, dd, ddd, dt, bias, tau_wind, tau_ff = (
        np.zeros(3) if a is None else a for a in args)
    e = eta - eta_d
    e[2] = ssa(e[2])
    A = np.abs
    out = A(law.Kp) @ A(e) + A(law.Ki) @ A(law.z) + A(law.Kd) @ (A(nu) + A(dd))
    out = (out + A(law.M) @ A(ddd) + A(law.D) @ A(dd) + A(bias) + A(tau_wind)
           + A(tau_ff))
    return np.maximum(out, 1.0)


def _reference_step(law, args):
    """The matrix form's step on ``law`` (a copy): tau, then its commit."""
    tau, commit = law._law_reference(*law._inputs(*args))
    commit()
    return tau


def test_pid_float_law_equals_the_matrix_form():
    rng = np.random.default_rng(29)
    worst_tau = worst_z = 0.0
    laws = branches = 0
    counts = {'saturated': 0, 'frozen': 0, 'clamped': 0, 'free': 0}
    while laws < 1000:
        law = _random_law(rng)
        if law is None:
            continue
        laws += 1
        law.z = rng.normal(0, 1, 3) * rng.choice([0.1, 10.0, 1e3])
        ref = copy.deepcopy(law)
        for _ in range(4):
            args = _random_inputs(rng)
            scale = _tau_scale(ref, args)
            z0 = ref.z.copy()
            got = law.update(*args[:6], bias=args[6], tau_wind=args[7], tau_ff=args[8])
            want = _reference_step(ref, args)
            worst_tau = max(worst_tau, float(np.max(np.abs(got - want) / scale)))
            zs = np.maximum(np.abs(ref.z), np.abs(z0)).max() + 1e-300
            worst_z = max(worst_z, float(np.max(np.abs(law.z - ref.z)) / zs))
            np.testing.assert_array_equal(law.saturated, ref.saturated)
            assert type(got) is np.ndarray and got.shape == (3,)
            e = args[0] - args[2]
            e[2] = ssa(e[2])
            stepped = np.array_equal(ref.z, z0 + e * args[5])
            kind = ('frozen' if np.array_equal(ref.z, z0) else 'free' if stepped
                    else 'clamped')
            counts[kind] += 1
            counts['saturated'] += bool(ref.saturated.any())
            branches += 1
    print(f'\npid floats: {laws} laws, {branches} steps {counts}, tau {worst_tau:.2g}, '
          f'z {worst_z:.2g} relative')
    assert min(counts.values()) >= 200
    assert worst_tau <= REL and worst_z <= REL


def test_pid_float_rows_follow_every_gain_change():
    rng = np.random.default_rng(30)
    law = PIDLaw(V.M, V.D, tau_max=[1e6, 1e6, 5e7])

    def same():
        ref = copy.deepcopy(law)
        for _ in range(20):
            args = _random_inputs(rng)
            got = law.update(*args[:6], bias=args[6], tau_wind=args[7], tau_ff=args[8])
            want = _reference_step(ref, args)
            np.testing.assert_allclose(got, want, rtol=0, atol=REL * _tau_scale(ref, args).max())

    same()
    law.set_gains(wn=[0.05, 0.06, 0.07])
    same()
    law.set_gains(Kp=2.0 * law.Kp)
    same()
    law.Kd = law.Kd * 1.5                         # assigned from outside
    law.Ki = np.zeros((3, 3))
    same()
    law.M, law.D = 1.1 * V.M, 0.9 * V.D
    same()
    for one in (law, copy.deepcopy(law)):          # cached rows: no change in place
        for K in (one.Kp, one.Kd, one.Ki, one.M, one.D):
            with pytest.raises(ValueError, match='read-only'):
                K[0, 0] = 1.0
    assert V.D.flags.writeable and law.D is not V.D   # the law holds its own copies
    p = law.params()
    p['Kp'][0, 0] = 1.0                           # copies, free to change
    assert law.Kp[0, 0] != 1.0


def test_pid_based_laws_equal_their_matrix_form(monkeypatch):
    """pd_bias runs the float path as it is; wohc through PIDLaw._law from its own _law:
    each against a copy with the matrix form in PIDLaw._law."""
    rng = np.random.default_rng(31)
    n = 0
    for cls in (PDBiasLaw, WOHCLaw):
        for _ in range(100):
            law = _random_law(rng, cls)
            if law is None:
                continue
            n += 1
            ref = copy.deepcopy(law)
            for _ in range(5):
                args = _random_inputs(rng)
                if cls is WOHCLaw:
                    args = args[:3] + (rng.normal(0, 0.1, 3), rng.normal(0, 0.01, 3)) + args[5:]
                got = law.update(*args[:6], bias=args[6], tau_wind=args[7], tau_ff=args[8])
                with monkeypatch.context() as m:
                    m.setattr(PIDLaw, '_law', PIDLaw._law_reference)
                    m.setattr(PIDLaw, 'update', DPLaw.update)
                    want = ref.update(*args[:6], bias=args[6], tau_wind=args[7],
                                      tau_ff=args[8])
                np.testing.assert_allclose(got, want, rtol=0,
                                           atol=REL * _tau_scale(ref, args).max())
                np.testing.assert_allclose(law.z, ref.z, rtol=REL, atol=1e-300)
    assert n >= 100


GOOD = dict(eta=np.array([1.0, 2.0, 0.3]), nu=np.array([0.1, 0.0, 0.01]),
            eta_d=np.array([1.5, 2.5, 0.2]), eta_d_dot=np.array([0.01, 0.0, 0.0]),
            eta_d_ddot=np.zeros(3), dt=0.1, bias=np.array([1e4, 2e4, 1e5]))


@pytest.mark.parametrize('name, value, text', [
    ('eta', np.array([1.0, math.nan, 0.0]), 'eta contains NaN or Inf'),
    ('nu', np.array([1.0, 0.0, math.inf]), 'nu contains NaN or Inf'),
    ('eta_d', np.zeros(4), r'eta_d must have 3 elements \(surge, sway, yaw\)'),
    ('eta_d_dot', np.zeros((3, 1)), 'eta_d_dot must have 3 elements'),
    ('eta_d_ddot', 'abc', 'eta_d_ddot must be numeric'),
    ('bias', np.array([1.0, -math.inf, 0.0]), 'bias contains NaN or Inf'),
    ('eta', None, 'eta contains NaN or Inf'),          # np.asarray(None, float): NaN
    ('dt', 0.0, 'dt must be positive and finite'),
    ('dt', math.nan, 'dt must be positive and finite'),
    ('dt', '0.1', 'dt must be positive and finite'),
])
def test_pid_quick_input_path_refuses_as_the_checks(name, value, text):
    law = PIDLaw(V.M, V.D, tau_max=[1e6, 1e6, 5e7])
    z = law.z.copy()
    with pytest.raises(ValueError, match=text):
        law.update(**dict(GOOD, **{name: value}))
    np.testing.assert_array_equal(law.z, z)


def test_pid_quick_input_path_takes_what_the_checks_take():
    """Lists, scalars, int and float32 arrays and a sum of entries that overflows leave the
    quick path and give the checked result; the non-finite tau refusal keeps the state."""
    law = PIDLaw(V.M, V.D, tau_max=[1e6, 1e6, 5e7])
    want = copy.deepcopy(law).update(**GOOD)
    for name, value in (('eta', [1.0, 2.0, 0.3]), ('eta_d_ddot', 0.0),
                        ('eta_d', np.array([1.5, 2.5, 0.2], dtype=np.float32)),
                        ('eta_d_ddot', np.zeros(3, dtype=int))):
        got = copy.deepcopy(law).update(**dict(GOOD, **{name: value}))
        ref = copy.deepcopy(law)
        args = ref._inputs(*(dict(GOOD, **{name: value})[k] for k in
                             ('eta', 'nu', 'eta_d', 'eta_d_dot', 'eta_d_ddot', 'dt', 'bias')),
                           None, None)
        np.testing.assert_allclose(got, ref._law_reference(*args)[0], rtol=1e-12, atol=1e-6)
    assert want.shape == (3,)
    huge = dict(GOOD, bias=np.array([1e308, 1e308, 0.0]))
    assert _input_floats(*huge.values(), None, None) is None      # the sum overflows
    big = copy.deepcopy(law).update(**huge)                     # finite entries: taken
    assert np.all(np.isfinite(big))
    nofree = PIDLaw(V.M, V.D)
    z = nofree.z.copy()
    with pytest.raises(ValueError, match='non-finite tau; state kept'):
        nofree.update(**dict(GOOD, bias=np.array([1e308, 1e308, 0.0]),
                             eta_d_dot=np.array([1e306, 1e306, 0.0])))
    np.testing.assert_array_equal(nofree.z, z)


def test_inputs_quick_path_gives_the_checked_arrays():
    """DPLaw._inputs (every law's) gives the same new arrays on its quick path."""
    rng = np.random.default_rng(32)
    for _ in range(200):
        args = list(_random_inputs(rng))
        quick = DPLaw._inputs(*args)
        slow = DPLaw._inputs(*[list(a) if isinstance(a, np.ndarray) else a for a in args])
        for q, s, a in zip(quick, slow, args):
            if isinstance(q, np.ndarray):
                np.testing.assert_array_equal(q, s)
                assert q is not a and q.dtype == np.float64
            else:
                assert q == s


def test_reference_model_limits_cached_where_they_change():
    rng = np.random.default_rng(33)
    ref = ReferenceModel3(wn=0.05, v_max=[1.0, 1.0, 0.05], a_max=[0.05, 0.05, 0.005])
    ref.reset([0.0, 0.0, 0.0])
    ref.set_setpoint([40.0, -30.0, 3.0])

    def same(steps=30):
        other = copy.deepcopy(ref)
        for _ in range(steps):
            dt = float(rng.choice([0.05, 0.1, 0.2]))
            for g, w in zip(ref.update(dt=dt), other.update_reference(dt)):
                np.testing.assert_allclose(g, w, rtol=REL, atol=REL)

    same()
    ref.configure(wn=[0.1, 0.08, 0.07], zeta=[0.9, 1.0, 1.1])
    same()
    ref.configure(v_max=[0.5, 2.0, 0.02], a_max=[0.02, 0.1, 0.001])
    same()
    ref.restart(ref.output()[0])                  # the straight-line limits
    assert not np.array_equal(ref._v_lim, ref.v_max)
    same()
    ref.set_setpoint([-10.0, 5.0, -2.0])          # back to the per-DOF limits
    np.testing.assert_array_equal(ref._v_lim, ref.v_max)
    same()
    for one in (ref, copy.deepcopy(ref)):
        for a in (one.wn, one.zeta, one.v_max, one.a_max, one._v_lim, one._a_lim):
            with pytest.raises(ValueError, match='read-only'):
                a[0] = 1.0
    # the heading re-centred by whole turns, the output wrapped
    ref.configure(v_max=[1.0, 1.0, 0.5], a_max=[0.1, 0.1, 0.1])
    ref.reset([0.0, 0.0, 6.2])
    ref.set_setpoint([0.0, 0.0, 6.7])
    for _ in range(200):
        x = ref.update(dt=0.5)[0]
        assert -math.pi <= x[2] < math.pi
        assert x[2] == ssa(float(ref._x[2]))
    assert ref._r[2] == pytest.approx(6.7 - 2.0 * math.pi, abs=1e-12)
    assert x[2] == pytest.approx(6.7 - 2.0 * math.pi, abs=0.05)


def test_reference_model_float_path_without_heading():
    """The velocity reference (no angle): no wrap, the same as the matrix form."""
    rng = np.random.default_rng(34)
    for _ in range(100):
        ref = ReferenceModel3(wn=rng.uniform(0.05, 0.5, 3), v_max=rng.uniform(0.01, 0.1, 3),
                              heading_index=None)
        ref.reset(rng.normal(0, 1, 3))
        ref.set_setpoint(rng.normal(0, 5, 3))
        other = copy.deepcopy(ref)
        for _ in range(10):
            for g, w in zip(ref.update(dt=0.1), other.update_reference(0.1)):
                np.testing.assert_allclose(g, w, rtol=REL, atol=REL)


def test_rotation_of_the_float_path_is_r_transpose():
    """R^T v = (c v0 + s v1, c v1 - s v0, v2): the form the float law writes out."""
    for psi in np.linspace(-4, 4, 17):
        c, s = math.cos(psi), math.sin(psi)
        v = np.array([1.5, -0.7, 0.3])
        np.testing.assert_allclose(Rz(psi).T @ v, [c * v[0] + s * v[1], c * v[1] - s * v[0],
                                                   v[2]], rtol=0, atol=1e-15)
