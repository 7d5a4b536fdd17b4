# Liao, Dong, Lin, Teo, Wang (MED 2014), "Robust Formation and Reconfiguration Control of
# Multiple VTOL UAVs": the simulation of Section IV / Fig. 2.
# Method note: docs/methods/liao2014_potential_field.md (section numbers "note §x" below).
# Frame: the shared NED frame (x north, y east, z down); altitude 5 m is d = -5.
name: liao2014_reconfiguration
description: >
  Three quadrotors start scattered, acquire a triangle behind a virtual leader, follow it through
  Table II's waypoints while the triangle rotates with the leader's yaw, and reconfigure:
  triangle -> extended triangle -> alongside -> tandem (Liao 2014, Section IV, Fig. 2).
seed: 1                      # nothing is random here (no noise), fixed anyway for reproducibility
origin:                      # NUS, Singapore: the authors' lab (NUS / Temasek Labs)
  lat_deg: 1.2966
  lon_deg: 103.7764
  alt_m: 15.0
duration_s: 400              # Fig. 5's time axis runs 0..400 s
takeoff_alt_m: 5.0           # the leader flies at 5 m throughout (Table II, d = -5)

# The paper's vehicles start "not in formation" (note §4.1). Spawns are scattered, not in any
# slot, 18.2 m (uav1-uav2), 16.2 m (uav2-uav3) and 21.6 m (uav1-uav3) apart, and placed so that
# no two straight paths to the first triangle slots cross: the law's repulsion only acts inside
# R_a = 5 m, and two quads closing at 8 m/s cannot stop within that under the 0.3 rad tilt
# limit (stopping distance v^2 / (2 g tan 0.3) = 2.6 m each), so crossing starts would test the
# vehicles' inertia, not the formation law.
# Limits are Table I (note §1.1): roll/pitch 0.3 rad, roll/pitch rate 0.9 rad/s,
# yaw rate 1.8 rad/s, cruise speed 5 m/s.
vehicles:
  - id: uav1
    type: quad
    dialect: px4
    controller: pid
    spawn_ned_m: [14.0, 6.0, 0.0]
    spawn_yaw_rad: 0.0
    limits: {max_speed_mps: 5.0, max_tilt_rad: 0.3, max_tilt_rate_radps: 0.9, max_yaw_rate_radps: 1.8}
  - id: uav2
    type: quad
    dialect: px4
    controller: pid
    spawn_ned_m: [-4.0, 3.0, 0.0]
    spawn_yaw_rad: 0.0
    limits: {max_speed_mps: 5.0, max_tilt_rad: 0.3, max_tilt_rate_radps: 0.9, max_yaw_rate_radps: 1.8}
  - id: uav3
    type: quad
    dialect: px4
    controller: pid
    spawn_ned_m: [2.0, -12.0, 0.0]
    spawn_yaw_rad: 0.0
    limits: {max_speed_mps: 5.0, max_tilt_rad: 0.3, max_tilt_rate_radps: 0.9, max_yaw_rate_radps: 1.8}

# Slots p_fri in the formation frame (x forward, y right, z down), which turns with the leader's
# yaw (psi_f = psi_v, gamma_f = 0; note §3.5). The paper's shape table is LOST (only the fragment
# "330s" survives, note §7): these shapes are the note's reconstruction. uav2 sits at the origin
# of every shape because p_fv = p_fr2 (the virtual leader's slot is uav2's), so every reshaping
# pivots about uav2. All slot separations are >= 10 m = 2 R_a.
formations:
  triangle:                  # equilateral, side 10 m, uav2 at the nose
    slots_m:
      uav1: [-8.660, -5.0, 0.0]
      uav2: [0.0, 0.0, 0.0]
      uav3: [-8.660, 5.0, 0.0]
  extended_triangle:         # the same triangle enlarged to side 20 m
    slots_m:
      uav1: [-17.321, -10.0, 0.0]
      uav2: [0.0, 0.0, 0.0]
      uav3: [-17.321, 10.0, 0.0]
  alongside:                 # line abreast, 10 m spacing
    slots_m:
      uav1: [0.0, -10.0, 0.0]
      uav2: [0.0, 0.0, 0.0]
      uav3: [0.0, 10.0, 0.0]
  tandem:                    # in trail: the alongside line rotated 270 deg clockwise about uav2,
    slots_m:                 # as the paper says ((x, y) -> (y, -x) seen from above)
      uav1: [-10.0, 0.0, 0.0]
      uav2: [0.0, 0.0, 0.0]
      uav3: [10.0, 0.0, 0.0]

