"""Moved to gcs/sim/fault_flight.py (shared with benchmarks/bench_faults.py)."""

from gcs.sim.fault_flight import fly_through_proxy

__all__ = ["fly_through_proxy"]
