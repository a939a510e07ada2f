"""`ftground log import FILE.ulg`: PX4 flight logs (ULog) into the project's flight log topics.

No PX4-written ULog could be found in a package on PyPI (the sdists of pyulog 0.6.0, 0.9.0, 1.0.0 and
1.3.0, px4tools, mavpose, flightdx, leaf-diag, autopilot-tools and petal-flight-log ship none), so the
ULog here is SYNTHETIC: written by :func:`write_ulog` below to the ULog file format (PX4's "ULog File
Format" page), with PX4's message formats for the topics read (field names and types of PX4's
vehicle_attitude, vehicle_local_position, vehicle_angular_velocity, sensor_combined, actuator_motors,
failure_detector_status, vehicle_land_detected, vehicle_gps_position; a subset of vehicle_status's),
fields ordered largest first with the padding PX4's logger adds. It is read with pyulog and also
re-written with pyulog's own writer (``ULog.write_ulog``), which must give the same import.
"""

from __future__ import annotations

import json
import math
import struct
import subprocess
from pathlib import Path

import numpy as np
import pytest

from typer.testing import CliRunner

from cliproc import ftground, one_error_line
from ftground.cli.main import app
from ftground.logimport import PX4_HEXA_X_AZIMUTH_DEG, UlogImportError, import_ulog, px4_rotor_numbers
from onboard import params
from onboard.flight.rotations import quat_from_euler
from onboard.log import log_summary, read_log
from onboard.msgs import FlightMode, FlightOutcome

# ---------------------------------------------------------------- a ULog writer (the file format, by hand)

_CODES = {"int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i", "uint32_t": "I",
          "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d", "bool": "?", "char": "c"}
_SIZES = {k: struct.calcsize("<" + v) for k, v in _CODES.items()}

