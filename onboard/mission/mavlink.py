"""MAVLink numbers of mission items: commands (MAV_CMD), frames (MAV_FRAME), parameter values, names.

What the mission files may hold, command by command (:data:`FLOWN`, :data:`PAYLOAD`, :data:`REFUSED`):
the commands this vehicle flies, the payload commands it keeps for the flight computer,
and the ones it refuses with the reason and what to do instead.
"""

from __future__ import annotations

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_NAV_LOITER_TURNS = 18
MAV_CMD_NAV_LOITER_TIME = 19
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_SPLINE_WAYPOINT = 82
MAV_CMD_NAV_DELAY = 93
MAV_CMD_CONDITION_DELAY = 112
MAV_CMD_CONDITION_YAW = 115
MAV_CMD_DO_JUMP = 177
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_DO_LAND_START = 189
MAV_CMD_DO_SET_ROI = 201
MAV_CMD_DO_SET_ROI_LOCATION = 195
MAV_CMD_DO_SET_ROI_NONE = 197

MAV_FRAME_GLOBAL = 0  # altitude above mean sea level
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3  # altitude above home
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_FRAME_GLOBAL_TERRAIN_ALT = 10
MAV_FRAME_GLOBAL_TERRAIN_ALT_INT = 11
#: NAV_LAND param2: precision-land mode
PRECISION_LAND_DISABLED, PRECISION_LAND_OPPORTUNISTIC, PRECISION_LAND_REQUIRED = 0, 1, 2
#: DO_CHANGE_SPEED param1 (ground speed, as QGC writes for multicopters) and param2 special values
SPEED_TYPE_GROUND = 1
SPEED_NO_CHANGE, SPEED_DEFAULT = -1.0, -2.0
#: DO_SET_ROI (201) param1: MAV_ROI_NONE, MAV_ROI_LOCATION
ROI_MODE_NONE, ROI_MODE_LOCATION = 0, 3
#: the most times a DO_JUMP may repeat its loop (-1, "for ever", is refused): a mission is unrolled before it flies
MAX_JUMP_REPEAT = 100

#: the commands this vehicle flies (navigation, speed, heading, holds, jumps)
FLOWN = {
    MAV_CMD_NAV_WAYPOINT: "WAYPOINT", MAV_CMD_NAV_LOITER_UNLIM: "LOITER_UNLIM", MAV_CMD_NAV_LOITER_TIME: "LOITER_TIME",
    MAV_CMD_NAV_RETURN_TO_LAUNCH: "RETURN_TO_LAUNCH", MAV_CMD_NAV_LAND: "LAND", MAV_CMD_NAV_TAKEOFF: "TAKEOFF",
    MAV_CMD_NAV_SPLINE_WAYPOINT: "SPLINE_WAYPOINT", MAV_CMD_NAV_DELAY: "NAV_DELAY",
    MAV_CMD_CONDITION_YAW: "CONDITION_YAW", MAV_CMD_DO_JUMP: "DO_JUMP",
    MAV_CMD_DO_CHANGE_SPEED: "DO_CHANGE_SPEED", MAV_CMD_DO_SET_ROI: "DO_SET_ROI",
    MAV_CMD_DO_SET_ROI_LOCATION: "DO_SET_ROI_LOCATION", MAV_CMD_DO_SET_ROI_NONE: "DO_SET_ROI_NONE",
}
#: payload and flight-computer commands: kept in the mission and written back to its files as they are, listed by
#: ``ftground mission validate``; this software does not act on them itself (CONDITION_DELAY delays the flight
#: computer's next DO item, not the flight): the companion's upload to the flight computer (``--fc-mission``)
#: carries them in their place among the waypoints, and the flight computer carries them out
PAYLOAD = {
    MAV_CMD_CONDITION_DELAY: "CONDITION_DELAY",
    181: "DO_SET_RELAY", 182: "DO_REPEAT_RELAY", 183: "DO_SET_SERVO", 184: "DO_REPEAT_SERVO",
    MAV_CMD_DO_LAND_START: "DO_LAND_START", 200: "DO_CONTROL_VIDEO", 202: "DO_DIGICAM_CONFIGURE",
    203: "DO_DIGICAM_CONTROL", 204: "DO_MOUNT_CONFIGURE", 205: "DO_MOUNT_CONTROL", 206: "DO_SET_CAM_TRIGG_DIST",
    208: "DO_PARACHUTE", 211: "DO_GRIPPER", 214: "DO_SET_CAM_TRIGG_INTERVAL", 530: "SET_CAMERA_MODE",
    531: "SET_CAMERA_ZOOM", 532: "SET_CAMERA_FOCUS", 1000: "DO_GIMBAL_MANAGER_PITCHYAW",
    1001: "DO_GIMBAL_MANAGER_CONFIGURE", 2000: "IMAGE_START_CAPTURE", 2001: "IMAGE_STOP_CAPTURE",
    2003: "DO_TRIGGER_CONTROL", 2500: "VIDEO_START_CAPTURE", 2501: "VIDEO_STOP_CAPTURE",
}
#: what this vehicle cannot fly: command -> (name, why and what to do)
REFUSED = {
    18: ("LOITER_TURNS", "circling a point is not flown by this multicopter; use LOITER_TIME (hold there) instead"),
    30: ("CONTINUE_AND_CHANGE_ALT", "a fixed-wing item; use a WAYPOINT at the new altitude instead"),
    31: ("LOITER_TO_ALT", "a fixed-wing item; use a WAYPOINT at that altitude instead"),
    84: ("VTOL_TAKEOFF", "a VTOL item, and this vehicle is a multicopter; use TAKEOFF (22) instead"),
    85: ("VTOL_LAND", "a VTOL item, and this vehicle is a multicopter; use LAND (21) instead"),
    3000: ("DO_VTOL_TRANSITION", "a VTOL item, and this vehicle is a multicopter; remove it"),
    92: ("NAV_GUIDED_ENABLE", "hands control to a companion mid-mission; remove it"),
    94: ("PAYLOAD_PLACE", "a winch payload descent; use LAND and DO_GRIPPER instead"),
    113: ("CONDITION_CHANGE_ALT", "use a WAYPOINT at the new altitude instead"),
    114: ("CONDITION_DISTANCE", "use a WAYPOINT where the next item should start instead"),
    176: ("DO_SET_MODE", "a mode change mid-mission is not supported; remove it"),
    179: ("DO_SET_HOME", "moving home mid-mission is not supported; set home before the flight"),
    196: ("DO_SET_ROI_WPNEXT_OFFSET", "use DO_SET_ROI_LOCATION (195) or CONDITION_YAW (115) instead"),
}
_NAMES = {**FLOWN, **PAYLOAD, **{c: name for c, (name, _) in REFUSED.items()}}


def command_name(command: int) -> str:
    """"183 DO_SET_SERVO", or "command 999" for one this software does not know."""
    name = _NAMES.get(command)
    return f"{command} {name}" if name else f"command {command}"


_GLOBAL_FRAMES = {MAV_FRAME_GLOBAL: "absolute", MAV_FRAME_GLOBAL_INT: "absolute",
                  MAV_FRAME_GLOBAL_RELATIVE_ALT: "relative", MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: "relative",
                  MAV_FRAME_GLOBAL_TERRAIN_ALT: "terrain", MAV_FRAME_GLOBAL_TERRAIN_ALT_INT: "terrain"}
