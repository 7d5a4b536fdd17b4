# Chen & Deng 2023, "Leader-Follower UAV formation flight control based on feature modelling",
# section 5 (method note docs/methods/chen2023_leader_follower.md, sections 4 and 9): the leader
# flies the helix x = 3 cos t, y = 3 sin t, z = 2 + 0.5 t; the follower starts displaced, at
# (5, 5) against its expected (1, 1.2), and converges onto its expected position relative to the
# leader. In wind: the anti-interference test ("formation and tracking under interference",
# section 5.2); chen2023_helix.yaml is the same flight in calm air (the trajectory-tracking test).
# Planner: gcs/planners/leader_follower_smc/ (the paper's sliding mode at the formation loop per
# axis, the PIDNN switching gain, the piecewise-power reaching law); law: pid / sign_smc fly the
# paper's two baselines (Fig. 4).
# Frame: the shared NED frame, d = 0 on the ground; the paper's z is up (z = 2 + 0.5 t is d = -2 - 0.5 t).
name: chen2023_helix_wind
description: >
  Chen & Deng 2023: the leader on the helix x = 3 cos t, y = 3 sin t, z = 2 + 0.5 t; the follower
  from (5, 5) to its expected (1, 1.2) relative to the leader, by the sliding mode with the PID
  neural-network switching gain, in a steady wind with periodic gusts.
seed: 3
origin:                      # Chongqing Jiaotong University (the authors' school); the paper gives no place
  lat_deg: 29.5206
  lon_deg: 106.5631
  alt_m: 240.0
# Our choice (the paper gives no duration): 30 s is ~4.8 turns of the helix (2 pi s each) and a
# 15 m climb; the follower settles within ~10 s, which leaves 20 s (3 turns) of steady state.
duration_s: 30
takeoff_alt_m: 2.0           # the helix starts at z = 2 m (t = 0)
vehicles:
  - id: leader
    type: quad
    controller: pid          # our choice: the PX4-style cascade tracks the leader's setpoints
    airframe: chen2023_leader    # paper 5.1: M1 = 1.2 kg, I = 0.013 / 0.032 / 0.021, l = 0.25 m
    spawn_ned_m: [3.0, 0.0, 0.0]     # under the helix's start (x = 3 cos 0, y = 3 sin 0)
  - id: follower
    type: quad
    controller: pid          # our choice: the formation law sends it acceleration setpoints
    airframe: chen2023_follower  # paper 5.1: M2 = 0.933 kg, same inertia and wheelbase
    # Paper 5.1: "actual start position (5, 5)" against the expected (1, 1.2). Our reading: both
    # are positions relative to the leader (the formation frame), north and east, so the follower
    # takes off 5 m north and 5 m east of the leader's spawn and has to close 4.0 m north and
    # 3.8 m east (5.5 m) onto its slot while the leader flies away on the helix.
    spawn_ned_m: [8.0, 5.0, 0.0]
formations:
  chen:
    # The expected position (1, 1.2) m relative to the leader, at its height. The formation frame
    # turns with the leader's heading, which stays 0 (no heading schedule): the offset is fixed in
    # NED, as the paper's ground-frame "expected position".
    slots_m:
      leader: [0.0, 0.0, 0.0]
      follower: [1.0, 1.2, 0.0]
leader:
  type: vehicle
  vehicle: leader
  trajectory:                # paper 5.1: x = 3 cos t, y = 3 sin t, z = 2 + 0.5 t (m, s)
    type: circle
    center_ned_m: [0.0, 0.0, -2.0]
    radius_m: 3.0
    angular_rate_radps: 1.0  # x north, y east: north to east is positive
    climb_rate_mps: 0.5
planner:
  type: leader_follower_smc
  law: proposed
events:
  - {type: formation, t_s: 0, formation: chen}
environment:
  # The paper's disturbance is not given ("under interference", section 5.2). Ours, the note's
  # "constant plus sinusoidal disturbance" (section 8): a steady 1.8 m/s wind plus a 1-cosine gust
  # of 2.1 m/s peak, 3 s long, every 6 s, across it (the vehicles' clock: all through the flight).
  wind_ned_mps: [1.5, 1.0, 0.0]
  gusts:
    - {start_s: 0.0, duration_s: 3.0, peak_ned_mps: [1.5, -1.5, 0.0], period_s: 6.0}
criteria:
  # The paper gives no number (its results are figures without values, and the pages with the
  # tracking tests are lost): every limit is ours (method note 9.6). Measured (RMS / max after
  # 10 s): batch 0.065 / 0.106 m, over MAVLink 0.098 / 0.147 m; in the band from 3.0-3.4 s.
  steady_state_settle_s: 10.0        # the steady-state window starts 10 s into the formation
  formation_error_tolerance_m: 0.2   # the note's 0.2 m band (claim 7: "stays in a small neighbourhood")
  formation_error_settle_max_s: 10.0 # in the band by 10 s and in it to the end
  slot_error_rms_max_m: 0.15         # steady-state RMS of the follower's error
  slot_error_max_m: 0.2              # and its largest: inside the band
  min_separation_m: 1.0              # the slot is 1.56 m from the leader
