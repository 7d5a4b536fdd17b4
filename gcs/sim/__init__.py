"""In-process simulation for tests, Monte-Carlo studies and benchmarks: no sockets, no processes.

- batch.py: `simulate(mission)`, a mission's planner flying the vehicle models (quad.py: the
  quadcopter and its onboard controller; plane.py: the fixed-wing on the SITL's guidance), the
  vehicle boundary in vehicle.py;
- linear_fleet.py: fleets of linear vehicle models (Zhao 2012's position-command quad, or any
  x+ = A x + B u), with an optional input delay, driven by a planner or step by step.
"""
