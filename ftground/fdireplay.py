"""The observer bank on a recorded flight: PX4 ULogs and the project's MCAP logs, any multirotor layout.

:func:`read_flight` takes from a log what the bank needs, at the rates it was logged:

=============================  ==============================================================================
needed                         ULog (PX4)                                   MCAP (this project)
=============================  ==============================================================================
gyro (rad/s, FRD)              ``sensor_combined.gyro_rad``, else           ``sensors/imu``
                               ``vehicle_angular_velocity.xyz``
motor outputs                  ``actuator_motors.control`` (relative        ``fc/motor_commands`` (N, rotors 1..6)
                               thrust 0..1), else ``actuator_outputs``
                               (PWM us: PWM_MAIN_MIN/MAX, then THR_MDL_FAC)
airborne, altitude (m)         ``vehicle_land_detected.landed``,            ``fc/vehicle_state`` (on_ground,
                               ``vehicle_local_position.z``                 position)
a known failure                ``vehicle_command`` VEHICLE_CMD_INJECT_      ``faults`` (injected rotor faults)
                               FAILURE (PX4's ``failure motor off -i N``)
=============================  ==============================================================================

PX4's motor k drives the airframe file's rotor given by ``px4.motor_of_rotor`` (else by the log's
CA_ROTORn_PX/PY places). :func:`replay` resamples onto a uniform grid at the slower of the gyro's and the
outputs' rates (the latest sample at or before each grid time) and steps :class:`onboard.fdi.bank.FdiBank`
there; a detection or identification before a known failure (or in a log without one) is a false alarm,
after which the bank starts afresh so that every false alarm of a long log is counted. The bank detects and
identifies on any layout; reconfiguring stays the hexarotor's, so nothing here acts on what it finds.
"""

from __future__ import annotations

import contextlib
import io
import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from onboard.flight.airframe import px4_outputs
from onboard.params import ParamSet

__all__ = ["FlightData", "ReplayError", "ReplayResult", "read_flight", "replay", "plot_replay", "KnownFailure"]

#: PX4's vehicle_command for failure injection and its motor unit / "off" type (MAVLink MAV_CMD_INJECT_FAILURE)
VEHICLE_CMD_INJECT_FAILURE = 420
FAILURE_UNIT_SYSTEM_MOTOR = 101
FAILURE_TYPE_OFF = 1
#: slowest log the bank is run on (Hz): below it one period is longer than the whole of a failure's transient
MIN_RATE_HZ = 5.0
#: two rotors' places closer than this (deg) are the same PX4 motor
_PLACE_MATCH_DEG = 15.0


class ReplayError(ValueError):
    """A log or airframe that cannot be replayed; the text names the file and the problem (one line)."""


@dataclass
class KnownFailure:
    t_s: float
    rotor: int | None  # the airframe file's rotor number, None when unknown
    source: str


@dataclass
class FlightData:
    """What the bank needs from a log: gyro and outputs at their own times (s on the log's clock)."""

    gyro_t_s: np.ndarray
    gyro_rad_s: np.ndarray  # (N, 3) FRD
    out_t_s: np.ndarray
    thrust_rel: np.ndarray  # (M, n) relative thrust 0..1 of the airframe file's rotors
    air_t_s: np.ndarray
    airborne: np.ndarray  # bool
    altitude_m: np.ndarray
    failures: list[KnownFailure] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    source: str = ""
    output_rel: np.ndarray | None = None  # (M, n) relative output 0..1 (PWM range), where the log had PWM
    thrust_model_factor: float = 0.0

    @property
    def gyro_rate_hz(self) -> float:
        return _rate(self.gyro_t_s)

    @property
    def output_rate_hz(self) -> float:
        return _rate(self.out_t_s)


def _rate(t: np.ndarray) -> float:
    if len(t) < 2 or t[-1] <= t[0]:
        return 0.0
    return (len(t) - 1) / float(t[-1] - t[0])


# ---------------------------------------------------------------------------- reading logs

