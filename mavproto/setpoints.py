"""SET_POSITION_TARGET_LOCAL_NED type_mask bits (POSITION_TARGET_TYPEMASK) and the common masks.

A set bit means "ignore this field". MAVSDK's offboard plugin sends the masks named below
(spec mavlink_surface.md section 2.1).
"""

from __future__ import annotations

IGNORE_PX, IGNORE_PY, IGNORE_PZ = 1, 2, 4
IGNORE_VX, IGNORE_VY, IGNORE_VZ = 8, 16, 32
IGNORE_AX, IGNORE_AY, IGNORE_AZ = 64, 128, 256
FORCE_SET = 512
IGNORE_YAW, IGNORE_YAW_RATE = 1024, 2048

IGNORE_POSITION = IGNORE_PX | IGNORE_PY | IGNORE_PZ
IGNORE_VELOCITY = IGNORE_VX | IGNORE_VY | IGNORE_VZ
IGNORE_ACCELERATION = IGNORE_AX | IGNORE_AY | IGNORE_AZ

MASK_POSITION_YAW = IGNORE_VELOCITY | IGNORE_ACCELERATION | IGNORE_YAW_RATE  # 2552
MASK_VELOCITY_YAW = IGNORE_POSITION | IGNORE_ACCELERATION | IGNORE_YAW_RATE  # 2503
MASK_POSITION_VELOCITY_YAW = IGNORE_ACCELERATION | IGNORE_YAW_RATE  # 2496
MASK_POSITION_VELOCITY_ACCELERATION_YAW = IGNORE_YAW_RATE  # 2048
MASK_VELOCITY_ACCELERATION_YAW_RATE = IGNORE_POSITION | IGNORE_YAW  # 1031


def type_mask_for(
    has_position: bool, has_velocity: bool, has_acceleration: bool, has_yaw: bool, has_yaw_rate: bool
) -> int:
    mask = 0
    if not has_position:
        mask |= IGNORE_POSITION
    if not has_velocity:
        mask |= IGNORE_VELOCITY
    if not has_acceleration:
        mask |= IGNORE_ACCELERATION
    if not has_yaw:
        mask |= IGNORE_YAW
    if not has_yaw_rate:
        mask |= IGNORE_YAW_RATE
    return mask


# ---------------------------------------------------------------------------------------------
# Attitude orders of a fixed-wing (pitch, heading, airspeed): SET_ATTITUDE_TARGET's type_mask
# (ATTITUDE_TARGET_TYPEMASK, a set bit ignores the field) and the speed/heading commands that go
# with it. Which message carries what in each dialect: sitl/autopilot/attitude_orders.py.
ATT_IGNORE_ROLL_RATE, ATT_IGNORE_PITCH_RATE, ATT_IGNORE_YAW_RATE = 1, 2, 4
ATT_IGNORE_THROTTLE, ATT_IGNORE_ATTITUDE = 64, 128
ATT_IGNORE_RATES = ATT_IGNORE_ROLL_RATE | ATT_IGNORE_PITCH_RATE | ATT_IGNORE_YAW_RATE
# PX4: the attitude (pitch and, on our planes, yaw as the heading order), no rates, no thrust.
MASK_ATTITUDE_PX4 = ATT_IGNORE_RATES | ATT_IGNORE_THROTTLE  # 71
# ArduPlane: the quaternion ignored as a whole, the pitch-rate bit clear: "pitch only" (ArduPlane
# reads the cleared rate bits as the Euler angles of q to force; its GCS_Mavlink.cpp).
MASK_PITCH_ONLY_ARDUPLANE = (
    ATT_IGNORE_ATTITUDE | ATT_IGNORE_THROTTLE | ATT_IGNORE_ROLL_RATE | ATT_IGNORE_YAW_RATE
)  # 197
# ArduPlane's GUIDED commands (ardupilotmega MAV_CMD), with their SPEED_TYPE / HEADING_TYPE.
MAV_CMD_GUIDED_CHANGE_SPEED, MAV_CMD_GUIDED_CHANGE_HEADING = 43000, 43002
SPEED_TYPE_AIRSPEED = 0
HEADING_TYPE_COURSE_OVER_GROUND, HEADING_TYPE_HEADING, HEADING_TYPE_DEFAULT = 0, 1, 2
