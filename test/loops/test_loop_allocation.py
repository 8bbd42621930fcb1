"""The allocation loop without ROS: the node's decisions on plain numbers.

Fed the inputs the node gets, the loop must give what the node publishes: the allocator's
result for the dt of the tau stamps, the previous command for the rate limits, failed
actuators left out, zero thrust once on the watchdog, and the node's diagnostics.
"""

import math

import numpy as np
import pytest

from marine_gnc.allocation.thrust_allocation import ActuatorState, ThrustAllocator
from marine_gnc.loops.allocation import (
    actuator_name, allocation_specs, AllocationLoop, CONTROL_TAU)
from marine_gnc.loops.base import ERROR, OK, Refused, WARN
from marine_gnc.models.vessel import load_vessel
from marine_gnc.core.params import defaults

VESSEL = load_vessel('supply_vessel')
LAYOUT = VESSEL.layout
TAU = np.array([5e4, 2e4, 0.0, 0.0, 0.0, 1e6])      # 6-DOF as wrench_to_tau gives it


def _loop(**values):
    return AllocationLoop(VESSEL, values, now=10.0)


def test_defaults_are_the_node_parameters():
    names = [s.name for s in allocation_specs(LAYOUT)]
    assert names[:3] == ['method', 'solver', 'period']
    assert defaults(allocation_specs(LAYOUT))['weights'] == [1.0] * LAYOUT.n
    loop = AllocationLoop('supply_vessel', {})
    assert loop.names == LAYOUT.names and loop.values['tau_timeout'] == 1.0


def test_taus_give_the_allocator_result_with_dt_from_stamps():
    loop = _loop()
    ref = ThrustAllocator(LAYOUT)
    tau3 = TAU[[0, 1, 5]]
    out1 = loop.on_tau(TAU, 100.0, now=10.5)
    r1 = ref.allocate(tau3, None, None, failed=np.zeros(LAYOUT.n, bool))
    assert out1.t == 100.0 and not out1.clock_stamped
    assert np.array_equal(out1.thrust, r1.thrust) and np.array_equal(out1.angle, r1.angle)
    assert out1.effort == [float(f) for f in r1.thrust]
    assert out1.velocity == [float(v) for v in r1.shaft_speed]
    assert out1.position == [float(a) for a in r1.angle]
    assert np.array_equal(out1.tau_achieved, r1.tau_achieved)
    # second tau 0.37 s later: dt = 0.37 (inside [0.01, 1.0]), previous = the first result
    out2 = loop.on_tau(TAU * 2.0, 100.37, now=10.9)
    r2 = ref.allocate(tau3 * 2.0, r1, min(max(100.37 - 100.0, 0.01), 1.0),
                      failed=np.zeros(LAYOUT.n, bool))
    assert np.array_equal(out2.thrust, r2.thrust)
    # a stamp 50 s later clips dt at 10 x period
    out3 = loop.on_tau(TAU, 150.0, now=11.0)
    r3 = ref.allocate(tau3, r2, 1.0, failed=np.zeros(LAYOUT.n, bool))
    assert np.array_equal(out3.thrust, r3.thrust)
    assert loop.commands == 3 and loop.last_received == 11.0


def test_rate_limits_off_and_fixed_dt():
    loop = _loop(rate_limits=False)
    ref = ThrustAllocator(LAYOUT)
    loop.on_tau(TAU, 1.0, 0.0)
    out = loop.on_tau(TAU * 3, 1.2, 0.0)
    r = ref.allocate(TAU[[0, 1, 5]] * 3, None, None, failed=np.zeros(LAYOUT.n, bool))
    assert np.array_equal(out.thrust, r.thrust)


def test_zero_stamp_takes_the_node_clock_and_stamps_are_ordered():
    loop = _loop()
    out = loop.on_tau(TAU, 0.0, now=20.000000001, t_clock=20.0)
    assert out.clock_stamped and out.t == 20.0
    out = loop.on_tau(TAU, 0.0, now=21.0)
    assert out.clock_stamped and out.t == 21.0
    assert loop.on_tau(TAU, 21.0, 21.0).t == 21.0              # an equal stamp passes
    with pytest.raises(Refused) as exc:
        loop.on_tau(TAU, 20.5, 21.0)
    assert exc.value.topic == CONTROL_TAU and 'out-of-order' in exc.value.reason
    assert loop.refused[CONTROL_TAU] == 1 and loop.commands == 3
    with pytest.raises(Refused, match='non-finite'):
        loop.on_tau(np.array([math.nan, 0.0, 0.0]), 22.0, 22.0)
    assert loop.refused[CONTROL_TAU] == 2 and loop.commands == 3


def test_watchdog_zero_thrust_once_warn_before_first_tau_error_after():
    loop = _loop(tau_timeout=0.5)
    assert loop.on_watchdog(10.4) is None
    st = loop.status(10.4)
    assert st.level == WARN and st.message == 'waiting for control/tau'
    out = loop.on_watchdog(10.6)
    assert out is not None and out.clock_stamped and out.t == 10.6
    assert list(out.effort) == [0.0] * LAYOUT.n and list(out.tau_achieved) == [0.0] * 3
    assert out.notes == [('warning', 'no control/tau in 0.60 s since start: zero thrust sent')]
    assert loop.on_watchdog(11.0) is None                       # once
    assert loop.status(11.0).message == 'waiting for control/tau; zero thrust sent'
    # a tau, then silence: ERROR with the age, angles of the last command kept
    out = loop.on_tau(TAU, 100.0, now=12.0)
    assert out.notes == [('info', 'control/tau fresh again: allocating')]
    angle = out.angle.copy()
    assert loop.on_watchdog(12.5) is None
    out = loop.on_watchdog(12.75)
    assert out.notes == [('error', 'no control/tau for 0.75 s: zero thrust sent')]
    assert np.array_equal(out.angle, angle) and not out.thrust.any()
    assert isinstance(loop.last, ActuatorState)
    st = loop.status(14.0)
    assert st.level == ERROR and st.message == 'no control/tau for 2.0 s: zero thrust sent'
    # the next command ramps from zero within the rate limits
    out = loop.on_tau(TAU, 100.1, now=14.0)
    limit = np.array([t.rate_limit * 0.1 + 1e-6 for t in LAYOUT.thrusters])
    assert np.all(np.abs(out.thrust) <= limit)
    assert loop.status(14.0).level in (OK, WARN) and not loop.stale


