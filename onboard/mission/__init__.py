"""Missions: a take-off, waypoints, loiters, headings, loops, payload items, and the end: the (precision)
landing at the pad, a return to launch, or what ``landing.mission_end`` says.

Import from here (``from onboard.mission import Mission, load_mission, validate``); each
submodule has one job, and each imports only the ones above it in this list:

- :mod:`~onboard.mission.errors`: :class:`MissionError`, the one exception (a malformed
  file, or a mission that breaks the limits; the message names the item and the rule).
- :mod:`~onboard.mission.geodesy`: :class:`Home` and the WGS-84 <-> local north/east
  conversions, :func:`global_to_local` and :func:`local_to_global` (the tangent plane at home).
- :mod:`~onboard.mission.positions`: :class:`LocalPosition`, :class:`GlobalPosition` (re-exported by the model).
- :mod:`~onboard.mission.fence`: geofences and rally points (:class:`Geofence`, :class:`FencePolygon`,
  :class:`FenceCircle`, :class:`RallyPoint`): their geometry and breach test, their rule
  (:func:`check_geofence`), and their .plan, YAML and MAVLink (fence and rally mission types) forms.
- :mod:`~onboard.mission.model`: the data model: :class:`Mission`, :class:`MissionItem`,
  :class:`ItemKind`, :class:`MissionFrame`, :class:`LocalPosition`, :class:`GlobalPosition`,
  :class:`LocalPlan` / :class:`LocalWaypoint` (what the simulator flies), the defaults,
  and :func:`describe` ("item 3 (waypoint, plan item 4)").
- :mod:`~onboard.mission.validation`: :class:`MissionLimits` and :func:`validate`.
- :mod:`~onboard.mission.review`: :func:`review`, what a mission will do: flown, passed through,
  skipped, notes, its end, its geofence and rally points (``ftground mission validate`` prints it).
- :mod:`~onboard.mission.mavlink`: MAVLink numbers: MAV_CMD commands, MAV_FRAME frames,
  precision-land and speed parameter values, command names; the commands flown, passed through
  (payload) and refused (with the reason).
- :mod:`~onboard.mission.formats`: the files: :data:`FORMATS`, :func:`format_for_path`,
  :func:`sniff_format`, :func:`parse_mission`, :func:`format_mission`,
  :func:`read_mission_text`, :func:`load_mission`, :func:`save_mission`; one module a
  format: ``formats.plan`` (QGroundControl .plan JSON), ``formats.wpl`` (QGC WPL 110),
  ``formats.yamlfile`` (the project's YAML), and ``formats.mavitems``, the MAVLink
  mission items <-> :class:`Mission` conversion that .plan and WPL share.

The package is pure: only :func:`read_mission_text` / :func:`load_mission` and
:func:`save_mission` touch files. It imports nothing of the simulator, the links, the
runtime, the API or the ground tools.
"""

from __future__ import annotations

from onboard.mission.errors import MissionError
from onboard.mission.formats import (
    FORMATS,
    format_for_path,
    format_mission,
    load_mission,
    parse_mission,
    read_mission_text,
    save_mission,
    sniff_format,
)
from onboard.mission.formats.plan import mission_from_plan, mission_to_plan, plan_from_text, plan_to_text
from onboard.mission.formats.wpl import mission_from_wpl, mission_to_wpl
from onboard.mission.formats.yamlfile import mission_from_yaml, mission_to_yaml
from onboard.mission.fence import FenceCircle, FencePolygon, Geofence, RallyPoint, check_geofence
from onboard.mission.geodesy import Home, global_to_local, local_to_global
from onboard.mission.model import (
    DEFAULT_ACCEPTANCE_M,
    DEFAULT_SPEED_M_S,
    LOCAL_DECIMALS,
    GlobalPosition,
    ItemKind,
    LocalPlan,
    LocalPosition,
    LocalWaypoint,
    Mission,
    MissionFrame,
    MissionItem,
    describe,
)
from onboard.mission.validation import MissionLimits, validate
from onboard.mission.review import describe_item, review, review_geofence
from onboard.mission.model import END_ACTIONS, MAX_FLOWN_ITEMS
from onboard.mission.mavlink import MAX_JUMP_REPEAT

__all__ = [
    "FenceCircle", "FencePolygon", "Geofence", "RallyPoint", "check_geofence",
    "DEFAULT_ACCEPTANCE_M", "DEFAULT_SPEED_M_S", "FORMATS", "GlobalPosition", "Home", "ItemKind", "LOCAL_DECIMALS",
    "LocalPlan", "LocalPosition", "LocalWaypoint", "Mission", "MissionError", "MissionFrame", "MissionItem",
    "MissionLimits", "describe", "format_for_path", "format_mission", "global_to_local", "load_mission",
    "local_to_global", "mission_from_plan", "mission_from_wpl", "mission_from_yaml", "mission_to_plan",
    "mission_to_wpl", "mission_to_yaml", "parse_mission", "plan_from_text", "plan_to_text", "read_mission_text",
    "save_mission", "sniff_format", "validate", "review", "review_geofence", "describe_item", "END_ACTIONS",
    "MAX_FLOWN_ITEMS",
    "MAX_JUMP_REPEAT",
]
