"""dmpc_relative: distributed leader-follower MPC from neighbour relative information (seed 001,
2022). Method note: docs/methods/dmpc_relative_sensing_2022.md. The planner: planner.py."""
