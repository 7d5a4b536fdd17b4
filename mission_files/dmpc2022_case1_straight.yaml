# DMPC leader-follower formation of fixed-wing UAVs from neighbour relative information (seed 001,
# Hindawi Math. Probl. Eng. 2022, article 7316009), section 5, Case 1: straight flight.
# Method note: docs/methods/dmpc_relative_sensing_2022.md (section 4: the cases; section 6: claims 1-10).
#
# The paper (text only; its tables and figures are lost): four UAVs, UAV1 the leader, the only one
# that knows the reference line; 0.1 s sampling, 200 steps (20 s); per axis |u| <= 12, |v| <= 20 m/s,
# acceleration change <= 10 m/s^2; "the distance converges after about 4.3 s" (Fig. 5(b)).
# Lost: Table 1 (initial states, desired relative positions, the reference line), Fig. 4 (topology).
# Everything below that is not one of those numbers is OUR choice, marked as such.
#
# Our UAV: the project's low-order fixed-wing (vehicles/fixed_wing.py: PX4 default speeds, airspeed
# envelope [10, 20] m/s = FW_AIRSPD_MIN / FW_AIRSPD_MAX, bank limit 50 deg = FW_R_LIM, airspeed lag
# 5 s, heading lag 0.75 s). Flyable: 15 m/s cruise (FW_AIRSPD_TRIM), straight.
#
# Start (plane_start: airborne): the planes boot in flight at takeoff_alt_m above their spawn, at
# 15 m/s on spawn_yaw_rad (north), and fly on for 10 s before the mission clock starts (t = 0): the
# leader is then at [150, 0, -50], where the reference line starts. Cases 1-3 share this start
# (Table 1 is shared by cases 1-3 in the paper; its values are lost): every follower 7-8 m from its
# slot (our choice; with these offsets the distances settle near the paper's 4.3 s).
name: dmpc2022_case1_straight
description: >
  Seed 001 (DMPC from relative information, 2022) Case 1: four planes, the leader on a straight
  reference line, the followers on relative measurements of their sensing-graph neighbours only.
seed: 0                      # nothing is random (the paper's Assumption 2: no wind, no sensor noise)
origin:                      # our choice: Jinan, Shandong (the paper's funder is the Shandong NSF)
  lat_deg: 36.6512
  lon_deg: 117.1201
  alt_m: 50.0
duration_s: 20               # paper: 200 steps of 0.1 s
takeoff_alt_m: 50.0          # our choice: the planes fly at 50 m

vehicles:
  # spawn = slot + the start offset (our choice): uav2 (+4, -6), uav3 (-6, +4), uav4 (+6, +4) m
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
  trajectory:                # our choice: north at the cruise airspeed, from where the leader is at t = 0
    type: line
    start_ned_m: [150.0, 0.0, -50.0]
    constant_velocity_ned_mps: [15.0, 0.0, 0.0]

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
  # Paper: distances converge after about 4.3 s; our acceptance window +- 1 s (the note's section 6,
  # claim 5), tolerance the report's default max(2 % of the distance, 0.5 m). Measured 4.4 s.
  pair_distance_settle_max_s: 5.3
  max_speed_max_mps: 20.0    # paper's velocity limit; our plane's FW_AIRSPD_MAX (no wind)
  min_separation_m: 15.0     # our choice (2 m span planes; measured 21.5 m)
  planner_fallbacks_max: 0   # every QP solves (measured 0)
