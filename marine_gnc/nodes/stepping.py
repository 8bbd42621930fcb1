"""The executor interface of the simulator's stepping loop.

The stepping loop (:meth:`marine_gnc.nodes.simulator.Simulator.loop_forever`) drives the
executor itself, running its callbacks whenever it waits. What it needs of an executor is
:class:`StepExecutor`: ``spin_once``, whether deliveries are queued in this process
(:meth:`~StepExecutor.pending`) and whether nothing can still come
(:meth:`~StepExecutor.settled`). A stack's :class:`~marine_gnc.nodes.stack.IntraProcess`
implements it; an rclpy executor (``EventsExecutor``, ``SingleThreadedExecutor``) is wrapped
in :class:`PlainExecutor` (nothing queued, never settled: a process whose messages go
through DDS answers the lockstep waves instead) by :func:`step_executor`.
"""

from __future__ import annotations

import time
from typing import Callable

__all__ = ['PlainExecutor', 'spin_until', 'step_executor', 'StepExecutor']


class StepExecutor:
    """What the stepping loop needs of an executor (see the module docstring)."""

    #: queued deliveries run at most per :meth:`spin_step` before the loop looks again
    CHAIN = 64
    #: executor events taken without waiting before the queue is drained (:meth:`drain`)
    DRAIN = 4

    def spin_once(self, timeout_sec: float | None = None) -> None:
        """Run one callback, waiting up to ``timeout_sec`` for one."""
        raise NotImplementedError

    def pending(self) -> bool:
        """Are deliveries queued in this process (run without waiting)?"""
        return False

    def settled(self) -> bool:
        """True when nothing a node of this process waits for can still come."""
        return False

    def spin_step(self, timeout: float) -> None:
        """One executor event (queued deliveries: all of a chain at once)."""
        if self.pending():
            for _ in range(self.CHAIN):
                if not self.pending():
                    break
                self.spin_once(timeout_sec=0.0)
            return
        self.spin_once(timeout_sec=timeout)

    def drain(self) -> None:
        """Run the callbacks that are ready now (commands, parameter changes) without
        waiting: the loop is behind its pacing, or runs unpaced."""
        for _ in range(self.DRAIN):
            self.spin_once(timeout_sec=0.0)
        while self.pending():       # a stack's queued deliveries, all
            self.spin_once(timeout_sec=0.0)


class PlainExecutor(StepExecutor):
    """An rclpy executor as a :class:`StepExecutor`: nothing queued, never settled."""

    def __init__(self, executor):
        self.executor = executor

    def spin_once(self, timeout_sec: float | None = None) -> None:
        self.executor.spin_once(timeout_sec=timeout_sec)


def step_executor(executor) -> StepExecutor:
    """``executor`` as a :class:`StepExecutor` (wrapped unless it is one)."""
    return executor if isinstance(executor, StepExecutor) else PlainExecutor(executor)


#: a stop request is seen within this many wall seconds of every wait
STOP_POLL = 0.1


def spin_until(executor: StepExecutor, running: Callable[[], bool], deadline: float,
               done: Callable[[], bool] | None = None) -> bool:
    """Run the executor's callbacks until ``done()`` holds (True) or the monotonic
    ``deadline`` passes or ``running()`` is False (False; ``done`` None: run out the time).

    Every wait of the stepping loop runs the executor: whatever the simulator waits for
    (the period's command, the pacing deadline, an un-pause) comes through callbacks it
    runs itself, so the loop also closes when the other nodes share this thread's executor.
    A stop request is seen within :data:`STOP_POLL` s.
    """
    while True:
        if done is not None and done():
            return True
        if not running():
            return False
        left = deadline - time.monotonic()
        if left <= 0.0:
            return False
        executor.spin_step(min(left, STOP_POLL))
