"""RRDLoop and the RRD law registry without rclpy: design choice, steps, roll-feedback
suspension, rrd/enable, live re-design, status."""

import math

import numpy as np
import pytest

from marine_gnc.sim import rrd as rrd_simulation
from marine_gnc.control import rrd
from marine_gnc.loops.base import OK, WARN, Refused
from marine_gnc.loops.rrd import DESIGN_KEYS, FIRST_DT, IMU, PARAMS, RRDLoop, build
from marine_gnc.models.craft import load_craft
from marine_gnc.core.params import check_values, defaults


@pytest.fixture(scope='module')
def ship():
    return load_craft('container_ship')


def values(ship, **over) -> dict:
    v = defaults(rrd.design_specs(ship))
    v.update(defaults(PARAMS))
    v.update(over)
    return v


def make(ship, **over) -> RRDLoop:
    return RRDLoop(ship, values(ship, **over))


def test_registry_holds_the_nodes_laws_and_parameters(ship):
    assert rrd.REGISTRY.names() == ('lq', 'pole_placement', 'fin', 'fin_rudder')
    assert rrd.LAWS == ('lq', 'pole_placement') and rrd.MODES == ('rudder', 'fin', 'fin_rudder')
    assert [rrd.law_name(m, 'pole_placement') for m in rrd.MODES] == \
        ['pole_placement', 'fin', 'fin_rudder']
    assert rrd.REGISTRY.keys_of('fin') == ('Q', 'R', 'fin.Q', 'fin.R')
    assert rrd.REGISTRY.keys_of('pole_placement') == \
        ('pole.omega_roll', 'pole.zeta_roll', 'pole.yaw_poles')
    names = [s.name for s in rrd.design_specs(ship)]
    assert names == ['law', 'mode', 'design_model', 'U0', 'Q', 'R', 'pole.omega_roll',
                     'pole.zeta_roll', 'pole.yaw_poles', 'fin.Q', 'fin.R', 'T_l', 'T_h', 'Ki',
                     'ramp_time', 'rudder_max', 'fin_max']
    assert set(names) == set(DESIGN_KEYS)
    d = defaults(rrd.design_specs(ship))
    assert d['rudder_max'] == float(ship.actuators[ship.actuator_index('rudder')].max)
    assert (d['U0'], d['Q'], d['R'], d['T_l'], d['T_h'], d['Ki']) == \
        (7.3, [10000.0, 1000.0, 10.0, 1.0], 5.0, 10.0, 20.0, 0.002)
    specs = rrd.design_specs(ship) + list(PARAMS)
    assert check_values(specs, {'pole.yaw_poles': [-0.1, 0.1, -0.2]}) == \
        'pole.yaw_poles: values must be negative (stable poles)'
    assert check_values(specs, {'Q': [1.0, 2.0]}) == 'Q: needs 4 values, got 2'


def test_each_law_is_its_design_function(ship):
    v = values(ship)
    A, B, E = rrd.container_design_model(ship, 7.3, 'book')
    b_fin = E * rrd.FinPair(alpha_max=v['fin_max']).moment_coefficient(7.3)
    law = rrd.REGISTRY['lq'].from_params(ship, v)
    d = rrd.lq_rrd(A, B, v['Q'], v['R'])
    assert np.array_equal(law.G1, d.G1) and np.array_equal(law.G2, d.G2)
    assert law.u_max == [v['rudder_max']] and law.Ki == [0.002]
    assert law.G1[0] == pytest.approx([0.1631, -16.1193, -6.7655, -1.1644, -0.4472],
                                      abs=1e-4)                       # Example 13.3
    law = rrd.REGISTRY['pole_placement'].from_params(ship, v)
    g = rrd.pole_placement_rrd(A, B, 0.193, 0.52, [-0.016, -0.026, -0.131])
    assert np.array_equal(law.G1, g.G1) and law.design is None
    law = rrd.REGISTRY['fin'].from_params(ship, v)
    d = rrd.fin_only_design(A, B, b_fin, v['Q'], v['R'], v['fin.Q'], v['fin.R'])
    assert np.array_equal(law.G1, d.G1) and np.array_equal(law.Bu, d.B)
    assert law.Ki == [0.002, 0.0] and law.u_max == [v['rudder_max'], v['fin_max']]
    law = rrd.REGISTRY['fin_rudder'].from_params(ship, v)
    d = rrd.fin_rudder_lq(A, np.hstack((B, b_fin[:, None])), v['Q'], [5.0, 5.0])
    assert np.array_equal(law.G1, d.G1) and law.Bu.shape == (5, 2)


def test_build_refuses_bad_designs_with_the_reason(ship):
    with pytest.raises(ValueError, match='positive definite'):
        build(ship, values(ship, R=0.0))
    with pytest.raises(ValueError, match='positive definite'):
        build(ship, values(ship, law='pole_placement', **{'fin.R': -1.0}))
    with pytest.raises(ValueError, match='unstable'):
        build(ship, values(ship, design_model='linearized', T_l=10.0))
    with pytest.raises(ValueError, match='unstable'):
        build(ship, values(ship, design_model='linearized', law='pole_placement'))
    ctl, design = build(ship, values(ship, design_model='linearized', T_l=0.0))
    assert design[2][0, 2] == pytest.approx(-46.71, abs=0.01)        # Jacobian LQ gain
    assert (ctl.T_l, ctl.T_h, ctl.ramp_time, ctl.m) == (0.0, 20.0, 30.0, 1)


