"""Zhao 2012 ch. 3: each fixed-wing wingman's pair MPC on its leader (docs/methods/zhao2012_mpc_ch1-4.md).

config.py declares the mission's `planner: {type: pair_mpc}` section; model.py is the pair's
kinematics and linear prediction model, mpc.py the wingman's QP, fallbacks.py what it flies when
the QP gives no plan, geometry.py the NED frame and the measurement, planner.py the Planner adapter.
"""