def read_flight(path: str | Path, airframe: ParamSet) -> FlightData:
    """The gyro, the motor outputs mapped onto ``airframe``'s rotors, airborne state and known failures."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError as exc:
        raise ReplayError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if head.startswith(b"ULog"):
        return _read_ulog(path, airframe)
    if head.startswith(b"\x89MCAP"):
        return _read_mcap(path, airframe)
    raise ReplayError(f"{path}: neither a PX4 ULog nor an MCAP flight log (starts with {head!r})")


def _vec(d: dict, name: str, n: int) -> np.ndarray | None:
    cols = [f"{name}[{i}]" for i in range(n)]
    if not all(c in d for c in cols):
        return None
    return np.column_stack([np.asarray(d[c], dtype=float) for c in cols])


def _motor_map(path: Path, airframe: ParamSet, params: dict, notes: list[str]) -> tuple[int, ...]:
    """PX4 motor number (1..n) of each of the file's rotors: the file's px4 section, else the log's places."""
    n = len(airframe["rotor_azimuth_deg"])
    az_file = np.array(airframe["rotor_azimuth_deg"], dtype=float)
    places = [(params.get(f"CA_ROTOR{i}_PX"), params.get(f"CA_ROTOR{i}_PY")) for i in range(n)]
    have_places = all(px is not None and py is not None and math.hypot(px, py) > 1e-6 for px, py in places)
    count = params.get("CA_ROTOR_COUNT")
    if count is not None and int(count) != n:
        raise ReplayError(f"{path}: the log's vehicle has {int(count)} rotors (CA_ROTOR_COUNT), the airframe file "
                          f"{airframe.path} {n}")
    declared = px4_outputs(airframe).motor_of_rotor
    if declared is not None:
        if have_places:
            for k, m in enumerate(declared):
                px, py = places[m - 1]
                gap = abs((math.degrees(math.atan2(py, px)) - az_file[k] + 180.0) % 360.0 - 180.0)
                if gap > _PLACE_MATCH_DEG:
                    notes.append(f"the log places PX4 motor {m} {gap:.0f} deg from rotor {k + 1} of the airframe "
                                 "file (px4.motor_of_rotor): check the mapping")
        return declared
    if not have_places:
        raise ReplayError(f"{path}: the airframe file {airframe.path} has no px4.motor_of_rotor and the log no "
                          "CA_ROTORn_PX/PY places: say which PX4 motor drives each rotor in the file's px4 section")
    out = []
    for k in range(n):
        gaps = [abs((math.degrees(math.atan2(py, px)) - az_file[k] + 180.0) % 360.0 - 180.0) for px, py in places]
        m = int(np.argmin(gaps))
        if gaps[m] > _PLACE_MATCH_DEG:
            raise ReplayError(f"{path}: no PX4 motor of the log sits near rotor {k + 1} of {airframe.path} "
                              f"(azimuth {az_file[k]:g} deg)")
        out.append(m + 1)
    if len(set(out)) != n:
        raise ReplayError(f"{path}: the log's rotor places do not tell the rotors of {airframe.path} apart (a "
                          "coaxial layout?): give px4.motor_of_rotor in the airframe file")
    notes.append("PX4 motors mapped to the airframe's rotors by the log's CA_ROTORn_PX/PY places")
    return tuple(out)


