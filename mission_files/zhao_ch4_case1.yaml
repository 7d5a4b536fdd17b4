# Zhao 2012 thesis, chapter 4, Case 1 (§4.6, Fig. 4.7 "Triangle Obstacle Collision Avoidance"):
# three quadrotors lined up along the y (east) axis; the leader is sent to (25, 0) and the wingmen
# keep 1 m commanded separation to their neighbours in y while the formation gets round a triangle.
# Spec: docs/methods/zhao2012_mpc_ch1-4.md §3.11 (Case 1) and §7 claim 12.
# Planner: gcs/planners/mmpc/ (multiplexed robust decentralized MPC, one vehicle per 0.1 s slot).
# Frame: the shared NED frame (x north, y east, z down); the formation flies at 5 m (d = -5).
name: zhao2012_ch4_case1_triangle
description: >
  Zhao 2012 ch. 4 Case 1: leader + 2 wingmen in a 1 m line abreast; the leader flies to (25, 0),
  the formation detours round a triangular obstacle on its way and closes up again.
seed: 1
origin:                      # NTU, Singapore (the thesis's lab)
  lat_deg: 1.3483
  lon_deg: 103.6831
  alt_m: 20.0
duration_s: 40               # thesis: not given; the fleet arrives after ~10 s, 30 s to settle
takeoff_alt_m: 5.0           # project choice: the formation altitude (thesis: 2-D, altitude not given)
vehicles:                    # thesis: "lined up along the y-axis" at the start (spec proposal: 1 m apart)
  - {id: uav1, type: quad, controller: pid, spawn_ned_m: [0.0, 0.0, 0.0]}
  - {id: uav2, type: quad, controller: pid, spawn_ned_m: [0.0, -1.0, 0.0]}
  - {id: uav3, type: quad, controller: pid, spawn_ned_m: [0.0, -2.0, 0.0]}
  # controller pid: the PX4 cascade that gcs/planners/quad_model.py models (Zhao's Assumption 1:
  # an autopilot that tracks position commands, modelled as a linear system). Airframe: the
  # default AscTec Hummingbird (the thesis's lab quad).
formations:
  line:                      # thesis: 1 m commanded separation between neighbours in y
    slots_m: {uav1: [0.0, 0.0, 0.0], uav2: [0.0, -1.0, 0.0], uav3: [0.0, -2.0, 0.0]}
leader:
  type: vehicle              # thesis: the GCS commands the leader only (Fig. 3.2)
  vehicle: uav1
  waypoints:
    - {t_s: 0, ned_m: [25.0, 0.0, -5.0]}   # thesis: target (25, 0) m
planner:
  type: mmpc
  slot_s: 0.1                # thesis §4.6: MMPC update interval 0.1 s
  sample_time_s: 0.3         # thesis: sample time 0.3 s
  horizon_steps: 3           # thesis: Nu = 3 (= N)
  schedule: null             # thesis: sequential (1, 2, 3, 1, 2, 3, ...)
  robust: true
  # Bound of the unmodelled position error per 0.3 s sample (spec proposal 0.05-0.2 m). It must
  # stay below (spacing - d_safe) / (2 x 2.56) = 0.078 m: the tightened separation is d_safe plus
  # the 3-step reach of BOTH vehicles (2.56 w each), and 1 m spacing must still be admissible.
  disturbance_m: 0.05
  uncertainty: 0.1           # thesis Remark 4 example: 10 %
  target_weight: 1.0         # thesis: Q_f = I
  formation_weight: 1.0      # thesis: Q_l = I
  input_weight: 0.1          # thesis: R = 0.1 I
  max_speed_mps: 5.0         # thesis: [5, 5, 5] m/s
  # Thesis: d_safe = 0.5 m. Project choice 0.6 m: the Hummingbird is 0.54 m rotor tip to rotor tip,
  # so at 0.5 m (inf-norm, centre to centre) two of them could touch; 0.6 m leaves 6 cm.
  d_safe_m: 0.6
  d_com_m: 10.0              # thesis: d_com = 10 m
  neighbours: 2              # thesis: two closest neighbours
  sensor_range_m: 3.0        # spec proposal (H_i > one-step travel 1.5 m)
  step_constraint: true      # (4.20)
  dims: 2                    # thesis: 2-D
obstacles:
  # Thesis: a red triangle, position and size not given. The spec's proposal (10,-3),(14,-3),
  # (12,1.5) mirrored in east so its apex points at the wingmen's side: the leader's detour to -E
  # moves the whole line clear of it (mirrored back, the line has to squeeze round the apex).
  # margin_m 0.5 = Hummingbird radius 0.27 m + 0.23 m for the real quad's tracking error.
  - {id: triangle, type: prism, vertices_ne_m: [[10.0, 2.5], [14.0, 2.5], [12.0, -1.0]],
     alt_range_m: [0.0, 30.0], margin_m: 0.5}
events:
  - {type: formation, t_s: 0, formation: line}
environment:
  wind_ned_mps: [0.0, 0.0, 0.0]   # thesis: nominal case
criteria:
  min_separation_m: 0.6      # = d_safe (Euclidean >= inf-norm)
  steady_state_settle_s: 20
  waypoint_tolerance_m: 0.3  # the leader at (25, 0)
  slot_error_rms_max_m: 0.15 # spec claim 12 proposal: formation error < 0.2 m after the obstacle
  slot_error_max_m: 0.3
  planner_fallbacks_max: 5
