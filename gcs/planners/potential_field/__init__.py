"""Liao 2014 potential field + consensus formation control (docs/methods/liao2014.md).

config.py declares the mission's `planner: {type: potential_field}` section; planner.py is the
paper's equations and the Planner adapter.
"""
