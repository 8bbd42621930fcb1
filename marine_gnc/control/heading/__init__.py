"""Heading and speed autopilots for rudder-steered craft (Handbook Sections 13.1.4,
13.2.3-13.2.4, 13.3.11, 13.4.1-13.4.3).

Pure numpy/scipy, no ROS. Every heading law is a :class:`HeadingLaw` with one interface::

    law = make_heading_law('pid', model, delta_max=math.radians(20))
    delta_c = law.update(psi, r, psi_d, r_d, r_d_dot, dt, v=0.0)

``update`` returns the rudder command (rad), always within ``+-delta_max`` and rate-limited
to ``delta_rate_max``. ``bumpless(delta_now)`` prepares a bumpless switch: the next
``update`` returns ``delta_now`` and the difference to the new law is absorbed by its
integral state (laws with integral action) or by an offset that decays with
``bumpless_time`` (laws without). Anti-windup: an integral state is frozen while the command
is saturated and integrating would drive it further into the limit.

Layout (one module per job; the arrows are the only imports inside the package):

- :mod:`.base`: :class:`HeadingModel`, the shared parameters (``MODEL_PARAMS``,
  ``LIMIT_PARAMS``), :class:`HeadingLaw` and the registry :data:`HEADING_LAWS`.
- one module per law family, each importing :mod:`.base` only and registering its class
  with ``@HEADING_LAWS.register``: :mod:`.pid`, :mod:`.lq`, :mod:`.fl`,
  :mod:`.backstepping`, :mod:`.sliding_mode` (``sliding_mode`` and
  ``sliding_mode_eigen``), :mod:`.los_backstepping`.
- :mod:`.registry`: imports the law modules in the order of the README table (the order of
  :data:`HEADING_LAWS`, the node's ``law`` choices) and defines :data:`LAWS` and
  :func:`make_heading_law`. No module of the package imports it back; this ``__init__``
  imports it first, so importing any module of the package registers every law, in order.
- :mod:`.speed`: the speed controllers :class:`SpeedPI` and
  :class:`SpeedFeedbackLinearization` (13.197)-(13.203).
- :mod:`.design`: the design context :class:`AutopilotDesign`, :func:`heading_model`,
  :func:`.design.fit_n3` and :func:`.design.craft_actuators`.

Adding a heading law: its module (the class with ``name``, ``GAINS``, ``PARAMS``,
``@HEADING_LAWS.register``) and one import line in :mod:`.registry`.

Elsewhere: the heading reference model :class:`marine_gnc.control.reference.AutopilotReference`
(13.210) with the package's other reference models, the in-process closed-loop run
:func:`marine_gnc.sim.autopilot.closed_loop`, the depth laws in
:mod:`marine_gnc.control.depth`.

Laws (registered in :data:`HEADING_LAWS`, a :class:`marine_gnc.core.params.Registry`; each
class declares its parameters as ``PARAMS`` and is built by ``from_params(design, values)``
from an :class:`AutopilotDesign`; :data:`LAWS` are those on a :class:`HeadingModel`):

- ``pid``: PID with reference feedforward on Nomoto's first-order model, pole placement.
- ``lq``: optimal autopilot; ``design='nomoto'`` gives Kp, Kd from a steering criterion
  (Koyama, Norrbin, Van Amerongen-Van Nauta Lemke) by (13.93)-(13.96);
  ``design='state_space'`` the LQ tracker on x = [v, r, psi] (13.97)-(13.105) via
  :func:`marine_gnc.control.lq.lqtracker`.
- ``feedback_linearization``: (13.204)-(13.209), optional integral action.
- ``backstepping``: (13.530)-(13.535) with nonlinear damping kappa_i |z_i|^n_i; integral
  action by integrator augmentation (13.333)-(13.350) or constant parameter adaptation
  (13.317)-(13.319).
- ``sliding_mode``: SISO sliding mode on the nonlinear Nomoto model (13.568)-(13.584),
  ``sat`` or ``tanh`` boundary layer.
- ``sliding_mode_eigen``: eigenvalue-decomposition sliding mode (13.585)-(13.612).
- ``los_backstepping``: Theorem 13.2 on thrust and rudder
  (:class:`.los_backstepping.HeadingLosBacksteppingLaw`, the
  :class:`marine_gnc.control.path_following.LosBackstepping` controller).

The model of the craft is a :class:`HeadingModel`: Nomoto's first-order nonlinear model
T r_dot + n3 r^3 + n1 r = K delta (13.573) (K may be negative: the laws then flip the rudder
sign) and, for the state-space laws, the linear sway-yaw model (13.99) with matrices A, b.
"""

# The names used outside the package (the autopilot loop, tests, benches, doc/api.md,
# doc/autopilot.md); everything else from its module.
from marine_gnc.control.heading.registry import (  # noqa: F401 (first: registers the laws)
    HEADING_LAWS, LAWS, HeadingLQLaw, make_heading_law)
from marine_gnc.control.heading.base import HeadingLaw, HeadingModel  # noqa: F401
from marine_gnc.control.heading.design import AutopilotDesign, heading_model  # noqa: F401
from marine_gnc.control.heading.lq import CRITERIA, steering_gains  # noqa: F401
from marine_gnc.control.heading.speed import SpeedFeedbackLinearization, SpeedPI  # noqa: F401
