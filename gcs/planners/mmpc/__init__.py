"""Zhao 2012 ch. 4: multiplexed robust decentralized MPC with obstacles and formation splits
(docs/methods/zhao2012.md).

config.py declares the mission's `planner: {type: mmpc}` section; the other modules are the
planner's pieces (planner.py: the Planner adapter).
"""
