"""Shared pytest fixtures: a private ROS domain per test process, and the repo's Python.

The markers (``slow``, ``paced``, ``alone``, ``repro``; declared in setup.cfg) are set in the
test files themselves: ``pytestmark`` for a whole module, ``@pytest.mark.slow`` on a single
long test. doc/tests.md says what each marker means and how ``make test`` runs them."""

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
for _path in (TESTS, REPO):     # the shared helpers as ``support``, and marine_gnc first
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))


@pytest.fixture(scope='session')
def domain_id() -> int:
    """The ROS_DOMAIN_ID this test process owns (also set in os.environ)."""
    return DOMAIN_ID
