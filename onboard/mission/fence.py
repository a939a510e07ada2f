"""Geofences and rally points: the model, its geometry, its checks, and its .plan, YAML and MAVLink forms.

Model
-----
- :class:`FencePolygon` (``vertices``, ``inclusion``): 3 to :data:`MAX_POLYGON_VERTICES` vertices, all
  :class:`LocalPosition` or all :class:`GlobalPosition`; closed implicitly (the last vertex joins the first).
- :class:`FenceCircle` (``center``, ``radius_m`` > 0, ``inclusion``).
- :class:`Geofence`: ``polygons``, ``circles`` (at most :data:`MAX_FENCES` together) and an optional
  ``return_point`` (QGC's "breach return point", MAV_CMD_NAV_FENCE_RETURN_POINT: kept and passed on;
  PX4 and this project do not fly to it, they return home or to a rally point).
- :class:`RallyPoint` (``position``, ``alt_m`` above home): where a return may end instead of home.

A geofence and the rally points are in the frame of their mission (local: m north/east of the take-off
point; global: degrees) and convert with it (:meth:`Geofence.in_frame`).

What is inside
--------------
As PX4 decides it: the vehicle is inside the geofence when it is inside at least one inclusion fence
(when there are any) and outside every exclusion fence; a point on a fence line counts as inside that
fence. (ArduPilot asks to be inside *every* inclusion fence: a file made for ArduPilot with several
overlapping inclusion fences allows more here.) Fences are horizontal: QGC's polygons and circles
carry no altitude, and neither do these. Fences are numbered in messages as the file orders them,
1-based, polygons and circles apart: "exclusion polygon 2" is the second polygon of the file.

:func:`check_geofence` is the rule :func:`onboard.mission.validate` applies: each polygon simple (its
edges do not cross), home inside, every item's position and every leg between them inside (exactly,
from the leg's crossings of the fence lines), rally points and the return point inside.

Files and MAVLink
-----------------
- QGroundControl ``.plan``: ``geoFence`` version 2 (``polygons``: ``{"inclusion", "polygon": [[lat,
  lon], ...], "version": 1}``, ``circles``: ``{"inclusion", "circle": {"center": [lat, lon], "radius":
  m}, "version": 1}``, optional ``breachReturn`` [lat, lon, alt]) and ``rallyPoints`` version 2
  (``points``: [[lat, lon, alt above home], ...]), the keys of QGC's GeoFenceController,
  QGCFencePolygon, QGCFenceCircle and RallyPointController.
- The project's YAML: ``geofence:`` (``polygons``, ``circles``, ``return_point``) and ``rally:``
  (:func:`geofence_to_yaml_lines`).
- MAVLink mission protocol, ``mission_type`` FENCE (1) and RALLY (2): MAV_CMD_NAV_FENCE_POLYGON_VERTEX_
  INCLUSION/EXCLUSION (5001/5002; param1 the polygon's vertex count, x/y latitude/longitude, one item
  a vertex), FENCE_CIRCLE_INCLUSION/EXCLUSION (5003/5004; param1 the radius in m), FENCE_RETURN_POINT
  (5000; z the altitude above home) in MAV_FRAME_GLOBAL, and MAV_CMD_NAV_RALLY_POINT (5100; z above home)
  in MAV_FRAME_GLOBAL_RELATIVE_ALT, as QGroundControl sends them (:func:`fence_to_mavlink`,
  :func:`fence_from_mavlink`, :func:`rally_to_mavlink`, :func:`rally_from_mavlink`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Callable, NamedTuple

from onboard.mission.errors import MissionError
from onboard.mission.geodesy import Home, global_to_local, local_to_global
from onboard.mission.positions import (GLOBAL_DECIMALS, LOCAL_DECIMALS, GlobalPosition, LocalPosition, Position,
                                       _number)

#: bounds that keep reading and checking a fence bounded in time (PX4 stores up to 256 fence items)
MAX_POLYGON_VERTICES = 256
MAX_FENCES = 64
MAX_RALLY_POINTS = 64

MAV_CMD_NAV_FENCE_RETURN_POINT = 5000
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION = 5003
MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION = 5004
MAV_CMD_NAV_RALLY_POINT = 5100
FENCE_COMMANDS = {5000: "FENCE_RETURN_POINT", 5001: "FENCE_POLYGON_VERTEX_INCLUSION",
                  5002: "FENCE_POLYGON_VERTEX_EXCLUSION", 5003: "FENCE_CIRCLE_INCLUSION",
                  5004: "FENCE_CIRCLE_EXCLUSION"}
RALLY_COMMANDS = {5100: "RALLY_POINT"}
MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_INT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 0, 3, 5, 6
_AMSL_FRAMES = (MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT)
_RELATIVE_FRAMES = (MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
#: .plan section versions (QGC's GeoFenceController, RallyPointController, QGCFencePolygon/QGCFenceCircle)
PLAN_GEOFENCE_VERSION = 2
PLAN_RALLY_VERSION = 2
PLAN_SHAPE_VERSION = 1
#: a point this close to a fence line counts as on it (m): float noise of the frame conversions
_ON_LINE_M = 1e-6


# ------------------------------------------------------------------------------------------------ the model
def _position(p: Any, what: str) -> Position:
    if not isinstance(p, (LocalPosition, GlobalPosition)):
        raise MissionError(f"{what} must be a LocalPosition or GlobalPosition, not {p!r}")
    return p


def _bool(x: Any, what: str) -> bool:
    if not isinstance(x, bool):
        raise MissionError(f"{what} must be true or false, not {x!r}")
    return x


@dataclass(frozen=True)
class FencePolygon:
    """A polygon fence: ``vertices`` in order (3 to :data:`MAX_POLYGON_VERTICES`), an inclusion or exclusion fence."""

    vertices: tuple[Position, ...]
    inclusion: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.vertices, (str, bytes)) or not isinstance(self.vertices, Iterable):
            raise MissionError(f"a fence polygon's vertices must be a list of positions, not {self.vertices!r}")
        vs = tuple(self.vertices)
        if len(vs) < 3:
            raise MissionError(f"a fence polygon needs at least 3 vertices, not {len(vs)}")
        if len(vs) > MAX_POLYGON_VERTICES:
            raise MissionError(f"a fence polygon has {len(vs)} vertices, more than the limit of "
                               f"{MAX_POLYGON_VERTICES}")
        kinds = {type(_position(v, "a fence vertex")) for v in vs}
        if len(kinds) > 1:
            raise MissionError("a fence polygon mixes local (m) and global (deg) vertices")
        object.__setattr__(self, "vertices", vs)
        _bool(self.inclusion, "a fence polygon's inclusion")


@dataclass(frozen=True)
class FenceCircle:
    """A circular fence: ``center``, ``radius_m`` (m, > 0), an inclusion or exclusion fence."""

    center: Position
    radius_m: float
    inclusion: bool = True

    def __post_init__(self) -> None:
        _position(self.center, "a fence circle's center")
        r = _number(self.radius_m, "a fence circle's radius_m")
        if not r > 0.0:
            raise MissionError(f"a fence circle's radius {r:g} m must be > 0")
        object.__setattr__(self, "radius_m", r)
        _bool(self.inclusion, "a fence circle's inclusion")


@dataclass(frozen=True)
class RallyPoint:
    """A place a return may end at instead of home: ``position`` and ``alt_m`` (m above home)."""

    position: Position
    alt_m: float

    def __post_init__(self) -> None:
        _position(self.position, "a rally point's position")
        object.__setattr__(self, "alt_m", _number(self.alt_m, "a rally point's alt_m"))


@dataclass(frozen=True)
class Geofence:
    """Polygon and circle fences (module doc), and QGC's breach return point; empty: no geofence."""

    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()
    return_point: RallyPoint | None = None

    def __post_init__(self) -> None:
        polys, circles = tuple(self.polygons), tuple(self.circles)
        for p in polys:
            if not isinstance(p, FencePolygon):
                raise MissionError(f"a geofence holds FencePolygon objects, not {type(p).__name__}")
        for c in circles:
            if not isinstance(c, FenceCircle):
                raise MissionError(f"a geofence holds FenceCircle objects, not {type(c).__name__}")
        if len(polys) + len(circles) > MAX_FENCES:
            raise MissionError(f"the geofence has {len(polys) + len(circles)} polygons and circles, more than the "
                               f"limit of {MAX_FENCES}")
        if self.return_point is not None and not isinstance(self.return_point, RallyPoint):
            raise MissionError(f"a geofence's return point is a RallyPoint, not {self.return_point!r}")
        object.__setattr__(self, "polygons", polys)
        object.__setattr__(self, "circles", circles)
        if len({type(p) for p in self.positions()}) > 1:
            raise MissionError("a geofence mixes local (m) and global (deg) positions")

    @property
    def is_empty(self) -> bool:
        """No polygon, no circle and no return point."""
        return not self.polygons and not self.circles and self.return_point is None

    def positions(self) -> list[Position]:
        out: list[Position] = [v for p in self.polygons for v in p.vertices]
        out += [c.center for c in self.circles]
        if self.return_point is not None:
            out.append(self.return_point.position)
        return out

    @property
    def frame(self) -> str | None:
        """"local", "global", or None for an empty geofence."""
        ps = self.positions()
        if not ps:
            return None
        return "local" if isinstance(ps[0], LocalPosition) else "global"

    def fences(self) -> list[tuple[str, FencePolygon | FenceCircle]]:
        """(name, fence) of every polygon and circle: "inclusion polygon 1", "exclusion circle 2", ..."""
        out: list[tuple[str, FencePolygon | FenceCircle]] = []
        for i, p in enumerate(self.polygons, 1):
            out.append((f"{'inclusion' if p.inclusion else 'exclusion'} polygon {i}", p))
        for i, c in enumerate(self.circles, 1):
            out.append((f"{'inclusion' if c.inclusion else 'exclusion'} circle {i}", c))
        return out

    # ----------------------------------------------------------------------- frames
    def in_frame(self, frame: str, home: Home | Sequence[float] | None) -> Geofence:
        """The same geofence with local (m) or global (deg) positions (rounded as :meth:`Mission.in_frame`)."""
        frame = getattr(frame, "value", frame)
        if self.frame in (None, frame):
            return self
        if home is None:
            raise MissionError("a geofence needs a home (lat, lon, alt above sea level) to change between local "
                               "and global positions")
        home = Home(*home)
        conv = lambda p, what: convert_position(p, frame, home, what)  # noqa: E731
        polys = tuple(FencePolygon(tuple(conv(v, f"geofence polygon {i} vertex {k}")
                                         for k, v in enumerate(p.vertices, 1)), p.inclusion)
                      for i, p in enumerate(self.polygons, 1))
        circles = tuple(FenceCircle(conv(c.center, f"geofence circle {i}"), c.radius_m, c.inclusion)
                        for i, c in enumerate(self.circles, 1))
        rp = self.return_point
        if rp is not None:
            rp = RallyPoint(conv(rp.position, "geofence return point"), rp.alt_m)
        return Geofence(polys, circles, rp)

    # ----------------------------------------------------------------------- geometry (local geofences)
    def _local(self) -> list[tuple[str, FencePolygon | FenceCircle]]:
        if self.frame == "global":
            raise MissionError("the geofence has latitudes/longitudes: convert it to local positions first "
                               "(Geofence.in_frame('local', home))")
        return self.fences()

    def breach(self, north_m: float, east_m: float) -> str | None:
        """Why the point (m from the take-off point) is outside the geofence (module doc), or None when inside.

        "outside inclusion polygon 1", "outside every inclusion fence (polygon 1, circle 1)", "inside exclusion
        circle 2". A local geofence only.
        """
        fences = self._local()
        pt = (float(north_m), float(east_m))
        inclusions = []
        inside_one = False
        for name, f in fences:
            d = _signed_distance(f, pt)
            if f.inclusion:
                inclusions.append(name)
                inside_one = inside_one or d >= -_ON_LINE_M
            elif d > _ON_LINE_M:
                return f"inside {name}"
        if inclusions and not inside_one:
            if len(inclusions) == 1:
                return f"outside {inclusions[0]}"
            return f"outside every inclusion fence ({', '.join(n.split(' ', 1)[1] for n in inclusions)})"
        return None

    def margin_m(self, north_m: float, east_m: float) -> float:
        """How far (m) the point is from breaching: the distance to the nearest fence line that bounds it,
        positive inside, negative in a breach (exact for fences that do not overlap); inf without fences."""
        fences = self._local()
        pt = (float(north_m), float(east_m))
        incl = [_signed_distance(f, pt) for _, f in fences if f.inclusion]
        excl = [-_signed_distance(f, pt) for _, f in fences if not f.inclusion]
        return min(max(incl) if incl else math.inf, min(excl) if excl else math.inf)

    def leg_breach(self, a_ne: Sequence[float], b_ne: Sequence[float]) -> tuple[float, str] | None:
        """(metres along the straight leg a->b, why) of the first point of the leg outside the geofence, or None.

        Exact: the leg is cut where it crosses fence lines and each piece is tested at its middle.
        """
        fences = self._local()
        a, b = (float(a_ne[0]), float(a_ne[1])), (float(b_ne[0]), float(b_ne[1]))
        ts = {0.0, 1.0}
        for _, f in fences:
            ts.update(t for t in _crossings(f, a, b) if 0.0 < t < 1.0)
        cuts = sorted(ts)
        length = math.dist(a, b)
        at = lambda t: (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))  # noqa: E731
        for t0, t1 in zip(cuts, cuts[1:]):
            why = self.breach(*at(t0)) or self.breach(*at(0.5 * (t0 + t1)))
            if why is not None:  # the breach begins where the piece does (a crossing, or the leg's start)
                return t0 * length, why
        why = self.breach(*b)
        return (length, why) if why is not None else None


