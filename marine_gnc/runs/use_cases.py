"""Use cases: the node sets, parameter files and launch arguments of each (no ROS here).

One use case (a DP vessel holding station, a container ship on a route, ...) is one
parameter file ``config/params/<name>.yaml`` and one launch file
``launch/<name>.launch.py``, and the scenario runner starts the same nodes from the same
file (a scenario YAML with ``params: <name>``), so what a launch starts on a real ROS 2
install is what the scenario tests run here, where ``ros2 launch`` is not installed.

A parameter file has one section per node, as ``ros2 launch`` and ``--params-file`` take
them: ``/**`` for every node and ``/**/<node>`` for one node in any namespace (a plain
``<node>`` key would match the node only in the root namespace, so it is refused). The
values a node gets are rcl's: the sections in the order they appear in the file (a node
section after ``/**`` wins over it), then the parameters given for the node by its fully
qualified name (the launch file's arguments, the scenario's own parameters), which win over
every wildcard section (:func:`merged`).

Several vessels on one graph: a namespace isolates everything a vessel has, simulated time
included. Each vessel has its own clock topic ``/<namespace>/clock``: every node of a
namespaced vessel is started with ``-r __ns:=/<namespace> -r /clock:=/<namespace>/clock``
(:func:`ros_arguments`; the launch files' ``namespace`` argument, the scenario runner's
``--namespace``), so two simulators in lockstep on one ROS domain each drive only their
own nodes. ``/diagnostics``, ``/rosout`` and ``/parameter_events`` stay global, as ROS
tools expect them; their entries name the node with its namespace.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from marine_gnc.core.config import ConfigError, config_dir, load_yaml
from marine_gnc.core.names import CLOCK, GT_ODOM, STATE_ODOM

#: section keys of a parameter file: every node, and one node in any namespace
ALL_NODES = '/**'
NODE_PREFIX = '/**/'
#: the no-observer remap of the rudder-craft nodes (the README's commands)
GROUND_TRUTH = {STATE_ODOM: GT_ODOM}


@dataclass(frozen=True)
class LawArgument:
    """A launch argument that selects a law (or guidance method) of one node."""

    arg: str
    node: str
    param: str

    def choices(self) -> tuple[str, ...]:
        """The real list: the names in the node's law registry (or its method choices)."""
        return law_choices(self.node, self.param)


@dataclass(frozen=True)
class UseCase:
    """One use case: its nodes, launch arguments and the scenario that tests it.

    Attributes
    ----------
    name : str
        ``config/params/<name>.yaml`` and ``launch/<name>.launch.py``.
    title : str
        One line for the launch file's and the README's description.
    nodes : tuple of str
        The nodes it starts (executable and node name are the same).
    laws : tuple of LawArgument
        The ``law``/``method`` launch arguments.
    craft : bool
        The vessel must be a rudder/propeller craft (else a DP vessel).
    remap : dict
        Topic remaps per node ({node: {from: to}}).
    scenario : str
        The scenario (``config/scenarios/``) whose runs exercise the parameter file.
    """

    name: str
    title: str
    nodes: tuple[str, ...]
    laws: tuple[LawArgument, ...]
    craft: bool
    remap: dict = field(default_factory=dict)
    scenario: str = ''

    @property
    def params_file(self) -> Path:
        """``config/params/<name>.yaml`` (source tree or installed share)."""
        return config_dir() / 'params' / f'{self.name}.yaml'


_DP = ('simulator', 'kalman_observer', 'dp_controller', 'allocation')
_DP_LAW = (LawArgument('law', 'dp_controller', 'law'),)
_ROUTE = (LawArgument('method', 'los_guidance', 'method'),
          LawArgument('law', 'autopilot', 'law'))

