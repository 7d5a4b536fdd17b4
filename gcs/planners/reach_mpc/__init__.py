"""reach_mpc: Zhao 2012 chapter 6, an MPC commanding Euler angles + thrust inside a reachable
safe envelope (docs/methods/zhao2012_ch6_reach.md)."""
