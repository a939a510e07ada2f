"""PX4 flight logs (ULog, ``.ulg``) into the project's flight log (MCAP), read with pyulog.

:func:`import_ulog` writes the PX4 topics a person looks at into the topics the project's own logs
use, so that ``ftground log info``, ``log summary`` and ``log plot attitude`` (and Foxglove, through
the views every flight log carries) work on a PX4 log:

========================================  =====================  =========================================
PX4 topic (fields)                        project topic          how
========================================  =====================  =========================================
vehicle_attitude (q), vehicle_local_      ``fc/vehicle_state``   one state at every attitude and every
position (x, y, z, vx, vy, vz),                                  local-position sample (the others held):
vehicle_angular_velocity (xyz),                                  PX4's q is already q_ned_frd (w, x, y, z),
vehicle_status (arming_state, nav_state),                        its x, y, z NED; the mode from nav_state
vehicle_land_detected (landed)                                   (below), on_ground from ``landed``
sensor_combined (gyro_rad,                ``sensors/imu``        every sample
accelerometer_m_s2)
actuator_motors (control) or              ``fc/motor_commands``  every sample; normalised thrust (0..1,
actuator_outputs (output, PWM)                                   PWM through PWM_MAIN_MIN/MAX) times
                                                                 ``max_thrust_n`` (N, the airframe file's by
                                                                 default); PX4's motor order to the project's
                                                                 rotor numbers by each motor's place
                                                                 (CA_ROTORn_PX/PY, else PX4's Hexa X order)
failure_detector_status (fd_*,            ``fdi/status``         every sample: ``detected`` when a flag is
motor_failure_mask)                                              up, ``detected_rotor`` the first failed
                                                                 motor's rotor; no residuals (NaN: PX4 logs
                                                                 none)
vehicle_status, failure_detector_status,  ``events``             a change of arming, of nav_state, of a
logged text messages                                             failure flag; every logged text line
(the whole log)                           ``report``             a flight report: duration, largest tilt,
                                                                 outcome (landed when it ends disarmed)
========================================  =====================  =========================================

Time: ``t_s`` is PX4's own clock (s since the autopilot booted, ``timestamp`` / 1e6), so the times
agree with PX4's tools. The log's epoch (the Unix time of ``t_s = 0``) comes from the GPS time in the
log (``time_utc_usec`` of vehicle_gps_position or sensor_gps); a log without one keeps epoch 0 and
says so. ``vehicle_local_position``'s reference (``ref_lat``, ``ref_lon``, ``ref_alt``, when
``xy_global``) is the home of the ``foxglove.LocationFix`` view.

Only a hexarotor's motors map onto the project's six rotors; other vehicles get every other topic.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from onboard.msgs import (Event, FdiStatus, FlightMode, FlightOutcome, FlightReport, ImuSample, MotorCommands,
                          VehicleState)

__all__ = ["ImportResult", "UlogImportError", "import_ulog", "px4_rotor_numbers"]

ULOG_MAGIC = b"ULog\x01\x12\x35"

#: PX4 nav_state values and their names (PX4's vehicle_status message)
NAV_STATES = {0: "MANUAL", 1: "ALTCTL", 2: "POSCTL", 3: "AUTO_MISSION", 4: "AUTO_LOITER", 5: "AUTO_RTL",
              6: "POSITION_SLOW", 10: "ACRO", 12: "DESCEND", 13: "TERMINATION", 14: "OFFBOARD", 15: "STAB",
              17: "AUTO_TAKEOFF", 18: "AUTO_LAND", 19: "AUTO_FOLLOW_TARGET", 20: "AUTO_PRECLAND", 21: "ORBIT",
              22: "AUTO_VTOL_TAKEOFF"}
_NAV_MODE = {17: FlightMode.TAKEOFF, 22: FlightMode.TAKEOFF, 18: FlightMode.LAND, 20: FlightMode.LAND,
             12: FlightMode.LAND, 13: FlightMode.LAND, 14: FlightMode.VELOCITY}
ARMING_STATE_ARMED = 2
#: PX4's Hexa X motor places (azimuth from the nose toward the right, deg), used when the log has no
#: CA_ROTORn_PX/PY parameters: motor 1 right, 2 left, 3 front left, 4 rear right, 5 front right, 6 rear left
PX4_HEXA_X_AZIMUTH_DEG = (90.0, -90.0, -30.0, 150.0, 30.0, -150.0)
_FD_FLAGS = ("fd_roll", "fd_pitch", "fd_alt", "fd_ext", "fd_arm_escs", "fd_battery", "fd_imbalanced_prop",
             "fd_motor")
_N_RESIDUALS = 7


class UlogImportError(ValueError):
    """A file that cannot be imported as a PX4 ULog; the text names the file and the problem (one line)."""


@dataclass
class ImportResult:
    out: Path
    counts: dict[str, int]
    t0_s: float
    t1_s: float
    epoch_ns: int
    notes: list[str] = field(default_factory=list)


def px4_rotor_numbers(params: dict, airframe_azimuth_deg) -> list[int] | None:
    """The project's rotor number (1..6) of each PX4 motor (index 0..5), by the motors' places.

    The places are PX4's CA_ROTORn_PX/PY parameters (m, FRD) when the log has them for six rotors,
    else PX4's Hexa X order; each motor takes the rotor of the airframe file whose azimuth is
    nearest. None when the log's vehicle has another number of rotors or the places do not match
    six distinct rotors.
    """
    count = params.get("CA_ROTOR_COUNT")
    if count is not None and int(count) != 6:
        return None
    places = [(params.get(f"CA_ROTOR{i}_PX"), params.get(f"CA_ROTOR{i}_PY")) for i in range(6)]
    if all(px is not None and py is not None and math.hypot(px, py) > 1e-6 for px, py in places):
        azimuths = [math.degrees(math.atan2(py, px)) for px, py in places]
    else:
        azimuths = list(PX4_HEXA_X_AZIMUTH_DEG)
    out = []
    for az in azimuths:
        diffs = [abs((az - a + 180.0) % 360.0 - 180.0) for a in airframe_azimuth_deg]
        k = int(np.argmin(diffs))
        if diffs[k] > 15.0:
            return None
        out.append(k + 1)
    return out if len(set(out)) == 6 else None


def _check_header(path: Path) -> None:
    try:
        with open(path, "rb") as f:
            head = f.read(16)
    except OSError as exc:
        raise UlogImportError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if len(head) == 0:
        raise UlogImportError(f"{path}: empty file (0 bytes), not a PX4 ULog")
    if not head.startswith(ULOG_MAGIC[: len(head)]) or len(head) < 16:
        if head.startswith(ULOG_MAGIC[: len(head)]):
            raise UlogImportError(f"{path}: only {len(head)} bytes, cut off inside the ULog header")
        raise UlogImportError(f"{path}: not a PX4 ULog (starts with {head[:8]!r}; ULog files start with "
                              f"{ULOG_MAGIC!r})")


def _ends_inside_a_message(path: Path) -> int | None:
    """The byte where the file's last ULog message starts when the file ends inside it (cut off), else None."""
    size = path.stat().st_size
    with open(path, "rb") as f:
        data = f.read()
    pos = 16
    while pos + 3 <= size:
        length = data[pos] | data[pos + 1] << 8
        if pos + 3 + length > size:
            return pos
        pos += 3 + length
    return pos if pos != size else None