USE_CASES: dict[str, UseCase] = {u.name: u for u in (
    UseCase('dp_demo', 'DP: supply vessel holding station in current, wind and waves '
            '(Kalman observer)', _DP, _DP_LAW, False, scenario='dp_demo'),
    UseCase('dp_passive', 'DP with the passive observer (13.3.9: pd_bias with bias '
            'feedforward)', ('simulator', 'passive_observer', 'dp_controller', 'allocation'),
            _DP_LAW, False, scenario='separation_principle'),
    UseCase('wopc', 'Weather-optimal position control (13.3.10): bow into the weather',
            _DP, _DP_LAW, False, scenario='wopc_turning_weather'),
    UseCase('container_autopilot', 'Container ship heading and speed autopilot',
            ('simulator', 'autopilot'), (LawArgument('law', 'autopilot', 'law'),), True,
            {'autopilot': GROUND_TRUTH}, scenario='container_autopilot'),
    UseCase('container_route', 'Container ship on a route: LOS guidance + autopilot',
            ('simulator', 'los_guidance', 'autopilot'), _ROUTE, True,
            {'autopilot': GROUND_TRUTH, 'los_guidance': GROUND_TRUTH},
            scenario='container_route_nodes'),
    UseCase('rrd_waves', 'Container ship course keeping in waves with rudder-roll damping',
            ('simulator', 'rrd_controller'), (LawArgument('law', 'rrd_controller', 'law'),),
            True, {'rrd_controller': GROUND_TRUTH}, scenario='rrd_waves'),
    UseCase('cs2_spath', 'CyberShip II S-path (13.3.12): enclosure LOS + LOS backstepping',
            ('simulator', 'los_guidance', 'autopilot'), _ROUTE, True,
            {'autopilot': GROUND_TRUTH, 'los_guidance': GROUND_TRUTH},
            scenario='cs2_spath_nodes'),
    UseCase('auv_depth', 'NPS AUV II depth autopilot (pitch-and-depth sliding mode)',
            ('simulator', 'autopilot'), (LawArgument('law', 'autopilot', 'law'),), True,
            {'autopilot': GROUND_TRUTH}, scenario='auv_depth'),
)}

#: the launch arguments every launch file takes besides its law/method arguments
COMMON_ARGUMENTS = ('namespace', 'vessel', 'real_time_factor', 'lockstep', 'params_file')


def law_choices(node: str, param: str) -> tuple[str, ...]:
    """The names a node offers for a law or method parameter (its registry's)."""
    if node == 'dp_controller' and param == 'law':
        # lazy: only the asked node's registry; each pulls in its laws (0.2-0.5 s), and
        # launch files import this module
        from marine_gnc.control.dp.registry import REGISTRY
        return REGISTRY.names()
    if node == 'autopilot' and param == 'law':
        from marine_gnc.loops.autopilot import LAW  # lazy: as REGISTRY above
        return tuple(LAW.choices)
    if node == 'los_guidance' and param == 'method':
        from marine_gnc.loops.guidance import METHODS  # lazy: as REGISTRY above
        return tuple(METHODS)
    if node == 'rrd_controller' and param == 'law':
        from marine_gnc.control.rrd import LAWS  # lazy: as REGISTRY above
        return tuple(LAWS)
    raise KeyError(f'{node}.{param} is no law or method parameter')


def use_case(name: str) -> UseCase:
    """The use case ``name``; ConfigError listing the known ones."""
    try:
        return USE_CASES[name]
    except KeyError:
        raise ConfigError(config_dir() / 'params' / f'{name}.yaml', 'params',
                          f'unknown use case; known: {", ".join(USE_CASES)}') from None


# --------------------------------------------------------------------------- parameter files
def _flatten(d: dict, prefix: str = '') -> dict:
    """Nested mappings as dotted names (``wopc: {radius: 20}`` -> ``wopc.radius``), as rcl."""
    out = {}
    for k, v in d.items():
        if isinstance(v, dict):
            out.update(_flatten(v, f'{prefix}{k}.'))
        else:
            out[f'{prefix}{k}'] = v
    return out


