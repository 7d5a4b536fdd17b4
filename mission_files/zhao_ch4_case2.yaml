# Zhao 2012 thesis, chapter 4, Case 2 (§4.6, Fig. 4.8 "Formation Split and Obstacle avoidance"):
# five quadrotors fly to (15, 0) in a V, then split: the leader takes W1, W2 to (50, 0) and W3
# leads W4 to (50, -15). Re-joining is not in the thesis (spec §3.9 proposal: reverse the split);
# here the fleet re-forms the V at (50, 0) at the end.
# Spec: docs/methods/zhao2012_mpc_ch1-4.md §3.9, §3.11 (Case 2) and §7 claim 13.
# Planner: gcs/planners/mmpc/. Frame: shared NED; the formation flies at 5 m (d = -5).
name: zhao2012_ch4_case2_split
description: >
  Zhao 2012 ch. 4 Case 2: 5 quads in a V to (15, 0); split into {leader, W1, W2} -> (50, 0) and
  {W3 (new sub-leader), W4} -> (50, -15), group 1 past an obstacle; re-join into the V at (50, 0).
seed: 2
origin:                      # NTU, Singapore (the thesis's lab)
  lat_deg: 1.3483
  lon_deg: 103.6831
  alt_m: 20.0
duration_s: 60               # thesis: not given; phase 1 ~8 s, phase 2 ~22 s, re-join ~30 s
takeoff_alt_m: 5.0
vehicles:                    # thesis: on the y axis at x = 0 (spacing: spec proposal)
  - {id: uav1, type: quad, controller: pid, spawn_ned_m: [0.0, 0.0, 0.0]}    # leader
  - {id: uav2, type: quad, controller: pid, spawn_ned_m: [0.0, 2.0, 0.0]}    # W1
  - {id: uav3, type: quad, controller: pid, spawn_ned_m: [0.0, -2.0, 0.0]}   # W2
  - {id: uav4, type: quad, controller: pid, spawn_ned_m: [0.0, -4.0, 0.0]}   # W3, group-2 leader
  - {id: uav5, type: quad, controller: pid, spawn_ned_m: [0.0, -6.0, 0.0]}   # W4
formations:
  vee:                       # thesis: a V (offsets not given); spec proposal, W4 on the gentler
    slots_m:                 # (-4.5, -4.5) variant (the crossing one swaps W3/W4 in a squeeze)
      uav1: [0.0, 0.0, 0.0]
      uav2: [-1.5, 1.5, 0.0]
      uav3: [-1.5, -1.5, 0.0]
      uav4: [-3.0, -3.0, 0.0]
      uav5: [-4.5, -4.5, 0.0]
leader:
  type: vehicle
  vehicle: uav1
  waypoints:
    - {t_s: 0, ned_m: [15.0, 0.0, -5.0]}     # thesis: phase 1 target (15, 0)
    - {t_s: 8, ned_m: [50.0, 0.0, -5.0]}     # the leader's target after the re-join (= group 1's)
planner:
  type: mmpc
  slot_s: 0.1                # thesis: 0.1 s; with 5 UAVs the cycle is 0.5 s (spec §3.10 proposal)
  sample_time_s: 0.3         # thesis
  horizon_steps: 3           # thesis: Nu = 3
  schedule: null             # round robin uav1..uav5
  robust: true
  disturbance_m: 0.05        # spec proposal; < (1.5 - 0.6) / 5.1 keeps the V's 1.5 m spacing admissible
  uncertainty: 0.1           # thesis Remark 4
  target_weight: 1.0         # thesis Q_f = I
  formation_weight: 1.0      # thesis Q_l = I
  input_weight: 0.1          # thesis R = 0.1 I
  max_speed_mps: 5.0         # thesis
  d_safe_m: 0.6              # thesis 0.5; 0.6 for the 0.54 m Hummingbird (see zhao_ch4_case1.yaml)
  d_com_m: 10.0              # thesis: groups 15 m apart are out of range: no inter-group edges
  neighbours: 2              # thesis
  sensor_range_m: 3.0        # spec proposal
  step_constraint: true
  dims: 2
obstacles:
  # Thesis: "obstacles are present", geometry not given. Project choice: a triangle on group 1's
  # leg at n = 30..34 with its apex towards group 2 (the detour side), margin as in Case 1.
  - {id: rock, type: prism, vertices_ne_m: [[30.0, 2.5], [34.0, 2.5], [32.0, -1.0]],
     alt_range_m: [0.0, 30.0], margin_m: 0.5}
events:
  - {type: formation, t_s: 0, formation: vee}
  - type: split              # thesis: at (15, 0) (spec proposal: when the leader is there; ~8 s)
    t_s: 8.0
    groups:
      - {leader: uav1, target_ned_m: [50.0, 0.0, -5.0],
         slots_m: {uav1: [0.0, 0.0, 0.0], uav2: [-1.5, 1.5, 0.0], uav3: [-1.5, -1.5, 0.0]}}
      - {leader: uav4, target_ned_m: [50.0, -15.0, -5.0],                 # thesis: W3 -> (50, -15)
         slots_m: {uav4: [0.0, 0.0, 0.0], uav5: [-1.5, 1.5, 0.0]}}         # spec: W4 at (-1.5, 1.5) of W3
  - {type: rejoin, t_s: 32.0, formation: vee}   # project choice (spec §3.9): back into the V
environment:
  wind_ned_mps: [0.0, 0.0, 0.0]
criteria:
  min_separation_m: 0.6
  steady_state_settle_s: 15  # each phase settles within ~15 s of its command
  waypoint_tolerance_m: 0.3
  # Spec claim 13: each group holds its sub-formation, measured on the steady windows of each
  # phase, and every follower sits in its slot relative to its group leader from 15 s after each
  # split/re-join (batch: 0.008 m RMS, 0.027 m max; over MAVLink at 5x: 0.010 / 0.036 m).
  steady_distance_error_max_m: 0.2
  slot_error_rms_max_m: 0.1
  slot_error_max_m: 0.3
  planner_fallbacks_max: 10
