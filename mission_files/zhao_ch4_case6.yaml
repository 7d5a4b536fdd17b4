# Zhao 2012 thesis, chapter 4, Case 6 (§4.6, Fig. 4.12): the same controller in 3-D; a
# hover-capable UAV may avoid an obstacle in the X-Y, X-Z or Y-Z plane. No numbers are given.
# Spec proposal (§3.11): 3 quads, altitude as the third coordinate, a box avoided vertically,
# the inf-norm d_safe in 3-D. Here the line formation descends from 5 m to 2 m towards (25, 0)
# past a 4 m tall, 14 m wide block: it goes OVER the block (X-Z plane) and then down.
# Spec: docs/methods/zhao2012_mpc_ch1-4.md §3.11 (Case 6) and §7 claim 17.
# Planner: gcs/planners/mmpc/. Frame: shared NED (d = -altitude).
name: zhao2012_ch4_case6_3d
description: >
  Zhao 2012 ch. 4 Case 6: 3-D MMPC; the line formation climbs over a block on its descent to
  (25, 0) at 2 m altitude.
seed: 6
origin:                      # NTU, Singapore (the thesis's lab)
  lat_deg: 1.3483
  lon_deg: 103.6831
  alt_m: 20.0
duration_s: 40
takeoff_alt_m: 5.0
vehicles:
  - {id: uav1, type: quad, controller: pid, spawn_ned_m: [0.0, 0.0, 0.0]}
  - {id: uav2, type: quad, controller: pid, spawn_ned_m: [0.0, -1.0, 0.0]}
  - {id: uav3, type: quad, controller: pid, spawn_ned_m: [0.0, -2.0, 0.0]}
formations:
  line:
    slots_m: {uav1: [0.0, 0.0, 0.0], uav2: [0.0, -1.0, 0.0], uav3: [0.0, -2.0, 0.0]}
leader:
  type: vehicle
  vehicle: uav1
  waypoints:
    - {t_s: 0, ned_m: [25.0, 0.0, -2.0]}     # project choice: 2 m altitude, beyond the block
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
  dims: 3                    # thesis Case 6: the same scheme in 3-D (3 positions + 3 velocities)
obstacles:
  # Project choice: a block 4 m (north) x 14 m (east) x 4 m tall, 4 m ahead of the spawn line; the
  # straight descent meets its top. Margin 0.5 m as in Case 1 (the top is then at 4.5 m).
  - {id: block, type: prism, vertices_ne_m: [[4.0, -8.0], [8.0, -8.0], [8.0, 6.0], [4.0, 6.0]],
     alt_range_m: [0.0, 4.0], margin_m: 0.5}
events:
  - {type: formation, t_s: 0, formation: line}
environment:
  wind_ned_mps: [0.0, 0.0, 0.0]
criteria:
  min_separation_m: 0.6
  steady_state_settle_s: 20
  waypoint_tolerance_m: 0.3
  slot_error_rms_max_m: 0.15
  planner_fallbacks_max: 5
