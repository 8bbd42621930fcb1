"""``simulator``: the vessel plant as a ROS node (stands in for the craft and its drivers).

Publishes ``gnss/fix`` (NavSatFix), ``imu/data`` (Imu, frame ``imu_link_frd``),
``wind/apparent`` (Vector3Stamped, ``base_link_frd``), ``ground_truth/odom`` (LF motion),
``ground_truth/wave_motion`` (eta_w), ``actuators/health`` and ``/clock``; takes
``actuators/command`` (JointState: effort = thrust N, or velocity = shaft speed rad/s;
position = azimuth angle rad) or ``sim/tau_ideal`` (WrenchStamped, bypasses the actuators).

The simulator runs on the wall clock and *is* the clock of the others (``publish_clock``).
In ``lockstep`` mode it waits, each control period, for the actuator command stamped with
that period's measurement time before stepping on (timeout ``lockstep_timeout`` wall seconds,
counted as a miss), so a seeded closed loop is repeatable on a loaded machine.

One thread: the stepping loop (:meth:`Simulator.loop_forever`) drives the executor itself,
running its callbacks whenever it waits (for the period's command, for the pacing, while
paused). So the same loop works when the simulator shares its process and executor with the
nodes of the loop (``stack``): the command it waits for is computed by callbacks it runs.

Safe behaviour: no actuator command for ``command_timeout`` simulated seconds sets every
thrust command to zero, as a thruster driver's watchdog would.

Craft mode: when ``vessel`` names a craft YAML (a ``model: <module>:<Class>`` string, e.g.
``container_ship``), the node runs a :class:`~marine_gnc.sim.craft.CraftPlant`
instead: ``actuators/command`` carries each actuator of the YAML by name in its field
(rudder angle in ``position``, shaft speed in ``velocity``, thrust in ``effort``); it publishes
``imu/data`` (roll, pitch, heading, rates, specific force), ``gnss/fix``,
``ground_truth/odom`` (6-DOF: roll and pitch in the quaternion, p, q in the twist),
``actuators/state`` (JointState, the actual servo positions) and ``/clock``, in the same
lockstep. Wind is not applied to a craft; ``external_load`` is a constant body load (a wind
moment, say), and ``wave_hs`` > 0 adds a wave-induced roll moment from a spectrum
(:class:`~marine_gnc.environment.wave_loads.WaveRollMoment`, issue 4). Without commands for
``command_timeout`` the rudders and planes go to zero (amidships); the shaft speed is held.
"""

from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rclpy.executors import ExternalShutdownException
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, NavSatFix, NavSatStatus
from std_srvs.srv import Trigger

from marine_gnc.config import ConfigError
from marine_gnc.frames import ned_to_fix
from marine_gnc.loops.base import Refused
from marine_gnc.loops.plant import (
    DATUM_BEFORE, is_craft_vessel, make_plant_loop, PeriodOutput,
    plant_specs, VESSEL_SPEC)
from marine_gnc.models.craft import load_craft
from marine_gnc.models.vessel import load_vessel
from marine_gnc.nodes import common as c

__all__ = ['ACTUATOR_STATE', 'Simulator', 'is_craft_vessel', 'main']

#: Actual actuator positions of a craft (what servo drivers report).
ACTUATOR_STATE = 'actuators/state'
_LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR,
           3: DiagnosticStatus.STALE}


