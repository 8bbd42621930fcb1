"""Issue 24 in the loop core: future stamps, the out-of-order reference, clock mismatch."""

from __future__ import annotations

import pytest

from marine_gnc.loops.base import (CLOCK_MISMATCH, ClockCheck, FUTURE_RUN, StampGuard,
                                   future_reason)


def test_future_reason_against_the_node_clock():
    assert future_reason(100.3, 100.0, 0.3) is None
    assert 'future stamp 100.400 s' in future_reason(100.4, 100.0, 0.3)
    assert future_reason(1e9, None, 0.3) is None       # no clock: nothing refused
    assert future_reason(1e9, 0.0, 0.3) is None        # clock not started yet


def test_one_future_message_neither_moves_nor_locks_the_time_line():
    now = [100.0]
    g = StampGuard(lambda: now[0], 0.3)
    g.admit('imu', 100.0)
    with pytest.raises(ValueError, match='future stamp'):
        g.admit('imu', 1100.0)
    assert g.future['imu'] == 1
    # within the tolerance ahead: accepted, but the reference stays at the clock
    g.admit('tau', 100.01, allow_equal=True)
    g.admit('tau', 100.0, allow_equal=True)             # the real one of the same period
    now[0] = 100.1
    g.admit('imu', 100.1)                                # the real stream goes on
    with pytest.raises(ValueError, match='out-of-order'):
        g.admit('imu', 100.1)                            # an exact repeat still refused
    with pytest.raises(ValueError, match='out-of-order'):
        g.admit('imu', 99.0)


def test_without_a_clock_the_guard_is_as_before():
    g = StampGuard()
    g.admit('imu', 1e6)
    with pytest.raises(ValueError, match='out-of-order'):
        g.admit('imu', 10.0)


def test_clock_mismatch_both_ways():
    ck = ClockCheck(0.3)
    for k in range(FUTURE_RUN):
        assert ck.check('gnss/fix', 1.8e9 + k, 50.0)
    assert 'clock mismatch' in ck.report() and ck.report() is None   # one report
    ck.check('state/odom', 50.0, 50.0 + CLOCK_MISMATCH + 1.0)
    assert 'behind' in ck.mismatch()
    ck.lag_bound = 0.0
    assert ck.mismatch() is None


# --------------------------------------------------------------------------- frames
@pytest.mark.parametrize('frame', ['map_NED', 'mapned', 'base_link', 'odom', 'base_link_frd',
                                   'wgs84'])
def test_unknown_world_frames_are_refused_with_the_frame_named(frame):
    from marine_gnc.nodes import common as c
    from marine_gnc.nodes.los_guidance import path_to_waypoints
    from support.rosutil import route_msg
    sp = c.make_pose([5.0, 0.0, 0.0], c.sec_to_stamp(1.0), frame_id=frame)
    with pytest.raises(ValueError, match=f'"{frame}"'):
        c.pose_to_eta(sp)
    with pytest.raises(ValueError, match=f'"{frame}"'):
        path_to_waypoints(route_msg([(0.0, 0.0), (100.0, 0.0)], frame))


def test_accepted_frames_convert_as_documented():
    import numpy as np
    from marine_gnc.nodes import common as c
    sp = c.make_pose([5.0, 1.0, 0.0], c.sec_to_stamp(1.0), frame_id='map')
    assert np.allclose(c.pose_to_eta(sp)[:2], [1.0, 5.0])       # ENU: x east, y north
    for fid in ('map_ned', ''):
        sp.header.frame_id = fid
        assert np.allclose(c.pose_to_eta(sp)[:2], [5.0, 1.0])
    w = c.make_wrench(np.array([1.0, 2.0, 3.0]), c.sec_to_stamp(1.0), frame_id='base_link')
    assert np.allclose(c.wrench_to_tau(w)[[0, 1, 5]], [1.0, -2.0, -3.0])
    w.header.frame_id = 'map_ned'
    with pytest.raises(ValueError, match='unknown body frame "map_ned"'):
        c.wrench_to_tau(w)


