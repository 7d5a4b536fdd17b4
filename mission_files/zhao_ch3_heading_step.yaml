# Zhao 2012 (NTU thesis), chapter 3, section 3.2.5: a leader-wingman pair in formation, the leader
# turns 60 degrees at once, the wingman's pair MPC (gcs/planners/pair_mpc/) keeps it out of the
# x_min / y_min box and brings it back to its nominal separation.
# Spec: docs/methods/zhao2012_mpc_ch1-4.md sections 2.x and 7 (claims 1-5).
#
# The thesis flies a "generic fixed-wing UAV" at 2 m/s with 2 m separations. Our plane
# (vehicles/fixed_wing.py, a 2 kg, 2 m span trainer) cannot fly below 10 m/s and 2 m is less than
# its span, so the case is SCALED: same time constants and sample time, every length and speed
# x 7.5 (= 15 m/s / 2 m/s). The relative kinematics (3.6)-(3.7) are invariant under that scaling
# (x -> k x, V -> k V, headings and time unchanged), so the geometry of the manoeuvre is the
# thesis's, 7.5 times larger.
#
# Measured time constants of our plane under velocity setpoints (in-process, SimPlaneVehicle of
# gcs/sim/plane.py at 400 Hz, 40 m, still air; step from straight and level at 15 m/s;
# tau = least-squares fit of ln(1 - fraction) between 10 % and 90 % of the step, and the 63 % time):
#   speed 15 -> 16, 15 -> 14, 15 -> 17 m/s:   tau_v = 5.00 s   (63 % at 5.00 s)
#   course 0 -> 5, 10, 20 deg:                 tau_psi = 0.75 s (63 % at 0.76 s)
#   course 0 -> 60 deg:                        63 % at 0.92 s: the turn rate saturates at
#                                              g tan(50 deg) / 15 m/s = 0.78 rad/s (bank limit)
# (the low-order plane IS the thesis's first-order speed/heading autopilot, (3.13)-(3.14), and the
# guidance turns a velocity setpoint into exactly those commands in still air), so
# tau_v_s = 5.0 and tau_psi_s = 0.75, the thesis's values. The 60 deg leader step is flown at the
# bank limit (the leader turns a little slower than the MPC's model of it predicts: the
# separation grows less than predicted, which is the safe side). The wingman's heading command
# slews at most 0.07 rad / 0.2 s = 0.35 rad/s: a 28 deg bank at 15 m/s, inside the limit.
# The measurement is reproduced by tests/test_pair_mpc.py::test_plane_time_constants.
name: zhao_ch3_heading_step
description: >
  Zhao 2012 section 3.2.5 scaled to a 15 m/s trainer: the leader turns 60 deg at t = 10 s, the
  wingman's pair MPC keeps x >= 7.5 m, y >= 7.5 m and recovers the 15 m / 15 m separation.
seed: 0                      # nothing is random here (no noise)
origin:                      # NTU, Singapore: the thesis's university
  lat_deg: 1.3483
  lon_deg: 103.6831
  alt_m: 20.0
duration_s: 60               # 10 s straight, the turn, 50 s to recover and hold (thesis: >= ~10 s shown)
takeoff_alt_m: 40.0          # project choice: both planes fly level at 40 m (the model is planar, (3.8))
plane_start: airborne        # (the default) both start in flight at 40 m, 15 m/s, heading north, 10 s
                             # before t = 0, in the batch simulator and over MAVLink alike

vehicles:
  # The planes start in formation (the thesis's pair is in formation before the turn): the
  # wingman at (-x_bar, -y_bar) = (-15, -15) m from the leader, both heading north. Both start
  # airborne (plane_start) at takeoff_alt_m at cruise airspeed on spawn_yaw_rad.
  - {id: lead, type: plane, spawn_ned_m: [0.0, 0.0, 0.0], spawn_yaw_rad: 0.0}
  - {id: wing, type: plane, spawn_ned_m: [-15.0, -15.0, 0.0], spawn_yaw_rad: 0.0}

formations:
  pair:
    slots_m:
      lead: [0.0, 0.0, 0.0]
      # wingman slot = leader slot + (-x_bar, -y_bar, 0): x_bar = y_bar = 2 m x 7.5 = 15 m, the
      # leader ahead and to the wingman's right (y > 0 = leader to starboard, thesis Fig. 3.1).
      wing: [-15.0, -15.0, 0.0]

leader:
  type: vehicle
  vehicle: lead
  # The thesis's "leader is turning 60 degree immediately", after 10 s of steady formation. The
  # turn is to the right, AWAY from the wingman: the case the thesis's constraints allow. A turn
  # toward the wingman at these rate limits makes y >= y_min infeasible within the first second
  # (the wingman cannot turn 60 deg as fast as the leader); the planner then falls back and
  # releases the violated bound to recover (gcs/planners/pair_mpc/, tests).
  heading: [{t_s: 0, yaw_rad: 0.0}, {t_s: 10, yaw_rad: 1.0472}]
  speed_mps: 15.0            # formation speed: cruise airspeed (PX4 FW_AIRSPD_TRIM); thesis 2 m/s x 7.5

planner:
  type: pair_mpc
  rate_hz: 5.0               # Ts = 0.2 s (thesis); time is not scaled
  tau_v_s: 5.0               # measured (above) = thesis
  tau_psi_s: 0.75            # measured (above) = thesis
  horizon_steps: 20          # N2 (thesis)
  control_horizon_steps: 3   # Nu (thesis)
  effort_weight: 0.5         # lambda: not given by the thesis; the planner's default (see its docstring)
  max_delta_speed_mps: 1.5   # thesis 0.2 m/s per step x 7.5 (a speed, scaled)
  max_delta_heading_rad: 0.07  # thesis; an angle, not scaled
  min_separation_x_m: 7.5    # thesis x_min = 1 m x 7.5
  min_separation_y_m: 7.5    # thesis y_min = 1 m x 7.5; with x >= 7.5 the planes stay >= 10.6 m apart
  terminal_constraint: false # the thesis's section 3.2.5 run does not say; with Nu = 3 it makes this
                             # turn infeasible (3 moves of 0.07 rad cannot reach the new heading)
  # Our plane's airspeed envelope is [10, 20] m/s (PX4 FW_AIRSPD_MIN / MAX); 1 m/s inside it so the
  # guidance never clamps the command (the thesis's unconstrained wingman reaches 1.45 x V in this
  # turn, 21.8 m/s scaled: the upper bound is active here).
  max_speed_mps: 19.0
  min_speed_mps: 11.0

events:
  - {type: formation, t_s: 0, formation: pair}

criteria:
  min_separation_m: 10.0     # what x >= 7.5, y >= 7.5 guarantee (10.6 m); measured minimum 21 m
  steady_state_settle_s: 35  # the turn at 10 s + the 20 s recovery of spec claim 3 + 5 s margin
  # Spec claim 3's 0.1 m x 7.5 = 0.75 m: measured < 0.001 m in the batch simulator after 35 s,
  # 0.011 m at most (0.006 m RMS) over MAVLink in lockstep, from the airborne start (from
  # plane_start: runway, the two take-off loiters, the same; 0.96 m at most in an earlier wall-clock
  # run at 10x). The thesis's number:
  slot_error_max_m: 0.75
  slot_error_rms_max_m: 0.5  # project choice (the thesis gives none)
  planner_fallbacks_max: 5   # batch: none; over MAVLink 0-2 per run (a noisy estimate, the previous plan flown)
