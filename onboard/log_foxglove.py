"""Foxglove's well-known messages of a flight: what the flight log adds so that Foxglove's 3D, Image, Map
and Log panels show the flight.

:class:`FoxgloveViews` turns the project's messages (``onboard.msgs``) into messages of Foxglove's
published schemas, built and encoded with Foxglove's own Python SDK (``foxglove-sdk``:
``foxglove.messages``, protobuf encoding, each schema a ``FileDescriptorSet`` named ``foxglove.X``).
:class:`onboard.log.FlightLogWriter` writes them on their own channels beside the project's topics;
:func:`onboard.log.read_log` leaves them out (they are views of topics it reads).

Topics, schemas and rates (on average, thinned from the source topic's; never more than the source's):

=====================  ===========================  ==================================  ==============
topic                  schema                       from                                rate
=====================  ===========================  ==================================  ==============
``/tf``                ``foxglove.FrameTransform``  ``world``->``ned`` (fixed),          ``pose_rate_hz``
                                                    ``ned``->``body`` (fc/vehicle_state),
                                                    ``ned``->``truth_body`` (truth/vehicle_state),
                                                    ``ned``->``pad`` (truth/pad)
``/vehicle/pose``      ``foxglove.PoseInFrame``     fc/vehicle_state, in ``ned``        ``pose_rate_hz``
``/truth/pose``        ``foxglove.PoseInFrame``     truth/vehicle_state, in ``ned``     ``pose_rate_hz``
``/pad/pose``          ``foxglove.PoseInFrame``     truth/pad (where the pad lies)      ``pose_rate_hz``
``/pad/estimate``      ``foxglove.PoseInFrame``     landing/status (vision), in ``ned`` ``pose_rate_hz``
``/vehicle/location``  ``foxglove.LocationFix``     fc/vehicle_state and the home       ``location_rate_hz``
``/log``               ``foxglove.Log``             events and faults                   every one
``/camera/image``      ``foxglove.CompressedImage`` camera/frame (JPEG as the runner    ``image_rate_hz``
                                                    reduced it)
``/camera/markers``    ``foxglove.ImageAnnotations`` the markers found in that frame    ``image_rate_hz``
``/scene``             ``foxglove.SceneUpdate``     truth/pad, mission/waypoints         on a change
=====================  ===========================  ==================================  ==============

Frames (see CONVENTIONS.md). Foxglove draws with z up, so the root frame ``world`` is
east-north-up (x east, y north, z up, as ROS's REP 103). Its child ``ned`` is the project's world
frame (x north, y east, z down, origin at the take-off point): the fixed transform ``world``->``ned``
has no translation and the rotation (x, y, z, w) = (sqrt(1/2), sqrt(1/2), 0, 0), 180 deg about
the north-east diagonal, which swaps x and y and flips z. Every other pose is logged in ``ned`` with
the project's own numbers: ``body`` is the vehicle's FRD body frame (translation ``pos_ned_m``,
rotation ``q_ned_frd``), ``pad`` is the pad frame (x to the right of the sheet, y toward its top,
z up). Quaternions are written x, y, z, w (Foxglove's order; the project's is w, x, y, z).

A :class:`~onboard.mission.Home` (latitude, longitude, altitude above sea level of the take-off
point) places the flight on the globe: ``/vehicle/location`` carries the vehicle's latitude,
longitude and altitude (m above sea level), from the NED position through
:func:`onboard.mission.local_to_global`, its heading (rad, clockwise from north, the yaw) and its
velocity (east, north, up: Foxglove's order, m/s). Without a home there is no ``/vehicle/location``.

Timestamps: every message carries the epoch time given by the writer (the same as its MCAP
``log_time``).
"""

from __future__ import annotations

import base64
import binascii
import math
from collections.abc import Callable
from typing import Any