def convert_position(p: Position, frame: str, home: Home, what: str = "position") -> Position:
    """``p`` as a local (m from home) or global (deg) position, rounded to LOCAL_DECIMALS / GLOBAL_DECIMALS."""
    if frame == "global":
        if isinstance(p, GlobalPosition):
            return p
        try:
            lat, lon = local_to_global(p.north_m, p.east_m, home)
        except MissionError as exc:
            raise MissionError(f"{what}: {exc}") from None
        return GlobalPosition(round(lat, GLOBAL_DECIMALS), round(lon, GLOBAL_DECIMALS))
    if isinstance(p, LocalPosition):
        return p
    n, e = global_to_local(p.lat_deg, p.lon_deg, home)
    return LocalPosition(round(n, LOCAL_DECIMALS) + 0.0, round(e, LOCAL_DECIMALS) + 0.0)


def convert_rally(rally: Iterable[RallyPoint], frame: str,
                  home: Home | Sequence[float] | None) -> tuple[RallyPoint, ...]:
    """Rally points in the local or global frame (see :func:`convert_position`)."""
    out = []
    frame = getattr(frame, "value", frame)
    for i, r in enumerate(rally, 1):
        if not isinstance(r, RallyPoint):
            raise MissionError(f"rally points are RallyPoint objects, not {type(r).__name__}")
        want = LocalPosition if frame == "local" else GlobalPosition
        if not isinstance(r.position, want):
            if home is None:
                raise MissionError("rally points need a home (lat, lon, alt above sea level) to change between "
                                   "local and global positions")
            r = RallyPoint(convert_position(r.position, frame, Home(*home), f"rally point {i}"), r.alt_m)
        out.append(r)
    if len(out) > MAX_RALLY_POINTS:
        raise MissionError(f"{len(out)} rally points, more than the limit of {MAX_RALLY_POINTS}")
    return tuple(out)