def test_health_reports_and_failed_parameter():
    loop = _loop()
    i = LAYOUT.index('azimuth_port')
    assert loop.on_tau(TAU, 1.0, 0.0).thrust[i] > 0.0
    notes = loop.on_health([('thrusters: azimuth_port', 2, 'tripped'), ('gps', 2, 'x')])
    assert notes == [('warning', 'actuator azimuth_port failed (tripped): reallocating '
                                 'without it')]
    assert loop.on_health([('azimuth_port', 3, 'stale')]) == []     # still failed
    out = loop.on_tau(TAU, 1.1, 0.0)
    assert out.thrust[i] == 0.0 and out.shaft_speed[i] == 0.0
    st = loop.status(0.0)
    assert st.values['failed_actuators'] == 'azimuth_port'
    assert loop.on_health([('azimuth_port', 1, '')]) == [('info', 'actuator azimuth_port '
                                                                  'healthy again')]
    # a mask and a name list give every actuator's state; an empty list changes nothing
    mask = np.zeros(LAYOUT.n, bool)
    mask[0] = True
    loop.on_health(mask)
    assert loop.failed().tolist() == mask.tolist()
    loop.on_health([])
    assert loop.failed().tolist() == mask.tolist()
    loop.on_health(['azimuth_port'])
    assert loop.failed()[i] and not loop.failed()[0]
    loop.on_health(np.zeros(LAYOUT.n, bool))
    names = [n for n in LAYOUT.names if n != 'azimuth_port']
    v = dict(loop.values, failed_actuators=[names[0]])
    assert loop.validate(v, ['failed_actuators']) is None
    loop.apply(v, ['failed_actuators'])
    assert loop.failed().tolist() == [n == names[0] for n in LAYOUT.names]
    for k in range(30):         # the others take over within their rate limits
        out = loop.on_tau(TAU, 1.2 + 0.1 * k, 0.0)
    assert out.thrust[0] == 0.0
    st = loop.status(0.0)
    assert st.level == WARN and st.message == f'allocating without {names[0]}'
    bad = dict(loop.values, failed_actuators=['nope'])
    assert 'unknown actuators' in loop.validate(bad, ['failed_actuators'])


def test_redesign_validate_apply_and_pinv():
    loop = _loop()
    old = loop.alloc
    bad = dict(loop.values, weights=[1.0, 2.0])
    assert '4 values' in loop.validate(bad, ['weights'])
    assert loop.alloc is old
    v = dict(loop.values, weights=[1.0, 1.0, 2.0, 2.0])
    assert loop.validate(v, ['weights']) is None
    loop.apply(v, ['weights'])
    assert loop.alloc is not old and loop.alloc.weights.tolist() == [1.0, 1.0, 2.0, 2.0]
    same = loop.alloc
    loop.apply(dict(v, capability_warn=0.5), ['capability_warn'])     # no allocator change
    assert loop.alloc is same
    v = dict(loop.values, method='pinv')
    assert loop.validate(v) is None             # changed names found by comparison
    loop.apply(v)
    out = loop.on_tau(TAU, 5.0, 0.0)
    ref = ThrustAllocator(LAYOUT, weights=[1.0, 1.0, 2.0, 2.0]).pinv(
        TAU[[0, 1, 5]], failed=np.zeros(LAYOUT.n, bool), previous=None, saturate=True)
    assert np.array_equal(out.thrust, ref.thrust)
    st = loop.status(0.0)
    assert st.level == OK and st.message == 'allocating (pinv)'
    assert st.values['solver'] == loop.alloc.solver and st.values['commands'] == 1
    assert loop.validate(dict(v, method='magic')) is not None


def test_infeasible_tau_warns_with_the_capability():
    loop = _loop()
    big = np.array([5e6, 0.0, 0.0, 0.0, 0.0, 0.0])
    loop.on_tau(big, 1.0, 0.0)
    out = loop.on_tau(big, 1.1, 0.0)
    for k, t in enumerate(LAYOUT.thrusters):
        assert abs(out.thrust[k]) <= t.max_thrust * (1 + 1e-9)
    assert out.tau_achieved[0] < 2e6
    st = loop.status(0.0)
    assert st.level == WARN and st.message.startswith('tau beyond capability: achieved [')
    assert loop.infeasible == 2 and float(st.values['tau_achieved'].split(',')[0]) < 2e6


def test_bad_initial_values_raise():
    with pytest.raises(ValueError, match='weights'):
        _loop(weights=[1.0])
    with pytest.raises(ValueError, match='method'):
        _loop(method='magic')


def test_actuator_name_forms():
    assert actuator_name('bow_tunnel_1') == 'bow_tunnel_1'
    assert actuator_name('thrusters: bow_tunnel_1') == 'bow_tunnel_1'
