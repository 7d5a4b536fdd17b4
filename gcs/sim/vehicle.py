"""One vehicle of the batch simulator, seen from the ground station: the vehicle boundary.

What the GCS hands a vehicle is a planner's `SetpointCommand` in the shared frame (None: not
commanded); what the vehicle flies is its own `vehicles.control.setpoint.Setpoint` in its home
frame (NaN: not commanded). `to_setpoint` is the one conversion between the two, here at the
boundary as the MAVLink link does it on the wire (the frame shift: gcs/frames.py). What the GCS
reads back is the vehicle's navigation estimate, moved into the shared frame.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod

import numpy as np

from gcs.frames import command_in_home_frame, position_in_shared_frame
from gcs.planners.base import SetpointCommand, VehicleObservation
from vehicles.control.setpoint import NAN3, Setpoint
from vehicles.frames import euler_from_quat
from vehicles.simulated_plane import SimulatedPlane
from vehicles.simulated_quad import SimulatedQuad


def _vector(v) -> tuple[float, float, float]:
    if v is None:
        return NAN3
    a = np.asarray(v, dtype=float)
    return (float(a[0]), float(a[1]), float(a[2]))


def _scalar(x: float | None) -> float:
    return math.nan if x is None else float(x)


def to_setpoint(cmd: SetpointCommand, home_ned_m: np.ndarray, max_thrust_n: float = math.nan) -> Setpoint:
    """A planner command in the shared frame -> the Setpoint a vehicle at `home_ned_m` flies.
    A quad's attitude target takes its thrust fraction of `max_thrust_n` (as the SITL does,
    sitl/autopilot/quad_attitude.py)."""
    own = command_in_home_frame(cmd, home_ned_m)
    if cmd.is_attitude_target:
        return Setpoint(
            yaw_rad=_scalar(cmd.yaw_rad),
            roll_rad=_scalar(cmd.roll_rad),
            pitch_rad=_scalar(cmd.pitch_rad),
            thrust_n=_scalar(cmd.thrust_fraction) * max_thrust_n,
        )
    return Setpoint(
        position_ned_m=_vector(own.position_ned_m),
        velocity_ned_mps=_vector(own.velocity_ned_mps),
        acceleration_ned_mps2=_vector(own.acceleration_ned_mps2),
        yaw_rad=_scalar(own.yaw_rad),
        yaw_rate_radps=_scalar(own.yaw_rate_radps),
        pitch_rad=_scalar(own.pitch_rad),
        airspeed_mps=_scalar(own.airspeed_mps),
    )


class SimVehicle(ABC):
    """What the batch simulator needs of a vehicle (subclasses: gcs/sim/quad.py, gcs/sim/plane.py).

    id; home_ned_m: its home (spawn) in the shared frame; setpoint: what it flies, in its own
    frame, held until the next `send`; `sim`: its SimulatedQuad or SimulatedPlane. Subclasses
    implement `tick(dt_s)`: one physics step on the current setpoint.
    """

    id: str
    home_ned_m: np.ndarray
    setpoint: Setpoint
    sim: SimulatedQuad | SimulatedPlane

    @abstractmethod
    def tick(self, dt_s: float) -> None: ...

    def send(self, cmd: SetpointCommand) -> None:
        """A planner command (shared frame) becomes the setpoint it flies from now on."""
        max_thrust = (
            4.0 * self.sim.params.rotor_max_thrust_n if isinstance(self.sim, SimulatedQuad) else math.nan
        )
        self.setpoint = to_setpoint(cmd, self.home_ned_m, max_thrust)

    def observation(self) -> VehicleObservation:
        """What the GCS sees of it: its own navigation estimate, in the shared frame."""
        e = self.sim.estimate()
        roll, pitch, yaw = euler_from_quat(e.attitude_q)
        return VehicleObservation(
            position_in_shared_frame(e.position_ned_m, self.home_ned_m),
            np.array(e.velocity_ned_mps),
            yaw,
            roll_pitch_rad=(roll, pitch),
        )

    def truth(self) -> tuple[np.ndarray, np.ndarray]:
        """Its true position (shared frame) and velocity, for the trace."""
        s = self.sim.state
        return position_in_shared_frame(s.position_ned_m, self.home_ned_m), np.array(s.velocity_ned_mps)
