# DMPC leader-follower formation of fixed-wing UAVs from neighbour relative information (seed 001,
# Hindawi Math. Probl. Eng. 2022, article 7316009), section 5, Case 4: multi-UAVs (Table 2).
# Method note: docs/methods/dmpc_relative_sensing_2022.md (section 4: the cases; section 6: claims 1-10).
#
# The paper: eight UAVs "in complex trajectories with changing turn radius"; the inter-aircraft
# distances converge "relatively quickly" (no number), states and inputs within their constraints.
# Lost: Table 2 (initial states, desired positions), the path, the 8-UAV topology.
# Our choices:
# - Path: a stretch of a figure eight (lemniscate of Gerono, width 0.7 of its length, 269 m half
#   length, 78.5 s period) through its lobe: over the 20 s the turn radius shrinks from 132 m to
#   67 m (at most 2.6 m/s^2 of turn, 15 deg of bank) and the speed it asks varies between 13.1 and
#   15.9 m/s: flyable inside [10, 20] m/s. Its axis and centre are set so that it starts where the
#   leader is at t = 0 ([150, 0, -50]) along its course (north) at its speed (15 m/s). (A whole
#   eight at a uniform angle rate asks between 0.47 and 1 times its top speed: not flyable by a
#   plane whose envelope is [10, 20] m/s, so the run flies the lobe.)
# - Formation: two diamonds of Case 1 in a row, 20 m steps, the rear row 5 m higher.
# - Sensing graph: a two-level tree (the note's proposal) where uav7 and uav8 sense two UAVs each
#   (their reference is the mean of what their two neighbours imply).
# - Start: as Cases 1-3 (the planes boot in flight at 50 m, 15 m/s north, fly on for 10 s,
#   plane_start: airborne), each follower 6-8 m from its slot.
name: dmpc2022_case4_eight
description: >
  Seed 001 (DMPC from relative information, 2022) Case 4: eight planes along a changing-radius
  stretch of a figure eight; the followers on relative measurements of their neighbours only.
seed: 0                      # nothing is random (paper Assumption 2)
origin:                      # our choice (as Case 1)
  lat_deg: 36.6512
  lon_deg: 117.1201
  alt_m: 50.0
duration_s: 20               # paper: 200 steps of 0.1 s
takeoff_alt_m: 50.0          # our choice

vehicles:
  # spawn = slot + the start offset (our choice); every plane starts at 50 m.
  - {id: uav1, type: plane, spawn_ned_m: [0.0, 0.0, 0.0], spawn_yaw_rad: 0.0}
  - {id: uav2, type: plane, spawn_ned_m: [-16.0, -26.0, 0.0], spawn_yaw_rad: 0.0}
  - {id: uav3, type: plane, spawn_ned_m: [-26.0, 24.0, 0.0], spawn_yaw_rad: 0.0}
  - {id: uav4, type: plane, spawn_ned_m: [-34.0, 4.0, 0.0], spawn_yaw_rad: 0.0}
  - {id: uav5, type: plane, spawn_ned_m: [-45.0, -44.0, 0.0], spawn_yaw_rad: 0.0}
  - {id: uav6, type: plane, spawn_ned_m: [-35.0, 45.0, 0.0], spawn_yaw_rad: 0.0}
  - {id: uav7, type: plane, spawn_ned_m: [-64.0, -14.0, 0.0], spawn_yaw_rad: 0.0}
  - {id: uav8, type: plane, spawn_ned_m: [-55.0, 15.0, 0.0], spawn_yaw_rad: 0.0}

formations:
  double_diamond:
    slots_m:                 # relative to UAV1, inertial frame (our choice)
      uav1: [0.0, 0.0, 0.0]
      uav2: [-20.0, -20.0, 0.0]
      uav3: [-20.0, 20.0, 0.0]
      uav4: [-40.0, 0.0, -5.0]
      uav5: [-40.0, -40.0, 0.0]
      uav6: [-40.0, 40.0, 0.0]
      uav7: [-60.0, -20.0, -5.0]
      uav8: [-60.0, 20.0, -5.0]

leader:
  type: vehicle
  vehicle: uav1
  trajectory:                # our choice (above)
    type: eight
    center_ned_m: [-40.13137, -99.73097, -50.0]
    half_length_m: 269.00755
    period_s: 78.539816      # angular rate 0.08 rad/s
    width_ratio: 0.7
    axis_yaw_rad: 0.0293291
    phase_rad: 0.8

planner:
  type: dmpc_relative
  rate_hz: 10.0              # paper: sampling time 0.1 s
  max_input_mps2: 12.0       # paper (read as m/s^2)
  max_velocity_mps: 20.0     # paper
  max_input_change_mps2: 10.0  # paper: per 0.1 s step (our reading)
  sensing_graph:             # our choice: [from, to], 'to' senses 'from'
    - [uav1, uav2]
    - [uav1, uav3]
    - [uav1, uav4]
    - [uav2, uav5]
    - [uav3, uav6]
    - [uav2, uav7]
    - [uav4, uav7]
    - [uav3, uav8]
    - [uav4, uav8]

events:
  - {type: formation, t_s: 0, formation: double_diamond}

criteria:
  # The paper gives no number ("relatively quickly"). Our limit: three quarters of the run; measured 9.1 s.
  pair_distance_settle_max_s: 15.0
  max_speed_max_mps: 20.0    # paper's velocity limit; our plane's FW_AIRSPD_MAX
  min_separation_m: 15.0     # our choice
  planner_fallbacks_max: 0
