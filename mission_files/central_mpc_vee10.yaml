# A centralized formation MPC (gcs/planners/central_mpc/) flying ten quadrotors: the baseline
# Zhao 2012 decentralizes (ch. 1 §1.2: "centralized: optimal, but heavy, fragile and poorly
# scalable"; ch. 4 §4.3: the stacked fleet model (4.6) that MMPC splits per vehicle). One QP over
# the whole fleet: the leader to its target, every pair of a group to its slot offset, inf-norm
# separation between all pairs, the known obstacle convexified per step (gcs/planners/obstacle_constraints.py).
# Not a scenario of the thesis: a demonstration and a load test of the planner (issue 5: 10 quads,
# solve <= 5 ms median / 20 ms p95; benchmarks/bench_central_mpc.py measures it on the model).
# Frame: the shared NED frame (x north, y east, z down); the fleet flies at 5 m (d = -5).
name: central_mpc_vee10
description: >
  Ten quadrotors take off from a 2 x 5 grid, form a V behind uav1 and fly 40 m north to its
  target around a 4 m x 6 m box, planned by one centralized MPC at 5 Hz.
seed: 1
origin:
  lat_deg: 1.3483
  lon_deg: 103.6831
  alt_m: 20.0
duration_s: 60               # the V forms in ~15 s, the 40 m leg and the detour take ~20 s
takeoff_alt_m: 5.0
vehicles:                    # a 2 x 5 grid, 3 m apart (takeoff clears every rotor disc)
  - {id: uav1, type: quad, controller: pid, spawn_ned_m: [0.0, 0.0, 0.0]}
  - {id: uav2, type: quad, controller: pid, spawn_ned_m: [0.0, 3.0, 0.0]}
  - {id: uav3, type: quad, controller: pid, spawn_ned_m: [0.0, -3.0, 0.0]}
  - {id: uav4, type: quad, controller: pid, spawn_ned_m: [0.0, 6.0, 0.0]}
  - {id: uav5, type: quad, controller: pid, spawn_ned_m: [0.0, -6.0, 0.0]}
  - {id: uav6, type: quad, controller: pid, spawn_ned_m: [-3.0, 0.0, 0.0]}
  - {id: uav7, type: quad, controller: pid, spawn_ned_m: [-3.0, 3.0, 0.0]}
  - {id: uav8, type: quad, controller: pid, spawn_ned_m: [-3.0, -3.0, 0.0]}
  - {id: uav9, type: quad, controller: pid, spawn_ned_m: [-3.0, 6.0, 0.0]}
  - {id: uav10, type: quad, controller: pid, spawn_ned_m: [-3.0, -6.0, 0.0]}
formations:
  vee:                       # a V of 1.5 m steps behind the leader (rank k at -1.5 k, +-1.5 k)
    slots_m:
      uav1: [-0.0, -0.0, 0.0]
      uav2: [-1.5, 1.5, 0.0]
      uav3: [-1.5, -1.5, 0.0]
      uav4: [-3.0, 3.0, 0.0]
      uav5: [-3.0, -3.0, 0.0]
      uav6: [-4.5, 4.5, 0.0]
      uav7: [-4.5, -4.5, 0.0]
      uav8: [-6.0, 6.0, 0.0]
      uav9: [-6.0, -6.0, 0.0]
      uav10: [-7.5, 7.5, 0.0]
leader:
  type: vehicle
  vehicle: uav1
  waypoints:
    - {t_s: 0, ned_m: [40.0, 0.0, -5.0]}
planner:
  type: central_mpc
  rate_hz: 5.0               # one solve per 0.2 s sample
  sample_time_s: 0.2
  horizon_steps: 8           # 1.6 s look-ahead (N = 10 measured p95 20.8 ms on this mission, over the 20 ms budget)
  target_weight: 1.0         # Zhao's Q_f = Q_l = I, R = 0.1 I (ch. 4 §4.6)
  formation_weight: 1.0
  input_weight: 0.1
  max_speed_mps: 5.0         # Zhao's [5, 5, 5] m/s
  # Zhao: 0.5 m. Project choice 0.6 m: a Hummingbird is 0.54 m tip to tip (see zhao_ch4_case1.yaml).
  d_safe_m: 0.6
  dims: 3
obstacles:
  - {id: box, type: prism, vertices_ne_m: [[18.0, -3.0], [22.0, -3.0], [22.0, 3.0], [18.0, 3.0]],
     alt_range_m: [0.0, 30.0], margin_m: 0.4}
events:
  - {type: formation, t_s: 0, formation: vee}
criteria:                    # measured in the batch sim (gcs.sim.batch.simulate) and over MAVLink (speedup 1)
  min_separation_m: 0.6      # d_safe itself (measured 0.83 m batch; the first planner: 0.29-0.33 m)
  steady_state_settle_s: 20
  waypoint_tolerance_m: 0.5  # measured miss 0.00 m batch, 0.005 m MAVLink
  slot_error_rms_max_m: 0.1  # measured 0.002 m batch, 0.009 m MAVLink
  slot_error_max_m: 0.2      # measured 0.02 m
  # measured 0 batch (the first planner: 50-60); one step that hits OSQP's time limit on a loaded
  # machine is 10 (one per vehicle), so two such steps are tolerated
  planner_fallbacks_max: 20
