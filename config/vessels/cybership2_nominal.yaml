# CyberShip II (CS2), NTNU Marine Cybernetics Laboratory: a 1:70 model of an offshore supply
# vessel, L = 1.255 m. 3-DOF nonlinear manoeuvring model of Skjetne, Smogeli & Fossen (2004)
# with the thrust and rudder inputs of the Handbook's (13.539):
#     M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r = [(1 - t) T, Y_delta delta, N_delta delta]
#
# Sources
#   [S04] R. Skjetne, O. N. Smogeli, T. I. Fossen (2004), "A nonlinear ship manoeuvering model:
#         Identification and adaptive control with experiments for a model ship", Modeling,
#         Identification and Control 25(1):3-27, doi:10.4173/mic.2004.1.1.
#         Table 1 (rigid body and added mass), Table 2 (surge and sway damping), Table 4
#         (yaw-related damping), rudder lift and actuator positions (Section 3, actuator model).
#   [H]   Fossen, Handbook of Marine Craft Hydrodynamics and Motion Control, Section 13.3.12
#         (L = 1.255 m, maximum surge force about 2.0 N, controller model M and N(nu)).
#   assumed: not in the sources; the reason is given next to the value.
# Units: SI, radians. Body frame FRD (x forward, y starboard, z down), origin at the CO.
name: cybership2_nominal
description: "CyberShip II, nominal hull: the controller model M, N of Section 13.3.12"
model: marine_gnc.models.cybership2:CyberShip2
# Nominal hull: M nu_r_dot + N nu_r = tau with the constant controller model of the CS2
# experiment printed in [H] Section 13.3.12 (N includes the Coriolis terms). Mass data,
# damping and added mass below are kept for reference only (not used with hull: nominal);
# rudder and propulsion are those of cybership2.yaml.
hull: nominal
nominal:
  M: [[25.8, 0.0, 0.0], [0.0, 33.8, 1.0115], [0.0, 1.0115, 2.76]]   # [H] 13.3.12
  N: [[2.0, 0.0, 0.0], [0.0, 7.0, 0.1], [0.0, 0.1, 0.5]]            # [H] 13.3.12
main:
  L: 1.255            # length (m) [S04], [H]
  B: 0.29             # beam (m) [S04]
  m: 23.8             # mass (kg) [S04 Table 1]
  I_z: 1.76           # yaw moment of inertia about the CO (kg m^2) [S04 Table 1]
  x_g: 0.046          # CG ahead of the CO (m) [S04 Table 1]
added_mass:           # [S04 Table 1]
  X_udot: -2.0
  Y_vdot: -10.0
  Y_rdot: 0.0
  N_vdot: 0.0
  N_rdot: -1.0
damping:              # D(nu_r) = -diag-terms below, [S04 Tables 2 and 4]
  X_u: -0.72253
  X_uu: -1.32742      # X_|u|u
  X_uuu: -5.86643
  Y_v: -0.88965
  Y_vv: -36.47287     # Y_|v|v
  Y_rv: -0.805        # Y_|r|v
  Y_r: -7.250
  Y_vr: -0.845        # Y_|v|r
  Y_rr: -3.450        # Y_|r|r
  N_v: 0.03130
  N_vv: 3.95645       # N_|v|v
  N_rv: 0.130         # N_|r|v
  N_r: -1.900
  N_vr: 0.080         # N_|v|r
  N_rr: -0.750        # N_|r|r
rudder:
  # Two rudders behind the main propellers. [S04] models the lift of each as
  # L = L_delta delta |u_rud| u_rud (plus a |delta| delta term); (13.539) needs constant
  # coefficients, so the lift is linearized at a design inflow speed u_rud0:
  #   Y_delta = -n L_delta u_rud0^2   (positive delta pushes the stern to port)
  #   N_delta = x_R Y_delta           (x_R < 0: positive delta turns to starboard, r > 0)
  count: 2
  L_delta: 6.43306    # lift coefficient per rudder, N / (rad (m/s)^2) [S04, L_delta^+]
  x_R: -0.549         # rudder position behind the CO (m) [S04]
  u_rud0: 0.3         # rudder inflow speed (m/s), assumed: 0.1 m/s hull speed plus the
                      # propeller slipstream at transit thrust (about 3 u, [S04] slipstream)
  max_angle: 0.6109   # rad (35 deg), assumed: usual rudder stop
  max_rate: 1.0       # rad/s, assumed: model-scale servo
  time_constant: 0.0  # s, servo moves at its rate limit
propulsion:
  thrust_deduction: 0.05  # t, assumed: typical for twin screws (no CS2 value published)
  max_thrust: 2.0         # N, total of both propellers [H: "maximum surge force about 2.0 N"]
  min_thrust: -1.0        # N, assumed: reversing gives about half the forward thrust
  max_rate: 4.0           # N/s, assumed
  time_constant: 0.1      # s, first-order shaft/thrust lag, assumed
# Defaults of the nodes for this craft (issue 15): what `vessel:=cybership2_nominal` alone
# gives (marine_gnc/loops/craft_defaults.py); explicit parameters override them. The values
# are those of the S-path experiment, config/scenarios/cs2_spath.yaml (and of the runs of
# test/nodes/test_los_node.py and the cs2_spath golden run, which give them explicitly).
defaults:
  simulator:
    initial_speed: 0.1          # start at the S-path speed u_d (m/s) [H 13.3.12]; the
                                # craft has no service speed (1 m/s otherwise)
  los_guidance:
    method: enclosure           # enclosure-based LOS (13.536) [H 13.3.12]
    ship_lengths:               # in ship lengths L = main.L
      enclosure_radius: 1.0     # "the ship enclosing circle ... one ship length" [H 13.3.12]
      acceptance_radius: 1.0    # "the radius of acceptance ... one ship length" [H 13.3.12]
      lookahead: 1.0            # Delta of lookahead / ILOS, assumed: one length (cs2_spath)
    switching: circle           # circle of acceptance only [H 13.3.12]
    approach_first: true        # first leg from the craft to wpt1, assumed (cs2_spath)
    speed: 0.1                  # u_d (m/s) [H 13.3.12]; ilos_sigma = speed / 4 = 0.025 m/s
  autopilot:
    law: los_backstepping       # Theorem 13.2, the controller of the experiment [H 13.3.12]
    reference.wn: 1.0           # rad/s, assumed: [H] smooths psi_d with three first-order
                                # filters whose T is not printed; 1 / T with T = 1 s (cs2_spath)
    reference.r_max: 1.0        # rad/s, assumed: not limiting (S-path turns ~0.1 rad/s)
    reference.a_max: 1.0        # rad/s^2, assumed: not limiting
