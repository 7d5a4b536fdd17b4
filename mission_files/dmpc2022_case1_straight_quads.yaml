# DMPC leader-follower formation from neighbour relative information (seed 001, Hindawi Math. Probl.
# Eng. 2022, article 7316009), section 5, Case 1 (straight flight) flown by QUADCOPTERS.
# Method note: docs/methods/dmpc_relative_sensing_2022.md. The paper's UAVs are fixed-wing
# (mission_files/dmpc2022_case1_straight.yaml); this variant is ours: the same planner, limits,
# formation and start offsets on the project's Hummingbird quads (PX4-style cascade), which fly
# over MAVLink in the test suite (tests/test_dmpc_relative.py).
# The paper: four UAVs, UAV1 the leader, 0.1 s sampling, 200 steps, per axis |u| <= 12,
# |v| <= 20 m/s, acceleration change <= 10 m/s^2; distances converge after about 4.3 s.
# Our choices: the quads take off to 10 m and hover at their spawn points (the GCS's flight
# procedure), then at t = 0 the reference line starts from the leader's hover point at 5 m/s north
# (a Hummingbird flies PX4's MPC_XY_VEL_MAX 12 m/s at most; from the hover the leader lags the
# line by 2.3 m at most, which the followers see as its motion). The planner's quad envelope also
# caps the horizontal acceleration at g tan(45 deg) and the vertical at PX4's 4 / 3 m/s^2 up / down.
name: dmpc2022_case1_straight_quads
description: >
  Seed 001 (DMPC from relative information, 2022) Case 1 with four quadcopters: the leader on a
  straight line from its hover point, the followers on relative measurements of their neighbours.
seed: 0                      # nothing is random (paper Assumption 2)
origin:                      # our choice (as the plane cases)
  lat_deg: 36.6512
  lon_deg: 117.1201
  alt_m: 50.0
duration_s: 20               # paper: 200 steps of 0.1 s
takeoff_alt_m: 10.0          # our choice

vehicles:
  # Case 1's start offsets (our choice): uav2 (+4, -6), uav3 (-6, +4), uav4 (+6, +4) m from their
  # slots, uav4 5 m below its slot.
  - {id: uav1, type: quad, spawn_ned_m: [0.0, 0.0, 0.0]}
  - {id: uav2, type: quad, spawn_ned_m: [-16.0, -26.0, 0.0]}
  - {id: uav3, type: quad, spawn_ned_m: [-26.0, 24.0, 0.0]}
  - {id: uav4, type: quad, spawn_ned_m: [-34.0, 4.0, 0.0]}

formations:
  diamond:
    slots_m:                 # Case 1's 3-D diamond (our choice), inertial frame
      uav1: [0.0, 0.0, 0.0]
      uav2: [-20.0, -20.0, 0.0]
      uav3: [-20.0, 20.0, 0.0]
      uav4: [-40.0, 0.0, -5.0]

leader:
  type: vehicle
  vehicle: uav1
  trajectory:                # our choice: from the leader's hover point, 5 m/s north
    type: line
    start_ned_m: [0.0, 0.0, -10.0]
    constant_velocity_ned_mps: [5.0, 0.0, 0.0]

planner:
  type: dmpc_relative
  rate_hz: 10.0              # paper: sampling time 0.1 s
  max_input_mps2: 12.0       # paper (read as m/s^2)
  max_velocity_mps: 20.0     # paper
  max_input_change_mps2: 10.0  # paper: per 0.1 s step (our reading)
  sensing_graph: [[uav1, uav2], [uav1, uav3], [uav2, uav4]]  # as Case 1 (our choice)

events:
  - {type: formation, t_s: 0, formation: diamond}

criteria:
  # paper 4.3 s + our 1 s window; measured 3.7 s in the batch simulator, 4.9 s over MAVLink (lockstep)
  pair_distance_settle_max_s: 5.3
  max_speed_max_mps: 12.5    # the quads' MPC_XY_VEL_MAX (12 m/s) + overshoot
  min_separation_m: 15.0     # our choice
  planner_fallbacks_max: 0
