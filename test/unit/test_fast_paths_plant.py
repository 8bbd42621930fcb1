"""The plant side's hand-optimised paths of issue 29 against the general code they shortcut.

The level heading round trip (``frames.heading_wire`` at roll and pitch +0.0), the list path
of ``frames.finite``, the actuator index table and the clock-less stamp check must give what
the general code gives, to the bit: the batch runner equals the ROS run only if they do.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from marine_gnc.core import frames
from marine_gnc.models.thrusters import Thruster, ThrusterLayout


def _bits(x: float) -> bytes:
    return struct.pack('<d', x)


def test_level_heading_wire_is_the_general_round_trip_to_the_bit():
    rng = np.random.default_rng(29)
    edges = [0.0, -0.0, math.pi, -math.pi, 2 * math.pi, -2 * math.pi, 5e-324, -5e-324,
             1e-300, math.nextafter(math.pi, 0.0), 3 * math.pi, 1e10, -1e10]
    values = edges + rng.uniform(-4.0, 4.0, 20000).tolist() + \
        rng.uniform(-1e-6, 1e-6, 5000).tolist() + rng.uniform(-100.0, 100.0, 5000).tolist()
    differ = [psi for psi in values
              if _bits(frames.heading_wire(psi)) != _bits(frames.attitude_wire(0.0, 0.0, psi)[2])]
    assert differ == []
    # -0.0 roll takes the general path (its sine is -0.0): still the general result
    assert _bits(frames.heading_wire(-0.0, -0.0, 0.0)) == \
        _bits(frames.attitude_wire(-0.0, 0.0, -0.0)[2])


@pytest.mark.parametrize('psi', [math.nan, math.inf])
def test_level_heading_wire_refuses_what_the_general_path_refuses(psi):
    with pytest.raises(ValueError):
        frames.attitude_wire(0.0, 0.0, psi)
    with pytest.raises(ValueError):
        frames.heading_wire(psi)


def test_finite_of_a_list_agrees_with_the_array_check():
    cases = [[1.0, 2.0], [1.0, math.nan], [math.inf], [], [1, 2], [True], [[1.0, 2.0]],
             [[1.0, math.nan]], ['a'], [np.float64(3.0)], [None]]
    for v in cases:
        try:
            want = bool(np.isfinite(np.asarray(v, dtype=float)).all())
        except (TypeError, ValueError):
            want = False
        assert bool(frames.finite(v)) is want, v


def test_actuator_index_is_the_first_of_its_name():
    def t(name):
        return Thruster(name=name, kind='tunnel', x=1.0, y=0.0, max_thrust=1e4,
                        max_shaft_speed=20.0, time_constant=1.0, rate_limit=1e4)
    lay = ThrusterLayout([t('a'), t('b'), t('a')])
    assert [lay.index(n) for n in ('a', 'b')] == [0, 1]
    with pytest.raises(KeyError):
        lay.index('c')


def test_try_admit_without_a_clock_is_check_then_accept():
    """The clock-less quick path of StampGuard.try_admit against check() and accept()
    (random stamps: repeats, equal, zero, negative, NaN, out of order; both allow_equal)."""
    from marine_gnc.loops.base import StampGuard
    rng = np.random.default_rng(7)
    fast, slow = StampGuard(), StampGuard()
    pool = [0.0, -1.0, math.nan, 1.0, 2.0, 2.0, 3.5]
    for _ in range(20000):
        topic = str(rng.integers(3))
        t = float(rng.choice(pool)) if rng.random() < 0.2 else float(rng.uniform(0.0, 10.0))
        eq = bool(rng.integers(2))
        want = slow.check(topic, t, eq)
        if want is None:
            slow.accept(topic, t)
        assert fast.try_admit(topic, t, eq) == want
        assert fast.last == slow.last and fast.ref == slow.ref