# ------------------------------------------------------------------------------------------------ geometry
def _ne(p: Position) -> tuple[float, float]:
    assert isinstance(p, LocalPosition)
    return (p.north_m, p.east_m)


def _seg_distance(p: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    ax, ay = b[0] - a[0], b[1] - a[1]
    L2 = ax * ax + ay * ay
    t = 0.0 if L2 == 0.0 else max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / L2))
    return math.hypot(p[0] - a[0] - t * ax, p[1] - a[1] - t * ay)


def _in_polygon(p: tuple[float, float], vs: Sequence[tuple[float, float]]) -> bool:
    """Even-odd rule (a simple polygon, as check_geofence requires)."""
    x, y = p
    inside = False
    j = len(vs) - 1
    for i in range(len(vs)):
        (xi, yi), (xj, yj) = vs[i], vs[j]
        if (yi > y) != (yj > y) and x < xi + (y - yi) * (xj - xi) / (yj - yi):
            inside = not inside
        j = i
    return inside


def _signed_distance(f: FencePolygon | FenceCircle, p: tuple[float, float]) -> float:
    """Distance (m) from ``p`` to the fence's line, positive inside the fence."""
    if isinstance(f, FenceCircle):
        c = _ne(f.center)
        return f.radius_m - math.dist(p, c)
    vs = [_ne(v) for v in f.vertices]
    d = min(_seg_distance(p, vs[i - 1], vs[i]) for i in range(len(vs)))
    return d if _in_polygon(p, vs) else -d


