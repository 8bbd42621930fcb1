"""The process of a node executable: rclpy's start and end, signals, executor, ``--help``.

:func:`run` (one node) and :func:`serve` (several, one process) start rclpy with SIGINT and
SIGTERM only *requesting* a stop (:data:`STOP`, :func:`init_process`), build the nodes (a
parameter refused at start-up is one line naming it and its file, exit code 2), spin them on
:func:`make_executor`'s executor and shut down in order: executor, nodes in reverse, rclpy.
:func:`exit_now` ends the process without the interpreter's slow teardown.
"""

from __future__ import annotations

import difflib
import logging
import os
import re
import signal
import sys
import tempfile
import threading
from typing import Any, Callable

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
import yaml

from marine_gnc.core.config import ConfigError
from marine_gnc.nodes.gnc_node import allowed_text, BUILDING, SHELL_SPECS
from marine_gnc.core.params import format_value, parameter_source


# --------------------------------------------------------------------------- overrides
def closest_name(name: str, names) -> str | None:
    """The declared name closest to ``name`` (a typo), or None."""
    best = difflib.get_close_matches(name, list(names), n=1, cutoff=0.0)
    return best[0] if best else None


def override_names(argv: list[str], node_name: str) -> list[tuple[str, str]]:
    """(name, where) of every parameter a single-node command line sets for ``node_name``:
    its ``-p`` names and the names of the params files' sections that name this node
    (``node``, ``/node``, ``/**/node``; the ``/**`` sections are shared with every node and
    not checked)."""
    out = [(n, '-p') for n in ros_overrides(argv)]
    for a, b in zip(argv, argv[1:]):
        if a != '--params-file':
            continue
        try:
            with open(b) as f:
                doc = yaml.safe_load(f)
        except (OSError, yaml.YAMLError):
            continue
        for key, sec in (doc or {}).items() if isinstance(doc, dict) else ():
            if str(key).strip('/').split('/')[-1] != node_name or str(key) == '/**':
                continue
            params = (sec or {}).get('ros__parameters') if isinstance(sec, dict) else None
            out += [(str(n), b) for n in (params or {})]
    return out


def check_overrides(node: Node, argv: list[str]) -> None:
    """Refuse (ConfigError: one line, exit 2) an override for a name the node does not
    declare, naming the closest declared one."""
    declared = set(node._parameters)
    for name, where in override_names(argv, node.get_name()):
        if name not in declared:
            near = closest_name(name, declared - {'start_type_description_service'})
            raise ConfigError('<parameters>', name, f'{node.get_name()} declares no parameter '
                              f'{name!r} (given in {where})' + (
                                  f'; did you mean {near!r}?' if near else ''))


def shutdown_quietly() -> None:
    """rclpy.try_shutdown(), tolerating a context that is already shut down."""
    try:
        rclpy.try_shutdown()
    except RuntimeError:
        if rclpy.ok():
            raise


#: Set by SIGINT/SIGTERM in a process started through :func:`init_process`.
STOP = threading.Event()
#: The command line of :func:`init_process`: a refused start-up parameter names the file that
#: gave it (:func:`with_source`, with :data:`marine_gnc.nodes.gnc_node.BUILDING`).
_ARGS: list[str] = []


def _request_stop(signum, frame) -> None:
    STOP.set()


def init_process(args: list[str] | None = None) -> None:
    """rclpy.init for a node executable, with SIGINT/SIGTERM only *requesting* a stop.

    rclpy's own handler shuts the context down from the signal, under whatever callback is
    running (a publish then raises, a take fails); the process may then exit 1. Here the
    signal only sets :data:`STOP`; the main thread leaves its loop, destroys the node and
    shuts rclpy down itself, in that order. (Until here, a signal ended the process at once:
    :mod:`marine_gnc.nodes.entry`, installed before the imports.)

    Raises
    ------
    ConfigError
        rcl refused the command line (a ``--params-file`` that cannot be read or parsed,
        a malformed ``-p``): one line naming the argument.
    """
    # rcl logs its own line ("Failed to parse global arguments") before it raises; the
    # ConfigError below says it all on one line, so rcl's stderr is held back meanwhile
    with tempfile.TemporaryFile() as held:
        fd = os.dup(2)
        os.dup2(held.fileno(), 2)
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
            error = None
        except RuntimeError as exc:     # rclpy's RCLError
            error = exc
        finally:
            os.dup2(fd, 2)
            os.close(fd)
        if error is None:
            held.seek(0)
            text = held.read()
            if text:                    # anything else rcl said goes out as it was
                os.write(2, text)
    if error is not None:
        raise ConfigError('<command line>', *rcl_argument_error(str(error))) from None
    _ARGS[:] = list(sys.argv if args is None else args)
    STOP.clear()
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)


