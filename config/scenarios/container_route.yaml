# Full-scale transit of the Son & Nomoto container ship (L = 175 m, config/vessels/
# container_ship.yaml) along a route of four waypoints in a 0.5 m/s current setting East:
# LOS or integral LOS -> third-order heading reference -> the `pid` heading autopilot of
# issue 3 (Nomoto model identified at 7 m/s) and a speed PI on the shaft. Used by
# test/unit/test_los.py (acceptance 3 of issue 5). All numbers are assumptions of this scenario.
name: container_route
description: "Container ship, 4 waypoints (about 23 km), 0.5 m/s current, LOS/ILOS + pid"
vessel: container_ship
speed: 7.0                      # m/s (service speed 7.3 m/s)
dt: 1.0                         # s, control and integration step
duration: 4200.0                # s, upper bound
run_out: 1000.0                 # m past the last waypoint, then stop
settle: 300.0                   # s after entering a leg before its "settled" RMS
current_ned: [0.0, 0.5]         # m/s [North, East]: the water moves East
initial:
  eta: [0.0, 0.0, 0.0]          # North (m), East (m), heading (rad)
route:                          # [North, East] (m)
  - [6000.0, 0.0]
  - [9000.0, 4000.0]
  - [9000.0, 10000.0]
  - [14000.0, 13000.0]
guidance:
  lookahead: 525.0              # Delta = 3 L
  acceptance_radius: 350.0      # 2 L
  switching: both               # circle of acceptance or past the waypoint's normal
  ilos_sigma: 1.75              # m/s, sigma = U / 4 (critically damped ILOS error dynamics)
reference:
  wn: 0.1                       # rad/s, third-order model (13.210), zeta = 1
autopilot:
  law: pid
  wn: 0.1                       # rad/s, pole placement on Nomoto's first-order model
  delta_max_deg: 20.0           # rudder limit of the container ship
  delta_rate_max_deg: 20.0      # deg/s
  speed_kp: 1.0                 # (rad/s) per (m/s)
  speed_ki: 0.01