#: PX4's formats of the topics the import reads: (type, field), as PX4's uORB messages define them
PX4_FORMATS: dict[str, list[tuple[str, str]]] = {
    "vehicle_attitude": [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float[4]", "q"),
                         ("float[4]", "delta_q_reset"), ("uint8_t", "quat_reset_counter")],
    "vehicle_local_position": [
        ("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("uint64_t", "ref_timestamp"),
        ("double", "ref_lat"), ("double", "ref_lon"), ("float", "x"), ("float", "y"), ("float", "z"),
        ("float[2]", "delta_xy"), ("float", "delta_z"), ("float", "vx"), ("float", "vy"), ("float", "vz"),
        ("float", "z_deriv"), ("float[2]", "delta_vxy"), ("float", "delta_vz"), ("float", "ax"), ("float", "ay"),
        ("float", "az"), ("float", "heading"), ("float", "delta_heading"), ("float", "ref_alt"),
        ("float", "dist_bottom"), ("float", "eph"), ("float", "epv"), ("float", "evh"), ("float", "evv"),
        ("float", "vxy_max"), ("float", "vz_max"), ("float", "hagl_min"), ("float", "hagl_max"),
        ("bool", "xy_valid"), ("bool", "z_valid"), ("bool", "v_xy_valid"), ("bool", "v_z_valid"),
        ("uint8_t", "xy_reset_counter"), ("uint8_t", "z_reset_counter"), ("uint8_t", "vxy_reset_counter"),
        ("uint8_t", "vz_reset_counter"), ("uint8_t", "heading_reset_counter"), ("bool", "heading_good_for_control"),
        ("bool", "xy_global"), ("bool", "z_global"), ("bool", "dist_bottom_valid"),
        ("uint8_t", "dist_bottom_sensor_bitfield"), ("bool", "dead_reckoning")],
    "vehicle_angular_velocity": [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float[3]", "xyz"),
                                 ("float[3]", "xyz_derivative")],
    "sensor_combined": [("uint64_t", "timestamp"), ("float[3]", "gyro_rad"), ("uint32_t", "gyro_integral_dt"),
                        ("int32_t", "accelerometer_timestamp_relative"), ("float[3]", "accelerometer_m_s2"),
                        ("uint32_t", "accelerometer_integral_dt"), ("uint8_t", "accelerometer_clipping"),
                        ("uint8_t", "gyro_clipping"), ("uint8_t", "accel_calibration_count"),
                        ("uint8_t", "gyro_calibration_count")],
    "actuator_motors": [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float[12]", "control"),
                        ("uint16_t", "reversible_flags")],
    "failure_detector_status": [("uint64_t", "timestamp"), ("float", "imbalanced_prop_metric"),
                                ("uint16_t", "motor_failure_mask"), ("bool", "fd_roll"), ("bool", "fd_pitch"),
                                ("bool", "fd_alt"), ("bool", "fd_ext"), ("bool", "fd_arm_escs"),
                                ("bool", "fd_battery"), ("bool", "fd_imbalanced_prop"), ("bool", "fd_motor")],
    "vehicle_status": [("uint64_t", "timestamp"), ("uint64_t", "armed_time"), ("uint64_t", "takeoff_time"),
                       ("uint64_t", "nav_state_timestamp"), ("uint32_t", "valid_nav_states_mask"),
                       ("uint32_t", "can_set_nav_states_mask"), ("uint16_t", "failure_detector_status"),
                       ("uint8_t", "arming_state"), ("uint8_t", "latest_arming_reason"),
                       ("uint8_t", "latest_disarming_reason"), ("uint8_t", "nav_state_user_intention"),
                       ("uint8_t", "nav_state"), ("uint8_t", "executor_in_charge"), ("uint8_t", "hil_state"),
                       ("uint8_t", "vehicle_type"), ("bool", "failsafe"), ("bool", "failsafe_and_user_took_over")],
    "vehicle_land_detected": [("uint64_t", "timestamp"), ("bool", "freefall"), ("bool", "ground_contact"),
                              ("bool", "maybe_landed"), ("bool", "landed"), ("bool", "in_ground_effect"),
                              ("bool", "in_descend")],
    "vehicle_gps_position": [("uint64_t", "timestamp"), ("uint64_t", "time_utc_usec"), ("int32_t", "lat"),
                             ("int32_t", "lon"), ("int32_t", "alt"), ("float", "eph"), ("float", "epv"),
                             ("uint8_t", "fix_type"), ("uint8_t", "satellites_used")],
}


def _split(t: str) -> tuple[str, int]:
    if t.endswith("]"):
        base, n = t[:-1].split("[")
        return base, int(n)
    return t, 1


def _with_padding(fields: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """PX4's logger: fields largest type first (stable), padding to a multiple of 8 bytes at the end."""
    out = sorted(fields, key=lambda f: -_SIZES[_split(f[0])[0]])
    size = sum(_SIZES[_split(t)[0]] * _split(t)[1] for t, _ in out)
    if size % 8:
        out.append((f"uint8_t[{8 - size % 8}]", "_padding0"))
    return out


def _pack(fields: list[tuple[str, str]], values: dict) -> bytes:
    """A data message's bytes: PX4's logger leaves out the padding at the end (the format keeps it)."""
    b = bytearray()
    for t, name in fields:
        if name.startswith("_padding"):
            continue
        base, n = _split(t)
        v = values.get(name, [0] * n if n > 1 else 0)
        vs = list(v) if n > 1 else [v]
        b += struct.pack("<" + _CODES[base] * n, *vs)
    return bytes(b)


def _msg(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def write_ulog(path: Path, start_us: int, samples: list[tuple[str, dict]], *, params_: dict, info: dict,
               texts: list[tuple[int, str, str]]) -> None:
    """A ULog file: header, flag bits, formats, info, parameters, subscriptions, then data and text in time order."""
    formats = {name: _with_padding(f) for name, f in PX4_FORMATS.items()}
    out = bytearray(b"ULog\x01\x12\x35" + bytes([1]) + struct.pack("<Q", start_us))
    out += _msg("B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
    for name, fields in formats.items():
        out += _msg("F", f"{name}:{''.join(f'{t} {n};' for t, n in fields)}".encode())
    for key, value in info.items():
        v = value.encode()
        k = f"char[{len(v)}] {key}".encode()
        out += _msg("I", bytes([len(k)]) + k + v)
    for key, value in params_.items():
        if isinstance(value, int):
            k, v = f"int32_t {key}".encode(), struct.pack("<i", value)
        else:
            k, v = f"float {key}".encode(), struct.pack("<f", value)
        out += _msg("P", bytes([len(k)]) + k + v)
    ids = {name: i for i, name in enumerate(formats)}
    for name, i in ids.items():
        out += _msg("A", struct.pack("<BH", 0, i) + name.encode())
    events = [(v["timestamp"], 0, name, v) for name, v in samples] + [(t, 1, lvl, text) for t, lvl, text in texts]
    for t, kind, a, b in sorted(events, key=lambda e: (e[0], e[1])):
        if kind == 0:
            out += _msg("D", struct.pack("<H", ids[a]) + _pack(formats[a], b))
        else:
            out += _msg("L", struct.pack("<BQ", ord(a), t) + b.encode())
    path.write_bytes(bytes(out))


# ---------------------------------------------------------------- a flight: take-off, hover, motor 3 fails, land

BOOT_US = 20_000_000  # the log starts 20 s after boot
UTC_AT_BOOT_US = 1_700_000_000_000_000  # 2023-11-14 22:13:20 UTC
HOME = (47.397742, 8.545594, 488.0)
FAIL_US = BOOT_US + 6_000_000
FLIGHT_US = 10_000_000


def _flight() -> list[tuple[str, dict]]:
    s: list[tuple[str, dict]] = []
    end = BOOT_US + FLIGHT_US

    def alt(t_us: int) -> float:
        x = (t_us - BOOT_US) / 1e6
        return 0.0 if x < 1 else min(5.0, (x - 1) * 2.0) if x < 8 else max(0.0, 5.0 - (x - 8) * 2.5)

    for t in range(BOOT_US, end + 1, 10_000):  # 100 Hz
        x = (t - BOOT_US) / 1e6
        q = quat_from_euler(0.05 * math.sin(x), -0.03 * math.cos(x), math.radians(30.0))
        s.append(("vehicle_attitude", {"timestamp": t, "timestamp_sample": t - 500, "q": q.tolist()}))
        s.append(("actuator_motors", {"timestamp": t, "timestamp_sample": t,
                                      "control": [0.5 + 0.01 * m for m in range(6)] + [math.nan] * 6}))
    for t in range(BOOT_US + 5_000, end + 1, 20_000):  # 50 Hz, 5 ms after the attitude samples
        s.append(("vehicle_local_position", {"timestamp": t, "timestamp_sample": t, "x": 1.5, "y": -0.5,
                                             "z": -alt(t), "vx": 0.0, "vy": 0.0, "vz": 0.0,
                                             "ref_lat": HOME[0], "ref_lon": HOME[1], "ref_alt": HOME[2],
                                             "xy_global": True, "z_global": True, "xy_valid": True}))
        s.append(("vehicle_angular_velocity", {"timestamp": t, "timestamp_sample": t, "xyz": [0.01, -0.02, 0.03]}))
    for t in range(BOOT_US, end + 1, 5_000):  # 200 Hz
        s.append(("sensor_combined", {"timestamp": t, "gyro_rad": [0.01, -0.02, 0.03], "gyro_integral_dt": 5000,
                                      "accelerometer_m_s2": [0.0, 0.0, -9.81], "accelerometer_integral_dt": 5000}))
    for t in range(BOOT_US, end + 1, 500_000):  # 2 Hz
        x = (t - BOOT_US) / 1e6
        armed = 0.5 <= x < 9.8
        nav = 17 if x < 3 else (4 if x < 8 else 18)
        s.append(("vehicle_status", {"timestamp": t, "arming_state": 2 if armed else 1, "nav_state": nav,
                                     "vehicle_type": 1}))
        s.append(("vehicle_land_detected", {"timestamp": t, "landed": not (1.0 <= x < 9.8)}))
        s.append(("failure_detector_status", {"timestamp": t, "fd_motor": t >= FAIL_US,
                                              "motor_failure_mask": (1 << 2) if t >= FAIL_US else 0}))
    for t in range(BOOT_US, end + 1, 200_000):  # 5 Hz
        s.append(("vehicle_gps_position", {"timestamp": t, "time_utc_usec": UTC_AT_BOOT_US + t, "lat": 473977420,
                                           "lon": 85455940, "alt": 488000, "fix_type": 3, "satellites_used": 12}))
    return s


SAMPLES = _flight()
#: PX4's control allocation geometry of a Hexa X (CA_ROTORn_PX/PY, m): its motor n at PX4_HEXA_X_AZIMUTH_DEG[n]
CA_PARAMS = {"CA_ROTOR_COUNT": 6, **{f"CA_ROTOR{i}_P{a}": round(0.275 * f(math.radians(az)), 6)
                                     for i, az in enumerate(PX4_HEXA_X_AZIMUTH_DEG)
                                     for a, f in (("X", math.cos), ("Y", math.sin))},
             "MPC_XY_CRUISE": 5.0}
TEXTS = [(BOOT_US + 1_000_000, "6", "[commander] Takeoff detected"),
         (FAIL_US + 10_000, "3", "[commander] Critical failure detected: motor 3")]


def cli(*args: str):
    """``ftground ARGS`` in this process (the same typer app the command runs): .returncode, .stdout, .stderr."""
    res = CliRunner().invoke(app, [str(a) for a in args], env={"COLUMNS": "200", "NO_COLOR": "1", "TERM": "dumb"})
    res.returncode = res.exit_code
    return res


def count(topic: str) -> int:
    return sum(1 for name, _ in SAMPLES if name == topic)


@pytest.fixture(scope="module")
def ulg(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("ulog") / "px4_hexa.ulg"
    write_ulog(path, BOOT_US, SAMPLES, params_=CA_PARAMS, info={"sys_name": "PX4", "ver_hw": "PX4_SITL"},
               texts=TEXTS)
    return path


@pytest.fixture(scope="module")
def imported(ulg: Path) -> tuple[Path, object]:
    out = ulg.with_name("px4_hexa.mcap")
    return out, import_ulog(ulg, out)


# ---------------------------------------------------------------- what comes in


def test_the_synthetic_log_reads_in_pyulog(ulg: Path) -> None:
    from pyulog import ULog

    u = ULog(str(ulg))
    assert not u.file_corruption and u.start_timestamp == BOOT_US
    names = {d.name for d in u.data_list}
    assert {"vehicle_attitude", "sensor_combined", "actuator_motors", "failure_detector_status"} <= names
    assert len(u.get_dataset("sensor_combined").data["timestamp"]) == count("sensor_combined")
    assert u.initial_parameters["CA_ROTOR_COUNT"] == 6


def test_topics_come_in_at_the_rates_logged_on_px4s_clock(imported) -> None:
    out, result = imported
    t_att = {v["timestamp"] for n, v in SAMPLES if n == "vehicle_attitude"}
    t_pos = {v["timestamp"] for n, v in SAMPLES if n == "vehicle_local_position"}
    assert result.counts["sensors/imu"] == count("sensor_combined")
    assert result.counts["fc/motor_commands"] == count("actuator_motors")
    assert result.counts["fdi/status"] == count("failure_detector_status")
    assert result.counts["fc/vehicle_state"] == len(t_att | t_pos)  # every attitude and every position sample
    s = log_summary(out)
    assert s["complete"] and s["epoch_ns"] == UTC_AT_BOOT_US * 1000  # GPS UTC less PX4's boot clock
    assert s["topics"]["sensors/imu"]["first_t_s"] == pytest.approx(BOOT_US / 1e6)
    assert s["topics"]["sensors/imu"]["last_t_s"] == pytest.approx((BOOT_US + FLIGHT_US) / 1e6)
    assert s["metadata"]["flight"]["source"] == "PX4 ULog"


def test_states_carry_px4s_attitude_position_and_modes(imported) -> None:
    out, _ = imported
    states = [m for _, m in read_log(out, topics=["fc/vehicle_state"])]
    by_t = {round(m.t_s * 1e6): m for m in states}
    t = BOOT_US + 4_000_000
    q = quat_from_euler(0.05 * math.sin(4.0), -0.03 * math.cos(4.0), math.radians(30.0))
    assert np.allclose(by_t[t].q_ned_frd, q, atol=1e-6)  # PX4's q is q_ned_frd, w first
    held = by_t[t].pos_ned_m  # the position of 15 ms before (50 Hz, 5 ms after the attitude), held
    assert held == pytest.approx((1.5, -0.5, -5.0), abs=1e-5)
    assert by_t[t].armed and by_t[t].mode is FlightMode.POSITION and not by_t[t].on_ground
    assert by_t[BOOT_US + 2_000_000].mode is FlightMode.TAKEOFF
    assert by_t[BOOT_US + 9_000_000].mode is FlightMode.LAND
    assert not states[-1].armed and states[-1].mode is FlightMode.DISARMED and states[-1].on_ground
    assert states[0].omega_frd_rad_s == pytest.approx((0.01, -0.02, 0.03))


def test_motors_map_onto_the_projects_rotor_numbers(imported) -> None:
    out, _ = imported
    af = params.load("airframe")
    rotors = px4_rotor_numbers(CA_PARAMS, af["rotor_azimuth_deg"])
    assert rotors == [6, 3, 2, 5, 1, 4]  # PX4's Hexa X: motor 1 right (rotor 6), 2 left (3), 3 front left (2) ...
    assert px4_rotor_numbers({}, af["rotor_azimuth_deg"]) == rotors  # no CA_ parameters: the Hexa X order
    assert px4_rotor_numbers({"CA_ROTOR_COUNT": 4}, af["rotor_azimuth_deg"]) is None  # a quad has no rotor 6
    cmd = next(m for _, m in read_log(out, topics=["fc/motor_commands"]))
    control = [0.5 + 0.01 * m for m in range(6)]  # PX4 motor m+1's command
    expected = [control[rotors.index(k)] * af["max_thrust_n"] for k in range(1, 7)]
    assert cmd.thrust_cmd_n == pytest.approx(expected, rel=1e-6)


def test_failure_flags_become_fdi_status_and_events(imported) -> None:
    out, _ = imported
    fdi = [m for _, m in read_log(out, topics=["fdi/status"])]
    before = [m for m in fdi if m.t_s < FAIL_US / 1e6]
    after = [m for m in fdi if m.t_s >= FAIL_US / 1e6]
    assert before and not any(m.detected for m in before)
    assert after and all(m.detected and m.detected_rotor == 2 for m in after)  # PX4 motor 3 is rotor 2
    assert all(math.isnan(r) for r in after[0].residuals)  # PX4 logs no residuals
    events = [m for _, m in read_log(out, topics=["events"])]
    texts = [e.text for e in events]
    assert "PX4 failure detector: motor; failed motor(s) 3 (rotor 2)" in texts
    assert "PX4 info: [commander] Takeoff detected" in texts
    assert any(e.kind == "error" and "Critical failure" in e.text for e in events)
    assert "PX4 armed" in texts and "PX4 disarmed" in texts and "PX4 nav_state AUTO_LAND" in texts


def test_the_foxglove_views_come_with_the_import(imported) -> None:
    out, _ = imported
    s = log_summary(out)
    assert s["topics"]["/vehicle/location"]["count"] > 0 and s["topics"]["/tf"]["count"] > 0
    from mcap.reader import make_reader
    from foxglove_schemas_protobuf.LocationFix_pb2 import LocationFix

    with open(out, "rb") as f:
        _, _, m = next(make_reader(f).iter_messages(topics=["/vehicle/location"]))
    fix = LocationFix()
    fix.ParseFromString(m.data)
    assert fix.timestamp.ToNanoseconds() == m.log_time
    assert m.log_time // 1_000_000_000 == (UTC_AT_BOOT_US + BOOT_US) // 1_000_000  # 2023, not 1970
    assert fix.latitude == pytest.approx(HOME[0] + 1.5 / 111_200, abs=2e-6)  # 1.5 m north of the reference
    assert fix.altitude == pytest.approx(HOME[2], abs=1e-3)  # on the ground at first


def test_pyulogs_own_writer_gives_the_same_import(ulg: Path, imported, tmp_path: Path) -> None:
    from pyulog import ULog

    again = tmp_path / "rewritten.ulg"
    ULog(str(ulg)).write_ulog(str(again))
    result = import_ulog(again, tmp_path / "rewritten.mcap")
    assert result.counts == imported[1].counts
    assert list(read_log(tmp_path / "rewritten.mcap", topics=["fc/vehicle_state"])) == \
        list(read_log(imported[0], topics=["fc/vehicle_state"]))


# ---------------------------------------------------------------- the command line, summary and plot


def test_import_then_summary_and_plot(ulg: Path, tmp_path: Path) -> None:
    out = tmp_path / "flight.mcap"
    proc = cli("log", "import", ulg, "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith(f"wrote {out}: 10.0 s of flight") and "sensors/imu 2001" in proc.stdout
    summary = cli("log", "summary", out, "--json")
    assert summary.returncode == 0, summary.stderr
    report = json.loads(summary.stdout.strip().splitlines()[-1])
    assert report["outcome"] == FlightOutcome.LANDED.value and report["sim_duration_s"] == pytest.approx(10.0)
    tilts = [math.acos(math.cos(0.05 * math.sin(x)) * math.cos(0.03 * math.cos(x))) for x in np.arange(0, 10.001, 0.01)]
    assert report["max_tilt_deg"] == pytest.approx(math.degrees(max(tilts)), abs=1e-3)
    assert report["extra"]["source"] == "PX4 ULog"
    png = tmp_path / "attitude.png"
    plot = cli("log", "plot", "attitude", out, "--out", png)
    assert plot.returncode == 0, plot.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000
    info = cli("log", "info", out)
    assert info.returncode == 0 and "2023-11-14 22:13:40 UTC" not in info.stdout  # t = 0 is boot, 20 s before
    assert "t = 0 s at 2023-11-14 22:13:20 UTC" in info.stdout


def test_the_command_with_its_default_output_name(ulg: Path, tmp_path: Path) -> None:
    copy = tmp_path / "copy.ulg"
    copy.write_bytes(ulg.read_bytes())
    proc = ftground("log", "import", str(copy), cwd=tmp_path)  # the installed command, in its own process
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "copy.mcap").is_file() and proc.stdout.startswith(f"wrote {tmp_path / 'copy.mcap'}")
    bad = tmp_path / "bad.ulg"
    bad.write_bytes(b"not a log")
    proc = ftground("log", "import", str(bad), cwd=tmp_path)
    assert proc.returncode == 2 and "not a PX4 ULog" in one_error_line(proc)


# ---------------------------------------------------------------- bad files: one line, exit 2


def _bad(tmp_path: Path, data: bytes, name: str = "bad.ulg") -> str:
    path = tmp_path / name
    path.write_bytes(data)
    proc = cli("log", "import", path, "-o", tmp_path / "out.mcap")
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert not (tmp_path / "out.mcap").exists() and not list(tmp_path.glob(".out.mcap.*"))  # nothing half-written
    return one_error_line(proc)


def test_files_that_are_not_ulogs(tmp_path: Path) -> None:
    assert "empty file" in _bad(tmp_path, b"")
    assert "not a PX4 ULog" in _bad(tmp_path, b"\x89MCAP0\r\n" + bytes(64))
    assert "not a PX4 ULog" in _bad(tmp_path, b"timestamp,x,y\n1,2,3\n")
    assert "cut off inside the ULog header" in _bad(tmp_path, b"ULog\x01\x12")


def test_truncated_and_corrupt_ulogs(ulg: Path, tmp_path: Path) -> None:
    data = ulg.read_bytes()
    first_data = data.index(b"ULog") + data.index(_msg("A", struct.pack("<BH", 0, 0) + b"vehicle_attitude"))
    # cut inside the definitions: the topics never start
    line = _bad(tmp_path, data[:200])
    assert "bad.ulg" in line and ("none of the PX4 topics" in line or "damaged" in line)
    line = _bad(tmp_path, data[:first_data])
    assert "none of the PX4 topics" in line
    # header garbage
    assert "not a PX4 ULog" in _bad(tmp_path, b"XLog" + data[4:])
    # an unknown incompatible flag (a newer ULog this pyulog cannot read)
    flags_at = 16 + 3 + 8
    assert "damaged ULog" in _bad(tmp_path, data[:flags_at] + b"\x02" + data[flags_at + 1:])
    # cut in the middle of the data, and a damaged format definition: the readable part comes in, and a note
    # on stderr says the file is damaged (a log cut off by a crash is the one a person most wants to see)
    broken = bytearray(data)
    at = data.index(b"vehicle_attitude:")
    broken[at + 17: at + 40] = b"\xff" * 23
    for name, damaged in (("cut", data[: len(data) // 2]), ("broken", bytes(broken))):
        path = tmp_path / f"{name}.ulg"
        path.write_bytes(damaged)
        proc = cli("log", "import", path, "-o", tmp_path / f"{name}.mcap")
        assert proc.returncode == 0, proc.stderr
        assert "note: the file is damaged or cut off" in proc.stderr, proc.stderr
        assert "the readable part was imported" in proc.stderr
        assert proc.stdout.startswith("wrote ") and len(proc.stdout.splitlines()) == 1  # pyulog's prints kept out
        s = log_summary(tmp_path / f"{name}.mcap")
        assert s["complete"] and 0 < s["topics"]["sensors/imu"]["count"] <= count("sensor_combined")
    assert log_summary(tmp_path / "cut.mcap")["topics"]["sensors/imu"]["count"] < count("sensor_combined")


def test_import_refuses_bad_arguments(ulg: Path, tmp_path: Path) -> None:
    assert "no such ULog file" in one_error_line(cli("log", "import", tmp_path / "nope.ulg"))
    proc = cli("log", "import", ulg, "-o", tmp_path / "x.txt")
    assert proc.returncode == 2 and ".mcap" in one_error_line(proc)
    proc = cli("log", "import", ulg, "-o", tmp_path / "no" / "x.mcap")
    assert proc.returncode == 2 and "no such folder" in one_error_line(proc)
    proc = cli("log", "import", ulg, "--max-thrust-n", "-1", "-o", tmp_path / "x.mcap")
    assert proc.returncode == 2 and "--max-thrust-n" in one_error_line(proc)
    with pytest.raises(UlogImportError, match="max thrust"):
        import_ulog(ulg, tmp_path / "x.mcap", max_thrust_n=math.inf)
