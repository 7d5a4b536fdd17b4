# Zhao 2012 thesis, chapter 6 simulation (Section 6.5.3, Figs. 6.8-6.11; spec zhao2012_mpc_ch5-7.md
# §6.3): one follower quad flies the MPC + NN-adaptive formation controller behind a leader that
# makes an aggressive X then Y dash. Planner: gcs/planners/reach_mpc/ (the MPC outputs Euler angles
# + thrust, with the reachability envelope); onboard: nn_adaptive (thesis §6.3, Table 6.1).
# Frame: the shared NED frame; the thesis's X, Y are our N, E and its heights are -d.
# The thesis's "formation shape [3, 3, 0]" is the follower's distance from the leader ("keep 3
# m in both X and Y and fly at the same height"), a leader-relative offset: the follower sits 3 m
# behind in X and 3 m behind in Y, slot [-3, -3, 0] (our choice of the sign; the spec's note
# that the follower starts at the origin, already in formation, follows from it).
# The comparison run without reachability: zhao_ch6_noreach.yaml (same leader script).
name: zhao2012_ch6_noreach
description: >
  Zhao 2012 ch. 6: the leader climbs to 1.4 m in 2 s, then dashes 10 m in X and 3.5 m in Y in
  under 3 s (> 3 m/s); the follower holds [3, 3, 0] m behind it with reach_mpc + nn_adaptive.
seed: 6
origin:
  lat_deg: 1.3483
  lon_deg: 103.6831
  alt_m: 20.0
duration_s: 8.0              # the thesis's figures cover ~6 s; 8 s shows the end (our choice)
takeoff_alt_m: 0.5           # the follower hovers just off the ground before the clock starts (ours: the
                             # lowest takeoff our SITL autopilots accept, so the file flies over MAVLink)
vehicles:
  - id: uav1
    type: quad
    controller: nn_adaptive  # thesis §6.3: dynamic inversion + SHL NN + PCH
    airframe: hummingbird    # Table 5.2 (the thesis's quad model, eq. 5.1-5.2)
    spawn_ned_m: [0.0, 0.0, 0.0]   # the leader starts at (3, 3, 0): the follower is in its slot
formations:
  ch6:
    slots_m: {uav1: [-3.0, -3.0, 0.0]}   # thesis: formation shape [3, 3, 0]
leader:
  type: virtual
  motion: linear
  waypoints:
    - {t_s: 0, ned_m: [3.0, 3.0, -0.5]}    # thesis: starts at (3, 3, 0) (our 0.5 m hover)
    - {t_s: 2, ned_m: [3.0, 3.0, -1.4]}    # thesis: climbs to 1.4 m in the first 2 s
    - {t_s: 3, ned_m: [6.5, 3.0, -1.4]}    # X dash from 2 s (3.5 m/s, ours: "> 3 m/s")
    - {t_s: 5, ned_m: [13.0, 6.5, -1.4]}   # Y from 3 s: 10 m in X, 3.5 m in Y in 3 s (thesis)
    - {t_s: 8, ned_m: [13.0, 6.5, -1.4]}
  yaw:
    - {t_s: 0, yaw_rad: 0.0}
planner:
  type: reach_mpc
  reachability: false   # the thesis's comparison run (Fig. 6.8: crashes at ~4 s)
events:
  - {type: formation, t_s: 0, formation: ch6}