def read_params_file(path: str | Path) -> list[tuple[str, dict]]:
    """The sections of a parameter file in file order: (``'*'`` or a node name, values).

    Raises
    ------
    ConfigError
        A key that is neither ``/**`` nor ``/**/<node>``, a section without
        ``ros__parameters``.
    """
    data = load_yaml(path)
    out = []
    for key, sec in data.items():
        if key == ALL_NODES:
            target = '*'
        elif isinstance(key, str) and key.startswith(NODE_PREFIX) and '/' not in key[4:] \
                and key[4:]:
            target = key[4:]
        else:
            raise ConfigError(path, str(key), f'a section is "{ALL_NODES}" or '
                              f'"{NODE_PREFIX}<node>" (a plain node name matches the node '
                              'only in the root namespace)')
        if not isinstance(sec, dict) or set(sec) != {'ros__parameters'} or \
                not isinstance(sec['ros__parameters'], dict):
            raise ConfigError(path, str(key), 'expected exactly a "ros__parameters" mapping')
        out.append((target, _flatten(sec['ros__parameters'])))
    return out


def file_params(path: str | Path, node: str) -> dict:
    """What the parameter file gives ``node``: its sections for every node and for ``node``
    in file order (a later one wins), as rcl applies wildcard sections."""
    out: dict = {}
    for target, values in read_params_file(path):
        if target in ('*', node):
            out.update(values)
    return out


def merged(path: str | Path | None, node: str, own: dict | None = None) -> dict:
    """The parameters ``node`` gets from the file at ``path`` and from ``own`` (given for the
    node by its fully qualified name: they win over the file)."""
    out = file_params(path, node) if path is not None else {}
    out.update(own or {})
    return out


def file_nodes(path: str | Path) -> set[str]:
    """The node names with a section of their own in the parameter file."""
    return {t for t, _ in read_params_file(path) if t != '*'}


def default_of(uc: UseCase, node: str, param: str, fallback: Any = None) -> Any:
    """The value the use case's parameter file gives ``node.param`` (``fallback`` without)."""
    return file_params(uc.params_file, node).get(param, fallback)


def default_vessel(uc: UseCase) -> str:
    """The use case's vessel: the simulator's ``vessel`` in its parameter file."""
    v = default_of(uc, 'simulator', 'vessel')
    if not isinstance(v, str):
        raise ConfigError(uc.params_file, f'{NODE_PREFIX}simulator.vessel',
                          'every parameter file names its vessel')
    return v


# --------------------------------------------------------------------------- namespaces
def namespace_prefix(namespace: str) -> str:
    """``/<namespace>`` without a trailing slash ('' for the root namespace); ValueError for a
    name ROS refuses."""
    ns = (namespace or '').strip().strip('/')
    if not ns:
        return ''
    for tok in ns.split('/'):
        if not tok or not (tok[0].isalpha() or tok[0] == '_') or \
                not all(ch.isalnum() or ch == '_' for ch in tok):
            raise ValueError(f'namespace {namespace!r}: each token must start with a letter '
                             'or "_" and hold only letters, digits and "_"')
    return '/' + ns


def clock_topic(namespace: str) -> str:
    """The clock topic of a vessel in ``namespace`` (``/clock`` in the root namespace)."""
    return namespace_prefix(namespace) + CLOCK


def ros_arguments(namespace: str, remap: dict | None = None,
                  node: str | None = None) -> list[str]:
    """``-r`` arguments (after ``--ros-args``) of a node of a vessel in ``namespace``: the
    namespace, the vessel's clock topic, and the node's topic remaps (with ``node`` given,
    as node-specific rules ``node:from:=to``, for a process holding several nodes)."""
    out = []
    ns = namespace_prefix(namespace)
    if ns:
        out += ['-r', f'__ns:={ns}', '-r', f'{CLOCK}:={clock_topic(ns)}']
    for src, dst in (remap or {}).items():
        out += ['-r', f'{node}:{src}:={dst}' if node else f'{src}:={dst}']
    return out


