"""``scenario``: run a scenario YAML with every node in its own OS process, in sim time.

    scenario dp_demo --output runs/dp_demo [--set dp_controller.law=lqr] [--duration 600]
    scenario --composed dp_demo      # the nodes composed in this process, on one executor
    scenario --in-process dp_demo    # the loop objects in this process, no ROS, no bag
    scenario dp_demo --namespace vessel2   # every node in /vessel2, clock /vessel2/clock

Starts the nodes named in ``config/scenarios/<name>.yaml`` (``python -m marine_gnc.nodes.X``
with the use case's parameter file ``config/params/<params>.yaml`` when the scenario names
one, the file its launch file uses, then a generated ``--params-file`` with the run's own
parameters keyed by the node's full name, which win over the use case's; with
``--composed`` or ``composed: true`` in the scenario, composed as ``stack`` composes them:
all in this process on the recorder's executor, parameters from the same files, messages
between them and to the recorder handed over without DDS, node logs on this process's
output), plays the timeline in simulated time, records the run to an MCAP bag with
:mod:`marine_gnc.bags` (from the serialized CDR, no round trip), and writes ``summary.json``
and ``dp.png``, both computed from that bag by :mod:`marine_gnc.runs.analysis` (the code of
the ``analyze`` command, so the two agree exactly; a craft run adds its route and depth
figures, :func:`marine_gnc.runs.scenario.craft_figures`). Exit code 0 when every pass
criterion holds, 1 when one fails, 2 for a configuration error, 3 when the run itself broke
(a node died, no clock).

``--namespace NS`` runs the vessel in ``/NS``: every node (the runner's own too) with
``-r __ns:=/NS -r /clock:=/NS/clock``, so two runs on one ROS domain are two vessels, each
in its own simulated time (:mod:`marine_gnc.runs.use_cases`).
"""

from __future__ import annotations

from dataclasses import replace
import math
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import SetParameters
from nav_msgs.msg import Path as PathMsg
from sensor_msgs.msg import Imu, JointState, NavSatFix
from std_msgs.msg import Float64, Int32
import yaml

from marine_gnc.runs import analysis
from marine_gnc.bags import BagWriter, header_stamp_ns, NAMESPACE_KEY, qos_profile_dict
from marine_gnc.core.config import ConfigError
from marine_gnc.loops.plant import is_craft_vessel
from marine_gnc.models.craft import load_craft
from marine_gnc.models.vessel import load_vessel
from marine_gnc.core.names import ACTIVE_LEG
from marine_gnc.nodes import common as c
from marine_gnc.nodes.stack import check_parameters, IntraProcess, node_class, NODES
from marine_gnc.runs import cli, use_cases
from marine_gnc.runs.batch import (add_run_arguments, prepare, report, run_in_process,
                                   run_info, write_outputs)
from marine_gnc.runs.cluster import single_blas_thread
from marine_gnc.runs.scenario import (AUTOPILOT_SETPOINTS, craft_figures, judge_figures,
                                      Scenario)

#: Setpoints of the timeline are sent this long (simulated s) before their time.
SETPOINT_LEAD = 2.0

#: Topics recorded to the bag and their types.
RECORDED = {
    c.GNSS: NavSatFix, c.IMU: Imu, c.STATE_ODOM: Odometry, c.GT_ODOM: Odometry,
    c.CONTROL_TAU: WrenchStamped, c.ACTUATOR_COMMAND: JointState, c.DP_SETPOINT: PoseStamped,
    c.STATE_BIAS: WrenchStamped, c.STATE_WAVE: PoseStamped, c.GT_WAVE: PoseStamped,
    c.ACHIEVED_TAU: WrenchStamped,
}
#: Topics recorded besides, when the scenario runs a rudder craft's nodes; headerless ones
#: are stamped with the simulated time of the latest ground truth.
CRAFT_RECORDED = {
    c.AUTOPILOT_HEADING: Float64, c.AUTOPILOT_SPEED: Float64, c.AUTOPILOT_DEPTH: Float64,
    c.CROSS_TRACK_ERROR: Float64, ACTIVE_LEG: Int32, c.WAYPOINTS: PathMsg,
}
HEADERLESS = (c.AUTOPILOT_HEADING, c.AUTOPILOT_SPEED, c.AUTOPILOT_DEPTH, c.CROSS_TRACK_ERROR,
              ACTIVE_LEG)