def test_steps_are_the_controller_with_the_nodes_state_and_dt(ship):
    """One command per IMU sample = RollDampingController.update on [v, p, r, phi, psi]."""
    g = make(ship)
    ref, _ = build(ship, values(ship))
    g.on_odom(np.array([7.3, 0.2, 0.0]))
    g.on_heading(math.radians(5.0))
    assert g.psi_d == pytest.approx(math.radians(5.0), abs=1e-15)
    rng = np.random.default_rng(2)
    t, t_prev = 10.0, None
    for k in range(300):
        t += 0.1
        phi, p, psi, r = rng.normal(0.0, [0.05, 0.01, 0.02, 0.001])
        out = g.on_imu(phi, p, psi, r, t, t)
        dt = FIRST_DT if t_prev is None else t - t_prev
        t_prev = t
        want = ref.update(np.array([0.2, p, r, phi, psi]), g.psi_d, dt)
        assert out.t == t and np.array_equal(out.u, want) and out.refused is None
    assert g.roll_feedback_active and g.status(t).message == 'running (rudder, roll feedback on)'


def test_heading_held_first_roll_rate_moves_the_rudder_and_enable_switch(ship):
    logs = []
    g = make(ship)
    g.log = lambda level, text: logs.append((level, text))
    assert g.status(0.0).message == 'waiting for imu/data'
    g.on_odom(np.array([7.3, 0.0, 0.0]))
    u = g.on_imu(0.0, 0.0, 0.2, 0.0, 10.0, 10.0).u
    assert g.psi_d == 0.2 and u[0] == 0.0
    assert logs[-1] == ('info', 'no autopilot/heading yet: holding 11.5 deg')
    d0 = g.on_imu(0.0, 0.0, 0.2, 0.0, 10.1, 10.1).u[0]
    d1 = g.on_imu(0.0, 0.005, 0.2, 0.0, 10.2, 10.2).u[0]
    assert d1 - d0 == pytest.approx(-0.005 * 16.12, rel=0.2)
    assert g.on_enable(False) == 'roll feedback disabled'
    assert g.on_enable(False) == 'roll feedback disabled (unchanged)'
    d2 = g.on_imu(0.0, 0.005, 0.2, 0.0, 10.3, 10.3).u[0]
    d3 = g.on_imu(0.0, -0.005, 0.2, 0.0, 10.4, 10.4).u[0]
    assert abs(d3 - d2) < 1e-3 and not g.roll_feedback_active
    assert g.status(10.4).message == 'running (rudder, roll feedback off)'
    assert g.on_enable(True) == 'roll feedback enabled' and g.rrd_enabled
    with pytest.raises(Refused, match='non-finite heading'):
        g.on_heading(math.nan)
    assert g.psi_d == 0.2 and g.refused['autopilot/heading'] == 1
    g.on_heading(2 * math.pi + 0.1)
    assert g.psi_d == pytest.approx(0.1, abs=1e-15)          # wrapped with ssa


@pytest.mark.parametrize('bad', ['nan_rate', 'big_roll', 'stale'])
def test_bad_roll_data_suspends_roll_feedback_heading_control_goes_on(ship, bad):
    logs = []
    g = make(ship, roll_recovery=0.5)
    g.log = lambda level, text: logs.append((level, text))
    g.on_odom(np.array([7.3, 0.0, 0.0]))
    g.on_imu(0.0, 0.0, 0.0, 0.0, 10.0, 10.0)
    g.on_heading(math.radians(10.0))
    if bad == 'nan_rate':
        out = g.on_imu(0.0, math.nan, 0.0, 0.0, 10.1, 10.1)
        why = 'roll or roll rate is NaN/Inf'
    elif bad == 'big_roll':
        out = g.on_imu(math.radians(70.0), 0.0, 0.0, 0.0, 10.1, 10.1)
        why = '|phi| = 70.0 deg beyond roll_limit 60 deg'
    else:
        out = g.on_imu(0.0, 0.0, 0.0, 0.0, 10.1, 11.6)
        why = 'roll data stale (1.50 s old)'
    assert np.all(np.isfinite(out.u)) and out.u[0] > 0.0     # heading control goes on
    assert not g.roll_feedback_active and g.fault == why and g.fault_count == 1
    assert logs[-1] == ('warning', f'roll feedback suspended: {why}; heading control '
                        'continues')
    st = g.status(10.2)
    assert (st.level, st.message) == (WARN, f'roll feedback suspended: {why}; heading '
                                            'control only')
    # good data for roll_recovery (0.5 s of stamps): roll feedback resumes
    for k in range(2, 8):
        g.on_imu(0.0, 0.0, 0.0, 0.0, 10.0 + 0.1 * k, 10.0 + 0.1 * k)
    assert g.fault == '' and g.roll_feedback_active
    assert logs[-1] == ('info', 'roll data good again: roll feedback resumes')
    assert g.status(11.0).level == OK