# --------------------------------------------------------------------------- launch
@dataclass(frozen=True)
class Argument:
    """One launch argument: name, default (text, as ``ros2 launch`` takes it), description
    and choices (None: free)."""

    name: str
    default: str
    description: str
    choices: tuple[str, ...] | None = None


def launch_arguments(uc: UseCase) -> list[Argument]:
    """The launch arguments of the use case's launch file, defaults from its parameter file."""
    out = [
        Argument('namespace', '', 'ROS namespace of this vessel ("" for none); its nodes use '
                 'the clock topic /<namespace>/clock, so vessels in other namespaces have '
                 'their own time'),
        Argument('vessel', default_vessel(uc), 'vessel or craft file in config/vessels/ (a '
                 + ('rudder/propeller craft' if uc.craft else 'DP vessel with thrusters')
                 + ')'),
    ]
    for la in uc.laws:
        choices = la.choices()
        default = default_of(uc, la.node, la.param, choices[0])
        out.append(Argument(la.arg, str(default), f'{la.node} {la.param}', choices))
    out += [
        Argument('real_time_factor', '1.0', 'simulated seconds per wall second (simulator)'),
        Argument('lockstep', 'false', 'the simulator waits each control period for the '
                 'command of that period', ('true', 'false')),
        Argument('params_file', str(uc.params_file), 'parameter file of the nodes (sections '
                 '/** and /**/<node>)'),
    ]
    return out


def check_arguments(uc: UseCase, values: dict[str, str]) -> str | None:
    """The reason the launch must not start (an unknown vessel, one of the wrong kind, a bad
    namespace, factor or parameter file), or None."""
    # lazy: the plant models (~0.2 s) only when a launch checks its arguments
    from marine_gnc.loops.plant import is_craft_vessel
    try:
        namespace_prefix(values.get('namespace', ''))
    except ValueError as exc:
        return str(exc)
    vessel = values.get('vessel', '')
    try:
        craft = is_craft_vessel(vessel)
    except ConfigError as exc:
        return f'vessel:={vessel}: {exc.reason}'
    if craft != uc.craft:
        kind = 'a rudder/propeller craft' if craft else 'a DP vessel with thrusters'
        other = [u.name for u in USE_CASES.values() if u.craft == craft]
        return (f'vessel:={vessel} is {kind}; {uc.name} needs '
                + ('a rudder/propeller craft' if uc.craft else 'a DP vessel with thrusters')
                + f' (use cases for {vessel}: {", ".join(other)})')
    try:
        rtf = float(values.get('real_time_factor', '1.0'))
    except ValueError:
        return f'real_time_factor:={values.get("real_time_factor")} is not a number'
    if not 0.01 <= rtf <= 10000.0:
        return f'real_time_factor:={rtf} outside [0.01, 10000]'
    try:
        read_params_file(values.get('params_file') or uc.params_file)
    except ConfigError as exc:
        return f'params_file: {exc}'
    return None


def node_parameters(uc: UseCase, node: str, values: dict[str, str]) -> dict:
    """The parameters the launch gives ``node`` by its name (they win over the file)."""
    out: dict = {'vessel': values['vessel']}
    if node == 'simulator':
        out['real_time_factor'] = float(values['real_time_factor'])
        out['lockstep'] = values['lockstep'] == 'true'
    else:
        out['use_sim_time'] = True
    for la in uc.laws:
        if la.node == node:
            out[la.param] = values[la.arg]
    return out


def exit_reason(node: str, returncode: int) -> str:
    """The launch's shutdown reason when a required node ends."""
    why = {2: 'a configuration error (its line above names the file or parameter)',
           0: 'it stopped'}.get(returncode, 'it failed')
    return f'{node} exited with code {returncode}: {why}; the launch stops all its nodes'


class LaunchRefused(RuntimeError):
    """Raised from a launch file's action: ``ros2 launch`` logs it at ERROR (``Caught
    exception in launch ...: <reason>``), stops every node and exits 1 (its ``Shutdown``
    action exits 0, whatever the reason)."""


