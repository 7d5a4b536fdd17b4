# DMPC leader-follower formation of fixed-wing UAVs from neighbour relative information (seed 001,
# Hindawi Math. Probl. Eng. 2022, article 7316009), section 5, Case 2: fixed turning radius.
# Method note: docs/methods/dmpc_relative_sensing_2022.md (section 4: the cases; section 6: claims 1-10).
#
# The paper: as Case 1 (four UAVs, 0.1 s, 200 steps, the same limits), the reference a turn of fixed
# radius; "compared to Case 1, the convergence rate of distance ... is slower" (no number given),
# the velocity converges to a value set by the radius, the input to a fluctuating curve.
# Lost: the radius and speed of the turn. Our choice: R = 100 m at 15 m/s (omega = 0.15 rad/s, a
# 2.25 m/s^2 turn, 13 deg of bank: flyable, the plane's bank limit is 50 deg and its tightest loiter
# 29 m at 15 m/s), clockwise, tangent to the leader's course at t = 0 (172 deg of turn in 20 s).
# Same start as Case 1 (the shared Table 1, lost): the planes boot in flight at 50 m, 15 m/s north,
# fly on for 10 s (plane_start: airborne), the leader is at [150, 0, -50] at t = 0. The desired
# relative positions are inertial (the paper's frame), so every follower flies the leader's circle
# translated by its offset, at the same speed.
name: dmpc2022_case2_turn
description: >
  Seed 001 (DMPC from relative information, 2022) Case 2: four planes, the leader on a 100 m
  fixed-radius turn, the followers on relative measurements of their neighbours only.
seed: 0                      # nothing is random (paper Assumption 2)
origin:                      # our choice (as Case 1)
  lat_deg: 36.6512
  lon_deg: 117.1201
  alt_m: 50.0
duration_s: 20               # paper: 200 steps of 0.1 s
takeoff_alt_m: 50.0          # our choice

vehicles:
  # Case 1's start (our choice): uav2 (+4, -6), uav3 (-6, +4), uav4 (+6, +4) m
  # north/east of their slots, and uav4 5 m below its slot (all start at 50 m).
  - {id: uav1, type: plane, spawn_ned_m: [0.0, 0.0, 0.0], spawn_yaw_rad: 0.0}
  - {id: uav2, type: plane, spawn_ned_m: [-16.0, -26.0, 0.0], spawn_yaw_rad: 0.0}
  - {id: uav3, type: plane, spawn_ned_m: [-26.0, 24.0, 0.0], spawn_yaw_rad: 0.0}
  - {id: uav4, type: plane, spawn_ned_m: [-34.0, 4.0, 0.0], spawn_yaw_rad: 0.0}

formations:
  diamond:
    # Desired positions relative to UAV1 in the inertial frame (the paper's error model is written in
    # the 3-D inertial frame; the shape is our choice): a 3-D diamond, 20 m steps, uav4 5 m higher.
    slots_m:
      uav1: [0.0, 0.0, 0.0]
      uav2: [-20.0, -20.0, 0.0]
      uav3: [-20.0, 20.0, 0.0]
      uav4: [-40.0, 0.0, -5.0]

leader:
  type: vehicle
  vehicle: uav1
  trajectory:                # our choice: R = 100 m, 15 m/s, clockwise, tangent to north at t = 0
    type: circle
    center_ned_m: [150.0, 100.0, -50.0]
    radius_m: 100.0
    angular_rate_radps: 0.15
    phase_rad: -1.5707963268  # the start is due west of the centre

planner:
  type: dmpc_relative
  rate_hz: 10.0              # paper: sampling time 0.1 s
  max_input_mps2: 12.0       # paper: 12 (printed "m/s"; read as m/s^2, see the method note section 5)
  max_velocity_mps: 20.0     # paper
  max_input_change_mps2: 10.0  # paper: per 0.1 s step (our reading)
  # Paper Fig. 4 is lost: the note's tree (our choice), [from, to]: 'to' senses 'from'.
  sensing_graph: [[uav1, uav2], [uav1, uav3], [uav2, uav4]]
  # horizon, weights, terminal gains: the planner's defaults (lost in the paper; our choices).

events:
  - {type: formation, t_s: 0, formation: diamond}

criteria:
  # The paper gives no number: slower than Case 1 (tests/test_dmpc_relative.py compares the two).
  # Our limit: 8 s (our choice, the first 40 % of the run); measured 4.6 s (Case 1: 4.4 s).
  pair_distance_settle_max_s: 8.0
  max_speed_max_mps: 20.0    # paper's velocity limit; our plane's FW_AIRSPD_MAX
  min_separation_m: 15.0     # our choice
  planner_fallbacks_max: 0
