"""``kalman_observer``: DP Kalman filter with wave filtering and bias (Fossen (2011) §11.3.6).

A thin ROS shell around :class:`marine_gnc.loops.observer.ObserverLoop` running the
``kalman`` estimator (:class:`marine_gnc.estimation.kalman.DPKalmanFilter`): every decision
described below (buffering, refusals, tau choice and pairing, frozen heading, watchdog,
restarts, diagnostics) is made by the loop; the node declares the parameters, converts the
messages, publishes what the loop returns and maps its status to ``/diagnostics``.

Subscribes
    ``gnss/fix`` (sensor_msgs/NavSatFix, best effort): antenna position, converted to
    ``map_ned`` about (``datum_lat``, ``datum_lon``); ``status < 0`` (no fix), NaN or
    out-of-range lat/lon are refused. Fixes are applied in stamp order: a fix not older than
    the filter is buffered and applied at the first ``imu/data`` stamped after it (predict to
    the fix, update, predict on; so a fix and an IMU message with the same stamp give the same
    estimate whichever arrives first); a fix up to ``gnss_max_latency``
    older than the filter (a driver's latency) is moved to the filter time with the
    estimated velocity and applied at once; older ones, and fixes older than the previous
    fix, are refused.
    ``imu/data`` (sensor_msgs/Imu, best effort): heading from the orientation (frame id
    ``*_frd``: NED/FRD; otherwise REP-103 ENU/FLU, converted in ``common``). Every accepted
    message advances the filter to its stamp (``predict`` with the last tau, R(psi) frozen at
    the previous measured heading), updates the heading and publishes the estimates stamped
    with the IMU stamp. A heading that has not changed at all for ``frozen_heading_after``
    seconds (a hung gyrocompass; a live one always shows noise and wave motion) is not used:
    the filter dead-reckons the heading on its model, WARN, until the value moves again.
    Out-of-order or repeated stamps are refused. With ``sync_tau`` a
    tick waits (at most until the next IMU message) for the tau computed from the previous
    estimate, so that a lockstep run does not depend on message arrival order.
    ``allocation/achieved_tau`` (geometry_msgs/WrenchStamped, reliable) and ``control/tau``
    (same type): the filter input X, Y, N, held until the next one. With ``tau_source``
    ``achieved`` (default) the allocation's achieved tau is used while it is fresh (not
    older than ``tau_timeout`` in stamp time) and the commanded tau otherwise; ``commanded``
    uses control/tau only. Neither fresh: zero. Why: the achieved tau respects the thrusters'
    rate and slew limits. With the commanded tau of an aggressive law (lqr) the filter's
    input differs from the force on the hull by what the allocation cannot deliver; in the
    dp_demo loop this made the LQ controller and the observer oscillate together (observer
    RMS 2.7 m, 153 gated fixes), while with the achieved tau the same loop holds 0.44 m p95
    and the observer 0.16 m RMS.
Publishes (reliable, depth 10)
    ``state/odom`` (nav_msgs/Odometry): ``map_ned`` -> ``base_link_frd``, pose = LF eta,
    twist = body nu, covariances from P at (x, y, yaw).
    ``state/bias`` (geometry_msgs/WrenchStamped, ``map_ned``): b (force.x North, force.y
    East, torque.z yaw).
    ``state/wave_motion`` (geometry_msgs/PoseStamped, ``map_ned``): eta_w.
    ``/diagnostics`` at 1 Hz: OK; WARN waiting for the first fix, dead reckoning (with the
    position age), no imu/data, heading frozen; counters of accepted and gated-out
    (outlier) measurements.
Services
    ``~/reset`` (std_srvs/Trigger): restart the filter; it re-initializes from the next fix.

The filter is never fed a NaN (inputs are validated first) and nothing non-finite is ever
published: an estimate that is not finite restarts the filter instead.
"""

from __future__ import annotations

from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from sensor_msgs.msg import Imu, NavSatFix
from std_srvs.srv import Trigger

from marine_gnc.core.config import ConfigError
from marine_gnc.loops.base import Refused
from marine_gnc.loops.observer import Estimate, observer_params, ObserverLoop
from marine_gnc.models.vessel import load_vessel
from marine_gnc.nodes import common as c
from marine_gnc.core.params import ParamSpec

#: the ``vessel`` parameter of both observers
VESSEL = ParamSpec('vessel', 'supply_vessel', 'vessel file in config/vessels/', read_only=True)


def parameters(over: dict, estimator: str = 'kalman') -> tuple[list, str]:
    """An observer's parameters for ``--help``, in the node's declaration order."""
    return [VESSEL] + list(observer_params(estimator)) + list(c.DATUM_SPECS), ''


