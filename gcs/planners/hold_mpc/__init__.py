"""Zhao 2012 ch. 5: input-hold, variable-horizon MPC over a fast onboard loop
(docs/methods/zhao2012_mpc_ch5-7.md, §10 for the implementation).

config.py declares the mission's `planner: {type: hold_mpc}` section; the other modules are the
planner's pieces: model.py (the hover model of the airframe), constraints.py (the rows and
their tightening), horizon_qp.py (one horizon's QP), references.py (the slot path and the
obstacle rows), search.py (choosing H), fallback.py (the terminal law), plan.py (plans and
reports), core.py (one follower's MPC update), planner.py (the Planner adapter).
"""
