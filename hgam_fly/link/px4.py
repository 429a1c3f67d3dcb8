"""PX4's MAVLink vocabulary, shared by the vehicles and the agents that fly them.

PX4 custom mode encoding (``custom_mode = main << 16 | sub << 24``): main modes MANUAL 1,
ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6, STABILIZED 7; AUTO sub modes READY 1,
TAKEOFF 2, LOITER 3 (Hold), MISSION 4, RTL 5, LAND 6.

The MAVLink numbers both sides use (commands, results, frames, type_mask bits, landed states,
parameter types) are defined here once, so neither side imports pymavlink for them.
"""

from __future__ import annotations

PX4_MAIN = {"MANUAL": 1, "ALTCTL": 2, "POSCTL": 3, "AUTO": 4, "ACRO": 5, "OFFBOARD": 6, "STABILIZED": 7}
PX4_AUTO_SUB = {"READY": 1, "TAKEOFF": 2, "LOITER": 3, "MISSION": 4, "RTL": 5, "LAND": 6}


# MAV_CMD numbers the vehicles handle in command_long.
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_REPOSITION = 192         # goto: Hold at a global position (MAVSDK's goto_location)
MAV_CMD_DO_SET_MISSION_CURRENT = 224
MAV_CMD_MISSION_START = 300         # param1 first item, param2 last item
MAV_CMD_COMPONENT_ARM_DISARM = 400
ARM_DISARM_FORCE = 21196           # param2 of MAV_CMD_COMPONENT_ARM_DISARM: skip the checks (PX4)

# The mission protocol: the MAV_CMD of the mission items the vehicles fly (and NAV_TAKEOFF, LAND and
# RETURN_TO_LAUNCH above), the plan types and MAV_MISSION_RESULT.
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_TIME = 19
MAV_CMD_NAV_DELAY = 93
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_MISSION_TYPE_MISSION, MAV_MISSION_TYPE_ALL = 0, 255
MAV_MISSION_RESULT_NAMES = ("ACCEPTED", "ERROR", "UNSUPPORTED_FRAME", "UNSUPPORTED", "NO_SPACE", "INVALID",
                            "INVALID_PARAM1", "INVALID_PARAM2", "INVALID_PARAM3", "INVALID_PARAM4",
                            "INVALID_PARAM5_X", "INVALID_PARAM6_Y", "INVALID_PARAM7", "INVALID_SEQUENCE", "DENIED",
                            "OPERATION_CANCELLED")
(MAV_MISSION_ACCEPTED, MAV_MISSION_ERROR, MAV_MISSION_UNSUPPORTED_FRAME, MAV_MISSION_UNSUPPORTED, MAV_MISSION_NO_SPACE,
 MAV_MISSION_INVALID, MAV_MISSION_INVALID_PARAM1, MAV_MISSION_INVALID_PARAM2, MAV_MISSION_INVALID_PARAM3,
 MAV_MISSION_INVALID_PARAM4, MAV_MISSION_INVALID_PARAM5_X, MAV_MISSION_INVALID_PARAM6_Y, MAV_MISSION_INVALID_PARAM7,
 MAV_MISSION_INVALID_SEQUENCE, MAV_MISSION_DENIED, MAV_MISSION_OPERATION_CANCELLED) = range(16)

# MAV_RESULT. PX4 answers a refused arm/disarm with TEMPORARILY_REJECTED; a refused mode change DENIED.
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128

MAV_FRAME_GLOBAL = 0                # altitude AMSL
MAV_FRAME_MISSION = 2               # a mission item with no position (DO_*, RETURN_TO_LAUNCH, NAV_DELAY)
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3   # altitude above home
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_LOCAL_OFFSET_NED = 7      # position an offset from the vehicle, NED
MAV_FRAME_BODY_NED = 8
MAV_FRAME_BODY_OFFSET_NED = 9       # position an offset in the heading frame (forward, right, down)

# POSITION_TARGET_TYPEMASK: a set bit means "ignore this field".
TYPEMASK_POS = (1, 2, 4)           # x, y, z
TYPEMASK_VEL = (8, 16, 32)
TYPEMASK_ACC = (64, 128, 256)
TYPEMASK_FORCE = 512               # accelerations are forces: not supported, such setpoints are rejected
TYPEMASK_YAW = 1024
TYPEMASK_YAW_RATE = 2048
TYPEMASK_VELOCITY_NED = 0x9C7      # MAVSDK's set_velocity_ned: velocity and yaw used (2503)

# MAV_LANDED_STATE
LANDED_ON_GROUND, LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING = 1, 2, 3, 4

# MAV_PARAM_TYPE of PARAM_VALUE
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


def encode_custom_mode(main: int, sub: int = 0) -> int:
    return (int(main) << 16) | (int(sub) << 24)


def decode_custom_mode(custom_mode: int) -> tuple[int, int]:
    return (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF


_MAIN_NAMES = {v: k for k, v in PX4_MAIN.items()}
_SUB_NAMES = {v: k for k, v in PX4_AUTO_SUB.items()}


def mode_name(main: int, sub: int) -> str:
    """PX4's name for a (main, sub) mode: ``OFFBOARD``, ``AUTO.LOITER`` (Hold), ..."""
    name = _MAIN_NAMES.get(main, f"MODE{main}")
    if main == PX4_MAIN["AUTO"]:
        return f"AUTO.{_SUB_NAMES.get(sub, sub)}"
    return name