def exit_actions(uc_name: str, node: str, returncode: int, first: bool,
                 shutting_down: bool) -> list[tuple[str, str]]:
    """What the launch does when a required node ends: [('log', text)], [('shutdown',
    reason)] or [('refuse', reason)] (raised as :class:`LaunchRefused`), in order.

    A node that fails (non-zero code) ends the launch non-zero, whenever it happens; a node
    that stops (code 0) of its own accord stops the launch, with one line; the others
    stopping after that, or on a Ctrl-C (``shutting_down``), say nothing more: one line per
    launch, not one per node.
    """
    reason = exit_reason(node, returncode)
    if returncode != 0:
        return [('refuse', f'[{uc_name}] {reason}')]
    if shutting_down or not first:
        return []
    return [('log', f'[{uc_name}] {reason}'), ('shutdown', reason)]


def generate_launch_description(name: str):
    """The ``LaunchDescription`` of use case ``name`` (``launch``/``launch_ros`` imported
    here, so this module imports without them).

    Every node is required: when one ends (a refused parameter, a vessel it cannot use) the
    launch shuts down with the reason instead of running on half a system, non-zero when
    the node failed (:func:`exit_actions`). The arguments are checked before any node
    starts (:func:`check_arguments`): a refusal is an ERROR and exit code 1
    (:class:`LaunchRefused`)."""
    # lazy: launch and launch_ros are ROS (they import rclpy); runs/ imports without them
    from launch import LaunchDescription
    from launch.actions import (DeclareLaunchArgument, LogInfo,  # lazy: ROS, as above
                                OpaqueFunction, RegisterEventHandler, Shutdown)
    from launch.event_handlers import OnProcessExit  # lazy: ROS, as above
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node  # lazy: ROS, as above

    uc = use_case(name)
    args = launch_arguments(uc)
    ended: list[str] = []      # the required nodes that have ended, in order

    def on_exit(node_name: str):
        def handler(event, context):
            ended.append(node_name)
            out = []
            for kind, text in exit_actions(uc.name, node_name, event.returncode,
                                           len(ended) == 1, context.is_shutdown):
                if kind == 'refuse':
                    raise LaunchRefused(text)
                out.append(LogInfo(msg=text) if kind == 'log' else Shutdown(reason=text))
            return out
        return handler

    def start(context):
        values = {a.name: LaunchConfiguration(a.name).perform(context) for a in args}
        reason = check_arguments(uc, values)
        if reason:
            raise LaunchRefused(f'[{uc.name}] not started: {reason}')
        ns = namespace_prefix(values['namespace'])
        actions = []
        for node_name in uc.nodes:
            remaps = [(CLOCK, clock_topic(ns))] if ns else []
            remaps += list(uc.remap.get(node_name, {}).items())
            node = Node(package='marine_gnc', executable=node_name, name=node_name,
                        namespace=ns or '/', output='screen', remappings=remaps,
                        parameters=[values['params_file'],
                                    node_parameters(uc, node_name, values)])
            actions += [node, RegisterEventHandler(OnProcessExit(
                target_action=node, on_exit=on_exit(node_name)))]
        return actions

    return LaunchDescription(
        [DeclareLaunchArgument(a.name, default_value=a.default, description=a.description,
                               choices=list(a.choices) if a.choices else None)
         for a in args] + [OpaqueFunction(function=start)])


def resolve_scenario_params(name: str) -> tuple[UseCase, Path]:
    """The use case named by a scenario's ``params`` key and its parameter file."""
    uc = use_case(name)
    path = uc.params_file
    if not path.is_file():
        raise ConfigError(path, 'params', 'the use case has no parameter file')
    return uc, path


__all__ = ['USE_CASES', 'UseCase', 'LawArgument', 'Argument', 'read_params_file', 'merged',
           'file_params', 'launch_arguments', 'check_arguments', 'ros_arguments',
           'clock_topic', 'namespace_prefix', 'generate_launch_description', 'LaunchRefused',
           'exit_actions', 'resolve_scenario_params']
