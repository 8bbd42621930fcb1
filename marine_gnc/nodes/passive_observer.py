"""``passive_observer``: nonlinear passive DP observer (Fossen (2011) §11.4.1).

A thin ROS shell (the ``passive`` configuration of the observer shell) with exactly the
topics, QoS, stamp handling and refusal behaviour of ``kalman_observer``, so that either
observer runs in front of the same controllers:

Subscribes ``gnss/fix`` (best effort), ``imu/data`` (best effort), ``allocation/achieved_tau``
and ``control/tau`` (reliable); publishes ``state/odom``, ``state/bias``, ``state/wave_motion``
(reliable, depth 10) and ``/diagnostics``; service ``~/reset``. See
:mod:`marine_gnc.nodes.kalman_observer` for the time line (fixes applied in stamp order at the
next IMU tick, late fixes moved by the estimated velocity up to ``gnss_max_latency``,
``sync_tau``, ``tau_source``): both nodes are the one observer shell around
:class:`marine_gnc.loops.observer.ObserverLoop`; this one runs its ``passive`` estimator
(:class:`marine_gnc.estimation.passive.PassiveObserver`).

What differs: the estimator has no covariance, so the Odometry covariances are nominal (the
measurement noise, ``position_std``/``heading_std``) and outliers are refused by an innovation
gate in metres/radians (``position_gate``, ``heading_gate``) instead of a chi-square gate; a
measurement is injected for at most ``position_hold``/``heading_hold`` seconds (dead reckoning
on the model after that).

Parameters: ``vessel``, ``wave_period`` (Tp, s), ``wave_damping`` (lambda),
``notch_damping`` (zeta_n > lambda), ``cutoff_ratio`` (omega_c / omega_0 > 1), ``k4``
(velocity injection per unit mass, 1/s^2), ``k3_ratio`` (K3/K4, 1/s; 1/T_b << K3/K4 <
omega_0), ``bias_time_constant`` (0 = integral bias), ``position_gate``, ``heading_gate``,
``max_consecutive_rejections``, ``position_hold``, ``heading_hold``, ``dead_reckoning_after``,
``position_std``, ``heading_std``, and as ``kalman_observer``: ``frozen_heading_after``,
``gnss_max_latency``,
``sync_tau``, ``tau_source``, ``tau_timeout``, ``imu_timeout``, ``datum_lat``, ``datum_lon``.
"""


from __future__ import annotations

from marine_gnc.nodes import common as c
from marine_gnc.nodes.kalman_observer import KalmanObserver, parameters as _parameters


class PassiveObserverNode(KalmanObserver):
    """The passive observer node; see the module docstring.

    KalmanObserver's shell with the ``passive`` estimator of the observer registry: only the
    estimator name and the node name differ.
    """

    ESTIMATOR = 'passive'

    def __init__(self, **kwargs):
        super().__init__('passive_observer', **kwargs)


def parameters(over: dict) -> tuple[list, str]:
    """The passive observer's parameters for ``--help``."""
    return _parameters(over, PassiveObserverNode.ESTIMATOR)


def main(args=None) -> int:
    """Entry point of ``ros2 run marine_gnc passive_observer``."""
    return c.run(lambda: PassiveObserverNode(), args, parameters, __doc__, 'passive_observer')


if __name__ == '__main__':
    raise SystemExit(main())