def _crossings(f: FencePolygon | FenceCircle, a: tuple[float, float], b: tuple[float, float]) -> list[float]:
    """Parameters t of the leg a + t (b - a) where it meets the fence's line."""
    dx, dy = b[0] - a[0], b[1] - a[1]
    if isinstance(f, FenceCircle):
        cx, cy = _ne(f.center)
        fx, fy = a[0] - cx, a[1] - cy
        qa, qb, qc = dx * dx + dy * dy, 2.0 * (fx * dx + fy * dy), fx * fx + fy * fy - f.radius_m ** 2
        disc = qb * qb - 4.0 * qa * qc
        if qa == 0.0 or disc < 0.0:
            return []
        s = math.sqrt(disc)
        return [(-qb - s) / (2.0 * qa), (-qb + s) / (2.0 * qa)]
    vs = [_ne(v) for v in f.vertices]
    out = []
    for i in range(len(vs)):
        p, q = vs[i - 1], vs[i]
        ex, ey = q[0] - p[0], q[1] - p[1]
        den = dx * ey - dy * ex
        if den == 0.0:
            continue  # parallel: an overlap is found by the pieces' middle points
        t = ((p[0] - a[0]) * ey - (p[1] - a[1]) * ex) / den
        u = ((p[0] - a[0]) * dy - (p[1] - a[1]) * dx) / den
        if -1e-12 <= u <= 1.0 + 1e-12:
            out.append(t)
    return out


def _orient(a, b, c) -> float:
    return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])


def _segments_meet(p1, p2, q1, q2) -> bool:
    d1, d2, d3, d4 = _orient(q1, q2, p1), _orient(q1, q2, p2), _orient(p1, p2, q1), _orient(p1, p2, q2)
    if ((d1 > 0) != (d2 > 0)) and ((d3 > 0) != (d4 > 0)) and 0.0 not in (d1, d2, d3, d4):
        return True

    def on(a, b, c, d) -> bool:  # c on segment a-b, collinear
        return d == 0.0 and min(a[0], b[0]) <= c[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])

    return on(q1, q2, p1, d1) or on(q1, q2, p2, d2) or on(p1, p2, q1, d3) or on(p1, p2, q2, d4)


#: a check that predicts where the vehicle stops allows this long (s) before braking begins: a control period,
#: the link and the flight computer's response
REACTION_S = 0.3
#: after a breach the vehicle must be this far inside (m) before another breach is acted on (one event, one
#: action, for a vehicle that stops on the line)
REARM_M = 1.0


def stop_point_ne(pos_ne: Sequence[float], vel_ne: Sequence[float], brake_m_s2: float) -> tuple[float, float]:
    """Where a vehicle at ``pos_ne`` moving at ``vel_ne`` (m, m/s, north/east) stops if it begins braking at
    ``brake_m_s2`` after :data:`REACTION_S`: the point a fence check with prediction tests."""
    speed = math.hypot(vel_ne[0], vel_ne[1])
    reach = REACTION_S + speed / (2.0 * brake_m_s2)
    return (float(pos_ne[0]) + float(vel_ne[0]) * reach, float(pos_ne[1]) + float(vel_ne[1]) * reach)


def return_destination(here_ne: Sequence[float],
                       rally_ne: Sequence[Sequence[float]]) -> tuple[tuple[float, float], int | None]:
    """Where a return from ``here_ne`` goes: the nearest (horizontally) of home (0, 0) and the rally points
    (north/east m from home), as PX4 returns; ties go to home. ``(north, east)`` and the rally point's number
    (1-based), or None for home. Validation, the flight core and ``onboard sitl`` all return by this rule."""
    best, which = (0.0, 0.0), None
    for k, r in enumerate(rally_ne, 1):
        if math.dist(here_ne[:2], r[:2]) < math.dist(here_ne[:2], best):
            best, which = (float(r[0]), float(r[1])), k
    return best, which


def polygon_problem(vertices_ne: Sequence[tuple[float, float]]) -> str | None:
    """Why a polygon (local vertices, m) cannot be a fence: a repeated vertex, no area, or crossing edges."""
    vs = [(float(n), float(e)) for n, e in vertices_ne]
    n = len(vs)
    for i in range(n):
        if math.dist(vs[i - 1], vs[i]) < 1e-3:
            return f"vertices {(i - 1) % n + 1} and {i + 1} are the same point"
    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # neighbours share a vertex
            if _segments_meet(vs[i], vs[(i + 1) % n], vs[j], vs[(j + 1) % n]):
                return (f"it crosses itself: the edge from vertex {i + 1} to {(i + 1) % n + 1} meets the edge from "
                        f"vertex {j + 1} to {(j + 1) % n + 1}")
    area = 0.5 * sum(vs[i - 1][0] * vs[i][1] - vs[i][0] * vs[i - 1][1] for i in range(n))
    if abs(area) < 1e-3:
        return "it has no area (its vertices are on one line)"
    return None


