"""Zhao 2012 ch. 5: input-hold, variable-horizon MPC over a fast onboard loop
(docs/methods/zhao2012.md).

config.py declares the mission's `planner: {type: hold_mpc}` section; the other modules are the
planner's pieces (planner.py: the Planner adapter).
"""
