"""A centralized formation MPC over the stacked fleet: the baseline Zhao 2012 decentralizes
(docs/methods/zhao2012_mpc_ch1-4.md; its implementation notes: how central_mpc got here).

config.py declares the mission's `planner: {type: central_mpc}` section; planner.py is the
Planner adapter; its pieces: model.py (the fleet's position loops, delay, limits, tracking law),
layout.py and fleet_qp.py (the sparse QP), cost.py, constraints.py (box, pair and obstacle
rows), deadlocks.py, reference.py (measured state, formation equilibrium), fallbacks.py.
"""
