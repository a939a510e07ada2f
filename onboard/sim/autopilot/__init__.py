"""The simulated PX4-like MAVLink autopilot (``onboard sitl``): the far end of a MAVLink link.

Import from here (``from onboard.sim.autopilot import build_sitl, MavlinkSitl``). :class:`MavlinkSitl`
is composed of one mixin per job; each module owns one job, and imports only the modules above
it in this list (and of :mod:`onboard.links`' companion side only the wire's own constant,
``MAV_CMD_RECONFIGURE``):

- :mod:`~onboard.sim.autopilot.common`: what every job shares: the identity (:data:`SYSTEM_ID`,
  :data:`COMPONENT_ID`), :data:`LOOP_RATE_HZ`, :data:`DEFAULT_HOME`, :data:`GLOBAL_FRAMES`, the
  MAVLink-to-NED coordinate conversions, and the ``mavlink`` dialect (MAVLink 2).
- :mod:`~onboard.sim.autopilot.transport`: UDP peers and transport: the socket, one MAVLink
  channel per peer, sending, receiving and dispatching to the ``_on_<message>`` handlers;
  HEARTBEAT, PING and TIMESYNC.
- :mod:`~onboard.sim.autopilot.navigator`: the navigator: the primitive steps (takeoff, goto,
  wait, land, ...) that the modes and the mission executor fly.
- :mod:`~onboard.sim.autopilot.modes`: the PX4 mode machine: main and sub modes
  (:data:`MAIN_MODES`, :data:`AUTO_SUB_MODES`), arming, SET_MODE, the offboard setpoints
  (SET_POSITION_TARGET_LOCAL_NED) and the per-tick failsafes and land detection.
- :mod:`~onboard.sim.autopilot.mission`: the mission protocol: upload, download, clear,
  the current item (:class:`MissionItemRecord`) and MISSION_CURRENT.
- :mod:`~onboard.sim.autopilot.executor`: the mission executor: AUTO.MISSION item by item.
- :mod:`~onboard.sim.autopilot.geofence`: the geofence and rally points: their upload checks, the breach
  check each tick and its action (``GF_ACTION``), where a return goes.
- :mod:`~onboard.sim.autopilot.parameters`: the parameter protocol (:data:`PARAMS`, among them the
  ground stations' setup parameters :data:`SETUP_PARAMS`).
- :mod:`~onboard.sim.autopilot.telemetry`: the telemetry scheduler: the streams and their rates per
  link profile (:data:`DEFAULT_RATES_HZ` onboard, :data:`RADIO_RATES_HZ` for ground stations),
  one-shot messages (PROTOCOL_VERSION among them), STATUSTEXT.
- :mod:`~onboard.sim.autopilot.fdi`: the autopilot's own FDI: the observer bank on the flight
  computer's samples, its events and its NAMED_VALUE_FLOAT residuals.
- :mod:`~onboard.sim.autopilot.commands`: the command handlers: COMMAND_LONG and COMMAND_INT
  (:data:`MAV_CMD_RECONFIGURE` among them).
- :mod:`~onboard.sim.autopilot.sitl`: the composition: :class:`MavlinkSitl` (its state, threads,
  the 50 Hz loop and the report), :func:`build_sitl` and :func:`parse_home`.
"""

from __future__ import annotations

from onboard.sim.autopilot.commands import FORCE_DISARM, MAV_CMD_RECONFIGURE
from onboard.sim.autopilot.common import COMPONENT_ID, DEFAULT_HOME, GLOBAL_FRAMES, LOOP_RATE_HZ, SYSTEM_ID
from onboard.sim.autopilot.mission import MISSION_TYPES, NAV_COMMANDS, MissionItemRecord
from onboard.sim.autopilot.modes import (ACC_IGNORE, ALTCTL, AUTO, AUTO_SUB_MODES, LAND, LOITER, MAIN_MODES, MISSION,
                                         OFFBOARD, POS_IGNORE, POSCTL, RTL, TAKEOFF, VEL_IGNORE, YAW_RATE_IGNORE)
from onboard.sim.autopilot.parameters import (FDI_RES_RATE_DEFAULT_HZ, FIXED, INT32, PARAMS, REAL32, SETUP_PARAMS,
                                              check_param, float_as_int, int_as_float)
from onboard.sim.autopilot.sitl import MavlinkSitl, build_sitl, parse_home
from onboard.sim.autopilot.telemetry import (CAPABILITIES, DEFAULT_RATES_HZ, FLIGHT_SW_VERSION, MAG_FIELD_NED_G,
                                             PROFILES, PROTOCOL_VERSION_ID, RADIO_RATES_HZ, SENSORS,
                                             ProtocolVersionMessage)
from onboard.sim.autopilot.transport import PEER_TIMEOUT_S

__all__ = [
    "MavlinkSitl", "build_sitl", "parse_home",
    "SYSTEM_ID", "COMPONENT_ID", "DEFAULT_HOME", "LOOP_RATE_HZ", "GLOBAL_FRAMES",
    "PEER_TIMEOUT_S",
    "MAIN_MODES", "AUTO_SUB_MODES", "AUTO", "OFFBOARD", "POSCTL", "ALTCTL", "TAKEOFF", "LOITER", "MISSION", "RTL",
    "LAND", "POS_IGNORE", "VEL_IGNORE", "ACC_IGNORE", "YAW_RATE_IGNORE",
    "MissionItemRecord", "NAV_COMMANDS", "MISSION_TYPES",
    "PARAMS", "SETUP_PARAMS", "FIXED", "FDI_RES_RATE_DEFAULT_HZ", "check_param", "REAL32", "INT32", "int_as_float",
    "float_as_int",
    "DEFAULT_RATES_HZ", "RADIO_RATES_HZ", "PROFILES", "PROTOCOL_VERSION_ID", "ProtocolVersionMessage",
    "FLIGHT_SW_VERSION", "CAPABILITIES", "SENSORS", "MAG_FIELD_NED_G",
    "FORCE_DISARM", "MAV_CMD_RECONFIGURE",
]
