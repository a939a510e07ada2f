"""The golden lockstep flights: a fixed set of scenario / seed / fault cases whose flight reports must
stay bit for bit (``tests/golden/flight_reports.json``, written by ``scripts/record_golden.py``).

Work that changes flight behaviour on purpose re-records the file in the same commit and says why
(case by case) in the commit message. The cases marked ``slow`` fly the full vision-landing
scenarios (about half a minute of CPU each); the default run flies the shortened ones.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

from onboard.msgs import FaultKind, to_dict
from onboard.sim.scenarios import SCENARIOS, FaultPlan, Waypoint, run_scenario

#: the report fields that depend on the wall clock, not on the flight
WALL_CLOCK_FIELDS = ("wall_s", "realtime_factor")

SHORT_LAND = replace(SCENARIOS["mission-land"], takeoff_alt_m=5.0, land_ne_m=(4.0, 2.0), duration_s=90.0,
                      waypoints=(Waypoint((4.0, 2.0, -4.0), speed_m_s=2.0, hold_s=1.0),))
SHORT_FAULT_LANDING = replace(SCENARIOS["fault-landing"], takeoff_alt_m=6.0, land_ne_m=(4.0, 2.0),
                               duration_s=120.0, waypoints=(Waypoint((4.0, 2.0, -5.5), speed_m_s=2.0, hold_s=1.0),))

#: name -> (whether it is slow, the keyword arguments of run_scenario)
CASES: dict[str, tuple[bool, dict]] = {
    "hover-s0": (False, dict(scenario="hover", seed=0)),
    "hover-s7-wind3": (False, dict(scenario="hover", seed=7, wind_m_s=3.0)),
    "waypoints-s0": (False, dict(scenario="waypoints", seed=0)),
    **{f"fault-hover-r{r}-s{r}": (False, dict(scenario="fault-hover", seed=r,
                                              faults=[FaultPlan(rotor=r, at_t_s=15.0)])) for r in range(1, 7)},
    "fault-hover-r2-loe-s11": (False, dict(scenario="fault-hover", seed=11,
                                           faults=[FaultPlan(rotor=2, at_t_s=15.0, kind=FaultKind.LOE,
                                                             factor=0.3)])),
    "fault-hover-r5-nofdi-s0": (False, dict(scenario="fault-hover", seed=0, fdi_enabled=False,
                                            faults=[FaultPlan(rotor=5, at_t_s=15.0)])),
    "short-land-s1-offset": (False, dict(scenario=SHORT_LAND, seed=1, wind_m_s=0.0, pad_offset_m=(0.8, -0.6))),
    "short-fault-landing-r4-s3": (False, dict(scenario=SHORT_FAULT_LANDING, seed=3,
                                              faults=[FaultPlan(rotor=4, below_alt_m=4.0)])),
    "mission-land-s0": (True, dict(scenario="mission-land", seed=0)),
    "fault-landing-r3-s0": (True, dict(scenario="fault-landing", seed=0,
                                       faults=[FaultPlan(rotor=3, below_alt_m=4.0)])),
}


def _exact(x):
    """Floats as their exact repr (JSON would print -0.0, nan and inf ambiguously), recursively."""
    if isinstance(x, float):
        return "nan" if math.isnan(x) else repr(x)
    if isinstance(x, dict):
        return {k: _exact(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_exact(v) for v in x]
    return x


#: cases the default run flies in another test, which checks the report against the golden file itself
#: (:func:`assert_golden`), so that the same flight is not flown twice; ``test_golden`` flies them with -m slow
CHECKED_ELSEWHERE = {"short-land-s1-offset": "tests/test_landing.py",
                     "short-fault-landing-r4-s3": "tests/test_landing.py"}


def as_golden(report) -> dict:
    """A flight report as the golden file keeps it: a JSON-ready dict, wall-clock fields left out, floats exact."""
    d = to_dict(report)
    for k in WALL_CLOCK_FIELDS:
        d.pop(k)
    return _exact(d)


def fly(name: str) -> dict:
    """The flight report of case ``name``, as the golden file keeps it."""
    return as_golden(run_scenario(**CASES[name][1]))


#: the recorded reports
GOLDEN = Path(__file__).parent / "golden" / "flight_reports.json"


def golden() -> dict:
    return json.loads(GOLDEN.read_text())


def diff(name: str, got: dict) -> dict:
    """Field -> (recorded, now) where ``got`` differs from case ``name``'s recorded report."""
    want = golden()[name]
    return {k: (want.get(k), got.get(k)) for k in sorted(set(want) | set(got)) if want.get(k) != got.get(k)}


def assert_golden(name: str, report) -> None:
    """AssertionError unless ``report`` is case ``name``'s recorded report, bit for bit."""
    d = diff(name, as_golden(report))
    assert not d, f"{name}: the flight report changed (recorded, now): {d}"