def _load(path: Path):
    from pyulog import ULog

    _check_header(path)
    try:  # pyulog prints what it finds damaged on stdout: kept out of the command's output (the notes say it)
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            ulog = ULog(str(path))
    except Exception as exc:  # pyulog raises plain exceptions (and struct/index errors) on damaged definitions
        raise UlogImportError(f"{path}: damaged ULog, pyulog cannot read it: {type(exc).__name__}: {exc}") from None
    return ulog


class _Topics:
    """The first instance of each logged PX4 topic, as ``name -> {field: numpy array}``."""

    def __init__(self, ulog) -> None:
        self.data: dict[str, dict[str, np.ndarray]] = {}
        for d in sorted(ulog.data_list, key=lambda d: d.multi_id):
            if d.name not in self.data and len(d.data.get("timestamp", ())) > 0:
                self.data[d.name] = d.data

    def get(self, topic: str, *fields: str) -> dict[str, np.ndarray] | None:
        d = self.data.get(topic)
        if d is None or not all(f in d for f in fields):
            return None
        return d


def _vec(d: dict, name: str, n: int) -> np.ndarray | None:
    cols = [f"{name}[{i}]" for i in range(n)]
    if not all(c in d for c in cols):
        return None
    return np.column_stack([np.asarray(d[c], dtype=float) for c in cols])


