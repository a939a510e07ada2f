"""One campaign flight: its inputs (a resolved spec flight) flown by the lockstep flight core, and its row.

This is what a Dask worker runs. A flight that raises becomes an ``error`` row with the traceback; it
never takes the worker down.
"""

from __future__ import annotations

import functools
import json
import os
import socket
import time
import traceback
from typing import Any

from ftground.campaign.spec import replay_command, sim_params

#: a landing counts as on the pad when the touchdown is within this of the pad's centre: half the board side
PAD_TOLERANCE_M = 0.4


@functools.lru_cache(maxsize=16)
def _airframe(path: str | None):
    from onboard.flight.airframe import load_airframe

    return load_airframe(path)


def run_kwargs(flight: dict[str, Any]) -> dict[str, Any]:
    """The arguments of :func:`onboard.sim.scenarios.run_scenario` for ``flight``, as `ftground sim run` builds
    them from the replay command's options."""
    from onboard.msgs import FaultKind
    from onboard.sim.lockstep_camera import Blinding
    from onboard.sim.scenarios import FaultPlan

    faults = None
    if flight.get("fault_rotor") is not None:
        kind = FaultKind(flight["fault_kind"])
        faults = [FaultPlan(rotor=int(flight["fault_rotor"]), at_t_s=flight.get("fault_at_s"),
                            below_alt_m=flight.get("fault_below_m"), kind=kind,
                            factor=float(flight["fault_factor"]) if kind == FaultKind.LOE else 0.0)]
    sim = None
    if flight.get("gust_intensity") is not None:
        sim = sim_params().with_values(gust_intensity=float(flight["gust_intensity"]))
    blinding = None
    if flight.get("blind_below_m") is not None:
        blinding = Blinding(float(flight["blind_below_m"]), float(flight["blind_s"]))
    return dict(scenario=flight["scenario"], seed=int(flight["seed"]), wind_m_s=flight.get("wind_m_s"),
                duration_s=flight.get("duration_s"), airframe=_airframe(flight.get("airframe")), sim=sim,
                faults=faults, fdi_enabled=bool(flight.get("fdi", True)),
                pad_offset_m=(float(flight.get("pad_offset_n_m") or 0.0), float(flight.get("pad_offset_e_m") or 0.0)),
                camera_degradation=flight.get("camera_degradation", "mild"), blinding=blinding,
                camera_mode=flight.get("camera_mode", "rendered"))


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"local:{os.getpid()}"


def _version() -> str:
    from onboard import __version__

    return __version__


def fly(flight: dict[str, Any]) -> dict[str, Any]:
    """Fly ``flight`` and return its row (see :data:`ftground.campaign.store.SCHEMA`)."""
    from onboard.sim.scenarios import run_scenario

    t0 = time.perf_counter()
    row: dict[str, Any] = dict(flight)
    row.update(replay=replay_command(flight), worker=_worker_name(), host=socket.gethostname(), version=_version())
    try:
        report = run_scenario(**run_kwargs(flight))
        row.update(report_columns(report, flight))
    except Exception:  # any failure of the flight is a row, not a lost worker
        row.update(outcome="error", error=traceback.format_exc(limit=30))
    row["wall_s"] = time.perf_counter() - t0
    row["finished_unix_s"] = time.time()
    return row


def report_columns(report, flight: dict[str, Any]) -> dict[str, Any]:
    """The outcome columns of a row, from a flight report."""
    outcome = report.outcome.value
    fdi = report.fdi or {}
    landing = report.landing or {}
    fault = report.fault or {}
    after = (report.extra or {}).get("after_fault") or {}
    err = report.landing_error_m
    on_pad = bool(outcome == "landed" and err is not None and err <= PAD_TOLERANCE_M)
    ident = fdi.get("identified_rotor")
    return {
        "outcome": outcome,
        "crashed": outcome == "crashed",
        "on_pad": on_pad,
        "safe": on_pad,
        "crash_reason": report.crash_reason,
        "landing_error_m": err,
        "touchdown_speed_m_s": report.touchdown_speed_m_s,
        "touchdown_tilt_deg": (report.extra or {}).get("touchdown_tilt_deg"),
        "max_tilt_deg": report.max_tilt_deg,
        "fault_t_s": fault.get("t_s"),
        "detection_latency_s": fdi.get("detection_latency_s"),
        "identification_latency_s": fdi.get("identification_latency_s"),
        "identified_rotor": ident,
        "identified_correct": None if flight.get("fault_rotor") is None else ident == flight.get("fault_rotor"),
        "false_alarms": fdi.get("false_alarms"),
        "altitude_loss_m": report.altitude_loss_m,
        "drift_m": after.get("max_horizontal_drift_m"),
        "heading_error_deg": after.get("max_heading_error_deg"),
        "max_position_error_after_fault_m": report.max_position_error_after_fault_m,
        "waypoints_reached": report.waypoints_reached,
        "aborts": landing.get("aborts"),
        "restarts": landing.get("restarts"),
        "phases": json.dumps(landing.get("phases")) if landing.get("phases") is not None else None,
        "time_to_land_s": landing.get("time_to_land_s"),
        "vision_fraction": landing.get("vision_fraction"),
        "sim_duration_s": report.sim_duration_s,
        "wind_used_m_s": report.wind_m_s,
        "error": None,
    }
