"""The mission an operator plans on the ground in the dashboard's 3D view: pure, no viser.

:class:`GroundPlan` holds the planned waypoints (m north / east of the take-off point, altitude m
above it, CONVENTIONS.md) and the land point, and turns them into an :class:`onboard.mission.Mission`
(a take-off to the first waypoint's altitude, the waypoints, a precision landing at the land point).
:meth:`GroundPlan.check` is the check of ``ftground mission validate``: the same
:func:`onboard.mission.validate` with the same default limits, and the same review
(:func:`onboard.mission.review`, the ``landing.mission_end`` parameter for a mission without a landing)
for the notes the panel shows. The text uploaded to the vehicle is the mission's YAML; the file saved
for QGroundControl is its ``.plan`` (:func:`onboard.mission.format_mission`), which needs a home.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from onboard import mission as mm

#: a new waypoint's altitude (m above home) when the panel gives none
DEFAULT_ALT_M = 5.0


@dataclass
class PlannedWaypoint:
    north_m: float
    east_m: float
    alt_m: float


@dataclass(frozen=True)
class PlanCheck:
    """What the check says: ``error`` (None when valid: the first rule broken, in the CLI's words), the
    review's ``notes`` and what is flown, in words."""

    valid: bool
    error: str | None
    notes: tuple[str, ...] = ()
    flown: tuple[str, ...] = ()
    end: str | None = None


def parse_home(text: str) -> mm.Home:
    """A home from "LAT,LON,ALT" (degrees, degrees, m above sea level), range-checked as the mission's home;
    MissionError naming the text otherwise."""
    parts = [p.strip() for p in str(text).split(",")]
    try:
        if len(parts) != 3:
            raise ValueError
        home = mm.Home(*(float(p) for p in parts))
        mm.Mission((), home)  # the home's range checks
    except (ValueError, mm.MissionError) as exc:
        detail = f": {exc}" if isinstance(exc, mm.MissionError) else ""
        raise mm.MissionError(f"home {text!r} is not LAT,LON,ALT (degrees, degrees, m above sea level){detail}") \
            from None
    return home


@dataclass
class GroundPlan:
    """Waypoints and a land point placed in the 3D view; ``version`` changes with every edit."""

    waypoints: list[PlannedWaypoint] = field(default_factory=list)
    land_ne_m: tuple[float, float] | None = None
    version: int = 0

    def _edited(self) -> None:
        self.version += 1

    def add(self, north_m: float, east_m: float, alt_m: float = DEFAULT_ALT_M) -> int:
        """Append a waypoint; its index (0-based; the panel numbers them from 1)."""
        for name, v in (("north_m", north_m), ("east_m", east_m), ("alt_m", alt_m)):
            if not math.isfinite(float(v)):
                raise ValueError(f"a waypoint's {name} must be a finite number of metres, got {v!r}")
        self.waypoints.append(PlannedWaypoint(float(north_m), float(east_m), float(alt_m)))
        self._edited()
        return len(self.waypoints) - 1

    def move(self, index: int, north_m: float, east_m: float, alt_m: float) -> None:
        self._index(index)
        for name, v in (("north_m", north_m), ("east_m", east_m), ("alt_m", alt_m)):
            if not math.isfinite(float(v)):
                raise ValueError(f"a waypoint's {name} must be a finite number of metres, got {v!r}")
        self.waypoints[index] = PlannedWaypoint(float(north_m), float(east_m), float(alt_m))
        self._edited()

    def delete(self, index: int) -> None:
        self._index(index)
        del self.waypoints[index]
        self._edited()

    def clear(self) -> None:
        self.waypoints.clear()
        self.land_ne_m = None
        self._edited()

    def set_land(self, north_m: float, east_m: float) -> None:
        if not (math.isfinite(float(north_m)) and math.isfinite(float(east_m))):
            raise ValueError("the land point needs finite north and east (m)")
        self.land_ne_m = (float(north_m), float(east_m))
        self._edited()

    def _index(self, index: int) -> None:
        if not 0 <= index < len(self.waypoints):
            raise IndexError(f"no waypoint {index + 1} (the plan has {len(self.waypoints)})")

    def mission(self) -> mm.Mission:
        """The planned mission (local frame): take-off to the first waypoint's altitude, the waypoints, and a
        precision landing at the land point when one is set. MissionError when it has no waypoint."""
        if not self.waypoints:
            raise mm.MissionError("the plan has no waypoint: click on the ground to add one")
        items = [mm.MissionItem.takeoff(self.waypoints[0].alt_m)]
        for w in self.waypoints:
            items.append(mm.MissionItem.waypoint(mm.LocalPosition(w.north_m, w.east_m), w.alt_m))
        if self.land_ne_m is not None:
            items.append(mm.MissionItem.land(mm.LocalPosition(*self.land_ne_m), precision=True))
        return mm.Mission(tuple(items))

    def check(self, end_action: str, limits: mm.MissionLimits = mm.MissionLimits()) -> PlanCheck:
        """Validate as ``ftground mission validate`` does (its default limits), with the review's notes."""
        try:
            mission = self.mission()
            mm.validate(mission, limits)
        except mm.MissionError as exc:
            return PlanCheck(False, str(exc))
        r = mm.review(mission, limits, end_action)
        notes = tuple(r.get("notes") or ()) + tuple(r.get("skipped") or ())
        flown = tuple(f"{f['item']}: {f['what']}" for f in r.get("flown") or ())
        end = (r.get("end") or {}).get("what")
        return PlanCheck(True, None, notes, flown, end)

    def yaml_text(self) -> str:
        """The mission's YAML, as uploaded to the vehicle."""
        return mm.format_mission(self.mission(), "yaml")

    def plan_text(self, home: mm.Home) -> str:
        """The mission as a QGroundControl .plan (JSON) around ``home``."""
        return mm.format_mission(self.mission().with_home(home), "plan")