# ------------------------------------------------------------------------------------------------ the rule
def check_geofence(mission) -> None:
    """Raise :class:`MissionError` at the first rule the mission's geofence or rally points break (module doc).

    The message names the fence and the item, rally point or leg: "item 3 (waypoint): inside exclusion
    circle 1", "item 4 (land): the leg from item 3 leaves inclusion polygon 1 after 35 m", "item 2 (waypoint):
    the leg from home enters exclusion circle 1 after 12 m".
    """
    from onboard.mission.model import describe  # the mission model imports this module

    fence: Geofence = mission.geofence
    if fence.is_empty and not mission.rally:
        return
    if fence.frame == "global" or any(isinstance(r.position, GlobalPosition) for r in mission.rally):
        home = mission.home
        fence = fence.in_frame("local", home)
        rally = convert_rally(mission.rally, "local", home)
    else:
        rally = tuple(mission.rally)
    for i, p in enumerate(fence.polygons, 1):
        why = polygon_problem([_ne(v) for v in p.vertices])
        if why is not None:
            raise MissionError(f"geofence polygon {i} ({'inclusion' if p.inclusion else 'exclusion'}): {why}")
    why = fence.breach(0.0, 0.0)
    if why is not None:
        raise MissionError(f"home (the take-off point) is {why}: a vehicle cannot take off in a geofence breach")
    here, here_name = (0.0, 0.0), "home"
    for i, it in enumerate(mission.items, 1):
        returning = getattr(it.kind, "value", it.kind) == "return"
        if returning:  # straight to the nearest of home and the rally points
            ne, k = return_destination(here, [_ne(r.position) for r in rally])
            to = "home" if k is None else f"rally point {k}"
        elif it.position is None:
            continue
        else:
            ne = mission.local_ne_m(it)
            why = fence.breach(*ne)
            if why is not None:
                raise MissionError(f"{describe(it, i)}: {why}")
        leg = fence.leg_breach(here, ne)
        if leg is not None:
            d, why = leg
            verb = why.replace("inside ", "enters ", 1) if why.startswith("inside") else why.replace("outside ",
                                                                                                   "leaves ", 1)
            if returning:
                raise MissionError(f"{describe(it, i)}: the straight return from {here_name} to {to} {verb} after "
                                   f"{d:.0f} m (this vehicle does not plan a return around fences, as PX4's RTL "
                                   "can): add waypoints that go round it, or a rally point")
            raise MissionError(f"{describe(it, i)}: the leg from {here_name} {verb} after {d:.0f} m")
        here, here_name = ne, to if returning else f"item {i}"
    for i, r in enumerate(rally, 1):
        why = fence.breach(*_ne(r.position))
        if why is not None:
            raise MissionError(f"rally point {i}: {why}")
    if fence.return_point is not None:
        why = fence.breach(*_ne(fence.return_point.position))
        if why is not None:
            raise MissionError(f"the geofence's return point: {why}")


# ------------------------------------------------------------------------------------------------ MAVLink items
class FenceItem(NamedTuple):
    """A fence or rally item as MISSION_ITEM_INT carries it (latitude/longitude in degrees here)."""

    command: int
    frame: int
    param1: float
    param2: float
    param3: float
    param4: float
    lat_deg: float
    lon_deg: float
    alt_m: float


def fence_to_mavlink(fence: Geofence) -> list[FenceItem]:
    """The MAVLink items (mission_type FENCE) of a global geofence: polygons vertex by vertex, circles, return point."""
    if fence.frame == "local":
        raise MissionError("the geofence has local positions: give it latitudes/longitudes first "
                           "(Geofence.in_frame('global', home))")
    out: list[FenceItem] = []
    for p in fence.polygons:
        cmd = MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION if p.inclusion else MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
        for v in p.vertices:
            out.append(FenceItem(cmd, MAV_FRAME_GLOBAL, float(len(p.vertices)), 0.0, 0.0, 0.0, v.lat_deg, v.lon_deg,
                                 0.0))
    for c in fence.circles:
        cmd = MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION if c.inclusion else MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION
        out.append(FenceItem(cmd, MAV_FRAME_GLOBAL, c.radius_m, 0.0, 0.0, 0.0, c.center.lat_deg, c.center.lon_deg, 0.0))
    rp = fence.return_point
    if rp is not None:
        out.append(FenceItem(MAV_CMD_NAV_FENCE_RETURN_POINT, MAV_FRAME_GLOBAL_RELATIVE_ALT, 0.0, 0.0, 0.0, 0.0,
                             rp.position.lat_deg, rp.position.lon_deg, rp.alt_m))
    return out


def rally_to_mavlink(rally: Iterable[RallyPoint]) -> list[FenceItem]:
    """The MAVLink items (mission_type RALLY) of global rally points: RALLY_POINT, altitude above home."""
    out = []
    for r in rally:
        if not isinstance(r.position, GlobalPosition):
            raise MissionError("rally points with local positions: give them latitudes/longitudes first")
        out.append(FenceItem(MAV_CMD_NAV_RALLY_POINT, MAV_FRAME_GLOBAL_RELATIVE_ALT, 0.0, 0.0, 0.0, 0.0,
                             r.position.lat_deg, r.position.lon_deg, r.alt_m))
    return out


def _item_position(it: FenceItem, where: str) -> GlobalPosition:
    if it.frame not in _AMSL_FRAMES + _RELATIVE_FRAMES:
        raise MissionError(f"{where}: frame {it.frame} is not a latitude/longitude frame (0, 3, 5 or 6)")
    try:
        return GlobalPosition(it.lat_deg, it.lon_deg)
    except MissionError as exc:
        raise MissionError(f"{where}: {exc}") from None


def _item_alt(it: FenceItem, home: Home | None, where: str) -> float:
    z = _number(it.alt_m, f"{where}: altitude")
    if it.frame in _RELATIVE_FRAMES:
        return z
    if home is None:
        raise MissionError(f"{where}: an altitude above sea level (frame {it.frame}) needs a home")
    return z - home.alt_amsl_m


