"""Zhao 2012 ch. 4: multiplexed robust decentralized MPC with obstacles and formation splits
(method note: docs/methods/zhao2012_mpc_ch1-4.md section 3; the project's choices: its section 10).

config.py declares the mission's `planner: {type: mmpc}` section; planner.py is the Planner
adapter; model.py, qp_layout.py, snapshot.py, constraints.py, fallbacks.py and state.py its pieces.
"""
