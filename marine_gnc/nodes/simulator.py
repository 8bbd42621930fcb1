"""``simulator``: the vessel plant as a ROS node (stands in for the craft and its drivers).

Publishes ``gnss/fix`` (NavSatFix), ``imu/data`` (Imu, frame ``imu_link_frd``),
``wind/apparent`` (Vector3Stamped, ``base_link_frd``), ``ground_truth/odom`` (LF motion),
``ground_truth/wave_motion`` (eta_w), ``actuators/health`` and ``/clock``; takes
``actuators/command`` (JointState: effort = thrust N, or velocity = shaft speed rad/s;
position = azimuth angle rad) or ``sim/tau_ideal`` (WrenchStamped, bypasses the actuators).

The simulator runs on the wall clock and *is* the clock of the others (``publish_clock``).
In ``lockstep`` mode simulated time holds at 0 until the loop is on the graph and closed (a
path from the sensors to the actuator command through the nodes; nodes may be started in
any order, one terminal after the other), then it waits, each control period, for the
actuator command stamped with that period's measurement time before stepping on, for as
long as the nodes of the loop are alive, so a seeded closed loop is bitwise repeatable
however loaded the machine is. Whether
the command can still come is decided from the nodes' own progress, not from a wall-clock
timeout (:mod:`marine_gnc.loops.lockstep`; the timings and decisions of the wait in
:mod:`marine_gnc.loops.lockstep_driver`): when every node of the loop has taken every
message and sent nothing more (the first period of a DP run: the observer has no fix yet),
the period goes on without a command, the same decision in every run. A node of the loop
that is gone (liveliness, within ~0.5 s, also after SIGKILL) is named (log ERROR and
``/diagnostics`` ERROR) and simulated time holds (``/clock`` stops) until it is back; the
period it missed then goes on without its command. ``lockstep_timeout`` applies only when
given explicitly (``-p lockstep_timeout:=2.0`` or set live): a wait longer than that many
wall seconds steps on without the command and counts a miss (``lockstep_misses``), the old
behaviour, which makes a run depend on the machine's load. A command publisher that is not a
marine_gnc node (a driver, a test probe) does not report its progress: the simulator then
waits for it as long as it is on the graph (or up to the explicit ``lockstep_timeout``).
A best-effort sensor message a node of the loop still lacks 1 s after a wave showed it
missing (lost in transport) is sent again, WARN (``lockstep_resent`` on ``/diagnostics``); a
message a node still lacks after five waves over 10 s while it is idle (sent before its
subscription matched: a node that had just started) cannot come, and the period goes on
without its command, WARN naming node, topic and stamp (``lockstep_dropped_periods``).

Pacing (``real_time_factor``): each plant step waits until its wall-clock time at the current
factor, at most one step of wall time; a new factor applies at once (the wait in progress
ends and the pacing restarts from the current time), and every wait ends within 0.1 s of a
stop request (SIGINT/SIGTERM).

One thread: the stepping loop (:meth:`Simulator.loop_forever`) drives the executor itself
(:class:`~marine_gnc.nodes.stepping.StepExecutor`),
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

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState, NavSatFix, NavSatStatus
from std_srvs.srv import Trigger

from marine_gnc.core.frames import ned_to_fix
from marine_gnc.loops.base import Refused
from marine_gnc.loops.lockstep_driver import Pacer
from marine_gnc.loops.plant import (
    DATUM_BEFORE, is_craft_vessel, make_plant_loop, PeriodOutput,
    plant_specs, VESSEL_SPEC)
from marine_gnc.models.craft import load_craft
from marine_gnc.models.vessel import load_vessel
from marine_gnc.nodes import common as c
from marine_gnc.nodes.sim_lockstep import SimLockstep
from marine_gnc.nodes.stepping import spin_until, step_executor, StepExecutor

__all__ = ['ACTUATOR_STATE', 'Simulator', 'is_craft_vessel', 'main']

# ACTUATOR_STATE: actual actuator positions of a craft (what servo drivers report)
from marine_gnc.core.names import ACTUATOR_STATE
_LEVELS = {0: DiagnosticStatus.OK, 1: DiagnosticStatus.WARN, 2: DiagnosticStatus.ERROR,
           3: DiagnosticStatus.STALE}


@c.loop_views('plant', 'craft', 'layout', 'lockstep_misses', 'mode')
class Simulator(c.GncNode):
    """The plant node; see the module docstring for topics and behaviour. The decisions are
    the :class:`~marine_gnc.loops.plant.PlantLoop`'s, the lockstep's and the pacing's those of
    :mod:`marine_gnc.loops.lockstep_driver`; this is their ROS shell (parameters, messages,
    the stepping loop in one thread with the executor; the lockstep's waves and waits in
    :class:`~marine_gnc.nodes.sim_lockstep.SimLockstep`)."""

    #: the simulator asks the lockstep questions; it does not answer them
    LOCKSTEP_REPORTS = False
    #: the sensor publishers keep their newest message, to send a lost one again
    KEEP_NEWEST = True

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
        # lockstep: the waves, the loop's progress and liveliness, the waits' decisions
        self.lockstep = SimLockstep(self)
        self.pacer = Pacer(self.lockstep.policy.rtf_window)
        # lockstep_timeout counts only when given (params file, -p, or set live)
        self._timeout_opt_in = 'lockstep_timeout' in self._parameter_overrides
        self._run: dict = {}
        self._cache_run()
        self.ready()

    # ------------------------------------------------------------------ parameters
    def stamp_clock(self) -> float:
        """Inputs (commands) are checked against the simulated time, not the wall clock
        this node runs on."""
        loop = getattr(self, 'loop', None)
        return float(loop.t) if loop is not None else 0.0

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
        if 'lockstep_timeout' in changes:
            self._timeout_opt_in = True
        self._cache_run()
        if 'failed_actuators' in changes and not self.craft_mode:
            self.publish_health()
        if 'real_time_factor' in changes:
            self.pacer.reset = True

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

        Ground truth is published every period, read or not (its transient-local history
        is what a reader matching late gets). Wind and WF motion nobody subscribes to are
        not built (they have no subscriber in a loop without a recorder; building and
        converting them was a tenth of the period's shell time): the count is the matched
        readers'.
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
        # always, read or not: its transient-local history is what a reader matching late
        # gets (the last 1000 samples)
        self.pub_gt.publish(c.make_odom(out.eta, out.nu, stamp))
        if self.pub_gt_wave.get_subscription_count():
            self.pub_gt_wave.publish(c.make_pose(out.eta_w, stamp))

    def _imu(self, out: PeriodOutput, stamp) -> Imu:
        m = out.meas
        imu = Imu()
        imu.header.stamp = stamp
        imu.header.frame_id = c.IMU_FRD
        c.set_quat(imu.orientation, out.roll_pitch[0], out.roll_pitch[1], m.heading)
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
        level, message, values = _LEVELS[st.level], st.message, dict(st.values)
        driver, state = self.lockstep.driver, self.lockstep.state
        values['lockstep_quiet_periods'] = driver.quiet_periods
        values['lockstep_resent'] = self.lockstep.monitor.resent
        values['lockstep_dropped_periods'] = driver.dropped_periods
        if state is not None and state[0] >= st.level:
            level, message = _LEVELS[state[0]], state[1]
        return level, message, values

    # ------------------------------------------------------------------ main loop
    def _running(self) -> bool:
        return c.running(self.context)

    def _pace(self, ex: StepExecutor, lockstep: bool) -> None:
        """Wait until the wall-clock time of the plant's time at ``real_time_factor``
        (:class:`~marine_gnc.loops.lockstep_driver.Pacer`; a change of the factor ends the
        wait in progress at once)."""
        now = time.monotonic()
        deadline = self.pacer.deadline(now, self.loop.t, self.dt, self._run['real_time_factor'])
        if deadline > now:
            spin_until(ex, self._running, deadline, lambda: self.pacer.reset)
        elif not lockstep:
            ex.drain()      # in lockstep the wait for the command runs them

    def loop_forever(self, executor) -> None:
        """Step, publish and pace until shutdown, running ``executor`` while waiting (the
        executor of this node, and in ``stack`` of every node of the process)."""
        loop, pacer, ex = self.loop, self.pacer, step_executor(executor)
        pacer.start_rtf(time.monotonic(), loop.t)
        waited = False
        pacer.reset = True
        while self._running():
            run = self._run     # the parameters, as apply_parameters keeps them
            if run['paused']:
                if run['publish_clock']:
                    self.pub_clock.publish(Clock(clock=c.sec_to_stamp(loop.t)))
                spin_until(ex, self._running,
                           time.monotonic() + self.lockstep.policy.paused_poll)
                pacer.reset = True
                continue
            lockstep = run['lockstep']
            if lockstep and not waited:
                self.lockstep.wait_for_loop(ex)
                waited = True
                pacer.reset = True
            pacer.mark(time.monotonic(), loop.t)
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
                    timeout = run['lockstep_timeout'] if self._timeout_opt_in else 0.0
                    outcome = self.lockstep.await_command(ex, out.t, timeout)
                    if outcome == 'miss':
                        loop.missed()
                    if self.lockstep.driver.count(outcome):
                        pacer.reset = True
            rtf = pacer.achieved(time.monotonic(), loop.t)
            if rtf is not None:
                loop.achieved_rtf = rtf
            self._pace(ex, lockstep)


def parameters(over: dict) -> tuple[list, str]:
    """The simulator's parameters for ``--help`` (those of the ``vessel`` given, in the
    order the node declares them) and a note naming the vessel."""
    vessel = str(over.get('vessel', VESSEL_SPEC.default))
    model = (load_craft if is_craft_vessel(vessel) else load_vessel)(vessel)
    specs = [VESSEL_SPEC]
    for s in plant_specs(vessel, model):
        if s.name == DATUM_BEFORE:
            specs += list(c.DATUM_SPECS)
        specs.append(s)
    return specs, f'vessel {vessel}; another vessel: --help --ros-args -p vessel:=NAME'


def main(args=None) -> int:
    """Entry point of ``ros2 run marine_gnc simulator`` (``--help``: what it does and its
    parameters). Run as a program it ends the process itself after the clean shutdown
    (:func:`~marine_gnc.nodes.common.exit_now`: within 1 s of SIGINT)."""
    code = c.run(Simulator, args, parameters, __doc__, 'simulator', spin=_step)
    if args is None:
        c.exit_now(code)
    return code


def _step(nodes: list, executor) -> None:
    """Spin the simulator through its stepping loop (returns when a stop is requested)."""
    executor.add_node(nodes[0])
    nodes[0].loop_forever(executor)


if __name__ == '__main__':
    raise SystemExit(main())
