"""Chen & Deng 2023 leader-follower formation by sliding mode at the formation loop
(docs/methods/chen2023_leader_follower.md, section 9).

config.py declares the mission's `planner: {type: leader_follower_smc}` section; model.py the
identified nominal model of each axis; laws.py the per-axis formation laws (the paper's sliding
mode with its PIDNN switching gain and reaching law, and the PID and sign-SMC baselines);
gain_network.py the 5-node tanh variant of the switching-gain network; planner.py the adapter.
"""
