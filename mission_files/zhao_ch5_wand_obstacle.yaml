# Zhao 2012 thesis, chapter 5 flight test (Section 5.7, Figs. 5.6-5.10; spec zhao2012_mpc_ch5-7.md
# §6.1): one AscTec Hummingbird follows a hand-held, Vicon-tracked wand (the virtual leader) at the
# offset L = [0, 0.7, -0.9] m while the wand is moved around a 100 x 100 mm square obstacle, in
# the ~1 m/s draught of the lab's wall fans, for about 10 minutes.
# Planner: gcs/planners/hold_mpc/ (input hold N = 5, Td = 0.04 s, variable horizon, tightened
# constraints, Table 5.1); onboard: robust feedback linearization (controller rfl).
# Frame: the shared NED frame; the lab floor is d = 0, the wand flies at 1.0 m (d = -1.0).
name: zhao2012_ch5_wand_obstacle
description: >
  Zhao 2012 ch. 5: a Hummingbird holds [0, 0.7, -0.9] m from a scripted wand that circles a
  100 x 100 mm obstacle; the wand's path is chosen so that the follower's slot path runs straight
  through the obstacle once per lap, so the MPC has to take the follower around it. 1 m/s gusts.
seed: 5
origin:                      # NTU, Singapore (the thesis's UAV lab)
  lat_deg: 1.3483
  lon_deg: 103.6831
  alt_m: 20.0
duration_s: 600              # "about 10 minutes" of continuous formation flight (Fig. 5.10)
takeoff_alt_m: 1.5           # indoor: a Vicon room, below the 3 m ceiling
vehicles:
  - id: uav1
    type: quad
    controller: rfl          # thesis §5.5: robust feedback linearization bottom layer
    airframe: hummingbird    # Table 5.2
    spawn_ned_m: [-2.5, 0.5, 0.0]   # 1 m behind the first slot, clear of the inflated obstacle
formations:
  wand:
    # L = [0, 0.7, -0.9] m relative to the wand (thesis §5.7: 0.7 m to the side, 0.9 m above,
    # NED z down). Relative to the leader itself: slot_of omitted.
    slots_m: {uav1: [0.0, 0.7, -0.9]}
leader:
  type: virtual
  motion: linear             # the wand moves smoothly by hand: straight legs at ~0.25 m/s
  # A 3.0 x 1.95 m rectangle around the obstacle (it encloses the obstacle at the origin), first
  # held 10 s at its first corner while the follower takes off into formation. Its west leg runs
  # at e = -0.45, so the follower's slot (0.7 m east) runs along e = +0.25: through the obstacle
  # grown by the vehicle radius (|e| < 0.32) every lap (36 s per lap: legs of 12 s and 9 s), so
  # avoidance is exercised 16 times.
  waypoints:
    - {t_s: 0, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 10, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 22, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 31, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 43, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 52, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 64, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 73, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 85, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 94, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 106, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 115, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 127, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 136, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 148, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 157, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 169, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 178, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 190, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 199, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 211, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 220, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 232, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 241, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 253, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 262, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 274, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 283, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 295, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 304, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 316, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 325, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 337, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 346, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 358, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 367, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 379, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 388, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 400, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 409, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 421, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 430, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 442, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 451, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 463, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 472, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 484, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 493, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 505, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 514, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 526, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 535, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 547, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 556, ned_m: [-1.5, -0.45, -1.0]}
    - {t_s: 568, ned_m: [1.5, -0.45, -1.0]}
    - {t_s: 577, ned_m: [1.5, 1.5, -1.0]}
    - {t_s: 589, ned_m: [-1.5, 1.5, -1.0]}
    - {t_s: 600, ned_m: [-1.5, 1.5, -1.0]}
  yaw: [{t_s: 0, yaw_rad: 0.0}]
planner:
  type: hold_mpc             # Table 5.1 values; Q_f and W are project choices (zhao2012_mpc_ch5-7.md §10)
  rate_hz: 50                # the ~50 Hz Xbee uplink of position + velocity references
  hold_steps: 5              # N
  model_step_s: 0.04         # Td (Ts = N Td = 0.2 s)
  max_horizon_blocks: 20
  max_horizontal_speed_mps: 2.0
  max_vertical_speed_mps: 1.2
  target_position_m: 0.1
  target_velocity_mps: 0.2
  disturbance_mps2: 0.5      # covers the 1 m/s gust: drag 0.25 N/(m/s) / 0.68 kg = 0.37 m/s^2
obstacles:
  # The 100 x 100 mm square of Table 5.1, floor to ceiling. margin_m = the Hummingbird's radius
  # 0.27 m (rotor tip to centre: arm 0.17 m + 0.10 m propeller) + 0.18 m safety for the tracking
  # error of the real vehicle about the MPC reference x_m in a 1 m/s gust (the rfl loop's
  # ~0.1 m while the plan bends round the obstacle).
  - {id: box, type: prism, vertices_ne_m: [[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]],
     alt_range_m: [0.0, 3.0], margin_m: 0.45}
events:
  - {type: formation, t_s: 0, formation: wand}
environment:
  # The wall fans: 1-cosine gusts of 1 m/s (4 s long, every 20 s) all through the mission.
  gusts:
    - {start_s: 0.0, duration_s: 4.0, peak_ned_mps: [0.6, 0.8, 0.0], period_s: 20.0}
criteria:
  steady_state_settle_s: 15
  # The slot runs through the obstacle for ~5 s per 36 s lap, where the follower waits beside it
  # and then goes round: measured in-process (tests/test_hold_mpc.py, first 60 s, 1 m/s gusts)
  # 0.22 m RMS over the run after 8 s, 0.10 m RMS where the slot is > 1 m from the obstacle,
  # 0.71 m at worst (beside the obstacle); no planner fallback; closest approach 0.50 m
  # (horizontal, to the box itself).
  # Over MAVLink (estimates 20-100 ms old, the 50 Hz stream, the planner in the GCS loop) at 5x:
  # 0.32-0.35 m RMS and 1.32-1.41 m at worst over a 2 min slice and the whole 10 min file. The
  # worst case is geometric: while the slot is inside the box the follower waits at the box's
  # inflated face, up to ~1.4 m from it; 2 m bounds that wait, 0.45 m RMS the whole flight.
  slot_error_rms_max_m: 0.45
  slot_error_max_m: 2.0