from foxglove.messages import (Color, CompressedImage, CubePrimitive, FrameTransform, ImageAnnotations,
                               LinePrimitive, LinePrimitiveLineType, LocationFix, Log, LogLevel, Point2, Point3,
                               PointsAnnotation, PointsAnnotationType, Pose, PoseInFrame, Quaternion, SceneEntity,
                               SceneUpdate, SpherePrimitive, TextPrimitive, Timestamp, Vector3)

from onboard.msgs import (CameraFrame, Event, FaultEvent, LandingStatus, MissionWaypoints, PadTruth, VehicleState)

__all__ = ["FOXGLOVE_TOPICS", "FoxgloveViews", "FRAME_BODY", "FRAME_NED", "FRAME_PAD", "FRAME_TRUTH_BODY",
           "FRAME_WORLD", "Q_WORLD_NED_XYZW", "is_foxglove_schema"]

FRAME_WORLD = "world"
FRAME_NED = "ned"
FRAME_BODY = "body"
FRAME_TRUTH_BODY = "truth_body"
FRAME_PAD = "pad"
FRAME_CAMERA = "camera"

_H = math.sqrt(0.5)
#: rotation of ``world`` (east-north-up) -> ``ned``, Foxglove's (x, y, z, w)
Q_WORLD_NED_XYZW = (_H, _H, 0.0, 0.0)

#: every topic the views write, with its Foxglove schema name
FOXGLOVE_TOPICS: dict[str, str] = {
    "/tf": "foxglove.FrameTransform",
    "/vehicle/pose": "foxglove.PoseInFrame",
    "/truth/pose": "foxglove.PoseInFrame",
    "/pad/pose": "foxglove.PoseInFrame",
    "/pad/estimate": "foxglove.PoseInFrame",
    "/vehicle/location": "foxglove.LocationFix",
    "/log": "foxglove.Log",
    "/camera/image": "foxglove.CompressedImage",
    "/camera/markers": "foxglove.ImageAnnotations",
    "/scene": "foxglove.SceneUpdate",
}

_EVENT_LEVEL = {"error": LogLevel.Error, "crash": LogLevel.Fatal, "fault": LogLevel.Warning,
                "fdi": LogLevel.Warning, "reconfigure": LogLevel.Warning, "link": LogLevel.Warning}


def is_foxglove_schema(name: str) -> bool:
    """Whether an MCAP schema name is one of Foxglove's well-known schemas (``foxglove.X``)."""
    return name.startswith("foxglove.")


def _stamp(ns: int) -> Timestamp:
    return Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _vec(v) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _quat_wxyz(q) -> Quaternion:
    """Foxglove's quaternion (x, y, z, w) of the project's (w, x, y, z)."""
    return Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0]))


def pad_quat_wxyz(yaw_rad: float) -> tuple[float, float, float, float]:
    """``q_ned_pad`` (w, x, y, z) of a pad lying flat with its top (+y) toward ``yaw_rad`` (0: north, + east).

    The pad's axes in NED: x = (-sin yaw, cos yaw, 0), y = (cos yaw, sin yaw, 0), z = (0, 0, -1): the
    rotation about NED z by yaw of the top-north pad, whose quaternion is (0, sqrt(1/2), sqrt(1/2), 0).
    """
    c, s = math.cos(yaw_rad / 2.0), math.sin(yaw_rad / 2.0)
    return (0.0, _H * (c - s), _H * (c + s), 0.0)


def _finite(*values: float) -> bool:
    return all(math.isfinite(float(v)) for v in values)