def rcl_argument_error(text: str) -> tuple[str, str]:
    """(argument, reason) of rcl's refusal of a command line, without its source
    locations (``, at /project/src/...``)."""
    text = ' '.join(text.split())
    m = re.search(r"Couldn't parse params file: '--params-file (.*?)'\. Error: (.*)", text)
    if m:
        reason = re.sub(r',? at [^ ,]+:\d+', '', m.group(2)).strip()
        return '--params-file', f'{m.group(1)}: {reason} (allowed: a readable YAML file ' \
                                f'with <node>: {{ros__parameters: {{name: value}}}} sections)'
    reason = re.sub(r',? at [^ ,]+:\d+', '', text.split('failed to initialize rcl: ')[-1])
    return '--ros-args', reason.strip()


def with_source(exc: ConfigError) -> ConfigError:
    """A node's refusal of a start-up parameter (``<parameters>``) with the file (or
    ``-p``) of the command line that gave the value in its place
    (:func:`marine_gnc.core.params.parameter_source`); ``exc`` itself when that is not known."""
    if exc.file != '<parameters>' or not BUILDING[0]:
        return exc
    source = parameter_source(_ARGS, BUILDING[0], exc.key)
    return ConfigError(source, exc.key, exc.reason) if source else exc


def exit_now(code: int) -> None:
    """End the process with ``code`` after a clean shutdown (node destroyed, rclpy shut
    down), without the interpreter's finalization: tearing down numpy, scipy and the DDS
    libraries took 0.3-0.5 s more, and a simulator must end within 1 s of SIGINT."""
    logging.shutdown()
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


def running(context=None) -> bool:
    """True until a stop is requested or the context is shut down."""
    return not STOP.is_set() and rclpy.ok(context=context)


def make_executor(context=None):
    """The executor of a node process: rclpy's C++ ``EventsExecutor`` where it exists.

    The Python ``SingleThreadedExecutor`` rebuilds its wait set on every wake-up (about
    0.6 ms per message here, most of a lockstep period); the events executor dispatches from
    C++. ``MARINE_GNC_EXECUTOR=single`` selects the Python executor.
    """
    if os.environ.get('MARINE_GNC_EXECUTOR', 'events') != 'single':
        try:
            # here, not at the top: an rclpy without the experimental executor still runs
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except ImportError:
            pass
    return SingleThreadedExecutor(context=context)


def build_node(node_factory: Callable[[], Node]) -> Node:
    """``node_factory()``, a parameter rclpy refuses at start-up (a value out of its
    range, of the wrong type, refused by a validator) raised as a :class:`ConfigError`,
    so that the executable prints one line naming it and exits 2 instead of a traceback."""
    try:
        return node_factory()
    except ParameterException as exc:
        # rclpy's text is '<what>: <parameter name(s)>'
        text, _, name = ' '.join(str(exc).split()).rpartition(': ')
        raise ConfigError('<parameters>', name, text or name) from exc


def ros_overrides(argv: list[str]) -> dict[str, Any]:
    """The ``-p name:=value`` pairs of a command line (values as YAML), for ``--help``."""
    out: dict[str, Any] = {}
    for a, b in zip(argv, argv[1:]):
        if a in ('-p', '--param') and ':=' in b:
            name, _, text = b.partition(':=')
            try:
                out[name] = yaml.safe_load(text)
            except yaml.YAMLError:
                out[name] = text
    return out


def wants_help(argv: list[str] | None) -> bool:
    """True when the command line (ROS arguments removed) asks for ``-h``/``--help``."""
    argv = list(sys.argv if argv is None else argv)
    try:
        rest = rclpy.utilities.remove_ros_args(argv)[1:]
    except RuntimeError:        # rcl refuses the ROS arguments: init_process says why
        rest = argv[1:argv.index('--ros-args')] if '--ros-args' in argv else argv[1:]
    return any(a in ('-h', '--help') for a in rest)