def fence_from_mavlink(items: Iterable[FenceItem], home: Home | None = None, src: str = "fence") -> Geofence:
    """A global geofence from MAVLink fence items (module doc); the message names the item (0-based seq)."""
    polys: list[FencePolygon] = []
    circles: list[FenceCircle] = []
    rp: RallyPoint | None = None
    open_poly: tuple[int, int, list[GlobalPosition]] | None = None  # (command, count, vertices)
    items = list(items)
    for seq, it in enumerate(items):
        where = f"{src} item {seq}"
        cmd = int(it.command)
        if cmd not in FENCE_COMMANDS:
            known = ", ".join(f"{c} {n}" for c, n in FENCE_COMMANDS.items())
            raise MissionError(f"{where}: command {cmd} is not a fence item ({known})")
        if open_poly is not None and cmd != open_poly[0]:
            raise MissionError(f"{where}: polygon of {open_poly[1]} vertices ends after {len(open_poly[2])}")
        pos = _item_position(it, where)
        if cmd in (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION):
            count = it.param1
            if not (math.isfinite(count) and count == int(count) and 3 <= count <= MAX_POLYGON_VERTICES):
                raise MissionError(f"{where}: vertex count (param1) {count:g} is not a whole number within "
                                   f"3..{MAX_POLYGON_VERTICES}")
            if open_poly is None:
                open_poly = (cmd, int(count), [])
            elif int(count) != open_poly[1]:
                raise MissionError(f"{where}: vertex count (param1) {count:g} in a polygon of {open_poly[1]}")
            open_poly[2].append(pos)
            if len(open_poly[2]) == open_poly[1]:
                polys.append(FencePolygon(tuple(open_poly[2]), cmd == MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION))
                open_poly = None
        elif cmd in (MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION):
            try:
                circles.append(FenceCircle(pos, it.param1, cmd == MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION))
            except MissionError as exc:
                raise MissionError(f"{where}: {exc} (param1)") from None
        else:
            if rp is not None:
                raise MissionError(f"{where}: a second return point")
            rp = RallyPoint(pos, _item_alt(it, home, where))
    if open_poly is not None:
        raise MissionError(f"{src} item {len(items) - 1}: polygon of {open_poly[1]} vertices ends after "
                           f"{len(open_poly[2])}")
    return Geofence(tuple(polys), tuple(circles), rp)


def rally_from_mavlink(items: Iterable[FenceItem], home: Home | None = None,
                       src: str = "rally") -> tuple[RallyPoint, ...]:
    """Global rally points from MAVLink RALLY_POINT items (altitude above home, or above sea level with a home)."""
    out = []
    for seq, it in enumerate(items):
        where = f"{src} item {seq}"
        if int(it.command) != MAV_CMD_NAV_RALLY_POINT:
            raise MissionError(f"{where}: command {it.command} is not a rally point ({MAV_CMD_NAV_RALLY_POINT})")
        out.append(RallyPoint(_item_position(it, where), _item_alt(it, home, where)))
    return convert_rally(out, "global", home)


# ------------------------------------------------------------------------------------------------ .plan
def geofence_to_plan(fence: Geofence) -> dict[str, Any]:
    """The ``geoFence`` section of a .plan (global geofence), as QGroundControl writes it."""
    if fence.frame == "local":
        raise MissionError("the geofence has local positions: give it latitudes/longitudes first")
    out: dict[str, Any] = {
        "circles": [{"circle": {"center": [c.center.lat_deg, c.center.lon_deg], "radius": c.radius_m},
                     "inclusion": c.inclusion, "version": PLAN_SHAPE_VERSION} for c in fence.circles],
        "polygons": [{"inclusion": p.inclusion, "polygon": [[v.lat_deg, v.lon_deg] for v in p.vertices],
                      "version": PLAN_SHAPE_VERSION} for p in fence.polygons],
        "version": PLAN_GEOFENCE_VERSION,
    }
    rp = fence.return_point
    if rp is not None:
        out["breachReturn"] = [rp.position.lat_deg, rp.position.lon_deg, rp.alt_m]
    return out


def rally_to_plan(rally: Iterable[RallyPoint]) -> dict[str, Any]:
    """The ``rallyPoints`` section of a .plan (global rally points): [lat, lon, alt above home]."""
    pts = []
    for r in rally:
        if not isinstance(r.position, GlobalPosition):
            raise MissionError("rally points with local positions: give them latitudes/longitudes first")
        pts.append([r.position.lat_deg, r.position.lon_deg, r.alt_m])
    return {"points": pts, "version": PLAN_RALLY_VERSION}


def _plan_type(x: Any) -> str:
    return {dict: "object", list: "list", str: "string", bool: "boolean", type(None): "null"}.get(
        type(x), "number" if isinstance(x, (int, float)) else type(x).__name__)


def _plan_coordinate(x: Any, n: int, where: str) -> list[float]:
    if (not isinstance(x, list) or len(x) != n
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in x)):
        what = "[lat, lon]" if n == 2 else "[lat, lon, alt]"
        raise MissionError(f"{where} is {x!r}, not {what} ({n} numbers)")
    return [float(v) for v in x]


def _plan_global(x: Any, n: int, where: str) -> tuple[GlobalPosition, list[float]]:
    c = _plan_coordinate(x, n, where)
    try:
        return GlobalPosition(c[0], c[1]), c
    except MissionError as exc:
        raise MissionError(f"{where}: {exc}") from None