class _Rate:
    """``rate_hz`` messages a second of log time on average, per key, from a faster source (``inf``: every one,
    0: none): a message is due once the next slot has come; slots follow each other by the period, and never
    fall more than half a period behind the source (after a gap the next one waits half a period)."""

    def __init__(self, rate_hz: float) -> None:
        if not rate_hz >= 0:
            raise ValueError(f"a Foxglove view rate must be >= 0 Hz, got {rate_hz!r}")
        self.period_ns = 0 if math.isinf(rate_hz) else (None if rate_hz == 0 else round(1e9 / rate_hz))
        self._next: dict[str, int] = {}

    def due(self, key: str, ns: int) -> bool:
        if self.period_ns is None:
            return False
        nxt = self._next.get(key)
        if nxt is not None and nxt - self.period_ns <= ns < nxt:
            return False  # (a clock that went back by more than a period starts afresh)
        p = self.period_ns
        self._next[key] = ns + p if nxt is None or ns < nxt - p else max(nxt + p, ns + p // 2)
        return True


class FoxgloveViews:
    """The Foxglove messages of each project message (see the module docstring).

    ``views(topic, msg, ns)`` returns ``[(foxglove topic, SDK message), ...]`` to write at epoch time
    ``ns`` (int ns); ``home`` (:class:`onboard.mission.Home` or None) can be set at any time.
    Rates are in Hz of log time; ``inf`` keeps every message of the source topic.
    """

    def __init__(self, *, home=None, pose_rate_hz: float = 10.0, location_rate_hz: float = 5.0,
                 image_rate_hz: float = 2.0) -> None:
        self.home = home
        self._pose = _Rate(pose_rate_hz)
        self._location = _Rate(location_rate_hz)
        self._image = _Rate(image_rate_hz)
        self._world_sent_ns: int | None = None
        self._vehicle_pos: tuple[float, float, float] | None = None
        self._scene: dict[str, Any] = {}  # entity id -> the source it was drawn from (redrawn on a change)
        self._handlers: dict[type, Callable[[str, Any, int], list]] = {
            VehicleState: self._vehicle, PadTruth: self._pad, LandingStatus: self._landing,
            Event: self._event, FaultEvent: self._fault, CameraFrame: self._camera,
            MissionWaypoints: self._waypoints,
        }

    def views(self, topic: str, msg: Any, ns: int) -> list[tuple[str, Any]]:
        handler = self._handlers.get(type(msg))
        if handler is None:
            return []
        out = handler(topic, msg, ns)
        if out and (self._world_sent_ns is None or ns - self._world_sent_ns >= 1_000_000_000
                    or ns < self._world_sent_ns):
            # the fixed world -> ned transform, at the start and once a second (a viewer opened mid-log finds it)
            self._world_sent_ns = ns
            out.insert(0, ("/tf", FrameTransform(timestamp=_stamp(ns), parent_frame_id=FRAME_WORLD,
                                                  child_frame_id=FRAME_NED, translation=Vector3(x=0.0, y=0.0, z=0.0),
                                                  rotation=Quaternion(x=Q_WORLD_NED_XYZW[0], y=Q_WORLD_NED_XYZW[1],
                                                                      z=Q_WORLD_NED_XYZW[2], w=Q_WORLD_NED_XYZW[3]))))
        return out

    # ------------------------------------------------------------------ poses
    def _vehicle(self, topic: str, st: VehicleState, ns: int) -> list:
        truth = topic.startswith("truth/")
        if not truth:
            self._vehicle_pos = tuple(st.pos_ned_m)
        if not _finite(*st.pos_ned_m, *st.q_ned_frd):
            return []
        out: list[tuple[str, Any]] = []
        key = "truth" if truth else "fc"
        if self._pose.due(key, ns):
            child = FRAME_TRUTH_BODY if truth else FRAME_BODY
            out.append(("/tf", FrameTransform(timestamp=_stamp(ns), parent_frame_id=FRAME_NED, child_frame_id=child,
                                              translation=_vec(st.pos_ned_m), rotation=_quat_wxyz(st.q_ned_frd))))
            out.append(("/truth/pose" if truth else "/vehicle/pose",
                        PoseInFrame(timestamp=_stamp(ns), frame_id=FRAME_NED,
                                    pose=Pose(position=_vec(st.pos_ned_m), orientation=_quat_wxyz(st.q_ned_frd)))))
        if not truth and self.home is not None and self._location.due("fc", ns):
            fix = self._location_fix(st, ns)
            if fix is not None:
                out.append(("/vehicle/location", fix))
        return out

    def _location_fix(self, st: VehicleState, ns: int) -> LocationFix | None:
        from onboard.mission.geodesy import local_to_global

        n, e, d = (float(v) for v in st.pos_ned_m)
        try:
            lat, lon = local_to_global(n, e, self.home)
        except ValueError:  # too far from home for the tangent plane (MissionError is a ValueError)
            return None
        vn, ve, vd = (float(v) for v in st.vel_ned_m_s)
        w, x, y, z = (float(v) for v in st.q_ned_frd)
        yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))  # CONVENTIONS.md: 0 north, + east
        return LocationFix(timestamp=_stamp(ns), frame_id=FRAME_BODY, latitude=lat, longitude=lon,
                           altitude=float(self.home.alt_amsl_m) - d, heading=yaw % (2.0 * math.pi),
                           velocity=Vector3(x=ve, y=vn, z=-vd) if _finite(vn, ve, vd) else None)

    def _landing(self, topic: str, st: LandingStatus, ns: int) -> list:
        rel, pos = st.pad_pos_ned_m, self._vehicle_pos
        if rel is None or pos is None or not _finite(*rel, *pos) or not self._pose.due("pad_estimate", ns):
            return []
        p = tuple(float(a) + float(b) for a, b in zip(pos, rel))
        return [("/pad/estimate", PoseInFrame(timestamp=_stamp(ns), frame_id=FRAME_NED,
                                              pose=Pose(position=_vec(p), orientation=Quaternion(w=1.0))))]

    def _pad(self, topic: str, pad: PadTruth, ns: int) -> list:
        if not _finite(*pad.pos_ned_m, pad.yaw_rad, pad.size_m):
            return []
        out: list[tuple[str, Any]] = []
        if self._pose.due("pad", ns):
            q = _quat_wxyz(pad_quat_wxyz(pad.yaw_rad))
            out.append(("/tf", FrameTransform(timestamp=_stamp(ns), parent_frame_id=FRAME_NED, child_frame_id=FRAME_PAD,
                                              translation=_vec(pad.pos_ned_m), rotation=q)))
            out.append(("/pad/pose", PoseInFrame(timestamp=_stamp(ns), frame_id=FRAME_NED,
                                                 pose=Pose(position=_vec(pad.pos_ned_m), orientation=q))))
        source = (tuple(pad.pos_ned_m), pad.yaw_rad, pad.size_m)
        if self._scene.get("pad") != source:
            self._scene["pad"] = source
            s = float(pad.size_m)
            entity = SceneEntity(
                timestamp=_stamp(ns), frame_id=FRAME_PAD, id="pad", frame_locked=True,
                cubes=[CubePrimitive(pose=Pose(position=Vector3(x=0.0, y=0.0, z=0.005), orientation=Quaternion(w=1.0)),
                                     size=Vector3(x=s, y=s, z=0.01), color=Color(r=0.95, g=0.95, b=0.95, a=1.0))],
                texts=[TextPrimitive(pose=Pose(position=Vector3(x=0.0, y=s / 2 + 0.1, z=0.05),
                                               orientation=Quaternion(w=1.0)),
                                     billboard=True, font_size=14.0, scale_invariant=True,
                                     color=Color(r=1.0, g=1.0, b=1.0, a=1.0), text="pad (top)")])
            out.append(("/scene", SceneUpdate(entities=[entity])))
        return out

    def _waypoints(self, topic: str, m: MissionWaypoints, ns: int) -> list:
        source = (tuple(tuple(w) for w in m.waypoints_ned_m), tuple(m.land_ne_m))
        if self._scene.get("waypoints") == source:
            return []
        self._scene["waypoints"] = source
        pts = [(float(w[0]), float(w[1]), float(w[2])) for w in m.waypoints_ned_m if _finite(*w)]
        land = (float(m.land_ne_m[0]), float(m.land_ne_m[1]), 0.0)
        ident = Quaternion(w=1.0)

        def at(p: tuple[float, float, float]) -> Pose:
            return Pose(position=Vector3(x=p[0], y=p[1], z=p[2]), orientation=ident)

        spheres = [SpherePrimitive(pose=at(p), size=Vector3(x=0.5, y=0.5, z=0.5),
                                   color=Color(r=0.1, g=0.5, b=1.0, a=0.9)) for p in pts]
        texts = [TextPrimitive(pose=at((p[0], p[1], p[2] - 0.6)), billboard=True, font_size=14.0, scale_invariant=True,
                               color=Color(r=1.0, g=1.0, b=1.0, a=1.0), text=f"WP{i}")
                 for i, p in enumerate(pts, 1)]
        land_mark = SpherePrimitive(pose=at(land), size=Vector3(x=0.6, y=0.6, z=0.1),
                                    color=Color(r=1.0, g=0.6, b=0.0, a=0.9))
        path = LinePrimitive(type=LinePrimitiveLineType.LineStrip, pose=at((0.0, 0.0, 0.0)), thickness=0.05,
                             points=[Point3(x=p[0], y=p[1], z=p[2]) for p in (*pts, land)],
                             color=Color(r=0.1, g=0.5, b=1.0, a=0.8))
        entity = SceneEntity(timestamp=_stamp(ns), frame_id=FRAME_NED, id="waypoints", frame_locked=False,
                             spheres=[*spheres, land_mark], lines=[path], texts=texts)
        return [("/scene", SceneUpdate(entities=[entity]))]

    # ------------------------------------------------------------------ events
    def _event(self, topic: str, ev: Event, ns: int) -> list:
        return [("/log", Log(timestamp=_stamp(ns), level=_EVENT_LEVEL.get(ev.kind, LogLevel.Info),
                             message=ev.text, name=f"onboard.{ev.kind}"))]

    def _fault(self, topic: str, f: FaultEvent, ns: int) -> list:
        if f.cleared:
            text = "faults cleared" if f.rotor is None else f"fault on rotor {f.rotor} cleared"
        else:
            kind = f.kind.value if f.kind is not None else "fault"
            text = f"fault injected: rotor {f.rotor} {kind}" + (f" (factor {f.factor:g})" if kind != "loss" else "")
        return [("/log", Log(timestamp=_stamp(ns), level=LogLevel.Warning, message=text, name="onboard.faults"))]

    # ------------------------------------------------------------------ camera
    def _camera(self, topic: str, frame: CameraFrame, ns: int) -> list:
        if not self._image.due("camera", ns):
            return []
        try:
            jpeg = base64.b64decode(frame.jpeg_b64, validate=True)
        except (binascii.Error, ValueError):
            return []
        out: list[tuple[str, Any]] = [("/camera/image", CompressedImage(timestamp=_stamp(ns), frame_id=FRAME_CAMERA,
                                                                        data=jpeg, format="jpeg"))]
        if frame.markers:
            shown = _jpeg_width(jpeg)
            scale = shown / frame.width if shown > 0 and frame.width > 0 else 1.0
            green = Color(r=0.0, g=1.0, b=0.0, a=1.0)
            points = [PointsAnnotation(timestamp=_stamp(ns), type=PointsAnnotationType.LineLoop,
                                       points=[Point2(x=x * scale, y=y * scale) for x, y in m.corners_px],
                                       outline_color=green, thickness=2.0) for m in frame.markers]
            out.append(("/camera/markers", ImageAnnotations(timestamp=_stamp(ns), points=points)))
        return out


def _jpeg_width(jpeg: bytes) -> float:
    """The width (px) in a JPEG's start-of-frame segment; 0 when it cannot be found."""
    i = 2
    while i + 9 < len(jpeg):
        if jpeg[i] != 0xFF:
            return 0.0
        marker = jpeg[i + 1]
        length = int.from_bytes(jpeg[i + 2:i + 4], "big")
        if marker in (0xC0, 0xC1, 0xC2):
            return float(int.from_bytes(jpeg[i + 7:i + 9], "big"))
        i += 2 + length
    return 0.0