def test_low_speed_and_missing_odom_switch_roll_feedback_off_with_warn(ship):
    g = make(ship)
    g.on_imu(0.0, 0.0, 0.0, 0.0, 10.0, 10.0)
    assert not g.roll_feedback_active
    assert g.status(10.0).message == 'waiting for state/odom: roll feedback off'
    g.on_odom(np.array([1.0, 0.5, 0.0]))
    g.on_imu(0.0, 0.0, 0.0, 0.0, 10.1, 10.1)
    st = g.status(10.1)
    assert (st.level, st.message) == (WARN, 'speed 1.1 m/s below min_speed: roll feedback off')
    assert st.values['speed'] == '1.12'


def test_stamps_refused_and_missing_heading_dead_reckoned_or_repeated(ship):
    g = make(ship)
    g.on_odom(np.array([7.3, 0.0, 0.0]))
    with pytest.raises(Refused, match='zero stamp'):
        g.on_imu(0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
    # no heading and no yaw rate before any: amidships, refused but answered (lockstep)
    out = g.on_imu(0.0, 0.0, math.nan, math.nan, 10.0, 10.0)
    assert out.u.tolist() == [0.0] and out.t == 10.0
    assert out.refused.reason == 'no usable heading or yaw rate'
    first = g.on_imu(0.0, 0.0, 0.1, 0.0, 10.1, 10.1).u
    with pytest.raises(Refused, match='out-of-order stamp 10.050 s'):
        g.on_imu(0.0, 0.0, 0.1, 0.0, 10.05, 10.2)
    with pytest.raises(Refused, match='out-of-order'):
        g.on_imu(0.0, 0.0, 0.1, 0.0, 10.1, 10.2)
    out = g.on_imu(0.0, 0.0, math.nan, math.nan, 10.2, 10.2)
    assert np.array_equal(out.u, first) and out.refused is not None
    assert g.refused[IMU] == 5
    # heading lost, yaw rate known: psi = ssa(psi + r dt)
    g.on_imu(0.0, 0.0, math.nan, 0.01, 10.3, 10.3)
    assert g.psi == pytest.approx(0.1 + 0.01 * 0.2, abs=1e-15)   # dt since the last step
    # yaw rate lost: r from the heading difference
    ref = g.ctl.u.copy()
    g.on_imu(0.0, 0.0, 0.104, math.nan, 10.4, 10.4)
    assert g.psi == 0.104 and not np.array_equal(ref, g.ctl.u)


def test_live_redesign_is_validated_and_swapped_in_bumplessly(ship):
    logs = []
    g = make(ship)
    g.log = lambda level, text: logs.append((level, text))
    g.on_odom(np.array([7.3, 0.0, 0.0]))
    g.on_heading(0.01)
    for k in range(50):
        g.on_imu(0.0, 0.0, 0.0, 0.0, 10.0 + 0.1 * k, 10.0 + 0.1 * k)
    old = g.ctl
    assert g.validate({'R': 0.0}).startswith('design refused: R must be positive definite')
    assert g.validate({'design_model': 'linearized', 'T_l': 10.0}).endswith(
        'running design kept')
    g.apply({'design_model': 'linearized', 'T_l': 10.0})       # refused: nothing swapped
    assert g.ctl is old
    assert g.validate({'roll_limit': 0.5}) is None
    g.apply({'roll_limit': 0.5})
    assert g.ctl is old and g.values['roll_limit'] == 0.5
    assert g.validate({'mode': 'fin_rudder', 'design_model': 'linearized', 'T_l': 0.0}) is None
    g.apply({'mode': 'fin_rudder', 'design_model': 'linearized', 'T_l': 0.0})
    assert g.ctl is not old and g.ctl.m == 2 and g.ctl.z == old.z and old.z != 0.0
    assert logs[-1] == ('info', 'RRD design updated')
    assert g.on_imu(0.0, 0.0, 0.0, 0.0, 15.0, 15.0).u.shape == (2,)
    assert g.status(15.0).values['mode'] == 'fin_rudder'
    # same actuators: the course filter carries over and the high pass restarts
    assert g.validate({'Ki': 0.001}) is None
    low = g.ctl.low.copy()
    g.apply({'Ki': 0.001})
    assert np.array_equal(g.ctl.low, low) and g.ctl._restart_high
    assert g.reset() == 'yaw integrator and filters cleared' and g.ctl.z == 0.0


def test_simulation_helpers_live_in_sim_rrd():
    assert not hasattr(rrd, 'simulate_linear') and not hasattr(rrd, 'Servo')
    s = rrd_simulation.Servo(0.1, 0.05)
    assert s.step([1.0], 1.0).tolist() == [0.05]
    assert s.step([1.0], 1.0).tolist() == [0.1]
