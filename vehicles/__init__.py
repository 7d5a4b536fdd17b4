"""Vehicle physics and onboard control (no I/O); the hot path may run compiled (vehicles/native.py)."""

from vehicles.native import extend_package_path

extend_package_path(__path__, __name__)
