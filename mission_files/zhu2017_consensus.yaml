# Zhu, Zhang, Yan, Qu (2017), "Three-dimensional formation keeping of multi-UAV based on consensus",
# J. Cent. South Univ. 24(6), section 5: three fixed-wing UAVs keep a 3-D triangle by second-order
# consensus with path-guidance reference states (gcs/planners/consensus/), flown by NDI on a
# nonlinear 6-DOF airframe, along waypoints A -> B -> C and then round a counter-clockwise circle
# about A. Method note: docs/methods/zhu2017_consensus.md (what the paper gives, what we chose).
#
# The planes are the 6-DOF Aerosonde with Zhu's NDI flight control (vehicles/fixed_wing_6dof.py,
# vehicles/control/fixed_wing_ndi.py: cruise 39 m/s, V_max 47 m/s, the paper's figures):
# `plane_model: 6dof` on every vehicle, booted in flight (`plane_start: airborne`, the default).
# Nothing is noisy: the paper's simulation has no sensor noise and no wind.
name: zhu2017_consensus
description: >
  Zhu 2017 section 5: three 6-DOF planes start scattered, form the 4 m triangle (U2 and U3 4 m
  below U1) by consensus within 600 s and keep it along A(0,0,100) -> B(9600,6400,500) ->
  C(0,6400,400) and two laps of a 1000 m counter-clockwise circle about A, at V_ref = 39 m/s.
seed: 0                        # nothing is random (no noise)
origin:                        # Chang'an University, Xi'an: the paper's university (ours)
  lat_deg: 34.2355
  lon_deg: 108.9174
  alt_m: 410.0
duration_s: 1000               # paper: simulation time 1000 s
takeoff_alt_m: 100.0           # the formation starts at A's altitude, 100 m (paper A(0, 0, 100))

vehicles:
  # The start: "not in formation: distances of dozens of metres, different headings" (paper;
  # Table 1 is lost). The note's proposal (ours): U1 at A heading 30 deg, U2 30 m behind / 20 m
  # east 4 m lower heading 50 deg, U3 the farthest behind (80 m / -40 m, 10 m lower, heading 0):
  # the one that "pursues the other two with high speed during the first 300 s". The planes start
  # airborne at takeoff_alt_m above their spawn point (the spawn's down shifts the start
  # altitude: 100, 96, 90 m), at cruise airspeed (39 m/s) on spawn_yaw_rad.
  - {id: uav1, type: plane, plane_model: 6dof, dialect: px4, spawn_ned_m: [0.0, 0.0, 0.0], spawn_yaw_rad: 0.5236}
  - {id: uav2, type: plane, plane_model: 6dof, dialect: px4, spawn_ned_m: [-30.0, 20.0, 4.0], spawn_yaw_rad: 0.8727}
  - {id: uav3, type: plane, plane_model: 6dof, dialect: ardupilot, spawn_ned_m: [-80.0, -40.0, 10.0], spawn_yaw_rad: 0.0}

formations:
  # "An equilateral triangle with side length 4 m; U2 and U3 fly 4 m lower than U1" (paper). Both
  # cannot hold in 3-D (U1 would be straight above), so the 4 m side is the horizontal triangle and
  # the 4 m drop comes on top (note section 5): U1 at the front apex, U2 left and U3 right,
  # 3.464 m behind; pair distances U1-U2 = U1-U3 = 5.657 m, U2-U3 = 4 m. Orientation: ours.
  triangle:
    slots_m:
      uav1: [0.0, 0.0, 0.0]
      uav2: [-3.464, -2.0, 4.0]
      uav3: [-3.464, 2.0, 4.0]

leader:
  # The formation is measured against U1, the root of the graph below (the report's slot errors:
  # U2 and U3 against U1 turned with U1's course); every plane is commanded by the planner.
  type: vehicle
  vehicle: uav1
  formation_frame: course
  trajectory:
    type: route
    speed_mps: 39.0            # V_ref (paper); the route's timetable, for the dashboard and the report
    waypoints_ned_m:
      - [0.0, 0.0, -100.0]       # A (paper: x = north, y = east, z = altitude up)
      - [9600.0, 6400.0, -500.0] # B
      - [0.0, 6400.0, -400.0]    # C
      # The paper flies "A -> B -> C firstly" (the arrow is lost), then the circle about A. Ours:
      # the last leg runs from C toward A and ends where it touches the circle (8.99 deg east of
      # north, at A's altitude), so the formation joins the circle without a turn.
      - [987.72, 156.25, -100.0]
    # A turn is "part of a circle" (paper section 3.2.2); its radius is ours (bank 17 deg at 39 m/s).
    turn_radius_m: 500.0
    circle: {center_ned_m: [0.0, 0.0, -100.0], radius_m: 1000.0, clockwise: false}

planner:
  type: consensus
  rate_hz: 5.0                 # operation step 0.2 s (paper)
  reference_speed_mps: 39.0    # V_ref (paper)
  graph:
    # Fig. 4 is lost. Ours (the note's proposal): U1 is the root (it hears nobody and flies the
    # path), U2 and U3 hear U1 and each other. [from, to]: `to` receives `from`'s position and velocity.
    edges: [[uav1, uav2], [uav1, uav3], [uav2, uav3], [uav3, uav2]]
  gamma_s: 2.0                 # paper: gamma > 1; 2 (the note's proposal)
  max_airspeed_mps: 47.0       # V_max (paper)

events:
  - {type: formation, t_s: 0, formation: triangle}

criteria:
  # Slot errors: U2 and U3 against U1 (the leader), in U1's course frame, from 600 s on (ours: the
  # paper's "formation keeping in 600 s").
  steady_state_settle_s: 600
  slot_error_max_m: 0.5              # ours
  pair_distance_settle_max_s: 600    # "the team achieves formation keeping in 600 s" (paper)
  formation_error_settle_max_s: 600  # "the errors ... approach 0 within 600 s" (paper)
  max_speed_max_mps: 47.0            # V_max (paper)
  min_separation_m: 2.0              # ours: no collision avoidance in the paper; never closer than 2 m