@c.loop_views('events', 'tau', 'taus', 'tau_used', 'pending', 'gnss_buffer', 'last_gnss_stamp')
class KalmanObserver(c.GncNode):
    """The Kalman observer node; see the module docstring.

    The ROS shell of both DP observers: a subclass (``passive_observer``) only names another
    estimator of :data:`marine_gnc.loops.observer.REGISTRY` (``ESTIMATOR``) and its node.
    """

    #: the estimator configuration the loop runs (a name in the observer registry)
    ESTIMATOR = 'kalman'

    def __init__(self, node_name: str = 'kalman_observer', **kwargs):
        super().__init__(node_name, **kwargs)
        self.vessel_name = self.declare_spec(VESSEL)
        specs = observer_params(self.ESTIMATOR)
        self.keys = tuple(s.name for s in specs)
        for s in specs:
            self.declare_spec(s)
        self.declare_datum()

        self.vessel = load_vessel(self.vessel_name)
        try:
            self.loop = ObserverLoop(self.ESTIMATOR, self.vessel, self.values(self.keys))
        except ValueError as exc:
            raise ConfigError('<parameters>', node_name, str(exc)) from exc
        self.refused = self.loop.refused

        self.pub_odom = self.create_publisher(Odometry, c.STATE_ODOM, c.RELIABLE_QOS)
        self.pub_bias = self.create_publisher(WrenchStamped, c.STATE_BIAS, c.RELIABLE_QOS)
        self.pub_wave = self.create_publisher(PoseStamped, c.STATE_WAVE, c.RELIABLE_QOS)
        # Creation order matters: rclpy's executor serves ready subscriptions in this order,
        # so a tau that is already in when the next imu/data arrives is taken first (the
        # step from t to t + dt then uses tau(t), which keeps a lockstep run repeatable).
        self.create_subscription(WrenchStamped, c.ACHIEVED_TAU,
                                 lambda m: self.on_tau(m, c.ACHIEVED_TAU), c.RELIABLE_QOS)
        self.create_subscription(WrenchStamped, c.CONTROL_TAU,
                                 lambda m: self.on_tau(m, c.CONTROL_TAU), c.RELIABLE_QOS)
        self.create_subscription(NavSatFix, c.GNSS, self.on_gnss, c.SENSOR_INPUT_QOS)
        self.create_subscription(Imu, c.IMU, self.on_imu, c.SENSOR_INPUT_QOS)
        self.create_service(Trigger, '~/reset', self.on_reset)
        self.ready()

    # ------------------------------------------------------------------ read-only views
    @property
    def kf(self):
        """The running estimator (DPKalmanFilter; PassiveObserver in passive_observer)."""
        return self.loop.estimator

    # ------------------------------------------------------------------ parameters
    def validate_parameters(self, changes):
        return self.loop.validate(self.merged(self.keys, changes), set(changes))

    def apply_parameters(self, changes):
        self.loop.apply(self.values(self.keys), set(changes))

    def on_reset(self, request, response):
        """Restart the estimator (it re-initializes from the next GNSS fix)."""
        self.loop.reset()
        response.success = True
        response.message = f'{self.loop.word} restarted; waiting for a GNSS fix'
        return response

    # ------------------------------------------------------------------ inputs
    def _step(self, call, *args) -> None:
        """Run one loop input, log what it queued, publish the estimates it returned."""
        try:
            out = call(*args)
        except Refused as r:
            out = []
            self._refusal_note[r.topic] = r.reason
            self.log('refused', f'refused message on {r.topic}: {r.reason}')
        for level, text in self.loop.take_log():
            self.log(level, text)
        for e in out:
            self.publish(e)

    def refuse(self, topic: str, reason: str) -> None:
        """Count (in the loop's counters) and log a message the shell cannot convert."""
        self.loop.refuse(topic, reason)
        self._refusal_note[topic] = reason
        self.log('refused', f'refused message on {topic}: {reason}')

    def on_tau(self, msg: WrenchStamped, topic: str) -> None:
        """Commanded or achieved generalized force, the estimator input."""
        try:
            tau = c.wrench_to_tau(msg)
        except ValueError as exc:
            return self.refuse(topic, str(exc))
        self._step(self.loop.on_tau, topic, tau[[0, 1, 5]], c.stamp_to_sec(msg.header.stamp))

    def on_gnss(self, msg: NavSatFix) -> None:
        """A fix, converted to map_ned about the datum."""
        try:
            p = c.navsat_to_ned(msg, self.p('datum_lat'), self.p('datum_lon'))[:2]
        except ValueError as exc:
            return self.refuse(c.GNSS, str(exc))
        self._step(self.loop.on_fix, p, c.stamp_to_sec(msg.header.stamp))

    def on_imu(self, msg: Imu) -> None:
        """A heading measurement (the estimator's tick)."""
        try:
            att, _rates = c.imu_attitude_rates(msg)
        except ValueError as exc:
            return self.refuse(c.IMU, str(exc))
        self._step(self.loop.on_imu, c.stamp_to_sec(msg.header.stamp), float(att[2]),
                   self.now_sec(), msg.header.stamp)

    # ------------------------------------------------------------------ outputs
    def publish(self, e: Estimate) -> None:
        """state/odom, state/bias and state/wave_motion, stamped with the IMU stamp."""
        stamp = e.stamp if e.stamp is not None else c.sec_to_stamp(e.t)
        b = e.bias
        self.pub_odom.publish(c.make_odom(e.eta, e.nu, stamp, e.P_eta, e.P_nu))
        bias = c.make_wrench(np.array([b[0], b[1], 0.0, 0.0, 0.0, b[2]]), stamp,
                             frame_id=c.MAP_NED)
        self.pub_bias.publish(bias)
        self.pub_wave.publish(c.make_pose(e.eta_w, stamp))


def main(args=None) -> int:
    """Entry point of ``ros2 run marine_gnc kalman_observer``."""
    return c.run(lambda: KalmanObserver(), args, parameters, __doc__, 'kalman_observer')


if __name__ == '__main__':
    raise SystemExit(main())