def help_text(prog: str, doc: str, specs: list | tuple, note: str = '') -> str:
    """``--help`` of a node executable: what it does (the module docstring's first
    paragraph) and its parameters from their ParamSpecs (default, unit, range, meaning)."""
    summary = ' '.join((doc or '').strip().split('\n\n')[0].split())
    lines = [summary, '',
             f'usage: ros2 run marine_gnc {prog} [--ros-args [-p NAME:=VALUE ...] '
             f'[--params-file FILE]]', '',
             f'parameters{f" ({note})" if note else ""}:']
    width = max([len(s.name) for s in specs] + [4])
    for s in specs:
        rng = allowed_text(s.default, s.lo, s.hi, s.choices)
        unit = f' {s.unit}' if s.unit else ''
        ro = ', read-only' if s.read_only else ''
        value = format_value(s.default).strip('`')
        lines.append(f'  {s.name:<{width}}  {value}{unit}  ({rng}{ro})')
        lines.append(f'  {"":<{width}}  {s.description}')
    lines += ['', 'A value refused at start-up ends the node with one line naming it '
              '(exit code 2).']
    return '\n'.join(lines)


def spin_plainly(nodes: list, executor) -> None:
    """Add ``nodes`` to ``executor`` and spin it until a stop is requested."""
    for node in nodes:
        executor.add_node(node)
    # spin_once with a timeout: the Python signal handler runs between calls
    while running():
        executor.spin_once(timeout_sec=0.1)


def serve(node_factories: list, args: list[str] | None = None,
          spin: Callable[[list, Any], None] = spin_plainly,
          executor_factory: Callable[[], Any] = make_executor) -> int:
    """Init rclpy, build the nodes, ``spin(nodes, executor)`` until SIGINT/SIGTERM and shut
    down cleanly (executor, nodes in reverse order, rclpy); return the exit code.

    A configuration error (bad YAML, bad parameter, a params file that cannot be read) is
    printed on one line with file and key and gives exit code 2.
    """
    nodes: list = []
    executor = None
    code = 0
    try:
        init_process(args)
        for factory in node_factories:
            if STOP.is_set():       # SIGINT/SIGTERM while the nodes are built: no more
                break
            nodes.append(build_node(factory))
        if not STOP.is_set():
            if len(nodes) == 1:     # one node per process: every override is its own
                check_overrides(nodes[0], list(sys.argv if args is None else args))
            executor = executor_factory()
            spin(nodes, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ConfigError as exc:
        print(f'configuration error: {with_source(exc)}', file=sys.stderr)
        code = 2
    finally:
        STOP.set()      # a node's own thread (a playback) ends too
        if executor is not None:
            executor.shutdown(timeout_sec=5.0)
        for node in reversed(nodes):
            node.destroy_node()
        shutdown_quietly()
    # a node that stopped on an error of its own (a full disk, a damaged bag) sets exit_code
    return code or max((getattr(n, 'exit_code', 0) or 0 for n in nodes), default=0)


def fixed_parameters(specs) -> Callable[[dict], tuple[list, str]]:
    """The ``parameters`` function of a node whose specs do not depend on its ``-p`` values
    (for :func:`run`'s ``--help`` and ``stack.node_parameters``)."""
    return lambda over: (list(specs), '')


def run(node_factory: Callable[[], Node], args: list[str] | None = None,
        parameters: Callable[[dict], tuple[list, str]] | None = None,
        doc: str = '', prog: str = '',
        spin: Callable[[list, Any], None] = spin_plainly) -> int:
    """Run one node until SIGINT/SIGTERM (:func:`serve`); return the exit code.

    ``--help`` prints ``doc``'s summary and the parameters ``parameters(overrides)`` gives
    ((specs, note); overrides: the ``-p`` values, e.g. the vessel) and exits 0 without
    starting a node.
    """
    argv = list(sys.argv if args is None else args)
    if wants_help(argv):
        try:
            specs, note = parameters(ros_overrides(argv)) if parameters else ([], '')
        except ValueError as exc:
            print(f'configuration error: {exc}', file=sys.stderr)
            return 2
        names = {s.name for s in specs}
        specs = list(specs) + [s for s in SHELL_SPECS if s.name not in names]
        print(help_text(prog or os.path.basename(argv[0]).removesuffix('.py'), doc, specs,
                        note))
        return 0
    return serve([node_factory], args, spin)
