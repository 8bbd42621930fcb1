# Son & Nomoto (1982) high-speed container ship, 4 DOF (surge, sway, roll, yaw), L = 175 m.
#
# Sources
#   [SN82]  K. Son and K. Nomoto (1982). On the coupled motion of steering and rolling of a
#           high speed container ship. Naval Architect of Ocean Engineering 20:73-83
#           (from J.S.N.A. Japan, Vol. 150, 1981).
#   [MSS]   Fossen and Perez, Marine Systems Simulator, VESSELS/container.m (Lauvdal 1994,
#           revisions 2001-07-20: my = 0.007049; 2022-07-22: corrected u_P = u*(...)). Every
#           coefficient below is the value printed there (nondimensional "prime" system:
#           forces / (rho/2 L^2 U^2), moments / (rho/2 L^3 U^2), masses / (rho/2 L^3),
#           inertias / (rho/2 L^5), velocities u/U, v/U, r L/U, p L/U, shaft speed n L/U).
#   [RRD]   MSS mssExamples/exRRD2.m (RRDcontainer: delta_max = 20 deg, delta_dot_max =
#           20 deg/s) and Fossen (2021) Example 13.3, which states the same steering machine.
#   [D13]   MSS mssExamples/exRRD2.m / VESSELS/Lcontainer.m: the linear nondimensional model
#           (Fossen 2021, Appendix D, (D.13)) M', N', G', b' that gives (13.134) at U0 = 7.3 m/s.
#
# The craft state is x = [u, v, r, N, E, psi, p, phi, n] (m/s, rad/s, m, rad, shaft rad/s);
# u, v are velocities over ground in the (rolled) body frame. The rudder angle is NOT a state
# (the simulator's ActuatorServo is the rudder servo); the shaft speed is, because the MSS
# shaft lag Tm = 5.65/n (n in rps) depends on n and is no fixed servo time constant.
name: container_ship
description: "Son & Nomoto (1982) container ship, 4 DOF, rudder + propeller (MSS container.m)"
model: marine_gnc.models.container:ContainerShip
main:
  L: 175.0            # length between perpendiculars (m) [MSS]
  B: 25.40            # beam (m) [MSS]
  d: 8.50             # mean draught (m) [MSS]
  rho: 1025.0         # water density (kg/m^3) [MSS]
  g: 9.81             # (m/s^2) [MSS]
  nabla: 21222.0      # displaced volume (m^3) [MSS]
  GM: 0.3             # metacentric height (m) [MSS: GM = 0.3/L in prime units]
  D_prop: 6.533       # propeller diameter (m) [MSS "D"]
  A_R: 33.0376        # rudder area (m^2) [MSS "AR"]
  rudder_aspect: 1.8219   # rudder aspect ratio Lambda [MSS "Delta"]
  t_deduction: 0.175  # thrust deduction t [MSS]
inertia:              # prime units [MSS]
  m: 0.00792
  mx: 0.000238        # surge added mass
  my: 0.007049        # sway added mass (2001 revision)
  Ix: 0.0000176
  Jx: 0.0000034       # roll added inertia
  Iz: 0.000456
  Jz: 0.000419        # yaw added inertia
  alphay: 0.05        # x-position of the sway added mass centre (prime)
  lx: 0.0313          # z-position of the surge added mass centre (prime)
  ly: 0.0313          # z-position of the sway added mass centre (prime)
hydrodynamics:        # prime units [MSS]
  X: {uu: -0.0004226, vr: -0.00311, rr: 0.00020, phiphi: -0.00020, vv: -0.00386}
  Y: {v: -0.0116, r: 0.00242, p: 0.0, phi: -0.000063, vvv: -0.109, rrr: 0.00177,
      vvr: 0.0214, vrr: -0.0405, vvphi: 0.04605, vphiphi: 0.00304, rrphi: 0.009325,
      rphiphi: -0.001368}
  K: {v: 0.0003026, r: -0.000063, p: -0.0000075, phi: -0.000021, vvv: 0.002843,
      rrr: -0.0000462, vvr: -0.000588, vrr: 0.0010565, vvphi: -0.0012012,
      vphiphi: -0.0000793, rrphi: -0.000243, rphiphi: 0.00003569}
  N: {v: -0.0038545, r: -0.00222, p: 0.000213, phi: -0.0001424, vvv: 0.001492,
      rrr: -0.00229, vvr: -0.0424, vrr: 0.00156, vvphi: -0.019058, vphiphi: -0.0053766,
      rrphi: -0.0038592, rphiphi: 0.0024195}