leader:
  type: virtual
  slot_of: uav2              # p_fv = p_fr2 (surviving fragment of the lost block, note §3.5)
  # Table II (cited as "Table 3" in the text), piecewise constant, no interpolation (note §4.1).
  waypoints:
    - {t_s: 0, ned_m: [0.0, 0.0, -5.0]}
    - {t_s: 20, ned_m: [-56.3810, 20.5227, -5.0]}    # 60 m at bearing 160 deg
    - {t_s: 90, ned_m: [-56.3810, 50.5227, -5.0]}    # 30 m east
    - {t_s: 145, ned_m: [-26.3810, 50.5227, -5.0]}   # 30 m north
    - {t_s: 200, ned_m: [-26.3810, 0.5227, -5.0]}    # 50 m west
    - {t_s: 305, ned_m: [-26.3810, -49.4773, -5.0]}  # 50 m west
  # psi_v(t) as printed (the "90s >= t", "145s >= t" typos read as <=): constant headings with
  # 15 s ramps that turn toward the next leg while the leader is still parked.
  yaw:
    - {t_s: 0, yaw_rad: 2.7925}
    - {t_s: 75, yaw_rad: 2.7925, rate_radps: -0.0814}   # 160 -> 90 deg
    - {t_s: 90, yaw_rad: 1.5708}
    - {t_s: 130, yaw_rad: 1.5708, rate_radps: -0.1047}  # 90 -> 0 deg
    - {t_s: 145, yaw_rad: 0.0}
    - {t_s: 185, yaw_rad: 0.0, rate_radps: -0.1047}     # 0 -> -90 deg
    - {t_s: 200, yaw_rad: -1.5708}

planner:
  type: potential_field
  rate_hz: 10                # Section V: formation loop and communication at 10 Hz
  k_f: -0.1                  # gains (25): K_f = -0.1 I_3
  k_v: -0.35                 # K_v = -0.35 I_3
  k_psi: -0.5                # K_psi = -0.5 (printed as a matrix, a typo: note §3.6)
  eps_a: 0.1                 # epsilon_a
  rho_a_m: 4.5               # rho_a
  r_a_m: 5.0                 # R_a, collision detection distance
  # Neither the graph nor the c_i are stated (note §1.2): a complete graph relayed by the ground
  # station and every vehicle hearing the leader is the natural reading.
  graph: complete
  leader_access: {uav1: 1.0, uav2: 1.0, uav3: 1.0}

# Shape switches: the paper gives no times (note §4.1, §7); the note's suggestion, aligned with
# the waypoint releases at 90, 145 and 200 s.
events:
  - {type: formation, t_s: 0, formation: triangle}
  - {type: formation, t_s: 90, formation: extended_triangle}
  - {type: formation, t_s: 145, formation: alongside}
  - {type: formation, t_s: 200, formation: tandem}

environment:                 # the simulation is nominal: no wind, no sensor noise
  wind_ned_mps: [0.0, 0.0, 0.0]

# The paper reports no simulation numbers (note §4.1); these are our nominal-case bounds.
criteria:
  min_separation_m: 3.5      # repulsion saturates the 5 m/s cap near 4 m (note §3.2), margin 0.5 m
  steady_state_settle_s: 20  # two outer-loop time constants (10 s team mode, note §3.2)
  steady_distance_error_max_m: 0.5
  # The vehicle on the leader's slot (uav2) is pulled off the leader's path while the shape
  # rotates about it and after each shape switch (the formation potential couples it to its
  # lagging neighbours); the batch simulator measures 4.6 m at most, during the 130-150 s turn.
  leader_path_error_max_m: 5.5  # 20 % above what the batch and MAVLink runs measure
  waypoint_tolerance_m: 1.0  # uav2 must come within 1 m of every waypoint while it is active
  shape_reached_rms_m: 1.0   # a shape is "reached" when its steady RMS shape error is below 1 m
