"""Moved to gcs/sim/lossy_proxy.py (shared with benchmarks/bench_faults.py)."""

from gcs.sim.lossy_proxy import LossyProxy

__all__ = ["LossyProxy"]