def _plan_shape(obj: Any, key: str, where: str) -> Any:
    if not isinstance(obj, dict):
        raise MissionError(f"{where} is a {_plan_type(obj)}, not an object")
    if obj.get("version") != PLAN_SHAPE_VERSION:
        raise MissionError(f"{where}: version {obj.get('version')!r} is not supported (only {PLAN_SHAPE_VERSION})")
    if not isinstance(obj.get("inclusion"), bool):
        raise MissionError(f"{where}: 'inclusion' is {obj.get('inclusion')!r}, not true or false")
    if key not in obj:
        raise MissionError(f"{where} has no '{key}'")
    return obj[key]


def geofence_from_plan(section: Any, where: str = "geoFence") -> Geofence:
    """A global geofence from a .plan's ``geoFence`` section (None: no geofence); the message names the shape.

    Version 1 (QGC before 3.3, a single ``polygon``) is accepted only empty: QGroundControl ignores it.
    """
    if section is None:
        return Geofence()
    if not isinstance(section, dict):
        raise MissionError(f"{where} is a {_plan_type(section)}, not an object")
    version = section.get("version")
    if version == 1 or "version" not in section:
        if any(section.get(k) for k in ("polygon", "polygons", "circles")):
            raise MissionError(f"{where}: version {version!r} (QGroundControl before 3.3) is not read: open the plan "
                               "in QGroundControl and save it again, or remove the fence")
        return Geofence()
    if version != PLAN_GEOFENCE_VERSION:
        raise MissionError(f"{where}: version {version!r} is not supported (only {PLAN_GEOFENCE_VERSION})")
    polys_doc, circles_doc = section.get("polygons", []), section.get("circles", [])
    for key, doc in (("polygons", polys_doc), ("circles", circles_doc)):
        if not isinstance(doc, list):
            raise MissionError(f"{where}.{key} is a {_plan_type(doc)}, not a list")
    if len(polys_doc) + len(circles_doc) > MAX_FENCES:
        raise MissionError(f"{where} has {len(polys_doc) + len(circles_doc)} polygons and circles, more than the "
                           f"limit of {MAX_FENCES}")
    polys = []
    for i, p in enumerate(polys_doc, 1):
        w = f"{where} polygon {i}"
        verts = _plan_shape(p, "polygon", w)
        if not isinstance(verts, list):
            raise MissionError(f"{w}: 'polygon' is a {_plan_type(verts)}, not a list of [lat, lon]")
        if len(verts) > MAX_POLYGON_VERTICES:
            raise MissionError(f"{w} has {len(verts)} vertices, more than the limit of {MAX_POLYGON_VERTICES}")
        vs = tuple(_plan_global(v, 2, f"{w} vertex {k}")[0] for k, v in enumerate(verts, 1))
        try:
            polys.append(FencePolygon(vs, p["inclusion"]))
        except MissionError as exc:
            raise MissionError(f"{w}: {exc}") from None
    circles = []
    for i, c in enumerate(circles_doc, 1):
        w = f"{where} circle {i}"
        body = _plan_shape(c, "circle", w)
        if not isinstance(body, dict) or "center" not in body or "radius" not in body:
            raise MissionError(f"{w}: 'circle' must be {{\"center\": [lat, lon], \"radius\": m}}, not {body!r}")
        center, _ = _plan_global(body["center"], 2, f"{w} center")
        try:
            circles.append(FenceCircle(center, _number(body["radius"], "radius"), c["inclusion"]))
        except MissionError as exc:
            raise MissionError(f"{w}: {exc}") from None
    rp = None
    if section.get("breachReturn") is not None:
        pos, c = _plan_global(section["breachReturn"], 3, f"{where}.breachReturn")
        rp = RallyPoint(pos, c[2])
    return Geofence(tuple(polys), tuple(circles), rp)


def rally_from_plan(section: Any, where: str = "rallyPoints") -> tuple[RallyPoint, ...]:
    """Global rally points from a .plan's ``rallyPoints`` section (None: none); altitudes above home.

    Version 1 is accepted only empty (QGroundControl ignores it)."""
    if section is None:
        return ()
    if not isinstance(section, dict):
        raise MissionError(f"{where} is a {_plan_type(section)}, not an object")
    version = section.get("version")
    points = section.get("points", [])
    if version == 1:
        if points:
            raise MissionError(f"{where}: version 1 (QGroundControl before 3.3) is not read: open the plan in "
                               "QGroundControl and save it again, or remove the rally points")
        return ()
    if version != PLAN_RALLY_VERSION:
        raise MissionError(f"{where}: version {version!r} is not supported (only {PLAN_RALLY_VERSION})")
    if not isinstance(points, list):
        raise MissionError(f"{where}.points is a {_plan_type(points)}, not a list of [lat, lon, alt]")
    if len(points) > MAX_RALLY_POINTS:
        raise MissionError(f"{where} has {len(points)} points, more than the limit of {MAX_RALLY_POINTS}")
    out = []
    for k, x in enumerate(points, 1):
        pos, c = _plan_global(x, 3, f"{where} point {k}")
        out.append(RallyPoint(pos, c[2]))
    return tuple(out)


# ------------------------------------------------------------------------------------------------ YAML
#: the header lines the project's YAML writer adds when a mission has a geofence or rally points
YAML_HEADER = """\
# geofence: polygons (vertices in order, [north_m, east_m] or [lat, lon]) and circles (centre and radius_m);
# inclusion: true = stay inside, false = stay out. rally: where a return may end instead of home (alt_m above home).
"""