CRAFT_NODES = ('autopilot', 'los_guidance', 'rrd_controller')


def recorded_topics(sc: Scenario) -> dict:
    """The topics a run of ``sc`` records (the craft's only with a craft's nodes, so a DP
    run's bag is as before)."""
    out = dict(RECORDED)
    if any(n in sc.nodes for n in CRAFT_NODES):
        out.update(CRAFT_RECORDED)
    return out


def _type_name(cls) -> str:
    mod = cls.__module__.split('.')[0]
    return f'{mod}/msg/{cls.__name__}'


#: Topics the simulator publishes best effort (sensors); recorded with that QoS offered.
SENSOR_TOPICS = (c.GNSS, c.IMU)


def bag_topic(topic: str, namespace: str = '') -> str:
    """The absolute name a recorded topic has in the bag, as rosbag2 and bag_recorder
    name it (``gnss/fix`` in ``/v1``: ``/v1/gnss/fix``)."""
    return topic if topic.startswith('/') else f'{namespace.rstrip("/")}/{topic}'


def open_bag(path: Path, topics: dict | None = None, namespace: str = '') -> BagWriter:
    """The run's bag (an old one at ``path`` is replaced), every recorded topic added
    under its absolute name in ``namespace`` ('' or '/v1', stored in custom_data so that a
    reader resolves relative names against it)."""
    if path.exists():
        shutil.rmtree(path)
    bag = BagWriter(path, storage='mcap').open()
    if namespace:
        bag.set_custom_data(NAMESPACE_KEY, namespace)
    for topic, cls in (topics or RECORDED).items():
        rel = 'best_effort' if topic in SENSOR_TOPICS else 'reliable'
        bag.add_topic(bag_topic(topic, namespace), _type_name(cls), [qos_profile_dict(rel)])
    return bag


