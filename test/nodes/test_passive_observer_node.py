"""passive_observer as its own OS process, fed by this test (synthetic sensors).

A vessel at rest at (20 m, -8 m, 30 deg): GNSS fixes of the antenna at 2 Hz and headings at
10 Hz in stamp time. Checks that state/odom, state/bias and state/wave_motion come with the
IMU stamps in map_ned, that the LF estimate sits on the vessel, that a NaN fix and a NaN
heading are refused (counted on /diagnostics) and that nothing non-finite is published; the
node exits 0 on SIGINT.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from sensor_msgs.msg import Imu, NavSatFix, NavSatStatus

from marine_gnc.core.kinematics import Rz, ned_to_llh
from marine_gnc.models.vessel import load_vessel
from marine_gnc.nodes import common as c
from support.rosutil import Probe, start_node, stop

pytestmark = [pytest.mark.slow, pytest.mark.paced]

ETA = np.array([20.0, -8.0, math.radians(30.0)])
ANT = load_vessel().gnss_antenna


def fix_msg(t, p_ned):
    lat, lon, _ = ned_to_llh(p_ned[0], p_ned[1], 0.0, c.DEFAULT_DATUM_LAT, c.DEFAULT_DATUM_LON)
    m = NavSatFix()
    m.header.stamp = c.sec_to_stamp(t)
    m.header.frame_id = 'gnss_link'
    m.status.status = NavSatStatus.STATUS_FIX
    m.latitude, m.longitude, m.altitude = math.degrees(lat), math.degrees(lon), 20.0
    return m


def imu_msg(t, psi):
    m = Imu()
    m.header.stamp = c.sec_to_stamp(t)
    m.header.frame_id = c.IMU_FRD
    m.orientation = c.quat_msg(0.0, 0.0, psi)
    return m


def _finite(msgs) -> bool:
    vals = []
    for m in msgs:
        p, q, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
        vals += [p.x, p.y, q.z, q.w, tw.linear.x, tw.linear.y, tw.angular.z]
    return bool(np.all(np.isfinite(vals)))


def test_passive_observer_process_estimates_and_refuses_nan(domain_id, tmp_path):
    proc = start_node('passive_observer', {}, tmp_path)
    probe = Probe(domain_id, 'passive_probe')
    try:
        for topic, cls in ((c.STATE_ODOM, Odometry), (c.STATE_BIAS, WrenchStamped),
                           (c.STATE_WAVE, PoseStamped)):
            probe.listen(cls, topic, c.RELIABLE_QOS)
        probe.listen(DiagnosticArray, c.DIAGNOSTICS, 10)
        n = probe.node
        pub_gnss = n.create_publisher(NavSatFix, c.GNSS, c.SENSOR_QOS)
        pub_imu = n.create_publisher(Imu, c.IMU, c.SENSOR_QOS)
        assert probe.spin_until(lambda: pub_imu.get_subscription_count() > 0
                                and pub_gnss.get_subscription_count() > 0
                                and n.count_publishers(c.STATE_ODOM) > 0, timeout=20.0)
        odom = probe.msgs[c.STATE_ODOM]
        rng = np.random.default_rng(5)
        ant = ETA[:2] + (Rz(ETA[2]) @ np.array([ANT[0], ANT[1], 0.0]))[:2]
        t = 10.0
        k = 0

        def tick():
            nonlocal t, k
            t += 0.1
            if k % 5 == 0:
                pub_gnss.publish(fix_msg(t, ant + 0.3 * rng.standard_normal(2)))
                probe.spin_for(0.02)
            k += 1
            pub_imu.publish(imu_msg(t, ETA[2] + math.radians(0.1) * rng.standard_normal()))
        # best effort on two topics: the observer starts at the first fix that gets through
        while not odom and k < 100:
            tick()
            probe.spin_for(0.05)
        assert odom, 'no state/odom within 10 s of stamp time'
        for _ in range(150):                       # then one state/odom per imu/data
            cnt = len(odom)
            tick()
            assert probe.spin_until(lambda: len(odom) > cnt, timeout=10.0), k
        m = odom[-1]
        assert m.header.frame_id == 'map_ned' and m.child_frame_id == 'base_link_frd'
        assert abs(c.stamp_to_sec(m.header.stamp) - t) < 1e-6
        eta, nu = c.odom_to_eta_nu(m)
        assert np.hypot(*(eta[:2] - ETA[:2])) < 0.5           # lever arm removed
        assert abs(math.degrees(eta[2] - ETA[2])) < 0.5
        assert probe.spin_until(lambda: probe.msgs[c.STATE_BIAS]
                                and probe.msgs[c.STATE_WAVE])
        assert probe.msgs[c.STATE_BIAS][-1].header.frame_id == 'map_ned'
        # NaN fix and NaN heading: refused, counted, no NaN published
        bad = fix_msg(t + 0.05, ant)
        bad.latitude = float('nan')
        pub_gnss.publish(bad)
        nan_imu = imu_msg(t + 0.07, 0.0)
        nan_imu.orientation.z = float('nan')
        pub_imu.publish(nan_imu)
        probe.spin_for(0.5)             # best effort, shallow queue: let it be taken first
        for _ in range(5):
            cnt = len(odom)
            t += 0.1
            pub_imu.publish(imu_msg(t, ETA[2]))
            assert probe.spin_until(lambda: len(odom) > cnt, timeout=10.0)
        assert _finite(odom)

        seen = []

        def refused():
            for arr in probe.msgs[c.DIAGNOSTICS]:
                for s in arr.status:
                    if s.name.endswith('passive_observer'):
                        v = {kv.key: kv.value for kv in s.values}
                        seen.append(v)
                        if int(v.get('refused gnss/fix', 0)) >= 1 \
                                and int(v.get('refused imu/data', 0)) >= 1:
                            return True
            return False
        assert probe.spin_until(refused, timeout=10.0), str(seen[-1:])
    finally:
        probe.close()
        code = stop(proc)
    log = proc.log_path.read_text()
    assert code == 0, log[-2000:]
    assert 'Traceback' not in log