def _read_ulog(path: Path, airframe: ParamSet) -> FlightData:
    from pyulog import ULog

    try:
        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            ulog = ULog(str(path))
    except Exception as exc:  # pyulog raises plain exceptions on damaged definitions
        raise ReplayError(f"{path}: damaged ULog, pyulog cannot read it: {type(exc).__name__}: {exc}") from None
    topics: dict[str, dict] = {}
    for d in sorted(ulog.data_list, key=lambda d: d.multi_id):
        if d.name not in topics and len(d.data.get("timestamp", ())) > 0:
            topics[d.name] = d.data
    params = {k: float(v) for k, v in dict(ulog.initial_parameters).items()}
    notes: list[str] = []
    if ulog.file_corruption:
        notes.append("the file is damaged or cut off: the readable part was used")
    n = len(airframe["rotor_azimuth_deg"])
    # gyro
    gyro, gt = None, None
    for topic, name in (("sensor_combined", "gyro_rad"), ("vehicle_angular_velocity", "xyz")):
        d = topics.get(topic)
        g = _vec(d, name, 3) if d is not None else None
        if g is not None:
            gyro, gt = g, np.asarray(d["timestamp"], dtype=np.int64)
            break
    if gyro is None:
        raise ReplayError(f"{path}: no gyro in the log (sensor_combined.gyro_rad or vehicle_angular_velocity.xyz)")
    motors = _motor_map(path, airframe, params, notes)
    order = [m - 1 for m in motors]
    sec = px4_outputs(airframe)
    fac = sec.thrust_model_factor if sec.thrust_model_factor is not None else params.get("THR_MDL_FAC", 0.0)
    output_rel = None
    d = topics.get("actuator_motors")
    control = _vec(d, "control", max(order) + 1) if d is not None else None
    if control is not None:
        ot = np.asarray(d["timestamp"], dtype=np.int64)
        thrust = np.clip(np.nan_to_num(control[:, order], nan=0.0), 0.0, 1.0)
        notes.append("motor outputs from actuator_motors (relative thrust 0..1)")
    else:
        d = topics.get("actuator_outputs")
        pwm = _vec(d, "output", max(order) + 1) if d is not None else None
        if pwm is None:
            raise ReplayError(f"{path}: no motor outputs in the log (actuator_motors.control or "
                              f"actuator_outputs.output for {n} motors)")
        ot = np.asarray(d["timestamp"], dtype=np.int64)
        lo = sec.pwm_min_us if sec.pwm_min_us is not None else params.get("PWM_MAIN_MIN", params.get("PWM_MAIN_MIN1", 1000.0))
        hi = sec.pwm_max_us if sec.pwm_max_us is not None else params.get("PWM_MAIN_MAX", params.get("PWM_MAIN_MAX1", 2000.0))
        if not hi > lo:
            raise ReplayError(f"{path}: PWM range {lo:g}..{hi:g} us is empty (PWM_MAIN_MIN/MAX or the file's px4 section)")
        u = np.clip((np.nan_to_num(pwm[:, order], nan=lo) - lo) / (hi - lo), 0.0, 1.0)
        output_rel = u
        thrust = fac * u * u + (1.0 - fac) * u
        notes.append(f"motor outputs from actuator_outputs: PWM {lo:g}..{hi:g} us as 0..1, thrust model factor "
                     f"{fac:g} (THR_MDL_FAC)")
    # airborne and altitude
    air_t, airborne, alt = _ulog_air(topics, gt, notes)
    failures = []
    vc = topics.get("vehicle_command")
    if vc is not None and "command" in vc:
        for i, cmd in enumerate(np.asarray(vc["command"], dtype=np.int64)):
            if cmd != VEHICLE_CMD_INJECT_FAILURE:
                continue
            unit = int(round(float(vc.get("param1", [0])[i])))
            kind = int(round(float(vc.get("param2", [0])[i])))
            inst = int(round(float(vc.get("param3", [0])[i])))
            if unit != FAILURE_UNIT_SYSTEM_MOTOR or kind != FAILURE_TYPE_OFF:
                continue
            rotor = motors.index(inst) + 1 if inst in motors else None
            what = f"PX4 failure injection: motor {inst} off" if inst else "PX4 failure injection: all motors off"
            failures.append(KnownFailure(int(vc["timestamp"][i]) / 1e6, rotor, what))
    return FlightData(gt / 1e6, gyro, ot / 1e6, thrust, air_t, airborne, alt, failures, notes,
                      f"PX4 ULog {path.name}", output_rel, float(fac))


