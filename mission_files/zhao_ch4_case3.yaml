# Zhao 2012 thesis, chapter 4, Case 3 (§4.6, Fig. 4.9): robust (constraint-tightened) decentralized
# formation flight in disturbances. The leader visits two targets, the wingman holds 3 m from it
# in y, both are disturbed; the thesis shows the non-robust controller losing feasibility at the
# first obstacle and the robust one finishing the mission.
# Spec: docs/methods/zhao2012_mpc_ch1-4.md §3.6, §3.11 (Case 3) and §7 claim 14.
# The thesis's |w| <= 1 m random position disturbances are a simulation device: tests/test_mmpc.py
# injects them into the linear fleet (robust vs non-robust). In this flight the disturbances are
# real ones, gusts on the real quad physics, and `disturbance_m` bounds the position error they
# cause per 0.3 s sample; set robust: false to fly the non-robust variant. Measured (batch
# simulator): these gusts, re-planned at 5 Hz by the PX4 loop, never push the nominal variant's
# ESTIMATE into a margin (its truth rides the first face at 0.02 m), so it stays feasible here;
# the thesis's loss of feasibility needs its 1 m jumps, flown with this file's planner settings
# in tests/test_mmpc.py::test_case3_robust_stays_feasible_where_nominal_does_not.
# Planner: gcs/planners/mmpc/. Frame: shared NED; 5 m altitude (d = -5).
name: zhao2012_ch4_case3_robust
description: >
  Zhao 2012 ch. 4 Case 3: leader + wingman (3 m to the side) visit two targets past two obstacles
  (one blocking the first leg, one flanking the second) in repeated 1.5 m/s gusts, with the robust (tightened) MMPC.
seed: 3
origin:                      # NTU, Singapore (the thesis's lab)
  lat_deg: 1.3483
  lon_deg: 103.6831
  alt_m: 20.0
duration_s: 40
takeoff_alt_m: 5.0
vehicles:
  - {id: uav1, type: quad, controller: pid, spawn_ned_m: [0.0, 0.0, 0.0]}
  - {id: uav2, type: quad, controller: pid, spawn_ned_m: [0.0, -3.0, 0.0]}
formations:
  pair:                      # thesis: the wingman keeps 3 m from the leader in the y direction
    slots_m: {uav1: [0.0, 0.0, 0.0], uav2: [0.0, -3.0, 0.0]}
leader:
  type: vehicle
  vehicle: uav1
  waypoints:                 # thesis: two target points (coordinates not given): project choice
    - {t_s: 0, ned_m: [20.0, 0.0, -5.0]}
    - {t_s: 12, ned_m: [20.0, 12.0, -5.0]}   # the linear fleet reaches target 1 after ~5.5 s
planner:
  type: mmpc
  slot_s: 0.1                # thesis
  sample_time_s: 0.3         # thesis
  horizon_steps: 3           # thesis
  schedule: null             # round robin (uav1, uav2)
  robust: true               # thesis Case 3 a); false reproduces b)
  # Position error per sample the gusts cause beyond the linear model (project estimate: the PX4
  # loop under a 1.5 m/s gust lags its model by ~0.1 m per 0.3 s); the tightened separation
  # 0.6 + 2 x 0.256 = 1.1 m stays far below the 3 m spacing.
  disturbance_m: 0.1
  uncertainty: 0.1
  target_weight: 1.0
  formation_weight: 1.0
  input_weight: 0.1
  max_speed_mps: 5.0
  d_safe_m: 0.6              # thesis 0.5; 0.6 for the 0.54 m Hummingbird (see zhao_ch4_case1.yaml)
  d_com_m: 10.0
  neighbours: 2
  sensor_range_m: 3.0
  step_constraint: true
  dims: 2
obstacles:                   # thesis: obstacles present ("the first obstacle"), not given.
  # Project choice. The first has a slanted nose towards the vehicles (a face square to the path is
  # a dead end for a 0.9 s horizon: the plan stops on it), then a 9 m face ALONG the leg to target
  # 1, 0.5 m into the straight leg, so the plan rides that face's margin: where a disturbance
  # pushes the nominal controller into it, its problem is infeasible and it stops there (thesis
  # Case 3 b; tests/test_mmpc.py under the thesis's 1 m disturbances); the robust one plans the
  # disturbance reach off the face. Round a vertex instead, the segment faces leave slack of their
  # own (measured: the nominal plan then never comes within 0.3 m of the margin). The second
  # flanks the leg to target 2, 1.5 m off the path (inflated): the wingman trails the leader along
  # that leg and its slot ends 3 m short of target 2, so an obstacle ON the leg would leave the slot
  # right behind a corner, where the 0.9 s plan of the slow position loop stalls (turning the
  # corner costs more input than 3 steps repay: a local minimum, see
  # docs/methods/zhao2012_mpc_ch1-4.md section 10).
  - {id: first, type: prism, vertices_ne_m: [[5.0, 3.0], [8.0, -0.5], [17.0, -0.5], [18.0, 3.0]],
     alt_range_m: [0.0, 30.0], margin_m: 0.5}
  - {id: second, type: prism, vertices_ne_m: [[22.0, 5.0], [25.0, 5.0], [23.5, 8.0]],
     alt_range_m: [0.0, 30.0], margin_m: 0.5}
events:
  - {type: formation, t_s: 0, formation: pair}
environment:
  gusts:                     # the disturbance: 1-cosine gusts, 1.5 m/s, 3 s long, every 7 s
    - {start_s: 0.0, duration_s: 3.0, peak_ned_mps: [0.0, 1.5, 0.0], period_s: 7.0}
criteria:
  min_separation_m: 0.6
  steady_state_settle_s: 15
  waypoint_tolerance_m: 0.5  # both targets visited
  # Thesis: the robust controller stays feasible throughout (measured here: 0 fallbacks; with the
  # terminal set (4.9) the terminal-law fallback is only used from inside it).
  planner_fallbacks_max: 0