class Collector(Node):
    """Sim-time node that records the run and plays the timeline."""

    def __init__(self, sc: Scenario, bag: BagWriter, topics: dict | None = None, **kwargs):
        super().__init__('scenario', parameter_overrides=[
            Parameter('use_sim_time', Parameter.Type.BOOL, True)], **kwargs)
        self.sc = sc
        self.bag = bag
        topics = topics or RECORDED
        self._last_gt: bytes | None = None
        self.counts = {t: 0 for t in topics}
        self.sim_t = 0.0
        self.events = sorted(sc.timeline, key=lambda e: e.t)
        self.fired: set = set()
        self.diag = {}
        #: composed runs: called with each ground-truth stamp (progress, end, wall limit)
        self.on_period = None
        self.lockstep_misses: int | None = None
        self.pub_sp = self.create_publisher(PoseStamped, c.DP_SETPOINT, c.RELIABLE_QOS)
        # the autopilot setpoints with rclpy's default QoS (reliable, volatile), as ``ros2
        # topic pub`` sends them; the route latched (los_guidance takes either, and a
        # volatile publisher would be refused by its transient-local subscription with a
        # WARN); created only when the run sends them
        used = {k for ev in sc.timeline for k in ev.autopilot}
        self.pub_ap = {k: self.create_publisher(Float64, AUTOPILOT_SETPOINTS[k], 10)
                       for k in sorted(used)}
        self.pub_route = self.create_publisher(PathMsg, c.WAYPOINTS, c.LATCHED_QOS) if (
            sc.route is not None or any(ev.route is not None for ev in sc.timeline)) else None
        #: the namespace of this vessel ('' or '/NS'), for its nodes' diagnostics
        self.ns = self.get_namespace().rstrip('/')
        self.param_clients = {}
        # Deep queues: the recorder must not lose what a faster-than-real-time loop sends.
        reliable = QoSProfile(depth=500, reliability=ReliabilityPolicy.RELIABLE)
        sensor = QoSProfile(depth=500, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic, cls in topics.items():
            qos = sensor if topic in SENSOR_TOPICS else reliable
            self.create_subscription(cls, topic, self._make_cb(topic, cls), qos, raw=True)
        self.create_subscription(DiagnosticArray, c.DIAGNOSTICS, self.on_diag, 50)
        # relative: the simulator of this vessel's namespace
        self.sim_params = self.create_client(SetParameters, 'simulator/set_parameters')

    def recording(self) -> bool:
        """True when the simulator's sensor and ground-truth topics reach this node and the
        setpoints and route it sends reach their subscribers."""
        pubs = list(self.pub_ap.values()) + ([self.pub_route] if self.pub_route else [])
        # the loop's own outputs too: a command sent before the recorder matched its
        # publisher would be missing from the bag (the first second of a run, under load)
        outs = [t for node, t in (('dp_controller', c.CONTROL_TAU),
                                  ('allocation', c.ACTUATOR_COMMAND),
                                  ('kalman_observer', c.STATE_ODOM),
                                  ('passive_observer', c.STATE_ODOM)) if node in self.sc.nodes]
        return all(self.count_publishers(t) > 0
                   for t in (c.GT_ODOM, c.IMU, c.GNSS, *outs)) and \
            self.sim_params.service_is_ready() and \
            all(p.get_subscription_count() > 0 for p in pubs)

    def publish_route(self, route: list) -> None:
        """A route on guidance/waypoints (poses in map_ned)."""
        self.pub_route.publish(c.make_path(route))
        self.get_logger().info(f'route of {len(route)} waypoints')

    def send_initial(self) -> None:
        """What the run sends before time starts: the top-level route, and the timeline's
        autopilot setpoints and routes at t = 0."""
        if self.sc.route is not None:
            self.publish_route(self.sc.route)
        self.play(0.0, initial=True)

    def start_time(self, ex, attempts: int = 5) -> bool:
        """Un-pause the simulator; True once it answered or its time is seen to run.

        A service response can be lost while DDS is still matching the client's reply
        reader (Fast DDS: "failed to send response"), so time running counts as an answer
        and the request is repeated a few times.
        """
        req = SetParameters.Request()
        req.parameters = [ParameterMsg(name='paused', value=Parameter('paused', value=False)
                                       .get_parameter_value())]
        for _ in range(attempts):
            fut = self.sim_params.call_async(req)
            t_end = time.monotonic() + 2.0
            while time.monotonic() < t_end:
                ex.spin_once(timeout_sec=0.05)
                if self.sim_t > 0.0:
                    return True
                if fut.done():
                    return all(r.successful for r in fut.result().results)
        return False

    def _make_cb(self, topic, cls):
        limit_ns = int(round(self.sc.duration * 1e9)) + 1000

        headerless = topic in HEADERLESS
        ground_truth = topic == c.GT_ODOM
        name = bag_topic(topic, self.ns)

        def cb(data: bytes):
            # keyed by the header stamp read from the CDR bytes: no deserialization (a
            # message without a header: the simulated time of the latest ground truth)
            t_ns = int(round(self.sim_t * 1e9)) if headerless else header_stamp_ns(data)
            if t_ns > limit_ns:
                return          # past the end: the run is over
            self.counts[topic] += 1
            self.bag.write(name, t_ns, data)
            if ground_truth:
                # the stamp is all the timeline needs: the pose is read only for a progress
                # line (deserializing every sample cost more than recording it)
                self._last_gt = data
                t = t_ns * 1e-9
                self.sim_t = max(self.sim_t, t)
                self.play(t)
                if self.on_period is not None:
                    self.on_period(t)
        return cb

    @property
    def last_gt(self) -> np.ndarray | None:
        """The latest ground-truth pose eta = [N, E, psi] (None before the first one)."""
        if self._last_gt is None:
            return None
        return c.odom_to_eta_nu(deserialize_message(self._last_gt, Odometry))[0]

    def on_diag(self, msg):
        for st in msg.status:
            if st.name.rpartition('/')[0] != self.ns:
                continue        # another vessel's node (/diagnostics is global)
            self.diag[st.name] = (c.diag_level(st), st.message,
                                  {kv.key: kv.value for kv in st.values})

    def play(self, t: float, initial: bool = False) -> None:
        """Fire the timeline events that are due at simulated time t.

        A setpoint goes out SETPOINT_LEAD seconds early, stamped with its event time: the
        controller schedules it for the first state at that stamp, so the step lands on the
        same control step in every run. Parameter changes are sent at their time.
        """
        for i, ev in enumerate(self.events):
            if (ev.autopilot or ev.route is not None) and t >= ev.t and \
                    (i, 'ap') not in self.fired:
                self.fired.add((i, 'ap'))
                if ev.route is not None:
                    self.publish_route(ev.route)
                for k, v in ev.autopilot.items():
                    self.pub_ap[k].publish(Float64(data=float(v)))
                    self.get_logger().info(f't={ev.t:.1f} s: {k} setpoint {v:g}')
            if initial:
                continue
            if (ev.setpoint is not None and t >= ev.t - SETPOINT_LEAD
                    and (i, 'sp') not in self.fired):
                self.fired.add((i, 'sp'))
                self.pub_sp.publish(c.make_pose(ev.setpoint, c.sec_to_stamp(max(ev.t, t))))
                self.get_logger().info(
                    f't={ev.t:.1f} s: setpoint N={ev.setpoint[0]:.1f} m '
                    f'E={ev.setpoint[1]:.1f} m psi={math.degrees(ev.setpoint[2]):.1f} deg')
            if t >= ev.t and (i, 'set') not in self.fired:
                self.fired.add((i, 'set'))
                for node, params in ev.set.items():
                    self.set_params(node, params)

    def set_params(self, node: str, params: dict) -> None:
        """Set parameters of a running node through its parameter service (async)."""
        cli = self.param_clients.get(node)
        if cli is None:
            cli = self.create_client(SetParameters, f'{node}/set_parameters')
            self.param_clients[node] = cli
        req = SetParameters.Request()
        req.parameters = [ParameterMsg(name=k, value=Parameter(k, value=v)
                                       .get_parameter_value()) for k, v in params.items()]
        cli.call_async(req)
        self.get_logger().info(f'set {node}: {params}')


def _write_params(out: Path, node: str, params: dict, ns: str = '') -> Path:
    """The run's own parameters of ``node``, keyed by its full name (as ``ros2 launch``
    writes a node's dictionary): they win over the use case's wildcard sections."""
    path = out / f'params_{node}.yaml'
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump({f'{ns}/{node}': {'ros__parameters': params}}, f)
    return path


def _write_stack_params(out: Path, params: dict, ns: str = '') -> Path:
    """One params file with a section per node, by full name (as ``ros2 launch`` writes
    them)."""
    path = out / 'params_stack.yaml'
    with open(path, 'w', encoding='utf-8') as f:
        yaml.safe_dump({f'{ns}/{node}': {'ros__parameters': p} for node, p in params.items()},
                       f)
    return path


def _spin(ex, seconds: float) -> None:
    """Run the runner's callbacks for ``seconds`` (in one call: waiting on a future that
    never completes; the events executor then returns to Python once, not per message)."""
    ex.spin_until_future_complete(Future(), timeout_sec=seconds)


def _stop(procs: dict) -> dict:
    codes = {}
    for name, p in procs.items():
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + 10.0
    for name, p in procs.items():
        try:
            codes[name] = p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(p.pid, signal.SIGKILL)
            codes[name] = p.wait()
    return codes


def _node_parameters(sc: Scenario, overrides: dict) -> dict:
    """The run's own parameters of every node it starts (the use case's file gives the rest).

    Parameters
    ----------
    sc : Scenario
        The scenario; its own parameters (``own``, else ``nodes``) by node.
    overrides : dict
        ``--set`` values by node, applied last.

    Returns
    -------
    dict
        ``{node: {parameter: value}}``: every node with the scenario's vessel; the simulator
        paused (until the recorder is on the graph) with the scenario's lockstep, real-time
        factor and seed unless given; every other node on simulated time.
    """
    params = {}
    for node, p in (sc.own or sc.nodes).items():
        q = dict(p)
        q.setdefault('vessel', sc.vessel)
        if node == 'simulator':
            q['paused'] = True      # until the recorder is on the graph
            q.setdefault('lockstep', sc.lockstep)
            q.setdefault('real_time_factor', sc.real_time_factor)
            q.setdefault('seed', sc.seed)
        else:
            q['use_sim_time'] = True
        q.update(overrides.get(node, {}))
        params[node] = q
    return params


class _ScenarioRun:
    """The state one :func:`run_scenario` threads through its steps, in their order:
    :meth:`open_bag`, :meth:`start_ros`, :meth:`play` (which ends by stopping and closing
    everything it started), :meth:`finish`.

    Parameters
    ----------
    sc : Scenario
        The scenario run.
    out : Path
        Output directory (exists).
    params : dict
        The run's own parameters by node (:func:`_node_parameters`).
    effective : dict
        What each node gets in all (the use case's file's, then the run's own), by node.
    ns : str
        The vessel's namespace, '' or ``/NS``.
    composed : bool
        The nodes composed in this process instead of one process each.
    quiet : bool
        No progress lines and no printed summary.
    """

    def __init__(self, sc: Scenario, out: Path, params: dict, effective: dict, ns: str,
                 composed: bool, quiet: bool):
        self.sc, self.out, self.params, self.effective = sc, out, params, effective
        self.ns, self.composed, self.quiet = ns, composed, quiet
        self.sim_p = effective['simulator']
        env = dict(os.environ)
        root = str(Path(__file__).resolve().parents[2])
        env['PYTHONPATH'] = root + os.pathsep + env.get('PYTHONPATH', '')
        env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self.env = env
        self.procs: dict = {}
        self.logs: dict = {}

    def open_bag(self, record_bag: bool) -> None:
        """Open the run's bag with its run info (the summary is computed from it).

        Parameters
        ----------
        record_bag : bool
            The bag in ``out/bag``; without, a scratch bag that :meth:`finish` removes.
        """
        # Every run is recorded: the summary is computed from the bag (with --no-bag, from a
        # scratch bag that is removed afterwards).
        self.scratch = None if record_bag else \
            tempfile.TemporaryDirectory(prefix='scenario_bag_')
        self.bag_path = self.out / 'bag' if record_bag else Path(self.scratch.name) / 'bag'
        self.topics = recorded_topics(self.sc)
        self.bag = open_bag(self.bag_path, self.topics, self.ns)
        # the simulator's parameters in all (its file's, the run's own): run_info's datum,
        # wave period and dropout
        info = run_info(self.sc, {'simulator': self.sim_p})
        self.bag.set_custom_data(analysis.RUN_INFO_KEY, info.to_json())

    def start_ros(self, wall_timeout: float | None) -> None:
        """Initialize rclpy with the runner's arguments and build the recorder
        (:class:`Collector`) on its executor; the wall clock starts.

        Parameters
        ----------
        wall_timeout : float, optional
            Wall-clock limit of the run (s); by default half the duration plus 300 s.
        """
        sc, ns = self.sc, self.ns
        self.ctx = Context()
        self.use_case_file = ['--params-file', str(sc.params_file)] if sc.params_file else []
        # composed: the nodes' parameters by node name, from the use case's file and one params
        # file with the run's own, as ``stack``; each node's remaps as node-specific rules
        args = ['scenario', '--ros-args'] + use_cases.ros_arguments(ns)
        if self.composed:
            args += self.use_case_file + ['--params-file',
                                          str(_write_stack_params(self.out, self.params, ns))]
            for n in self.params:
                args += use_cases.ros_arguments('', sc.remap.get(n), node=n)
        rclpy.init(context=self.ctx, args=args,
                   domain_id=int(self.env.get('ROS_DOMAIN_ID', '0')))
        self.node = Collector(sc, self.bag, self.topics, context=self.ctx)
        # the C++ events executor: the Python one rebuilt its wait set for every message and
        # could not keep up with a loop at RTF 40 (11 topics, 100 messages per simulated s)
        self.ex = c.make_executor(context=self.ctx)
        if self.composed:
            self.ex = IntraProcess(self.ex)
        self.ex.add_node(self.node)
        self.t_wall0 = self.t_run0 = time.monotonic()
        self.limit = wall_timeout or (sc.duration / 2.0 + 300.0)
        self.run_wall = 0.0
        self.broke = ''
        self.built: list = []

    def play(self) -> None:
        """Start the nodes, run simulated time to the duration, drain what is in flight;
        then, whatever happened, stop and close everything (:meth:`_close`)."""
        try:
            # Everyone but the simulator first, so that the loop is closed when time starts.
            others = [n for n in self.params if n != 'simulator']
            if self.composed:
                self.broke, self.t_run0 = _run_composed(self.node, self.ex, others, self.built,
                                                        self.quiet, self.limit, self.t_wall0)
            else:
                self._start_processes(others)
                self._start_time()
                self._run_processes()
            self.run_wall = time.monotonic() - self.t_run0
            self._drain()
        finally:
            self._close()

    def _start_processes(self, others: list) -> None:
        """Start a process per node, the simulator last once the others are on the graph.

        Parameters
        ----------
        others : list of str
            Every node but the simulator, in the order they start.
        """
        for name in others + ['simulator']:
            if name == 'simulator':
                _wait_for_nodes(self.ex, self.node, others, self.procs)
            pf = _write_params(self.out, name, self.params[name], self.ns)
            self.logs[name] = open(self.out / f'{name}.log', 'w', encoding='utf-8')
            self.procs[name] = subprocess.Popen(
                [sys.executable, '-m', f'marine_gnc.nodes.{name}', '--ros-args']
                + self.use_case_file + ['--params-file', str(pf)]
                + use_cases.ros_arguments(self.ns, self.sc.remap.get(name)),
                env=self.env, stdout=self.logs[name], stderr=subprocess.STDOUT,
                start_new_session=True)

    def _start_time(self) -> None:
        """Wait (30 s at most) until the recorder hears the loop, send what goes before
        time starts, un-pause the simulator; simulated time starts on the wall clock."""
        node, ex = self.node, self.ex
        t_end = time.monotonic() + 30.0
        while not node.recording() and time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        node.send_initial()     # a route, setpoints at t = 0: delivered before time runs
        _spin(ex, 0.5 if node.pub_route or node.pub_ap else 0.0)
        if not node.start_time(ex):
            self.broke = f'the simulator did not start (see {self.out}/simulator.log)'
        self.t_run0 = time.monotonic()

    def _run_processes(self) -> None:
        """Spin the recorder until simulated time reaches the duration, a node exits or the
        wall-clock limit is reached (``broke`` says which); progress every tenth."""
        node, sc = self.node, self.sc
        next_report = 0.0
        # the plant's time is a float sum of its steps: the sample at the duration may be
        # stamped a few ns early (1999.999999995 s), and the next one is past the end
        while node.sim_t < sc.duration - 1e-6 and not self.broke:
            _spin(self.ex, 0.02)
            dead = [n for n, p in self.procs.items() if p.poll() is not None]
            if dead:
                self.broke = f'node(s) {dead} exited early (see {self.out}/<node>.log)'
                break
            wall = time.monotonic() - self.t_wall0
            if wall > self.limit:
                self.broke = f'wall-clock limit {self.limit:.0f} s reached at t = ' \
                    f'{node.sim_t:.1f} s'
                break
            if not self.quiet and node.sim_t >= next_report:
                _progress(node, wall)
                next_report += sc.duration / 10.0

    def _drain(self) -> None:
        """Deliver what is in flight to the recorder."""
        if self.composed:
            t_end = time.monotonic() + 0.2
            while time.monotonic() < t_end:
                self.ex.spin_once(timeout_sec=0.01)
        else:
            _spin(self.ex, 0.5)

    def _close(self) -> None:
        """Stop the node processes (their exit codes kept), close their logs and the bag,
        keep the wall time and the nodes' last diagnostics, destroy the nodes, shut rclpy
        down."""
        self.codes = _stop(self.procs)
        for f in self.logs.values():
            f.close()
        self.bag.close()
        self.wall = time.monotonic() - self.t_wall0
        self.diag = dict(self.node.diag)
        if self.composed:
            self.ex.shutdown(timeout_sec=1.0)
        for n in reversed(self.built):
            n.destroy_node()
        self.node.destroy_node()
        rclpy.shutdown(context=self.ctx)

    def summary(self) -> tuple[analysis.BagRun, dict]:
        """The run read back from its bag and its summary: the figures, the criteria judged,
        and what the run was (law, seed, timing, messages, exit codes, diagnostics; the bag's
        path when it is kept).

        Returns
        -------
        run : analysis.BagRun
            The run as read from the bag.
        summary : dict
            The fields of ``summary.json``.
        """
        sc, node, diag, effective = self.sc, self.node, self.diag, self.effective
        run = analysis.read_run(self.bag_path)
        summary = analysis.summarize(run)
        if any(n in sc.nodes for n in CRAFT_NODES):
            summary.update(craft_figures(self.bag_path, sc))
        judge_figures(summary, sc.figure_criteria)
        sim_diag = next((v for k, v in diag.items() if k.endswith('/simulator')), None)
        law_node = next((n for n in ('dp_controller', 'autopilot', 'rrd_controller')
                         if n in effective), None)
        summary.update({
            'law': effective[law_node].get('law') if law_node else None,
            'use_case': sc.use_case or None, 'namespace': self.ns or None,
            'seed': sc.seed, 'lockstep': bool(self.sim_p.get('lockstep')),
            'composed': self.composed,
            'wall_time_s': round(self.wall, 2),
            # simulated seconds per wall second while time ran (start-up excluded)
            'real_time_factor': round(min(node.sim_t, sc.duration) / self.run_wall, 2)
            if self.run_wall > 0 else None,
            'lockstep_misses': node.lockstep_misses if node.lockstep_misses is not None
            else int(sim_diag[2].get('lockstep_misses', -1)) if sim_diag else None,
            'messages': node.counts, 'exit_codes': self.codes,
            'bag': str(self.bag_path) if self.scratch is None else None,
            'nodes_diagnostics': {k: {'level': v[0], 'message': v[1]} for k, v in diag.items()},
        })
        return run, summary

    def finish(self, make_plot: bool) -> tuple[int, dict]:
        """Judge the run, write its outputs, remove a scratch bag, print the summary.

        Parameters
        ----------
        make_plot : bool
            Write ``dp.png`` besides ``summary.json``.

        Returns
        -------
        code : int
            0 pass, 1 a criterion failed, 3 the run broke.
        summary : dict
            The summary written.
        """
        run, summary = self.summary()
        code = 0
        if self.broke:
            summary['error'] = self.broke
            summary['pass'] = False
            code = 3
        elif not summary.get('pass'):
            code = 1
        write_outputs(summary, run, self.sc, self.out, make_plot)
        if self.scratch is not None:
            self.scratch.cleanup()
        if not self.quiet:
            report(summary, self.out)
        return code, summary


def run_scenario(sc: Scenario, out: Path, overrides: dict, quiet: bool = False,
                 record_bag: bool = True, make_plot: bool = True,
                 wall_timeout: float | None = None,
                 composed: bool | None = None, namespace: str = '') -> tuple[int, dict]:
    """Run a scenario end to end; return (exit code, summary).

    ``composed``: the nodes composed in this process, on the recorder's executor (default:
    the scenario's ``composed``, else one process per node). ``namespace``: the vessel's
    namespace ('' for none); its nodes and the runner use ``/<namespace>/clock``.

    The steps (:class:`_ScenarioRun`): the nodes' parameters, the bag, rclpy and the
    recorder, the nodes started and time run to the duration, everything stopped, the
    summary from the bag.
    """
    composed = sc.composed if composed is None else bool(composed)
    ns = use_cases.namespace_prefix(namespace)
    out.mkdir(parents=True, exist_ok=True)
    # a bad vessel file fails here, before any process starts
    (load_craft if is_craft_vessel(sc.vessel) else load_vessel)(sc.vessel)
    # the run's own parameters per node; the use case's file gives the rest
    params = _node_parameters(sc, overrides)
    # what each node gets in all (the file's, then the run's own)
    effective = {n: {**sc.nodes.get(n, {}), **q} for n, q in params.items()}
    run = _ScenarioRun(sc, out, params, effective, ns, composed, quiet)
    run.open_bag(record_bag)
    run.start_ros(wall_timeout)
    run.play()
    return run.finish(make_plot)


def _run_composed(node: Collector, ex: IntraProcess, others: list, built: list, quiet: bool,
                  limit: float, t_wall0: float) -> tuple[str, float]:
    """Run the scenario's nodes in this process, on the runner's executor with the
    recorder (``stack``'s intra-process delivery: a topic nobody outside subscribes to
    never goes through DDS); the simulator's stepping loop drives the executor until the
    recorder has the ground truth at the duration. Returns (what broke or '', the wall
    time at which simulated time started). ``built`` receives the nodes built."""
    try:
        for name in others + ['simulator']:
            built.append(c.build_node(lambda: node_class(name)(context=node.context)))
    except ConfigError as exc:
        return f'configuration error: {exc}', time.monotonic()
    for n in built:
        ex.add_node(n)
    ex.connect()
    sim = built[-1]
    # every endpoint of the loop is in this process
    sim.lockstep.driver.policy = replace(sim.lockstep.policy, match_wait=0.1)
    sc = node.sc
    state = {'next_report': 0.0, 'broke': ''}

    def on_period(t: float) -> None:
        wall = time.monotonic() - t_wall0
        if t >= sc.duration - 1e-6:
            c.STOP.set()
        elif wall > limit:
            state['broke'] = f'wall-clock limit {limit:.0f} s reached at t = {t:.1f} s'
            c.STOP.set()
        if not quiet and t >= state['next_report']:
            _progress(node, wall)
            state['next_report'] += sc.duration / 10.0
    node.on_period = on_period
    c.STOP.clear()
    node.send_initial()         # queued for the nodes of this process: a route, setpoints
    sim.set_parameters([Parameter('paused', value=False)])
    t_run0 = time.monotonic()
    sim.loop_forever(ex)
    if not state['broke'] and node.sim_t < sc.duration - 1e-6:
        state['broke'] = f'stopped at t = {node.sim_t:.1f} s'
    node.lockstep_misses = sim.loop.lockstep_misses
    return state['broke'], t_run0


def _wait_for_nodes(ex, node: Node, names: list, procs: dict, timeout: float = 30.0) -> None:
    """Spin until every node in ``names`` is on the graph in the runner's namespace (so the
    loop closes at t = 0)."""
    t_end = time.monotonic() + timeout
    ns = node.get_namespace().rstrip('/')
    while time.monotonic() < t_end:
        ex.spin_once(timeout_sec=0.1)
        here = {n for n, n_ns in node.get_node_names_and_namespaces() if n_ns.rstrip('/') == ns}
        if set(names) <= here:
            return
        if any(p.poll() is not None for p in procs.values()):
            return


def _progress(node: Collector, wall: float) -> None:
    txt = f'[scenario] t = {node.sim_t:6.1f} / {node.sc.duration:.0f} s  wall {wall:6.1f} s'
    if node.last_gt is not None:
        sp = node.sc.setpoint_at(np.array([node.sim_t]), np.zeros(3))[0]
        e = node.last_gt - sp
        txt += f'  error N {e[0]:+6.2f} m  E {e[1]:+6.2f} m  psi {math.degrees(e[2]):+6.2f} deg'
    print(txt, flush=True)


def check_sets(sc: Scenario, overrides: dict) -> None:
    """ValueError for the first ``--set`` value a node would refuse at start-up (checked
    against the node's parameter specs before any process starts)."""
    for node, given in overrides.items():
        if node in NODES:
            values = {'vessel': sc.vessel, **sc.nodes.get(node, {}), **given}
            reason = check_parameters(node, values, given)
            if reason:
                raise ValueError(f'--set {reason}')


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``ros2 run marine_gnc scenario``."""
    single_blas_thread()        # here and in the node processes (inherited environment)
    ap = cli.ArgumentParser(prog='scenario', description=__doc__.split('\n\n')[0])
    add_run_arguments(ap)
    ap.add_argument('--no-bag', action='store_true')
    ap.add_argument('--composed', action='store_true', default=None,
                    help='run the nodes composed in this process on one executor, as stack '
                         "does (default: the scenario's composed, else one process per node)")
    ap.add_argument('--in-process', action='store_true',
                    help='run the loop objects in this process, no ROS (same summary, '
                         'no bag; marine_gnc.runs.batch)')
    ap.add_argument('--namespace', default='',
                    help='run the vessel in this ROS namespace: every node with __ns:=/NS '
                         'and /clock:=/NS/clock (several vessels on one graph)')
    argv = sys.argv if argv is None else argv
    args = ap.parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    try:
        sc, overrides, out = prepare(args)
        check_sets(sc, overrides)
        use_cases.namespace_prefix(args.namespace)
        if args.in_process:
            code, _ = run_in_process(sc, out, overrides, quiet=args.quiet,
                                     make_plot=not args.no_plot)
            return code
    except (ConfigError, ValueError) as exc:
        print(f'configuration error: {exc}', file=sys.stderr)
        return 2
    code, _ = run_scenario(sc, out, overrides, quiet=args.quiet, record_bag=not args.no_bag,
                           make_plot=not args.no_plot, composed=args.composed,
                           namespace=args.namespace)
    return code


if __name__ == '__main__':
    raise SystemExit(main())
