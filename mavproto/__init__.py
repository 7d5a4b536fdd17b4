"""MAVLink protocol definitions shared by the ground station and the vehicles.

Neither `gcs` nor `sitl` may import the other, yet both must agree on datagram parsing,
PX4 custom-mode numbers and SET_POSITION_TARGET type masks; those live here, once.
"""
