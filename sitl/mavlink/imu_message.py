"""HIGHRES_IMU from the simulated IMU: what PX4 streams on request (MAVSDK's `telemetry.imu()`).

The accelerometer measures the specific force in the body frame (FRD): the true acceleration
minus gravity, rotated into the body, plus the IMU's accelerometer bias and noise when the
sensors are not ideal (vehicles/sensors.py Imu). The gyro is the body rate the navigation sees
(truth + the gyro error). Magnetometer: a fixed Earth field (our choice: 0.21 G north, 0.43 G
down, about central Europe, where PX4 SITL's default home is) rotated into the body. Pressure:
the ISA atmosphere at the vehicle's altitude above mean sea level. Only sent while the client
asks for it (SET_MESSAGE_INTERVAL / REQUEST_MESSAGE), as PX4 does on its normal link.
"""

from __future__ import annotations

import math

from vehicles.frames import rotation_matrix_from_quat
from vehicles.sensors import GRAVITY_MPS2

EARTH_FIELD_NED_GAUSS = (0.21, 0.0, 0.43)
ISA_SEA_LEVEL_HPA = 1013.25
ISA_TEMPERATURE_C = 15.0
FIELDS_UPDATED = 0x1FFF  # acc, gyro, mag (3 each), abs + diff pressure, pressure altitude, temperature


def _to_body(r, v) -> tuple[float, float, float]:
    """R^T v: a NED vector in the body frame (R rotates body to NED)."""
    return (
        r[0][0] * v[0] + r[1][0] * v[1] + r[2][0] * v[2],
        r[0][1] * v[0] + r[1][1] * v[1] + r[2][1] * v[2],
        r[0][2] * v[0] + r[1][2] * v[1] + r[2][2] * v[2],
    )


def isa_pressure_hpa(altitude_amsl_m: float) -> float:
    """Static pressure of the International Standard Atmosphere (troposphere)."""
    return ISA_SEA_LEVEL_HPA * (1.0 - 2.25577e-5 * altitude_amsl_m) ** 5.25588


def highres_imu_fields(sim, time_usec: int, altitude_amsl_m: float) -> tuple:
    """The HIGHRES_IMU fields (time_usec .. id) of the simulated vehicle `sim` now."""
    s = sim.state
    r = rotation_matrix_from_quat(s.attitude_q).tolist()
    an, ae, ad = s.acceleration_ned_mps2
    imu = getattr(getattr(sim, "navigation", None), "imu", None)
    bn, be, bd = imu.accel_bias_mps2 if imu is not None else (0.0, 0.0, 0.0)
    ax, ay, az = _to_body(r, (an + bn, ae + be, ad + bd - GRAVITY_MPS2))
    gx, gy, gz = sim.estimate().body_rates_radps
    mx, my, mz = _to_body(r, EARTH_FIELD_NED_GAUSS)
    pressure = isa_pressure_hpa(altitude_amsl_m)
    if not math.isfinite(pressure):
        pressure = 0.0
    return (time_usec, ax, ay, az, gx, gy, gz, mx, my, mz, pressure, 0.0, altitude_amsl_m,
            ISA_TEMPERATURE_C - 0.0065 * altitude_amsl_m, FIELDS_UPDATED, 0)  # fmt: skip
