# CyberShip II S-path of Fossen's Handbook Section 13.3.12 (Fossen et al. 2003a experiment):
# LOS guidance -> three first-order filters -> LOS backstepping (Theorem 13.2) -> thrust and
# rudder. Used by test/unit/test_los.py (in-process closed loop); every number from Section
# 13.3.12 unless marked.
name: cs2_spath
description: "CS2 S-path, 8 waypoints, u_d = 0.1 m/s, enclosure LOS, R = acceptance = L"
vessel: cybership2_nominal      # the controller model as plant; cybership2: identified hull
duration: 200.0                 # s (assumed: the 18 m path at 0.1 m/s plus the run-out)
speed: 0.1                      # u_d (m/s)
route:                          # [North, East] (m), wpt1 .. wpt8
  - [0.372, -0.181]
  - [-0.628, 1.320]
  - [0.372, 2.820]
  - [1.872, 3.320]
  - [6.872, -0.681]
  - [8.372, -0.181]
  - [9.372, 1.320]
  - [8.372, 2.820]
initial:
  eta: [-0.69, -1.25, 1.78]     # x (m), y (m), psi (rad)
  nu: [0.1, 0.0, 0.0]           # u (m/s), v (m/s), r (rad/s)
guidance:
  method: enclosure             # (13.536)
  enclosure_radius: 1.255       # one ship length
  lookahead: 1.255              # Delta for the lookahead/ILOS laws (assumed: one length)
  acceptance_radius: 1.255      # one ship length
  switching: circle
  approach_first: true          # first leg from the initial position to wpt1 (assumed)
reference:
  form: cascade                 # three first-order low-pass filters in cascade
  T: 1.0                        # s, each filter (assumed; not printed in the book)
controller:                     # Theorem 13.2, Section 13.3.12
  law: los_backstepping
  M: [[25.8, 0.0, 0.0], [0.0, 33.8, 1.0115], [0.0, 1.0115, 2.76]]
  N: [[2.0, 0.0, 0.0], [0.0, 7.0, 0.1], [0.0, 0.1, 0.5]]
  c: 0.75
  k1: 25.0
  k2: 10.0
  k3: 2.5
# Acceptance 2 of issue 5: a straight 40 m path (the MCLab tank length) with a 0.02 m/s
# current across it; integral LOS against plain LOS (assumed set-up: the book has no current
# experiment).
current_test:
  route: [[0.0, 0.0], [40.0, 0.0]]
  initial:
    eta: [0.0, 0.0, 0.0]
    nu: [0.1, 0.0, 0.0]
  current_speed: 0.02           # m/s, perpendicular to the path
  lookahead: 1.255              # Delta (m)
  acceptance_radius: 1.255
  ilos_sigma: 0.025             # m/s: critically damped ILOS error dynamics, sigma = U / 4
  dt: 0.1                       # s, control and integration step
  duration: 380.0
  steady_window: [250.0, 370.0]