def _ulog_air(topics: dict, gyro_t: np.ndarray, notes: list[str]):
    ld = topics.get("vehicle_land_detected")
    lp = topics.get("vehicle_local_position")
    if lp is not None and "z" in lp:
        t = np.asarray(lp["timestamp"], dtype=np.int64)
        z = np.asarray(lp["z"], dtype=float)
    else:
        t, z = gyro_t[[0, -1]], np.full(2, -math.inf)
        notes.append("no vehicle_local_position: the altitude gate of the bank is off")
    if ld is not None and "landed" in ld:
        lt = np.asarray(ld["timestamp"], dtype=np.int64)
        landed = np.asarray(ld["landed"], dtype=bool)
        on_ground = landed[np.clip(np.searchsorted(lt, t, side="right") - 1, 0, len(lt) - 1)]
    else:
        on_ground = np.zeros(len(t), dtype=bool)
        notes.append("no vehicle_land_detected: airborne assumed (the altitude gate still applies)")
    ground = z[on_ground]
    z0 = float(np.median(ground)) if ground.size else (float(z[0]) if np.isfinite(z[0]) else 0.0)
    return t / 1e6, ~on_ground, -(z - z0)


def _read_mcap(path: Path, airframe: ParamSet) -> FlightData:
    from onboard.log import LogError, read_log

    n = len(airframe["rotor_azimuth_deg"])
    if n != 6:
        raise ReplayError(f"{path}: the project's logs are of its hexarotor; {airframe.path} has {n} rotors")
    gt, g, ot, thr, st, air, alt, fails = [], [], [], [], [], [], [], []
    z0 = None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for topic, m in read_log(path, {"sensors/imu", "fc/motor_commands", "fc/vehicle_state", "faults"}):
                if topic == "sensors/imu":
                    gt.append(m.t_s)
                    g.append(m.gyro_frd_rad_s)
                elif topic == "fc/motor_commands":
                    ot.append(m.t_s)
                    thr.append(m.thrust_cmd_n)
                elif topic == "fc/vehicle_state":
                    if z0 is None:
                        z0 = m.pos_ned_m[2]
                    st.append(m.t_s)
                    air.append(not m.on_ground)
                    alt.append(-(m.pos_ned_m[2] - z0) if m.on_ground is not None else math.nan)
                elif topic == "faults" and not m.cleared and m.rotor is not None and m.factor == 0.0:
                    fails.append(KnownFailure(m.t_s, m.rotor, f"injected fault: rotor {m.rotor} {m.kind}"))
    except LogError as exc:
        raise ReplayError(str(exc)) from None
    if not gt or not ot:
        raise ReplayError(f"{path}: the log has no {'sensors/imu' if not gt else 'fc/motor_commands'} messages")
    if not st:
        st, air, alt = [gt[0], gt[-1]], [True, True], [math.inf, math.inf]
    thrust = np.clip(np.array(thr, dtype=float) / airframe["max_thrust_n"], 0.0, 1.0)
    return FlightData(np.array(gt), np.array(g, dtype=float), np.array(ot), thrust, np.array(st),
                      np.array(air, dtype=bool), np.array(alt, dtype=float), fails,
                      ["thrust commands (N) over the airframe's max_thrust_n as relative thrust"], f"MCAP log {path.name}")


# ---------------------------------------------------------------------------- the grid and the bank

@dataclass
class Grid:
    """The flight on a uniform grid: the latest gyro, outputs and airborne state at or before each time."""

    rate_hz: float
    t_s: np.ndarray
    gyro: np.ndarray
    thrust_rel: np.ndarray
    airborne: np.ndarray
    altitude_m: np.ndarray
    output_rel: np.ndarray | None


