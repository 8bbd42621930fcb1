"""The executables' entry points: SIGINT or SIGTERM during start-up ends a node quietly.

Every console script (``setup.py``: ``<name> = marine_gnc.nodes.entry:<name>``) imports
this module first, and its first statement below installs a handler of SIGINT and SIGTERM
before anything heavy is imported (numpy, scipy, rclpy, the DDS libraries: about 1-2 s of
start-up on a loaded machine). A signal then ends the process at once with
:data:`STOPPED_EXIT` and no traceback (a ``KeyboardInterrupt`` raised inside an import used
to print one from every node still starting, about 170 lines for a launch, and exit -2:
``process has died``). For a node, :func:`marine_gnc.nodes.common.init_process` replaces the
handler with the one that requests a clean stop of the running node, which ends with the
same code; a command-line tool gets Python's default handlers back before its ``main`` runs.
``python -m marine_gnc.nodes.<node>`` is guarded the same way (``marine_gnc/nodes/
__init__.py``).
"""

import os
import signal
import sys

#: exit code of a node stopped by SIGINT/SIGTERM, whenever the signal came: a stop asked
#: for is a clean stop (``ros2 launch``: "process has finished cleanly")
STOPPED_EXIT = 0


def _flush() -> None:
    for f in (sys.stdout, sys.stderr):
        try:
            f.flush()
        except (OSError, ValueError):
            pass


def _stop_now(signum, frame) -> None:
    """Signal handler during start-up: flush what was printed and end the process."""
    _flush()
    os._exit(STOPPED_EXIT)


def guard() -> None:
    """Install the start-up handler of SIGINT and SIGTERM (:func:`_stop_now`)."""
    signal.signal(signal.SIGINT, _stop_now)
    signal.signal(signal.SIGTERM, _stop_now)


guard()

#: One BLAS / OpenMP thread in every node (unless set otherwise), read by OpenBLAS when numpy
#: loads: the runners use one (marine_gnc.runs.cluster.single_blas_thread), and a bag they
#: recorded, replayed into a node, then gives the recorded estimates to the last bit (the
#: thread count changes the rounding); the matrices of the loops are 3 x 3 to 15 x 15, where
#: a thread pool only costs.
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')

import importlib  # noqa: E402 - after the handler, on purpose

from marine_gnc.nodes import NODE_EXECUTABLES as NODES  # noqa: E402 - already imported

#: every executable of setup.py (``lib/marine_gnc/<name>``)
EXECUTABLES = NODES | {'analyze', 'bag_recover', 'scenario', 'setpoint', 'campaign',
                       'capability', 'capability_l3'}


def run(name: str) -> int:
    """Import ``marine_gnc.nodes.<name>`` (a signal meanwhile: :func:`_stop_now`) and run
    its ``main``; a command-line tool first gets Python's default signal handlers back.

    A node's process ends as soon as its ``main`` has shut it down cleanly, without the
    interpreter's teardown (0.3-0.5 s): Python puts the default SIGINT action back during
    it, so the second SIGINT of a Ctrl-C under ``ros2 launch`` (the terminal's to the whole
    group, then the launch's to each node it still sees) killed the node there, exit -2:
    "process has died".
    """
    module = importlib.import_module(f'marine_gnc.nodes.{name}')
    if name not in NODES:
        signal.signal(signal.SIGINT, signal.default_int_handler)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        return module.main()
    code = module.main()
    import logging  # lazy: only a node's exit needs it; entry loads nothing it can avoid
    logging.shutdown()
    _flush()
    os._exit(code if isinstance(code, int) else 1)


def __getattr__(name: str):
    """``entry.<executable>``: the console script's function (``sys.exit(<name>())``)."""
    if name in EXECUTABLES:
        return lambda: run(name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