# --------------------------------------------------------------------------- parameters
def test_live_values_outside_their_physical_range_are_refused():
    import math
    from marine_gnc.loops import dp as dp_loop
    from marine_gnc.loops.plant import _sensor_specs
    from marine_gnc.models.vessel import load_vessel
    specs = {s.name: s for s in dp_loop.parameter_specs(load_vessel('supply_vessel'))}
    specs.update({s.name: s for s in dp_loop.REFERENCE_PARAMS})
    tau = specs['tau_max']
    assert tau.check(tau.default) is None
    assert 'at most' in tau.check([1e300, 1e300, 1e300])
    assert tau.check([x * dp_loop.TAU_MAX_MULTIPLE for x in tau.default]) is None
    v = specs['reference.v_max']
    assert 'at most' in v.check([1e12, 1.0, 0.05])
    assert v.check([2.0, 2.0, math.radians(5.0)]) is None
    windows = {s.name: s for s in _sensor_specs()}['gnss_dropout_windows']
    assert windows.check([100.0, 160.0, 300.0, 310.0]) is None
    assert 'end is before its start' in windows.check([100.0, 50.0])
    assert 'pairs' in windows.check([100.0])


def test_use_sim_time_is_read_only_after_start(domain_id):
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from marine_gnc.nodes.allocation import AllocationNode
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = AllocationNode(context=ctx, parameter_overrides=[
            Parameter('use_sim_time', value=True)])
        r = node.set_parameters([Parameter('use_sim_time', value=False)])[0]
        assert not r.successful and 'read-only after start' in r.reason
        assert node.get_parameter('use_sim_time').value is True
        assert node.set_parameters([Parameter('use_sim_time', value=True)])[0].successful
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


# --------------------------------------------------------------------------- security
def test_a_vessel_model_outside_the_craft_registry_is_never_imported(tmp_path):
    import sys
    from marine_gnc.core.config import ConfigError
    from marine_gnc.models.craft import CRAFT_REGISTRY, load_craft
    mod = tmp_path / 'i24_evil_module.py'
    mod.write_text('import pathlib\npathlib.Path(__file__).with_suffix(".ran").touch()\n'
                   'class Evil:\n    pass\n')
    sys.path.insert(0, str(tmp_path))
    try:
        for spec in ('i24_evil_module:Evil', 'os:system', 'subprocess:Popen'):
            vessel = tmp_path / 'evil.yaml'
            vessel.write_text(f'model: "{spec}"\n')
            with pytest.raises(ConfigError, match='not a registered craft'):
                load_craft(str(vessel))
        assert 'i24_evil_module' not in sys.modules
        assert not (tmp_path / 'i24_evil_module.ran').exists()
    finally:
        sys.path.remove(str(tmp_path))
    for spec in CRAFT_REGISTRY:          # the package's own crafts still load
        name = {'NpsAuv': 'auv', 'ContainerShip': 'container_ship',
                'CyberShip2': 'cybership2'}[spec.split(':')[1]]
        assert type(load_craft(name)).__name__ == spec.split(':')[1]


# --------------------------------------------------------------------------- setpoints
def _dp_loop(**values):
    from marine_gnc.loops.base import Refused  # noqa: F401
    from marine_gnc.loops.dp import DPControlLoop, parameter_specs
    from marine_gnc.models.vessel import load_vessel
    from marine_gnc.core.params import defaults
    vessel = load_vessel('supply_vessel')
    v = defaults(parameter_specs(vessel))
    v.update(values)
    return DPControlLoop(vessel, v)


def test_a_setpoint_beyond_the_bound_is_refused_with_the_reason():
    import numpy as np
    from marine_gnc.loops.base import Refused
    loop = _dp_loop()
    assert loop.values['max_setpoint_distance'] == 1000.0    # supply_vessel.yaml defaults
    loop.on_state(np.zeros(3), np.zeros(3), 1.0, 1.0)
    with pytest.raises(Refused, match='beyond max_setpoint_distance 1000 m'):
        loop.on_setpoint(np.array([1e12, 1e12, 0.0]), 1.0)
    assert loop.refused['dp/setpoint'] == 1
    loop.on_setpoint(np.array([500.0, 0.0, 0.0]), 1.0)
    assert loop.setpoint[0] == 500.0