def _held(t_src: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    idx = np.searchsorted(t_src, t + 1e-9, side="right") - 1
    return values[np.clip(idx, 0, len(values) - 1)]


def on_grid(data: FlightData, rate_hz: float | None = None) -> Grid:
    """Resample ``data`` at ``rate_hz`` (default: the slower of the gyro's and the outputs' logged rates)."""
    logged = min(data.gyro_rate_hz, data.output_rate_hz)
    rate = float(rate_hz) if rate_hz is not None else logged
    if not math.isfinite(rate) or rate < MIN_RATE_HZ:
        raise ReplayError(f"{data.source}: rate {rate:.3g} Hz is below {MIN_RATE_HZ:g} Hz, too slow for the bank "
                          f"(gyro logged at {data.gyro_rate_hz:.1f} Hz, outputs at {data.output_rate_hz:.1f} Hz)")
    t0 = max(data.gyro_t_s[0], data.out_t_s[0])
    t1 = min(data.gyro_t_s[-1], data.out_t_s[-1])
    if t1 - t0 < 10.0 / rate:
        raise ReplayError(f"{data.source}: gyro and motor outputs overlap for only {max(t1 - t0, 0):.3f} s")
    t = t0 + np.arange(int(math.floor((t1 - t0) * rate)) + 1) / rate
    air = _held(data.air_t_s, data.airborne.astype(np.int8), t).astype(bool)
    return Grid(rate, t, _held(data.gyro_t_s, data.gyro_rad_s, t), _held(data.out_t_s, data.thrust_rel, t), air,
                _held(data.air_t_s, data.altitude_m, t),
                None if data.output_rel is None else _held(data.out_t_s, data.output_rel, t))


@dataclass
class ReplayResult:
    rate_hz: float
    n_rotors: int
    t_s: np.ndarray
    residuals: np.ndarray  # (N, n + 1) rad/s; NaN while the bank is not running
    threshold: np.ndarray  # (N,) rad/s
    detections: list[dict]
    identifications: list[dict]
    withdrawn: int
    airborne_s: float
    failure: KnownFailure | None
    notes: list[str]

    def summary(self) -> dict:
        f = self.failure
        out = {"rate_hz": round(self.rate_hz, 3), "rotors": self.n_rotors, "airborne_s": round(self.airborne_s, 3),
               "detections": self.detections, "identifications": self.identifications,
               "withdrawn": self.withdrawn, "notes": self.notes,
               "false_alarms": sum(1 for d in self.detections if d["false_alarm"]),
               "failure": None if f is None else {"t_s": f.t_s, "rotor": f.rotor, "source": f.source}}
        if f is not None:
            det = next((d for d in self.detections if not d["false_alarm"]), None)
            ide = next((d for d in self.identifications if not d["false_alarm"]), None)
            out["detection_latency_s"] = None if det is None else round(det["t_s"] - f.t_s, 6)
            out["identification_latency_s"] = None if ide is None else round(ide["t_s"] - f.t_s, 6)
            out["identified_rotor"] = None if ide is None else ide["rotor"]
            out["identified_correctly"] = ide is not None and f.rotor is not None and ide["rotor"] == f.rotor
        return out


def replay(data: FlightData, airframe: ParamSet, fdi: ParamSet, *, rate_hz: float | None = None,
           failure: KnownFailure | None = None) -> ReplayResult:
    """Step the observer bank through the flight; ``failure`` (else the log's own first one) gives latencies."""
    from onboard.fdi.bank import FdiBank

    grid = on_grid(data, rate_hz)
    failure = failure or (data.failures[0] if data.failures else None)
    n = len(airframe["rotor_azimuth_deg"])
    unit_n = float(airframe["max_thrust_n"])
    bank = FdiBank(airframe, fdi, rate_hz=grid.rate_hz)
    zeros = np.zeros(n)
    res = np.full((len(grid.t_s), n + 1), np.nan)
    thr = np.full(len(grid.t_s), np.nan)
    detections: list[dict] = []
    identifications: list[dict] = []
    withdrawn = 0
    fault_t = failure.t_s if failure is not None else math.inf
    thrust_n = grid.thrust_rel * unit_n
    for k, t in enumerate(grid.t_s.tolist()):
        before = (bank.decision.detected_t_s, bank.decision.identified_rotor, bank.decision.withdrawn)
        d = bank.step(t, grid.gyro[k], thrust_n[k], zeros, bool(grid.airborne[k]), float(grid.altitude_m[k]))
        if bank.active:
            res[k] = bank.residuals
            thr[k] = bank.threshold_rad_s
        if d.detected_t_s is not None and before[0] is None:
            detections.append({"t_s": round(t, 6), "residual_rad_s": round(float(bank.residuals[0]), 5),
                               "false_alarm": t < fault_t})
        withdrawn += d.withdrawn - before[2]
        if d.identified_rotor is not None and before[1] is None:
            identifications.append({"t_s": round(t, 6), "rotor": d.identified_rotor,
                                    "px4_motor": _px4_motor(airframe, data, d.identified_rotor),
                                    "false_alarm": t < fault_t})
            if t < fault_t:  # a false alarm: start afresh, so that the rest of the log is still watched
                bank = FdiBank(airframe, fdi, rate_hz=grid.rate_hz)
    airborne_s = float(np.sum(grid.airborne & (grid.altitude_m >= fdi["min_altitude_m"]))) / grid.rate_hz
    notes = list(data.notes)
    if rate_hz is None and abs(data.gyro_rate_hz - data.output_rate_hz) > 0.05 * grid.rate_hz:
        notes.append(f"gyro logged at {data.gyro_rate_hz:.1f} Hz, outputs at {data.output_rate_hz:.1f} Hz: the bank "
                     f"ran at {grid.rate_hz:.1f} Hz")
    return ReplayResult(grid.rate_hz, n, grid.t_s, res, thr, detections, identifications, withdrawn, airborne_s,
                        failure, notes)


def _px4_motor(airframe: ParamSet, data: FlightData, rotor: int) -> int | None:
    motors = px4_outputs(airframe).motor_of_rotor
    return None if motors is None else motors[rotor - 1]


def plot_replay(result: ReplayResult, out: str | Path, before_s: float = 0.3, after_s: float = 1.0) -> Path:
    """Residuals like ``ftground log plot residuals``: around the failure, else around the first detection,
    else the whole flight."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ftground.figures import save_figure

    f = result.failure
    det = result.detections[0]["t_s"] if result.detections else None
    t0 = f.t_s if f is not None else det
    t = result.t_s
    sel = np.isfinite(result.residuals[:, 0])
    if t0 is not None:
        sel &= (t >= t0 - before_s) & (t <= t0 + after_s)
    if not sel.any():
        raise ReplayError("no residuals to plot: the bank never ran (the vehicle was not airborne in the log)")
    x = (t[sel] - (t0 or 0.0)) * 1e3
    ident = next((d["rotor"] for d in result.identifications if f is None or not d["false_alarm"]), None)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(12, 4.5), sharex=True)
    ax0.plot(x, result.residuals[sel, 0], color="black", lw=1.5, label="nominal hypothesis")
    ax0.plot(x, result.threshold[sel], color="#d62728", lw=1.0, ls=":", label="detection threshold (adaptive)")
    ax0.set_title("Detection: is the vehicle still the nominal one?")
    ax0.set_ylabel("residual (rad/s)")
    colours = plt.get_cmap("tab10")
    for k in range(1, result.n_rotors + 1):
        bold = k == ident
        ax1.plot(x, result.residuals[sel, k], color=colours((k - 1) % 10), lw=2.2 if bold else 1.0,
                 label=f"rotor {k} failed" + (" (identified)" if bold else ""))
    ax1.set_title("Identification: which failed rotor explains it? (lowest wins)")
    for ax in (ax0, ax1):
        ax.set_xlabel("time from failure (ms)" if f is not None else "time (ms)")
        ax.grid(alpha=0.3)
        ax.set_ylim(bottom=0.0)
        if f is not None:
            ax.axvline(0.0, color="grey", ls="--", lw=1.0)
        for d in result.detections:
            ax.axvline((d["t_s"] - (t0 or 0.0)) * 1e3, color="#d62728", lw=0.8)
        ax.legend(fontsize=8, loc="upper right")
    title = f"FDI replay at {result.rate_hz:.0f} Hz"
    if f is not None:
        title += f": {f.source} at t = {f.t_s:.2f} s"
    title += f"; identified: rotor {ident}" if ident else "; nothing identified"
    fig.suptitle(title)
    fig.tight_layout()
    return save_figure(fig, Path(out), dpi=110)
