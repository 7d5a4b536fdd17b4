# Zhao 2012 thesis, chapter 4, Case 4 (Fig. 4.10; its text is lost, spec §0.4): a small pop-up
# obstacle, narrower than the distance a vehicle covers in one 0.3 s step at 5 m/s (1.5 m), so
# sample-point constraints alone let the formation fly straight through it (Fig. 4.10 a). The
# spatial-horizon step constraint (4.20) |p(k+1) - p(k)| <= H* (an inscribed 16-gon), active while
# the obstacle is within the sensor range (5 m here), keeps every segment clear (Fig. 4.10 b); the sensed
# obstacle also joins the vehicle's polytope set so the plan routes round it.
# Spec: docs/methods/zhao2012_mpc_ch1-4.md §3.8.3, §3.11 (Case 4) and §7 claim 15.
# Planner: gcs/planners/mmpc/. Frame: shared NED; 5 m altitude (d = -5).
name: zhao2012_ch4_case4_popup
description: >
  Zhao 2012 ch. 4 Case 4: the Case 1 line formation flies to (25, 0); a 0.5 m pole pops up on the
  leader's path at t = 1 s and is seen only within 5 m; (4.20) keeps the fleet clear of it.
seed: 4
origin:                      # NTU, Singapore (the thesis's lab)
  lat_deg: 1.3483
  lon_deg: 103.6831
  alt_m: 20.0
duration_s: 40
takeoff_alt_m: 5.0
vehicles:                    # spec proposal: 3 UAVs as in Case 1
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
    - {t_s: 0, ned_m: [25.0, 0.0, -5.0]}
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
  # Spec proposal 3 m (> the 1.5 m one-step travel). Project choice 5 m: on the real quad physics a
  # 5 m/s Hummingbird needs ~3.5 m to stop (tilt-limited braking plus up to one 0.3 s cycle before
  # its next solve); sighted at 3 m it ran into the pole's margin (gcs/sim/batch.py, 3 violations).
  sensor_range_m: 5.0
  step_constraint: true      # (4.20)
  dims: 2                    # thesis: 2-D
obstacles:
  # Spec proposal: a circle of radius 0.4 m on the leader's path. Project choice: radius 0.25 m
  # with margin 0.4 m (Hummingbird radius 0.27 m + 0.13 m), inflated diameter 1.3 m: still below
  # the 1.5 m one-step travel, so it is "small" in Zhao's sense. It pops up at 1 s, when the
  # leader is ~8 m short of it, and is sighted ~5 m ahead.
  - {id: pole, type: cylinder, center_ne_m: [12.0, 0.0], radius_m: 0.25, alt_range_m: [0.0, 30.0],
     appears_s: 1.0, sensed: true, margin_m: 0.4}
events:
  - {type: formation, t_s: 0, formation: line}
environment:
  wind_ned_mps: [0.0, 0.0, 0.0]
criteria:
  min_separation_m: 0.6
  steady_state_settle_s: 20
  waypoint_tolerance_m: 0.3
  slot_error_rms_max_m: 0.15
  planner_fallbacks_max: 5   # the late sighting (1.5-3 m ahead at 5 m/s) may force a brake