def _held(t_src: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``values`` (rows at ``t_src``) held to the times ``t`` (the latest at or before; the first before it)."""
    idx = np.searchsorted(t_src, t, side="right") - 1
    return values[np.clip(idx, 0, len(values) - 1)]


def _epoch_ns(topics: _Topics) -> tuple[int, str]:
    for name in ("vehicle_gps_position", "sensor_gps"):
        d = topics.get(name, "time_utc_usec")
        if d is None:
            continue
        utc = np.asarray(d["time_utc_usec"], dtype=np.int64)
        ts = np.asarray(d["timestamp"], dtype=np.int64)
        ok = np.flatnonzero(utc > 946_684_800_000_000)  # after 2000: a GPS time, not an empty field
        if ok.size:
            i = ok[0]
            return max(0, int(utc[i] - ts[i]) * 1000), f"GPS time of {name}"
    return 0, ""


def _home(topics: _Topics):
    d = topics.get("vehicle_local_position", "ref_lat", "ref_lon", "ref_alt")
    if d is None:
        return None
    ok = np.asarray(d.get("xy_global", np.ones(len(d["ref_lat"]))), dtype=bool)
    lat, lon = np.asarray(d["ref_lat"], dtype=float), np.asarray(d["ref_lon"], dtype=float)
    good = np.flatnonzero(ok & np.isfinite(lat) & np.isfinite(lon) & ((lat != 0) | (lon != 0))
                          & (np.abs(lat) <= 90) & (np.abs(lon) <= 180))
    if not good.size:
        return None
    from onboard.mission import Home

    i = good[0]
    return Home(float(lat[i]), float(lon[i]), float(d["ref_alt"][i]))


def _params(ulog) -> dict[str, float]:
    return {k: float(v) for k, v in dict(ulog.initial_parameters).items()}


def import_ulog(path: str | os.PathLike[str], out: str | os.PathLike[str], *, max_thrust_n: float | None = None,
                airframe=None) -> ImportResult:
    """Read the PX4 ULog ``path`` and write the project's flight log ``out`` (MCAP), atomically.

    ``max_thrust_n`` (N, one rotor at full command) turns PX4's normalised motor commands into the
    project's thrust commands; default: ``max_thrust_n`` of ``airframe`` (a ParamSet; default: the
    shipped airframe file). Raises :class:`UlogImportError` (one line) for a file that is not a ULog, is
    damaged in its definitions, or holds none of the topics above.
    """
    from onboard import params as param_files
    from onboard.log import FlightLogWriter

    path, out = Path(path), Path(out)
    ulog = _load(path)
    topics = _Topics(ulog)
    notes: list[str] = []
    cut_at = _ends_inside_a_message(path)
    if getattr(ulog, "file_corruption", False) or cut_at is not None:
        where = f" (it ends inside the message at byte {cut_at})" if cut_at is not None else ""
        notes.append(f"the file is damaged or cut off{where}: the readable part was imported")
    af = airframe if airframe is not None else param_files.load("airframe")
    thrust_n = float(max_thrust_n if max_thrust_n is not None else af["max_thrust_n"])
    if not (math.isfinite(thrust_n) and thrust_n > 0):
        raise UlogImportError(f"max thrust must be a positive number of newtons, got {thrust_n!r}")
    params = _params(ulog)

    items: list[tuple[int, int, str, object]] = []  # (timestamp us, order, topic, message)

    def add(t_us, topic: str, msg) -> None:
        items.append((int(t_us), len(items), topic, msg))

    # ---------------------------------------------------------------- vehicle state
    att = topics.get("vehicle_attitude")
    q = _vec(att, "q", 4) if att is not None else None
    lpos = topics.get("vehicle_local_position", "x", "y", "z")
    states = 0
    if q is not None or lpos is not None:
        t_att = np.asarray(att["timestamp"], dtype=np.int64) if q is not None else np.zeros(0, dtype=np.int64)
        t_pos = np.asarray(lpos["timestamp"], dtype=np.int64) if lpos is not None else np.zeros(0, dtype=np.int64)
        t = np.union1d(t_att, t_pos)
        qs = _held(t_att, q, t) if q is not None else np.tile([1.0, 0.0, 0.0, 0.0], (len(t), 1))
        if lpos is not None:
            pos = _held(t_pos, np.column_stack([np.asarray(lpos[k], dtype=float) for k in ("x", "y", "z")]), t)
            if all(k in lpos for k in ("vx", "vy", "vz")):
                vel = _held(t_pos, np.column_stack([np.asarray(lpos[k], dtype=float) for k in ("vx", "vy", "vz")]),
                            t)
            else:
                vel = np.zeros((len(t), 3))
        else:
            pos = vel = np.zeros((len(t), 3))
            notes.append("no vehicle_local_position: positions are 0")
        av = topics.get("vehicle_angular_velocity")
        w = _vec(av, "xyz", 3) if av is not None else None
        if w is not None:
            omega = _held(np.asarray(av["timestamp"], dtype=np.int64), w, t)
        else:
            sc = topics.get("sensor_combined")
            g = _vec(sc, "gyro_rad", 3) if sc is not None else None
            omega = _held(np.asarray(sc["timestamp"], dtype=np.int64), g, t) if g is not None else np.zeros((len(t), 3))
        vs = topics.get("vehicle_status", "arming_state")
        if vs is not None:
            t_vs = np.asarray(vs["timestamp"], dtype=np.int64)
            armed = _held(t_vs, np.asarray(vs["arming_state"]) == ARMING_STATE_ARMED, t)
            nav = _held(t_vs, np.asarray(vs.get("nav_state", np.full(len(t_vs), 2)), dtype=int), t)
        else:
            armed, nav = np.ones(len(t), dtype=bool), np.full(len(t), 2)
            notes.append("no vehicle_status: armed and position mode assumed")
        ld = topics.get("vehicle_land_detected", "landed")
        if ld is not None:
            on_ground = _held(np.asarray(ld["timestamp"], dtype=np.int64), np.asarray(ld["landed"], dtype=bool), t)
        else:
            on_ground = ~armed
        for i in range(len(t)):
            mode = FlightMode.DISARMED if not armed[i] else _NAV_MODE.get(int(nav[i]), FlightMode.POSITION)
            add(t[i], "fc/vehicle_state",
                VehicleState(t[i] / 1e6, tuple(pos[i].tolist()), tuple(vel[i].tolist()), tuple(qs[i].tolist()),
                             tuple(omega[i].tolist()), bool(armed[i]), mode, bool(on_ground[i])))
        states = len(t)

    # ---------------------------------------------------------------- IMU
    sc = topics.get("sensor_combined")
    if sc is not None:
        g, a = _vec(sc, "gyro_rad", 3), _vec(sc, "accelerometer_m_s2", 3)
        if g is not None and a is not None:
            for ts, gi, ai in zip(sc["timestamp"], g.tolist(), a.tolist()):
                add(ts, "sensors/imu", ImuSample(int(ts) / 1e6, tuple(gi), tuple(ai)))

    # ---------------------------------------------------------------- motors
    rotors = px4_rotor_numbers(params, af["rotor_azimuth_deg"])
    motors = topics.get("actuator_motors")
    control = _vec(motors, "control", 6) if motors is not None else None
    if control is None:
        outputs = topics.get("actuator_outputs")
        pwm = _vec(outputs, "output", 6) if outputs is not None else None
        if pwm is not None:
            lo, hi = params.get("PWM_MAIN_MIN", 1000.0), params.get("PWM_MAIN_MAX", 2000.0)
            control = np.clip((pwm - lo) / max(hi - lo, 1.0), 0.0, 1.0)
            motors = outputs
            notes.append(f"motor commands from actuator_outputs (PWM {lo:g}..{hi:g} us as 0..1)")
    if control is not None and rotors is None:
        notes.append("the log's vehicle is not a hexarotor with six motors in a Hexa X layout: motor commands "
                     "not imported")
    elif control is not None:
        order = [rotors.index(k) for k in range(1, 7)]  # project rotor k (1..6) <- PX4 motor order[k-1]
        cmd = np.clip(np.nan_to_num(control[:, order], nan=0.0), 0.0, 1.0) * thrust_n
        for ts, row in zip(motors["timestamp"], cmd.tolist()):
            add(ts, "fc/motor_commands", MotorCommands(int(ts) / 1e6, tuple(row), (0.0,) * 6))
        notes.append(f"PX4 motors 1..6 are rotors {', '.join(map(str, rotors))}; thrust = command x "
                     f"{thrust_n:g} N")

    # ---------------------------------------------------------------- failure flags and events
    fd = topics.get("failure_detector_status")
    if fd is not None:
        flags = [f for f in _FD_FLAGS if f in fd]
        mask = np.asarray(fd.get("motor_failure_mask", np.zeros(len(fd["timestamp"]))), dtype=np.int64)
        nan = (math.nan,) * _N_RESIDUALS
        previous: tuple = ()
        for i, ts in enumerate(fd["timestamp"]):
            up = tuple(f for f in flags if bool(fd[f][i]))
            failed = [m + 1 for m in range(16) if mask[i] >> m & 1]
            rotor = rotors[failed[0] - 1] if failed and rotors is not None and failed[0] <= 6 else None
            add(ts, "fdi/status", FdiStatus(int(ts) / 1e6, bool(up) or bool(failed), rotor, None, nan, nan))
            now = (up, tuple(failed))
            if now != previous:
                what = ", ".join(f[3:] for f in up) or "no failure"
                if failed:
                    what += "; failed motor(s) " + ", ".join(
                        f"{m}" + (f" (rotor {rotors[m - 1]})" if rotors is not None and m <= 6 else "") for m in failed)
                if previous or up or failed:
                    add(ts, "events", Event(int(ts) / 1e6, "fdi", f"PX4 failure detector: {what}"))
                previous = now
    vs = topics.get("vehicle_status", "arming_state")
    if vs is not None:
        last_arm, last_nav = None, None
        navs = vs.get("nav_state")
        for i, ts in enumerate(vs["timestamp"]):
            arm = int(vs["arming_state"][i]) == ARMING_STATE_ARMED
            if arm != last_arm:
                add(ts, "events", Event(int(ts) / 1e6, "mode", "PX4 armed" if arm else "PX4 disarmed"))
                last_arm = arm
            if navs is not None and int(navs[i]) != last_nav:
                n = int(navs[i])
                add(ts, "events", Event(int(ts) / 1e6, "mode", f"PX4 nav_state {NAV_STATES.get(n, n)}"))
                last_nav = n
    levels = {ord("0"): "emergency", ord("1"): "alert", ord("2"): "critical", ord("3"): "error",
              ord("4"): "warning", ord("5"): "notice", ord("6"): "info", ord("7"): "debug"}
    for m in getattr(ulog, "logged_messages", ()):
        level = levels.get(m.log_level, "info")
        kind = "error" if level in ("emergency", "alert", "critical", "error") else "fc"
        add(m.timestamp, "events", Event(m.timestamp / 1e6, kind, f"PX4 {level}: {m.message}"))

    if not items:
        raise UlogImportError(f"{path}: none of the PX4 topics the project reads (vehicle_attitude, "
                              "vehicle_local_position, sensor_combined, actuator_motors, actuator_outputs, "
                              "failure_detector_status, vehicle_status) is in this log")
    items.sort(key=lambda it: (it[0], it[1]))
    t0_us, t1_us = items[0][0], items[-1][0]

    # ---------------------------------------------------------------- the report
    tilt = 0.0
    if q is not None:
        qq = np.asarray(q, dtype=float)
        r22 = 1.0 - 2.0 * (qq[:, 1] ** 2 + qq[:, 2] ** 2)
        tilt = float(np.degrees(np.arccos(np.clip(r22, -1.0, 1.0))).max())
    last_state = next((m for _, _, tp, m in reversed(items) if tp == "fc/vehicle_state"), None)
    landed = last_state is not None and not last_state.armed and last_state.on_ground
    duration = (t1_us - t0_us) / 1e6
    epoch, epoch_source = _epoch_ns(topics)
    if not epoch:
        notes.append("no GPS time in the log: timestamps are PX4's seconds since boot from 1970-01-01")
    home = _home(topics)
    info = dict(ulog.msg_info_dict)
    extra = {"source": "PX4 ULog", "file": path.name,
             "sys_name": str(info.get("sys_name", "")), "ver_hw": str(info.get("ver_hw", "")),
             "ver_sw": str(info.get("ver_sw", "")), "states": states, "notes": list(notes)}
    report = FlightReport(scenario=f"px4 ulog {path.name}", seed=0,
                          outcome=FlightOutcome.LANDED if landed else FlightOutcome.TIMEOUT,
                          landing_error_m=None, touchdown_speed_m_s=None, max_tilt_deg=tilt,
                          max_position_error_m=math.nan, sim_duration_s=duration, wall_s=duration,
                          realtime_factor=1.0, wind_m_s=math.nan, extra=extra)

    # ---------------------------------------------------------------- writing
    out.parent.mkdir(parents=True, exist_ok=True)
    fd_, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".part", dir=out.parent)
    os.close(fd_)
    counts: dict[str, int] = {}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # NaN residuals of fdi/status are logged as null on purpose
            with FlightLogWriter(tmp, metadata={"source": "PX4 ULog", "file": path.name,
                                                "epoch": epoch_source or "none (no GPS time)",
                                                "home": str(home) if home is not None else "none"},
                                 epoch_ns=epoch, home=home) as w:
                for _, _, topic, msg in items:
                    w.write(topic, msg)
                    counts[topic] = counts.get(topic, 0) + 1
                w.write("report", report, t_s=t1_us / 1e6)
                counts["report"] = 1
        os.replace(tmp, out)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return ImportResult(out, counts, t0_us / 1e6, t1_us / 1e6, epoch, notes)