propeller_rudder:     # [MSS]
  kk: 0.631           # slipstream coefficient k
  epsilon: 0.921      # wake ratio at the rudder
  xR: -0.5            # rudder x-position (prime)
  wp: 0.184           # wake fraction at the propeller
  tau: 1.09           # wake change with drift/yaw
  xp: -0.526          # propeller x-position (prime)
  cpv: 0.0
  cpr: 0.0
  ga: 0.088           # flow straightening gamma
  cRr: -0.156
  cRrrr: -0.275
  cRrrv: 1.96
  cRX: 0.71           # rudder drag factor in X
  aH: 0.237           # rudder-hull interaction a_H
  zR: 0.033           # rudder z-position (prime)
  xH: -0.48           # x-position of the hull interaction force (prime)
  KT: [0.527, -0.455]         # open-water thrust coefficient K_T = c0 + c1 J
  rudder_lift: [6.13, 2.25]   # lift slope 6.13 Lambda / (Lambda + 2.25)
shaft:                # shaft dynamics n_dot = (n_c - n)/Tm [MSS]
  Tm_coefficient: 5.65        # Tm = 5.65 / n (s, n in rps) for n > n_low
  Tm_low_speed: 18.83         # Tm (s) for n <= n_low
  n_low_rps: 0.3
actuators:
  # Rudder servo of Example 13.3 / [RRD] (MSS container.m itself uses 10 deg and 5 deg/s);
  # servo without lag: moves at the rate limit towards the command, as in [MSS].
  - name: rudder
    field: position
    min: -0.3490658503988659      # -20 deg (rad)
    max: 0.3490658503988659       # +20 deg
    rate_max: 0.3490658503988659  # 20 deg/s
    time_constant: 0.0
  # Shaft speed set point to the governor, 0..160 rpm [MSS n_max]; the shaft's own lag is a
  # state of the craft (Tm above), so this servo only saturates.
  - name: propeller
    field: velocity
    min: 0.0
    max: 16.755160819145562       # 160 rpm (rad/s)
    rate_max: .inf
    time_constant: 0.0
operating_point:
  service_speed: 7.3    # m/s: steady speed at 70 rpm is 7.33 m/s (MSS exRRD2/exRRD3: U0 = 7.3, n = 70 rpm)
  U0_rrd: 7.3           # operating point of (13.134) [RRD]
min_speed: 0.1          # floor of U in the prime normalization (m/s); model is for U >~ 1 m/s
gnss_antenna: [0.0, 0.0, -20.0]   # antenna lever arm in base_link_frd (m), assumed
linear_d13:
  # [D13] nondimensional linear model, exactly as printed in exRRD2.m, state order
  # [v, p, r]. NOTE: the first rows of M' and N' there keep the column order [v, r, p] of
  # Lcontainer.m (the other rows are permuted); (13.134) and the G1 of Example 13.3 are computed
  # with exactly these rows, so they are kept here ("book"). linear_d13_model(...,
  # book=False) permutes the first rows consistently.
  M: [[0.01497, 0.0003525, -0.0002205],
      [-0.0002205, 0.0000210, 0.0],
      [0.0003525, 0.0, 0.000875]]
  N: [[0.012035, 0.00522, 0.0],
      [-0.000314, 0.0000075, 0.0000692],
      [0.0038436, -0.000213, 0.00243]]
  G: [[0.0, 0.0000704, 0.0],
      [0.0, 0.0004966, 0.0],
      [0.0, 0.0001468, 0.0]]
  b: [-0.002578, 0.0000855, 0.00126]
# Defaults of the nodes for this craft (issue 15): what `vessel:=container_ship` alone gives
# (marine_gnc/loops/craft_defaults.py); explicit parameters override them. The autopilot's
# defaults are the container ship's already (its parameter table); los_guidance takes the
# length rule of marine_gnc/loops/guidance.py: lookahead and enclosing circle 3 L = 525 m,
# circle of acceptance 2 L = 350 m (config/scenarios/container_route.yaml, issue 3).
defaults:
  los_guidance:
    speed: 7.0                  # u_d (m/s) of container_route.yaml (service speed 7.3 m/s);
                                # ilos_sigma = speed / 4 = 1.75 m/s