def test_a_corrected_setpoint_is_followed_from_where_the_reference_is():
    """500 m to the north-east for 4 s, then back to the hold point: the reference turns
    back from where it is (its low-pass stage restarted), not after running on towards the
    old setpoint. Measured: the reference at most 2.3 m out, 0.95 m 60 s after the
    correction; with the old set_setpoint 29.7 m and 25.7 m."""
    import numpy as np
    loop = _dp_loop()
    t = 1.0
    loop.on_state(np.zeros(3), np.zeros(3), t, t)
    loop.on_setpoint(np.array([500.0, 500.0, 0.0]), t)
    for k in range(40):
        t += 0.1
        loop.on_state(np.zeros(3), np.zeros(3), t, t)
    loop.on_setpoint(np.array([0.0, 0.0, 0.0]), t)
    far = []
    for k in range(1200):
        t += 0.1
        loop.on_state(np.zeros(3), np.zeros(3), t, t)
        far.append(float(np.hypot(*loop.eta_d[:2])))
    print(f'\nreference after the correction: furthest {max(far):.3f} m, 60 s after '
          f'{far[599]:.3f} m, 120 s after {far[-1]:.3f} m')
    assert max(far) < 3.0 and far[599] < 2.0 and far[-1] < 0.2


def test_deviation_warning_and_alarm_limits():
    from marine_gnc.loops.base import ERROR, OK, WARN
    from marine_gnc.loops.dp import deviation_level
    v = {'position_warning': 3.0, 'position_alarm': 5.0, 'heading_warning_deg': 3.0,
         'heading_alarm_deg': 5.0}
    assert deviation_level(1.0, 1.0, v)[0] == OK
    level, text = deviation_level(4.0, 1.0, v)
    assert level == WARN and 'position deviation 4.00 m above the warning limit 3' in text
    assert deviation_level(1.0, 6.0, v)[0] == ERROR


# --------------------------------------------------------------------------- tau
def test_tau_beyond_the_capability_multiple_is_refused_by_allocation():
    import numpy as np
    from marine_gnc.loops.allocation import AllocationLoop
    from marine_gnc.loops.base import Refused
    loop = AllocationLoop('supply_vessel')
    cap = loop.capability
    out = loop.on_tau(np.array([0.5 * cap[0], 0.0, 0.0]), 1.0, 1.0)
    assert out is not None
    for tau in ([1e30, 0.0, 0.0], [0.0, 11.0 * cap[1], 0.0], [0.0, 0.0, -11.0 * cap[2]]):
        with pytest.raises(Refused, match='beyond tau_bound_multiple 10'):
            loop.on_tau(np.array(tau), 1.1, 1.1)
    assert loop.refused['control/tau'] == 3
    # a tau beyond the capability but within the bound: allocated, saturated
    out = loop.on_tau(np.array([5.0 * cap[0], 0.0, 0.0]), 1.2, 1.2)
    assert out is not None and np.all(np.isfinite(out.effort))


def test_the_fallback_saturates_toward_the_demanded_direction():
    """The generalized inverse scaled as a whole (the allocation's fallback when a QP
    fails): the achieved tau is the demanded one scaled, and only the most loaded actuator
    is at its limit; per-actuator clipping put every one at its limit and turned tau."""
    import numpy as np
    from marine_gnc.allocation.thrust_allocation import ThrustAllocator, dof_capability
    from marine_gnc.models.vessel import load_vessel
    layout = load_vessel('supply_vessel').layout
    alloc = ThrustAllocator(layout)
    cap = dof_capability(layout)
    tau = np.array([3.0 * cap[0], 2.0 * cap[1], 0.5 * cap[2]])
    res = alloc.pinv(tau, uniform=True)
    k = res.tau_achieved / tau
    assert np.allclose(k, k[0], rtol=1e-9) and 0.0 < k[0] < 1.0
    limits = np.array([t.max_thrust for t in layout.thrusters])
    at_limit = np.isclose(np.abs(res.thrust), limits, rtol=1e-9)
    assert at_limit.sum() == 1
    clipped = alloc.pinv(tau, saturate=True)
    kc = clipped.tau_achieved / tau
    print(f'\nscaled: tau x {k[0]:.3f} in every DOF, {at_limit.sum()} of {len(limits)} at '
          f'its limit; clipped per actuator: tau x {np.round(kc, 3)}')


