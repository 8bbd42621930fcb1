"""The autopilot loop core without ROS (issue 11): :class:`AutopilotLoop` and the heading and
depth law registries.

The regression test feeds the loop a scripted input sequence (setpoints, refusals, IMU and
odometry, a live law switch, a refused design, a lost IMU with its watchdog, disable/enable,
reset) decoded exactly as the node decodes its messages (:func:`marine_gnc.core.frames.
attitude_wire`, :func:`marine_gnc.core.frames.stamp_wire`); the expected commands were published
by the ``autopilot`` node of commit cbf030f (before the loop core) for the same messages.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from support import golden
from marine_gnc.core.config import ConfigError
from marine_gnc.control import heading as ap
from marine_gnc.control.depth import DEPTH_LAW, DEPTH_LAWS, DepthSlidingMode
from marine_gnc.control.reference import AutopilotReference
from marine_gnc.core.frames import attitude_wire, sec_to_ns, stamp_wire
from marine_gnc.loops import autopilot as core
from marine_gnc.loops.autopilot import AutopilotLoop
from marine_gnc.loops.base import ERROR, OK, WARN, Refused
from marine_gnc.models.craft import load_craft

D = math.radians


@pytest.fixture(scope='module')
def ship_design():
    return ap.AutopilotDesign(load_craft('container_ship'), 7.3, 'container_ship')


@pytest.fixture(scope='module')
def auv_design():
    craft = load_craft('auv')
    return ap.AutopilotDesign(craft, float(craft.service_speed), 'auv')


def _loop(design, **values):
    logs = []
    loop = AutopilotLoop(design, values, log=lambda lv, text: logs.append((lv, text)))
    return loop, logs


def _step(loop, t, psi=0.0, r=0.0, u=7.3, theta=0.0, q=0.0, z=0.0, w=0.0, odom=True):
    if odom:
        loop.on_state(t, np.array([u, 0.0, r]), z, w, t)
    return loop.on_imu(t, np.array([0.0, theta, psi]), np.array([0.0, q, r]), t)


# ----------------------------------------------------------------------------- registries
def test_registries_hold_every_law_in_the_readme_order():
    assert ap.HEADING_LAWS.names() == ('pid', 'lq', 'feedback_linearization', 'backstepping',
                                       'sliding_mode', 'sliding_mode_eigen',
                                       'los_backstepping')
    assert ap.LAWS == ap.HEADING_LAWS.names()[:-1]
    assert core.LAW.choices == ap.HEADING_LAWS.names()
    assert core.LAW.description.endswith('sliding_mode_eigen, los_backstepping')
    assert DEPTH_LAWS[DEPTH_LAW] is DepthSlidingMode
    # each law declares its own gains, all under its name, and is built from them
    for name, cls in ap.HEADING_LAWS.items():
        assert cls.GAINS and all(s.name.startswith(name + '.') for s in cls.GAINS)
        assert set(ap.HEADING_LAWS.keys_of(name)) >= {s.name for s in cls.GAINS}
    # class names are unique across the code base (the DP laws keep PIDLaw, LQLaw, ...)
    assert not hasattr(ap, 'PIDLaw') and not hasattr(ap, 'HeadingReference')
    assert ap.HEADING_LAWS['lq'] is ap.HeadingLQLaw


def test_specs_take_the_craft_defaults(ship_design, auv_design):
    specs = {s.name: s for s in core.specs(ship_design)}
    lim = ship_design.rudder_limit
    assert specs['delta_max'].default == lim == specs['delta_max'].hi
    assert specs['pid.wn'].default == 0.05          # 1/T = 0.011: the 0.05 floor
    assert 'depth.poles' not in specs and 'max_depth' not in specs
    assert specs['max_speed'].default == pytest.approx(16.75, abs=0.01)
    auv = {s.name: s for s in core.specs(auv_design)}
    T = auv_design.identified.T
    assert auv['sliding_mode.lambda'].default == round(1.0 / T, 3) == auv_design.wn0
    assert auv['backstepping.k3'].default == auv_design.wn0
    assert auv['depth.poles'].default == [-0.4, -0.5, -0.6] and auv['depth.eta'].read_only
    assert auv['sliding_mode_eigen.poles'].check([-0.1]) == 'needs 2 values'
    assert auv['los_backstepping.M'].check([1.0] * 8) == 'needs 9 values'


def test_from_params_builds_the_law_of_make_heading_law(ship_design):
    v = {s.name: s.default for s in core.specs(ship_design)}
    v.update({'lq.criterion': 'norrbin'})
    law = ap.HEADING_LAWS['lq'].from_params(ship_design, v)
    ref = ap.HeadingLQLaw(ship_design.identified, ship_design.rudder_limit,
                          ship_design.rudder_rate_limit, criterion='norrbin')
    assert (law.Kp, law.Kd) == (ref.Kp, ref.Kd)
    v['model.T'] = 50.0
    assert ap.HEADING_LAWS['pid'].from_params(ship_design, v).model.T == 50.0
    with pytest.raises(ValueError, match='Y_delta'):
        ap.HEADING_LAWS['los_backstepping'].from_params(ship_design, v)


# ----------------------------------------------------------------------------- the loop
def test_first_step_is_the_reference_and_law_by_hand(ship_design):
    loop, logs = _loop(ship_design, law='sliding_mode')
    assert logs[0][1].startswith('container_ship: K = 0.127 1/s')
    # the law's gains as plain numbers (issue 25: it printed np.float64(35.64...))
    assert 'law sliding_mode {' in logs[0][1] and 'np.' not in logs[0][1], logs[0][1]
    loop.on_heading(D(10.0))
    cmd = _step(loop, 10.0, psi=0.0)
    law = ap.make_heading_law('sliding_mode', ship_design.model(loop.values),
                              ship_design.rudder_limit, ship_design.rudder_rate_limit)
    ref = AutopilotReference()
    ref.reset(0.0)
    ref.set_setpoint(D(10.0))
    psi_d, r_d, r_d_dot = ref.update(core.FIRST_DT)
    assert cmd.t == 10.0 and cmd.name == ['rudder', 'propeller']
    assert cmd.position[0] == law.update(0.0, 0.0, psi_d, r_d, r_d_dot, core.FIRST_DT, v=0.0)
    assert cmd.velocity[1] == loop.speed.n_per_speed * 7.3 + 0.0     # on speed: no PI term
    assert cmd.effort == []


def test_refusals_are_counted_and_the_previous_values_kept(ship_design):
    loop, logs = _loop(ship_design)
    with pytest.raises(Refused, match='non-finite heading'):
        loop.on_heading(math.nan)
    loop.on_speed(6.5)
    for bad in (math.inf, -1.0, 100.0):
        with pytest.raises(Refused):
            loop.on_speed(bad)
    with pytest.raises(Refused, match='no depth mode for container_ship'):
        loop.on_depth(10.0)
    _step(loop, 5.0)
    with pytest.raises(Refused, match='out-of-order'):
        _step(loop, 4.9, odom=False)
    with pytest.raises(Refused, match='zero stamp'):
        _step(loop, 0.0, odom=False)
    loop.on_state(5.0, np.array([7.0, 0.0, 0.0]), 0.0, 0.0, 5.0)     # equal stamp passes
    with pytest.raises(Refused):
        loop.on_state(4.0, np.array([7.0, 0.0, 0.0]), 0.0, 0.0, 5.0)
    assert loop.speed_sp == 6.5 and loop.heading_sp == 0.0
    assert dict(loop.refused) == {'autopilot/heading': 1, 'autopilot/speed': 3,
                                  'autopilot/depth': 1, 'imu/data': 2, 'state/odom': 1}
    assert ('info', 'speed setpoint 6.50 m/s') in logs


def test_watchdog_puts_the_rudder_amidships_and_holds_the_shaft(ship_design):
    loop, logs = _loop(ship_design, state_timeout=1.0)
    assert loop.on_watchdog(0.5) is None                  # no IMU yet: nothing
    assert loop.status(0.5).level == WARN
    loop.on_heading(D(60.0))
    for k in range(30):
        cmd = _step(loop, 1.0 + 0.1 * k)
    assert cmd.position[0] > D(0.5)
    n = cmd.velocity[1]
    t_last = 1.0 + 0.1 * 29
    assert loop.on_watchdog(t_last + 1.0) is None         # exactly the timeout: not stale
    out = loop.on_watchdog(t_last + 1.05)
    assert out.t == t_last + 1.05 and out.position == [0.0, 0.0] and out.velocity == [0.0, n]
    assert loop.on_watchdog(t_last + 1.15).position[0] == 0.0   # every tick while stale
    assert [lv for lv, text in logs if 'stale' in text] == ['error']
    st = loop.status(t_last + 1.2)
    assert st.level == ERROR and st.message == 'imu/data stale (1.2 s): rudder amidships'
    # fresh IMU: bumpless from amidships, then rate-limited (dt capped at the timeout)
    assert _step(loop, t_last + 1.3).position[0] == 0.0
    nxt = _step(loop, t_last + 1.4).position[0]
    assert 0.0 < nxt <= D(20.0) * 0.1 + 1e-12
    assert ('info', 'fresh IMU again: control resumed') in logs
    assert loop.status(t_last + 1.35).level == OK


def test_enable_reset_and_feedforward_status(ship_design):
    loop, _ = _loop(ship_design)
    _step(loop, 1.0)
    msg, cmd = loop.enable(False, 1.05)
    assert msg == 'autopilot disabled: rudder amidships sent once' and cmd.t == 1.05
    assert cmd.position[0] == 0.0
    assert loop.enable(False, 1.06) == ('autopilot already disabled', None)
    assert _step(loop, 1.1) is None                       # disabled: nothing
    assert loop.status(1.1).message == 'disabled'
    assert loop.enable(True, 1.15) == ('autopilot enabled', None)
    assert loop.reset() == 'integral states cleared, reference restarted'
    assert _step(loop, 1.2, odom=False) is not None
    assert _step(loop, 2.25, odom=False) is not None
    st = loop.status(2.3)                                 # odometry 1.2 s old
    assert st.level == WARN and 'shaft speed by feedforward' in st.message


def test_live_switch_validates_builds_and_swaps_bumplessly(ship_design):
    loop, logs = _loop(ship_design)
    loop.on_heading(D(30.0))
    for k in range(40):
        cmd = _step(loop, 1.0 + 0.1 * k, r=0.001)
    reason = loop.validate({'law': 'lq', 'lq.criterion': 'custom', 'lq.lambda2': 0.0})
    assert reason.startswith('lq design refused: lambda2') and reason.endswith(
        'running law "pid" kept')
    assert loop.validate({'sliding_mode.lambda': 0.0}).startswith('sliding_mode design')
    assert loop.validate({'reference.wn': 0.2}) is None
    assert loop.validate({'law': 'sliding_mode'}) is None
    candidate = loop._candidate
    loop.apply({'law': 'sliding_mode'})
    assert loop.law is candidate and loop.law.name == 'sliding_mode'
    assert logs[-1][1].startswith('heading law pid -> sliding_mode (bumpless from')
    nxt = _step(loop, 5.0, r=0.001)
    assert nxt.position[0] == pytest.approx(cmd.position[0], abs=1e-12)
    loop.apply({'speed.kp': 1.5})
    assert loop.speed.kp == 1.5 and loop.values['speed.kp'] == 1.5


def test_auv_depth_mode_commands_the_stern_plane(auv_design):
    loop, _ = _loop(auv_design)
    cmd = _step(loop, 1.0, u=1.885)
    assert cmd.name == ['rudder', 'stern_plane', 'propeller']
    loop.on_depth(10.0)
    planes = [_step(loop, 1.1 + 0.1 * k, u=1.885).position[1] for k in range(40)]
    assert planes[-1] > D(0.5)                            # positive plane dives
    assert max(map(abs, planes)) <= D(20.0) + 1e-12
    assert np.abs(np.diff([0.0] + planes)).max() <= loop.plane_rate * 0.1 + 1e-12
    with pytest.raises(Refused, match='outside'):
        loop.on_depth(-5.0)
    assert loop.depth_sp == 10.0
    assert loop.status(5.2).values['depth_setpoint'] == '10.00'


def test_thrust_and_rudder_craft_runs_theorem_13_2():
    loop, _ = _loop('cybership2', law='los_backstepping')
    cmd = _step(loop, 1.0, u=0.1, psi=0.1)
    assert cmd.name == ['rudder', 'thrust'] and cmd.effort[0] == 0.0
    assert cmd.effort[1] == loop.thrust and loop.speed_sp == 0.1
    with pytest.raises(ConfigError, match='no Nomoto model for cybership2'):
        AutopilotLoop('cybership2', {'law': 'pid'})


def test_bad_values_and_crafts_are_config_errors(ship_design):
    with pytest.raises(ConfigError, match='state_timeout'):
        AutopilotLoop(ship_design, {'state_timeout': 0.0})
    with pytest.raises(ConfigError, match='vessel'):
        AutopilotLoop('no_such_vessel', {})
    with pytest.raises(ConfigError, match='depth design failed'):
        AutopilotLoop('auv', {'depth.poles': [-0.4, -0.5, 0.6]})


# ----------------------------------------------------------------------------- bitwise
def events(vessel):
    """The scripted inputs of the bitwise check (the same on the node and the loop)."""
    ev = []
    t = 50.0
    psi, r, z = 0.2, 0.0, 0.0
    u = {'container_ship': 7.0, 'auv': 1.5, 'cybership2': 0.1}[vessel]

    def tick(k, odom=True, dt=0.1):
        nonlocal t, psi, r, z
        t = round(t + dt, 6)
        r = 0.002 * math.sin(0.3 * k)
        psi += 0.1 * r
        z += 0.05 if vessel == 'auv' else 0.0
        if odom:
            ev.append(('odom', t, u + 0.01 * math.cos(k), 0.01 * math.sin(k), z,
                       0.001 * math.cos(0.5 * k)))
        ev.append(('imu', t, 0.001 * math.sin(0.7 * k), psi, 0.0005 * math.cos(k), r))

    tick(0, odom=False)
    ev.append(('heading', math.radians(25.0)))
    ev.append(('heading', float('nan')))
    ev.append(('speed', u * 0.9))
    ev.append(('speed', -1.0))
    ev.append(('depth', 4.0))
    for k in range(1, 25):
        tick(k)
    ev.append(('imu', t - 0.05, 0.0, 0.0, 0.0, 0.0))          # out of order: refused
    if vessel == 'cybership2':
        ev.append(('param', {'los_backstepping.k3': 2.0}))
    else:
        ev.append(('param', {'law': 'sliding_mode'}))
        ev.append(('param', {'law': 'lq', 'lq.criterion': 'custom', 'lq.lambda2': 0.0}))
    for k in range(25, 40):
        tick(k)
    ev.append(('param', {'reference.wn': 0.1, 'speed.kp': 3.0}))
    for k in range(40, 45):
        tick(k, odom=False)
    now = t
    for k in range(15):                                       # IMU lost: watchdog
        now = round(now + 0.1, 6)
        ev.append(('watchdog', now))
    t = now
    for k in range(45, 55):
        tick(k)
    ev.append(('enable', False, round(t + 0.01, 6)))
    tick(55)
    ev.append(('enable', True, round(t + 0.01, 6)))
    ev.append(('reset',))
    for k in range(56, 70):
        tick(k, dt=0.1 + 0.01 * (k % 3))
    return ev


def _node_clock(t):
    """The node clock (s) the harness of the recording set for an input stamped ``t``."""
    return (sec_to_ns(t) + 3_000_000) * 1e-9


def run_events(loop, evs):
    """Feed ``evs`` to the loop as the node does; (stamp ns, position, velocity, effort) of
    every published command."""
    out = []

    def publish(cmd):
        if cmd is not None:
            out.append((sec_to_ns(cmd.t), cmd.position, cmd.velocity, cmd.effort))

    for e in evs:
        kind = e[0]
        try:
            if kind == 'odom':
                _, t, u, v, z, w = e
                loop.on_state(stamp_wire(t), np.array([u, v, 0.0]), z, w, _node_clock(t))
            elif kind == 'imu':
                _, t, theta, psi, q, r = e
                att = np.array(attitude_wire(0.0, theta, psi))
                publish(loop.on_imu(stamp_wire(t), att, np.array([0.0, q, r]),
                                    _node_clock(t)))
            elif kind in ('heading', 'speed', 'depth'):
                getattr(loop, 'on_' + kind)(e[1])
            elif kind == 'param':
                if loop.validate(e[1]) is None:
                    loop.apply(e[1])
            elif kind == 'watchdog':
                publish(loop.on_watchdog(sec_to_ns(e[1]) * 1e-9))
            elif kind == 'enable':
                publish(loop.enable(e[1], sec_to_ns(e[2]) * 1e-9)[1])
            elif kind == 'reset':
                loop.reset()
        except Refused:
            pass
    return out


#: what the node of cbf030f published for events(vessel): number of commands, spot values
#: (index: (stamp ns, rudder, shaft or thrust)) and refusals; every command of the same events
#: on the loop core is in ``data/loops/autopilot_commands.npz`` (recorded on an AMD EPYC,
#: Zen 4, at the change of issue 23; its spots differ from these by at most 1e-13 relative)
RECORDED = {
    ('container_ship', 'pid'): (
        75, {0: (50100000000, 0.0, 7.300791305210618),
             30: (53100000000, -0.007272212234251202, 3.393086920021217),
             45: (55600000000, 0.0, 4.04210451921546),
             74: (58640000000, -0.14283542968017912, 4.120461076397024)},
        {'autopilot/heading': 1, 'autopilot/speed': 1, 'autopilot/depth': 1, 'imu/data': 1}),
    ('auv', 'backstepping'): (
        75, {0: (50100000000, 0.0, 157.07963267948966),
             30: (53100000000, -0.006050774614340776, 111.88860360870868),
             45: (55600000000, 0.0, 112.02612120790292),
             74: (58640000000, 0.0964060370890567, 126.27963267948968)},
        {'autopilot/heading': 1, 'autopilot/speed': 1, 'imu/data': 1}),
    ('cybership2', 'los_backstepping'): (
        75, {0: (50100000000, 0.0, 0.0),
             30: (53100000000, -0.011325966599797515, -0.08997666681488857),
             45: (55600000000, 0.0, -0.11718723625556349),
             74: (58640000000, -0.005333264281696327, -0.2931366182485497)},
        {'autopilot/heading': 1, 'autopilot/speed': 1, 'autopilot/depth': 1, 'imu/data': 1}),
}
COMMANDS = Path(__file__).resolve().parents[1] / 'data' / 'loops' / 'autopilot_commands.npz'


def _rows(out) -> np.ndarray:
    """(t, position..., velocity..., effort...) per published command."""
    return np.array([[ns * 1e-9, *pos, *vel, *eff] for ns, pos, vel, eff in out])


def _run_recorded(vessel, law):
    # the reference model of the recording given explicitly: CS2's defaults are now the
    # S-path's (config/vessels/cybership2.yaml); explicit values give the same commands
    ref = {s.name: s.default for s in AutopilotReference.PARAMS}
    loop = AutopilotLoop(vessel, {'vessel': vessel, 'law': law, **ref})
    return loop, run_events(loop, events(vessel))


@pytest.mark.repro
@pytest.mark.parametrize('vessel,law', list(RECORDED))
def test_loop_gives_the_commands_the_node_published_before_the_loop_core(vessel, law):
    """Regression against recordings (golden's stated tolerance, issue 23); a second run
    here gives the same commands to the last bit."""
    n, spots, refused = RECORDED[(vessel, law)]
    loop, out = _run_recorded(vessel, law)
    assert len(out) == n
    for i, (ns, rudder, last) in spots.items():
        got = out[i]
        assert got[0] == ns
        assert got[1][0] == pytest.approx(rudder, rel=1e-9, abs=1e-15)
        assert (got[3][-1] if got[3] else got[2][-1]) == pytest.approx(last, rel=1e-9)
    assert golden.excess(np.load(COMMANDS)[f'{vessel}-{law}'], _rows(out)) <= 1.0
    assert dict(loop.refused) == refused
    assert np.array_equal(_rows(_run_recorded(vessel, law)[1]), _rows(out))


# ----------------------------------------------------------------------------- per craft, logs
def test_craft_defaults_cs2_section_container_and_auv_unchanged(ship_design, auv_design):
    """CS2 takes los_backstepping and the S-path reference limits from its YAML section;
    the container ship and the AUV keep the spec defaults (their golden runs use them)."""
    from marine_gnc.core.params import defaults
    cs2 = load_craft('cybership2_nominal')
    d = defaults(core.specs(ap.AutopilotDesign(cs2, 1.0, 'cybership2_nominal')))
    assert (d['law'], d['reference.wn'], d['reference.r_max'], d['reference.a_max']) == \
        ('los_backstepping', 1.0, 1.0, 1.0)
    base = {s.name: s.default for s in AutopilotReference.PARAMS}
    for design in (ship_design, auv_design):
        d = defaults(core.specs(design))
        assert d['law'] == 'pid'
        assert {k: d[k] for k in base} == base
    loop, _ = _loop(ap.AutopilotDesign(cs2, 1.0, 'cybership2_nominal'))
    assert loop.law.name == 'los_backstepping'
    assert loop.ref._ref.wn[2] == 1.0
    # an explicit value overrides (pid has no model of a thrust-and-rudder craft: refused)
    loop, _ = _loop(ap.AutopilotDesign(cs2, 1.0, 'cybership2_nominal'), **{'reference.wn': 0.5})
    assert loop.values['reference.wn'] == 0.5 and loop.ref._ref.wn[2] == 0.5
    with pytest.raises(ConfigError, match='use law los_backstepping'):
        _loop(ap.AutopilotDesign(cs2, 1.0, 'cybership2_nominal'), law='pid')


def test_setpoint_logs_info_on_a_new_value_debug_for_a_stream(ship_design):
    """INFO for a new value after a pause (a user's command); DEBUG for the same value again
    and for every message of a 10 Hz guidance stream."""
    loop, logs = _loop(ship_design)
    logs.clear()
    loop.on_heading(D(10.0), 1.0)
    loop.on_heading(D(10.0), 2.0)                    # the same value (ros2 topic pub at 1 Hz)
    loop.on_heading(D(30.0), 3.0)                    # a new value after a pause
    for k in range(100):                             # 10 s of a 10 Hz LOS stream
        loop.on_heading(D(31.0 + 0.1 * k), 10.0 + 0.1 * k)
        loop.on_speed(7.0, 10.0 + 0.1 * k)
    infos = [text for lv, text in logs if lv == 'info']
    assert infos == ['heading setpoint 10.0 deg', 'heading setpoint 30.0 deg',
                     'heading setpoint 31.0 deg', 'speed setpoint 7.00 m/s']
    assert sum(lv == 'debug' for lv, _ in logs) == len(logs) - 4
    assert loop.heading_sp == pytest.approx(D(40.9))
    # a pause of 3 s keeps the stream (a guidance that stalled); one of 6 s ends it
    logs.clear()
    loop.on_heading(D(50.0), 23.0)
    loop.on_heading(D(60.0), 29.5)
    assert [lv for lv, _ in logs] == ['debug', 'info']
    # lockstep far faster than real time: 1 s apart on the simulated clock, 10 ms on the
    # wall clock: a stream
    logs.clear()
    for k in range(5):
        loop.on_heading(D(70.0 + k), 100.0 + k, 5000.0 + 0.01 * k)
    assert [lv for lv, _ in logs] == ['info'] + ['debug'] * 4
