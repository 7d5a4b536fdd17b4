"""A centralized formation MPC over the stacked fleet: the baseline Zhao 2012 decentralizes
(docs/methods/zhao2012.md).

config.py declares the mission's `planner: {type: central_mpc}` section; the other modules are
the planner's pieces (planner.py: the Planner adapter).
"""