@c.loop_views('plant', 'craft', 'layout', 'lockstep_misses', 'mode')
class Simulator(c.GncNode):
    """The plant node; see the module docstring for topics and behaviour. The decisions are
    the :class:`~marine_gnc.loops.plant.PlantLoop`'s; this is its ROS shell (parameters,
    messages, wall-clock pacing and the lockstep wait, in one thread with the executor)."""

    def __init__(self, **kwargs):
        super().__init__('simulator', **kwargs)
        self.vessel_name = self.declare_spec(VESSEL_SPEC)
        self.craft_mode = is_craft_vessel(self.vessel_name)
        model = (load_craft if self.craft_mode else load_vessel)(self.vessel_name)
        self.specs = plant_specs(self.vessel_name, model)
        values = {}
        for s in self.specs:
            if s.name == DATUM_BEFORE:
                self.declare_datum()
            values[s.name] = self.declare_spec(s)
        self.dt = values['step_size']
        self.period = values['control_period']
        self.loop = make_plant_loop(self.vessel_name, values, model)
        self.refused = self.loop.refused
        self._pace_reset = True

        self.pub_clock = self.create_publisher(Clock, c.CLOCK, 10)
        self.pub_gnss = self.create_publisher(NavSatFix, c.GNSS, c.SENSOR_QOS)
        self.pub_imu = self.create_publisher(Imu, c.IMU, c.SENSOR_QOS)
        if self.craft_mode:
            self.pub_gt = self.create_publisher(c.Odometry, c.GT_ODOM, c.GROUND_TRUTH_QOS)
            self.pub_act = self.create_publisher(JointState, ACTUATOR_STATE, c.RELIABLE_QOS)
            self.create_subscription(JointState, c.ACTUATOR_COMMAND, self.on_craft_command,
                                     c.RELIABLE_QOS)
            self.create_service(Trigger, '~/reset', self.on_craft_reset)
        else:
            self.pub_wind = self.create_publisher(Vector3Stamped, c.WIND_APPARENT,
                                                  c.SENSOR_QOS)
            self.pub_gt = self.create_publisher(c.Odometry, c.GT_ODOM, c.GROUND_TRUTH_QOS)
            self.pub_gt_wave = self.create_publisher(c.PoseStamped, c.GT_WAVE, c.RELIABLE_QOS)
            self.pub_health = self.create_publisher(DiagnosticArray, c.ACTUATOR_HEALTH,
                                                    c.RELIABLE_QOS)
            self.create_subscription(JointState, c.ACTUATOR_COMMAND, self.on_command,
                                     c.RELIABLE_QOS)
            self.create_subscription(WrenchStamped, c.TAU_IDEAL, self.on_tau_ideal,
                                     c.RELIABLE_QOS)
            self.create_service(Trigger, '~/reset', self.on_reset)
            self.create_timer(1.0, self.publish_health)
        self._run: dict = {}
        self._cache_run()
        self.ready()

    # ------------------------------------------------------------------ parameters
    def _all(self, changes) -> dict:
        return self.merged([s.name for s in self.specs], changes)

    def validate_parameters(self, changes):
        return self.loop.validate(self._all(changes), changes)

    #: parameters the stepping loop reads every step (kept in :attr:`_run`, not looked up)
    RUN_PARAMS = ('paused', 'lockstep', 'publish_clock', 'real_time_factor',
                  'lockstep_timeout', 'datum_lat', 'datum_lon')

    def _cache_run(self) -> None:
        self._run = {k: self.p(k) for k in self.RUN_PARAMS if self.has_parameter(k)}

    def apply_parameters(self, changes):
        self.loop.apply(self._all(changes), changes)
        self._cache_run()
        if 'failed_actuators' in changes and not self.craft_mode:
            self.publish_health()
        if 'real_time_factor' in changes:
            self._pace_reset = True

    # ------------------------------------------------------------------ inputs
    def _command(self, msg: JointState) -> None:
        try:
            self.loop.command(list(msg.name), list(msg.position), list(msg.velocity),
                              list(msg.effort), c.stamp_to_sec(msg.header.stamp))
        except Refused as exc:
            self.refused_input(exc)

    def on_command(self, msg: JointState) -> None:
        """Actuator command: thrust from effort (or shaft speed), azimuth angle from position."""
        self._command(msg)

    def on_craft_command(self, msg: JointState) -> None:
        """Actuator commands by name, each in the JointState field of its ActuatorSpec."""
        self._command(msg)

    def on_tau_ideal(self, msg: WrenchStamped) -> None:
        """Ideal generalized force, applied directly (no actuator lag or limits)."""
        try:
            tau = c.wrench_to_tau(msg)
        except ValueError as exc:
            return self.refuse(c.TAU_IDEAL, str(exc))
        try:
            self.loop.tau_ideal(tau[[0, 1, 5]], c.stamp_to_sec(msg.header.stamp))
        except Refused as exc:
            self.refused_input(exc)

    def _craft_timeout(self) -> None:
        """Watchdog: rudders, planes and fins to zero; shaft speed and thrust held."""
        self.get_logger().warning(self.loop.timeout(), throttle_duration_sec=10.0)

    def on_reset(self, request, response):
        """Put the vessel back at ``initial_state`` with zero thrust."""
        response.message = self.loop.reset()
        response.success = True
        return response

    def on_craft_reset(self, request, response):
        """Put the craft back at its initial state (speed, heading, position)."""
        return self.on_reset(request, response)

    # ------------------------------------------------------------------ outputs
    def publish_health(self) -> None:
        """Per-actuator OK/failed on ``actuators/health`` (what thruster drivers report)."""
        t, states = self.loop.health()
        arr = DiagnosticArray()
        arr.header.stamp = c.sec_to_stamp(t)
        for name, failed in states:
            st = DiagnosticStatus()
            st.name = name
            st.hardware_id = 'simulator'
            st.level = DiagnosticStatus.ERROR if failed else DiagnosticStatus.OK
            st.message = 'failed' if failed else 'ok'
            arr.status.append(st)
        self.pub_health.publish(arr)

    def publish_measurements(self, out: PeriodOutput) -> None:
        """Sensors and ground truth of one control period.

        A message nobody subscribes to is not built (wind, ground truth and WF motion have
        no subscriber in a loop without a recorder; building and converting them was a
        tenth of the period's shell time): the count is the matched readers'.
        """
        m = out.meas
        stamp = c.sec_to_stamp(out.t)
        if m.gnss is not None:
            self._publish_fix(out, stamp)
        self.pub_imu.publish(self._imu(out, stamp))
        if self.craft_mode:
            return self._craft_publish(out, stamp)
        if self.pub_wind.get_subscription_count():
            wind = Vector3Stamped()
            wind.header.stamp = stamp
            wind.header.frame_id = c.BASE_FRD
            wind.vector.x, wind.vector.y = float(out.wind[0]), float(out.wind[1])
            self.pub_wind.publish(wind)
        if self.pub_gt.get_subscription_count():
            self.pub_gt.publish(c.make_odom(out.eta, out.nu, stamp))
        if self.pub_gt_wave.get_subscription_count():
            self.pub_gt_wave.publish(c.make_pose(out.eta_w, stamp))

    def _imu(self, out: PeriodOutput, stamp) -> Imu:
        m = out.meas
        imu = Imu()
        imu.header.stamp = stamp
        imu.header.frame_id = c.IMU_FRD
        imu.orientation = c.quat_msg(out.roll_pitch[0], out.roll_pitch[1], m.heading)
        av, hv = out.attitude_var, out.heading_var
        imu.orientation_covariance = [av, 0.0, 0.0, 0.0, av, 0.0, 0.0, 0.0, hv]
        (imu.angular_velocity.x, imu.angular_velocity.y,
         imu.angular_velocity.z) = (float(v) for v in m.rates)
        rv = out.rate_var
        imu.angular_velocity_covariance = [rv, 0.0, 0.0, 0.0, rv, 0.0, 0.0, 0.0, rv]
        (imu.linear_acceleration.x, imu.linear_acceleration.y,
         imu.linear_acceleration.z) = (float(v) for v in m.accel)
        return imu

    def _craft_publish(self, out: PeriodOutput, stamp) -> None:
        eta, nu = out.eta, out.nu
        odom = c.make_odom(eta[[0, 1, 5]], nu[[0, 1, 5]], stamp, phi=float(eta[3]),
                           theta=float(eta[4]))
        odom.pose.pose.position.z = float(eta[2])
        odom.twist.twist.linear.z = float(nu[2])
        odom.twist.twist.angular.x = float(nu[3])
        odom.twist.twist.angular.y = float(nu[4])
        self.pub_gt.publish(odom)
        act = JointState()
        act.header.stamp = stamp
        act.name = [name for name, _ in out.actuators]
        u = out.u_actual
        for f in ('position', 'velocity', 'effort'):
            setattr(act, f, [float(u[i]) if field == f else 0.0
                             for i, (_, field) in enumerate(out.actuators)])
        self.pub_act.publish(act)

    def _publish_fix(self, out: PeriodOutput, stamp) -> None:
        ne = out.meas.gnss
        lat, lon, alt = ned_to_fix(ne[0], ne[1], out.gnss_altitude, self._run['datum_lat'],
                                   self._run['datum_lon'])
        fix = NavSatFix()
        fix.header.stamp = stamp
        fix.header.frame_id = 'gnss_link'
        fix.status.status = NavSatStatus.STATUS_GBAS_FIX
        fix.status.service = NavSatStatus.SERVICE_GPS
        fix.latitude = lat
        fix.longitude = lon
        fix.altitude = alt
        var = out.gnss_var
        fix.position_covariance = [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, 4.0 * var]
        fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
        self.pub_gnss.publish(fix)

    def diagnostic_status(self):
        st = self.loop.status(self.now_sec())
        return _LEVELS[st.level], st.message, st.values

    # ------------------------------------------------------------------ main loop
    def _spin_until(self, executor, deadline: float, done=None) -> bool:
        """Run the executor's callbacks until ``done()`` holds (True) or the monotonic
        ``deadline`` passes or a stop is requested (False; ``done`` None: run out the time).

        Every wait of the stepping loop is this one: whatever the simulator waits for (the
        period's command, the pacing deadline, an un-pause) comes through callbacks it runs
        itself, so the loop also closes when the other nodes share this thread's executor.
        """
        settled = getattr(executor, 'settled', None) if done is not None else None
        queue = getattr(executor, 'queue', None)    # a stack's queued deliveries
        burst = 0
        while True:
            if done is not None and done():
                return True
            if queue and burst < 64:
                # a queued delivery runs at once: no time or stop check between the
                # callbacks of one chain (a stop is seen when the queue empties)
                burst += 1
                executor.spin_once(timeout_sec=0.0)
                continue
            burst = 0
            if not c.running(self.context):
                return False
            left = deadline - time.monotonic()
            if left <= 0.0:
                return False
            if settled is not None and not executor.queue and settled():
                return bool(done())     # a stack with nothing in flight: it cannot come
            # one callback per call; short enough that a stop request is seen within 0.1 s
            executor.spin_once(timeout_sec=min(left, 0.1))

    def _drain(self, executor) -> None:
        """Run the callbacks that are ready now (commands, parameter changes) without
        waiting: the loop is behind its pacing, or runs unpaced."""
        for _ in range(4):
            executor.spin_once(timeout_sec=0.0)
        while getattr(executor, 'queue', None):     # a stack's queued deliveries, all
            executor.spin_once(timeout_sec=0.0)

    def _wait_for_loop(self, executor, timeout: float = 20.0) -> None:
        """Lockstep: hold time at zero until the loop is on the graph (a sensor subscriber
        and an actuator publisher), so discovery does not cost the first periods."""
        t_end = time.monotonic() + timeout
        while c.running(self.context) and time.monotonic() < t_end:
            cmd = (self.count_publishers(c.ACTUATOR_COMMAND)
                   + self.count_publishers(c.TAU_IDEAL))
            if self.pub_imu.get_subscription_count() > 0 and cmd > 0:
                # let the data paths of both directions match too
                self._spin_until(executor, time.monotonic() + self.match_wait)
                return
            self._spin_until(executor, time.monotonic() + 0.05)
        self.get_logger().warning('lockstep: no actuator publisher on the graph yet; '
                                  'starting anyway')

    #: wall seconds the lockstep start waits after the loop is on the graph, for the data
    #: paths to match (the composed scenario runner sets it shorter: every endpoint of its
    #: loop is in its own process)
    match_wait = 1.5

    def loop_forever(self, executor) -> None:
        """Step, publish and pace until shutdown, running ``executor`` while waiting (the
        executor of this node, and in ``stack`` of every node of the process)."""
        loop = self.loop
        wall0 = sim0 = 0.0
        rtf_wall, rtf_sim = time.monotonic(), loop.t
        waited = False
        while c.running(self.context):
            run = self._run     # the parameters, as apply_parameters keeps them
            if run['paused']:
                if run['publish_clock']:
                    self.pub_clock.publish(Clock(clock=c.sec_to_stamp(loop.t)))
                self._spin_until(executor, time.monotonic() + 0.05)
                self._pace_reset = True
                continue
            lockstep = run['lockstep']
            if lockstep and not waited:
                self._wait_for_loop(executor)
                waited = True
            if self._pace_reset:
                wall0, sim0 = time.monotonic(), loop.t
                self._pace_reset = False
            step = loop.step()
            if step.warning:
                self.get_logger().warning(step.warning, throttle_duration_sec=10.0)
            out = step.period
            if out is not None:
                # /clock once per control period: every subscriber wakes up for each one,
                # and nothing outside the simulator sees the plant's inner steps
                if run['publish_clock']:
                    self.pub_clock.publish(Clock(clock=c.sec_to_stamp(out.t)))
                self.publish_measurements(out)
                if lockstep:
                    t_out = out.t
                    ok = self._spin_until(
                        executor, time.monotonic() + run['lockstep_timeout'],
                        lambda: not loop.command_due(t_out))
                    if not ok and c.running(self.context):
                        loop.missed()
                        self._pace_reset = True
            now = time.monotonic()
            if now - rtf_wall >= 1.0:
                loop.achieved_rtf = (loop.t - rtf_sim) / (now - rtf_wall)
                rtf_wall, rtf_sim = now, loop.t
            deadline = wall0 + (loop.t - sim0) / self._run['real_time_factor']
            if deadline > now:
                self._spin_until(executor, deadline)
            elif not lockstep:
                self._drain(executor)   # in lockstep the wait for the command runs them


def main(args=None) -> int:
    """Entry point of ``ros2 run marine_gnc simulator``."""
    c.init_process(args)
    node = executor = None
    code = 0
    try:
        node = c.build_node(Simulator)
        executor = c.make_executor()
        executor.add_node(node)
        node.loop_forever(executor)     # returns when SIGINT/SIGTERM requests a stop
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as exc:
        print(f'configuration error: {exc}', file=sys.stderr)
        code = 2
    finally:
        c.STOP.set()
        if executor is not None:
            executor.shutdown(timeout_sec=5.0)
        if node is not None:
            node.destroy_node()
        c.shutdown_quietly()
    return code


if __name__ == '__main__':
    raise SystemExit(main())
