# DMPC leader-follower formation of fixed-wing UAVs from neighbour relative information (seed 001,
# Hindawi Math. Probl. Eng. 2022, article 7316009), section 5, Case 3: variable turning radius.
# Method note: docs/methods/dmpc_relative_sensing_2022.md (section 4: the cases; section 6: claims 1-10).
#
# The paper: as Case 1, the reference a turn whose radius grows; tracking is good while the radius is
# small, "when the turning radius becomes larger, the formation has an error in the tracking of the
# reference line because the speed has reached the maximum value" (Fig. 7(c)); the inter-UAV
# distances still converge ("slower than when flying in a straight line") within the input limits.
# Lost: the path. Our choice: a spiral at constant turn rate whose radius grows by 2 m/s, so that the
# speed it demands, sqrt(2^2 + (omega R(t))^2), is 15 m/s at t = 0 (the leader's speed), crosses
# the 20 m/s limit at t = 15 s (second half of the run) and reaches 21.7 m/s at t = 20 s; R from
# 88.6 m to 128.6 m (at most 3.7 m/s^2 of turn, 21 deg of bank: flyable). The limit the leader meets
# is our plane's airspeed envelope, 20 m/s = FW_AIRSPD_MAX (= the paper's 20 m/s); the plane's 5 s
# airspeed lag makes it fall behind already as the demand approaches 20 m/s.
# Same start as Case 1 (the leader at [150, 0, -50], 15 m/s north at t = 0; the spiral's tangent
# there points north).
name: dmpc2022_case3_spiral
description: >
  Seed 001 (DMPC from relative information, 2022) Case 3: four planes, the leader on a spiral whose
  demanded speed crosses the 20 m/s limit at t = 15 s: it saturates, its tracking error grows, the
  inter-UAV distances still converge.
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
  trajectory:                # our choice (above): 15 m/s at t = 0, 20 m/s at t = 15 s
    type: circle
    center_ned_m: [138.18672, 87.80852, -50.0]
    radius_m: 88.59961
    angular_rate_radps: 0.1677893
    radius_rate_mps: 2.0
    phase_rad: -1.4370647    # the start's bearing from the centre, so the start velocity is north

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
  # The paper gives no number ("slower than in straight flight"). Our limit: the distances settled by
  # three quarters of the run; measured 9.4 s (the follower of a follower closes its last metre while
  # the fleet accelerates toward the airspeed limit).
  pair_distance_settle_max_s: 15.0
  max_speed_max_mps: 20.0    # the saturation: never above the 20 m/s limit (measured 19.8 m/s)
  min_separation_m: 15.0     # our choice
  planner_fallbacks_max: 0
