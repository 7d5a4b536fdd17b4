"""Zhao 2012 ch. 3: each fixed-wing wingman's pair MPC on its leader (docs/methods/zhao2012.md).

config.py declares the mission's `planner: {type: pair_mpc}` section; planner.py is the pair
model, its MPC and the Planner adapter.
"""
