"""Shared pytest fixtures: a private ROS domain per test process, and the repo's Python."""

import fcntl
import os
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
REPO = TESTS.parent
_LOCK = None


def _claim_domain() -> int:
    """Claim a ROS_DOMAIN_ID no other test process on this machine holds (file lock)."""
    global _LOCK
    for dom in list(range(11, 100)) + list(range(1, 11)):
        f = open(f'/tmp/marine_gnc_domain_{dom}.lock', 'w')
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.close()
            continue
        _LOCK = f
        return dom
    raise RuntimeError('no free ROS_DOMAIN_ID in 1..99')


DOMAIN_ID = _claim_domain()
os.environ['ROS_DOMAIN_ID'] = str(DOMAIN_ID)
# one BLAS thread, as the runners and the nodes (marine_gnc.nodes.entry) use: the in-process
# runs here round as the node processes they are compared with bitwise (set before numpy loads)
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ['PYTHONPATH'] = str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', '')
for _path in (REPO, TESTS):     # marine_gnc, and the shared helpers as ``support``
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))


@pytest.fixture(scope='session')
def domain_id() -> int:
    """The ROS_DOMAIN_ID this test process owns (also set in os.environ)."""
    return DOMAIN_ID


#: Modules marked slow as a whole: closed loops across processes, golden runs, colcon, bags
#: recorded by the scenario runner, the fault suite (``make check`` leaves them out).
SLOW_MODULES = {
    'test_golden.py', 'test_closed_loop_dp.py', 'test_lockstep_repeatable.py',
    'test_node_faults.py', 'test_dp_faults.py', 'test_package.py', 'test_bags.py',
    'test_rrd_node.py', 'test_los_node.py', 'test_autopilot_node.py', 'test_simulator_node.py',
    'test_craft_simulator.py', 'test_bad_input_processes.py', 'test_setpoint_cli.py',
    'test_passive_observer_node.py', 'test_dp_fl_stack.py', 'test_first_hour.py',
    'test_stack.py', 'test_use_cases.py', 'test_two_vessels.py', 'test_lockstep_load.py',
    'test_bounded_inputs.py', 'test_cli_startup.py', 'test_lockstep_start.py',
    'test_lockstep_vessels.py', 'test_signal_startup.py', 'test_hostile_processes.py',
}
#: Single in-process tests that take seconds (long closed loops)
SLOW_TESTS = (
    'test_passive_dp.py::test_wopc', 'test_passive_dp.py::test_separation_principle',
    'test_passive_dp.py::test_backstepping_tracks_square',
    'test_passive_dp.py::test_passive_and_kalman', 'test_passive_dp.py::test_wave_motion',
    'test_rrd.py::test_fins_and_rudder', 'test_rrd.py::test_fin_only',
    'test_rrd.py::test_course_keeping_in_waves_nonlinear',
    'test_core_models.py::test_damping_dissipates',
    'test_dp_control.py::test_bias_feedforward_pd', 'test_dp_control.py::test_saturated_step',
    'test_los.py::test_container_ship_route',
    'test_bag_recover.py::test_recorder_sigkilled_mid_run_loses_at_most_one_second',
    'test_bag_recover.py::test_recorder_on_a_full_disk',
    'test_analyze_player.py::test_bag_player_exits_1_when',
    'test_analyze_player.py::test_bag_player_started_after_a_subscriber',
    'test_cdr_padding.py::test_composed_and_separate_runner_bags',
    'test_dp_wohc.py::test_dp_demo',
    'test_dp_fl_body.py::test_velocity_setpoint_across_processes',
)


#: Modules that run nodes as OS processes outside lockstep (free-running sim time paced on the
#: wall clock, nodes such as los_guidance that the lockstep does not wait for, process start
#: and stop, SIGINT): marked ``paced``, ``make test`` runs them two modules at a time after
#: the first lane; their bounds are in simulated time or counts, with margins that hold with
#: one other such module on the second core (measured: the lane passes at -n 2). The first
#: lane runs the rest three modules at a time (pytest-xdist, ``--dist loadscope``): the
#: in-process tests and the seeded lockstep runs across processes (closed_loop_dp, golden,
#: lockstep_repeatable, stack, two_vessels, simulator_restart), whose results do not depend
#: on the load (issue 14: bitwise equal with both cores saturated); each worker claims its
#: own ROS_DOMAIN_ID above. A new module that starts nodes outside lockstep belongs here.
PACED_MODULES = {
    'test_allocation_node.py', 'test_analyze_player.py', 'test_autopilot_node.py',
    'test_bad_input_processes.py', 'test_bag_recover.py', 'test_bags.py',
    'test_bounded_inputs.py', 'test_craft_simulator.py', 'test_dp_controller_node.py',
    'test_dp_fl_body.py', 'test_first_hour.py', 'test_kalman_node.py',
    'test_lockstep_load.py', 'test_lockstep_start.py', 'test_lockstep_vessels.py',
    'test_los_node.py',
    'test_node_faults.py', 'test_package.py', 'test_passive_observer_node.py',
    'test_rrd_node.py', 'test_setpoint_cli.py', 'test_signal_startup.py',
    'test_simulator_node.py',
    'test_time_jump_nodes.py', 'test_use_cases.py', 'test_visualization.py',
    'test_hostile_processes.py',
}
#: Of those, the modules whose figures are wall-clock latencies and gaps (the IMU flood's
#: p99, a kill reported within 2 s, /clock gaps while the real-time factor changes, SIGINT
#: within 1 s) or that load both cores themselves (the CPU-hog pairs): marked ``alone``
#: too, run one at a time last, on an otherwise idle machine.
ALONE_MODULES = {'test_bounded_inputs.py', 'test_lockstep_load.py'}


def pytest_collection_modifyitems(config, items):
    """Mark the slow tests (``-m 'not slow'``: the fast inner loop of ``make check``) and the
    paced and alone ones (``-m paced``: nodes outside lockstep; ``-m alone``: wall-clock
    figures, run one at a time)."""
    for item in items:
        path = item.nodeid.split('::')[0]
        name = '/'.join(path.split('/')[-1:]) + '::' + item.nodeid.split('::', 1)[-1]
        if Path(path).name in SLOW_MODULES or name.startswith(SLOW_TESTS):
            item.add_marker(pytest.mark.slow)
        if Path(path).name in PACED_MODULES:
            item.add_marker(pytest.mark.paced)
        if Path(path).name in ALONE_MODULES:
            item.add_marker(pytest.mark.alone)
