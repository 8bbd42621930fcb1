"""Helpers the tests share; a test imports them from here, never from another test module.

- :mod:`support.rosutil`: nodes as OS processes (``start_node``, ``stop``), a probe node on
  its own rclpy context (``Probe``), ``NodeHarness`` for a node built in the test process.
- :mod:`support.golden`: the golden runs (seeded lockstep loops across processes) and their
  comparison with the recordings in ``test/data/golden``; also a script
  (``python test/support/golden.py record|check [NAME ...]``).
- :mod:`support.lockstep_runs`: seeded lockstep loops and the ground truth they give.
- :mod:`support.restart`: a simulator restart in the dp_demo loop in one process.
- :mod:`support.dp_loop`: the ``dp_controller`` loop core at its defaults, a settled pid loop.
- :mod:`support.ideal_plant`: the supply vessel behind an ideal allocation with a thrust lag.
- :mod:`support.fault_harness`: the dp_demo loop in one process with fault hooks.
- :mod:`support.executables`: setup.py's executables and which are command-line tools.
- ``rate_publisher.py``: a publisher process started by path (``python .../rate_publisher.py``).

``test/`` is on ``sys.path`` (``test/conftest.py``), so ``import support`` works from every
folder of the suite.
"""