# --------------------------------------------------------------------------- floods
def test_rate_reason_bounds_the_stamps_not_the_wall_clock():
    from marine_gnc.loops.base import rate_reason
    assert rate_reason(1_001_500_000, 1_000_000_000, 1000.0) is None      # 1.5 ms after
    assert rate_reason(1_000_500_000, 1_000_000_000, 1000.0).startswith('0.000500 s after')
    assert rate_reason(5, 0, 1000.0) is None                            # the first one
    assert rate_reason(1_000_000_001, 1_000_000_000, 0.0) is None       # 0: no bound


def test_a_fresh_stamp_flood_on_imu_is_cut_to_max_input_rate(domain_id):
    """10 000 IMU messages 0.1 ms apart (a 10 kHz flood of fresh stamps) reach the observer's
    subscription: with max_input_rate 1000 Hz nine of ten are dropped unread and counted;
    max_input_rate 0 takes them all."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import Imu
    from marine_gnc.nodes import common as c
    from marine_gnc.nodes.kalman_observer import KalmanObserver
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = KalmanObserver(context=ctx, parameter_overrides=[
            Parameter('max_input_rate', value=1000.0)])
        sub = next(s for s in node.subscriptions if s.topic_name.endswith(c.IMU))

        def feed(n, t0):
            for k in range(n):
                m = Imu()
                m.header.frame_id = c.IMU_FRD
                m.header.stamp = c.sec_to_stamp(t0 + k * 1e-4)
                m.orientation.w = 1.0
                sub.callback(serialize_message(m))     # what the executor hands the node
        before = node._dropped[c.IMU]
        feed(10_000, 100.0)
        dropped = node._dropped[c.IMU] - before
        assert 8_950 <= dropped <= 9_050, dropped       # 9 of 10
        assert node.set_parameters([Parameter('max_input_rate', value=0.0)])[0].successful
        before = node._dropped[c.IMU]
        feed(100, 200.0)
        assert node._dropped[c.IMU] == before
        assert not node.set_parameters([Parameter('max_input_rate', value=-1.0)])[0].successful
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


def test_a_setpoint_flood_costs_the_path_a_bounded_share_and_the_newest_wins(domain_id):
    """The state -> tau path first (``SIDE_TOPICS``): 1 000 distinct setpoints reach
    ``dp_controller`` before one state. It serves ``SIDE_INPUT_BUDGET`` of them, holds the
    rest unread (each newer one replacing the held one: dropped, counted), and serves the
    newest just before the state that follows, so the control step of that state already
    steers to it."""
    import rclpy
    from rclpy.context import Context
    from rclpy.serialization import serialize_message
    from geometry_msgs.msg import PoseStamped
    import numpy as np
    from marine_gnc.nodes import common as c
    from marine_gnc.nodes.dp_controller import DPController
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    try:
        node = DPController(context=ctx)
        subs = {s.topic_name.rsplit('/', 1)[-1]: s for s in node.subscriptions}
        served = []
        on_setpoint = node.loop.on_setpoint

        def counting(eta_r, t):
            served.append(float(eta_r[0]))
            on_setpoint(eta_r, t)
        node.loop.on_setpoint = counting
        for k in range(1000):
            sp = PoseStamped()
            sp.header.frame_id = c.MAP_NED
            sp.pose.position.x = 0.01 * (k + 1)
            sp.pose.orientation.w = 1.0
            subs['setpoint'].callback(serialize_message(sp))
        assert len(served) == c.SIDE_INPUT_BUDGET
        assert node.held[c.DP_SETPOINT] == 1000 - c.SIDE_INPUT_BUDGET
        assert node._dropped[c.DP_SETPOINT] == 1000 - c.SIDE_INPUT_BUDGET - 1
        odom = c.make_odom(np.zeros(3), np.zeros(3), c.sec_to_stamp(0.0))
        subs['odom'].callback(serialize_message(odom))
        assert served[-1] == 10.0 and len(served) == c.SIDE_INPUT_BUDGET + 1
        assert node.loop.setpoint[0] == 10.0
        # the budget is back: the next setpoints are served at once
        sp.pose.position.x = 3.0
        subs['setpoint'].callback(serialize_message(sp))
        assert served[-1] == 3.0
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