def geofence_to_yaml_lines(fence: Geofence, rally: Sequence[RallyPoint], flow: Callable[[Any], str]) -> list[str]:
    """The ``geofence:`` and ``rally:`` lines of the project's YAML (nothing for an empty geofence / no rally)."""
    def pos(p: Position) -> dict[str, float]:
        if isinstance(p, LocalPosition):
            return {"north_m": p.north_m, "east_m": p.east_m}
        return {"lat": p.lat_deg, "lon": p.lon_deg}

    def pair(p: Position) -> list[float]:
        return [p.north_m, p.east_m] if isinstance(p, LocalPosition) else [p.lat_deg, p.lon_deg]

    lines = []
    if not fence.is_empty:
        lines.append("geofence:")
        if fence.polygons:
            lines.append("  polygons:")
            for p in fence.polygons:
                lines.append(f"    - {flow({'inclusion': p.inclusion, 'vertices': [pair(v) for v in p.vertices]})}")
        if fence.circles:
            lines.append("  circles:")
            for c in fence.circles:
                lines.append(f"    - {flow({'inclusion': c.inclusion, **pos(c.center), 'radius_m': c.radius_m})}")
        if fence.return_point is not None:
            rp = fence.return_point
            lines.append(f"  return_point: {flow({**pos(rp.position), 'alt_m': rp.alt_m})}")
    if rally:
        lines.append("rally:")
        for r in rally:
            lines.append(f"  - {flow({**pos(r.position), 'alt_m': r.alt_m})}")
    return lines


def geofence_from_yaml(fence_doc: Any, rally_doc: Any, frame: str) -> tuple[Geofence, tuple[RallyPoint, ...]]:
    """The geofence and rally points of the project's YAML (``geofence:``, ``rally:``) in the mission's ``frame``."""
    frame = getattr(frame, "value", frame)
    keys = ("north_m", "east_m") if frame == "local" else ("lat", "lon")

    def make(a: Any, b: Any, where: str) -> Position:
        a, b = _number(a, f"{where} {keys[0]}"), _number(b, f"{where} {keys[1]}")
        try:
            return LocalPosition(a, b) if frame == "local" else GlobalPosition(a, b)
        except MissionError as exc:
            raise MissionError(f"{where}: {exc}") from None

    def mapping(d: Any, allowed: tuple[str, ...], required: tuple[str, ...], where: str) -> dict:
        if not isinstance(d, dict):
            raise MissionError(f"{where} must be a mapping ({', '.join(required)}), not {d!r}")
        unknown = [str(k) for k in d if k not in allowed]
        if unknown:
            other = ("lat", "lon") if frame == "local" else ("north_m", "east_m")
            hint = (f"; the mission's frame is {frame}: positions are {' and '.join(keys)}"
                    if any(k in other for k in unknown) else "")
            raise MissionError(f"{where}: unknown key(s) {', '.join(unknown)} (known: {', '.join(allowed)}){hint}")
        missing = [k for k in required if k not in d]
        if missing:
            raise MissionError(f"{where}: needs {', '.join(missing)}")
        return d

    def rally_point(d: Any, where: str) -> RallyPoint:
        d = mapping(d, (*keys, "alt_m"), (*keys, "alt_m"), where)
        return RallyPoint(make(d[keys[0]], d[keys[1]], where), _number(d["alt_m"], f"{where} alt_m"))

    fence = Geofence()
    if fence_doc is not None:
        d = mapping(fence_doc, ("polygons", "circles", "return_point"), (), "geofence")
        polys_doc, circles_doc = d.get("polygons") or [], d.get("circles") or []
        for key, doc in (("polygons", polys_doc), ("circles", circles_doc)):
            if not isinstance(doc, list):
                raise MissionError(f"geofence {key} must be a list, not {doc!r}")
        if len(polys_doc) + len(circles_doc) > MAX_FENCES:
            raise MissionError(f"the geofence has {len(polys_doc) + len(circles_doc)} polygons and circles, more "
                               f"than the limit of {MAX_FENCES}")
        polys = []
        for i, p in enumerate(polys_doc, 1):
            w = f"geofence polygon {i}"
            p = mapping(p, ("inclusion", "vertices"), ("vertices",), w)
            vs = p["vertices"]
            if not isinstance(vs, list) or len(vs) > MAX_POLYGON_VERTICES:
                raise MissionError(f"{w}: vertices must be a list of at most {MAX_POLYGON_VERTICES} "
                                   f"[{', '.join(keys)}] pairs")
            pts = []
            for k, v in enumerate(vs, 1):
                if not isinstance(v, list) or len(v) != 2:
                    raise MissionError(f"{w} vertex {k} must be [{', '.join(keys)}], not {v!r}")
                pts.append(make(v[0], v[1], f"{w} vertex {k}"))
            try:
                polys.append(FencePolygon(tuple(pts), p.get("inclusion", True)))
            except MissionError as exc:
                raise MissionError(f"{w}: {exc}") from None
        circles = []
        for i, c in enumerate(circles_doc, 1):
            w = f"geofence circle {i}"
            c = mapping(c, ("inclusion", *keys, "radius_m"), (*keys, "radius_m"), w)
            try:
                circles.append(FenceCircle(make(c[keys[0]], c[keys[1]], w), _number(c["radius_m"], "radius_m"),
                                           c.get("inclusion", True)))
            except MissionError as exc:
                raise MissionError(f"{w}: {exc}") from None
        rp = None if d.get("return_point") is None else rally_point(d["return_point"], "geofence return_point")
        fence = Geofence(tuple(polys), tuple(circles), rp)
    rally: tuple[RallyPoint, ...] = ()
    if rally_doc is not None:
        if not isinstance(rally_doc, list):
            raise MissionError(f"rally must be a list of {{{', '.join(keys)}, alt_m}}, not {rally_doc!r}")
        if len(rally_doc) > MAX_RALLY_POINTS:
            raise MissionError(f"{len(rally_doc)} rally points, more than the limit of {MAX_RALLY_POINTS}")
        rally = tuple(rally_point(r, f"rally point {k}") for k, r in enumerate(rally_doc, 1))
    return fence, rally
