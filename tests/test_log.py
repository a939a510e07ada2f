"""Tests of the MCAP flight log (onboard/log.py)."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import pytest
from mcap.reader import make_reader

import mcap.writer
from onboard import log as flightlog
from onboard.log import (
    FlightLogWriter,
    IncompleteLogWarning,
    LogError,
    NonFiniteWarning,
    json_schema,
    log_summary,
    read_log,
)
from onboard.msgs import (
    MESSAGE_TYPES,
    MissionWaypoints,
    AllocationStatus,
    Event,
    FaultEvent,
    FaultKind,
    FdiStatus,
    FlightMode,
    FlightOutcome,
    FlightReport,
    GnssFix,
    ImuSample,
    LandingPhase,
    LandingStatus,
    MarkerObservation, PadObservation, PadTruth,
    MotorCommands,
    MotorThrusts,
    PositionSetpoint,
    VehicleState,
    VelocitySetpoint,
    Wind,
    to_dict,
)

REPO = Path(__file__).resolve().parents[1]

# a finalised log must be read through its index, silently; tests that expect the warning say so
pytestmark = pytest.mark.filterwarnings("error::onboard.log.IncompleteLogWarning")


# ---------------------------------------------------------------- helpers


def vehicle_state(t: float, mode: FlightMode = FlightMode.POSITION) -> VehicleState:
    return VehicleState(
        t_s=t,
        pos_ned_m=(1.0 + t, -2.5, -10.0 - 0.1 * t),
        vel_ned_m_s=(0.1, 0.2, -0.3),
        q_ned_frd=(0.9238795325112867, 0.0, 0.0, 0.3826834323650898),
        omega_frd_rad_s=(0.01, -0.02, 1e-9),
        armed=True,
        mode=mode,
        on_ground=False,
    )


def one_of_each(t: float) -> list[tuple[str, object]]:
    """One message of every type (a topic each), all stamped ``t`` (s) except the report."""
    return [
        ("truth/vehicle_state", vehicle_state(t)),
        ("fc/vehicle_state", vehicle_state(t, FlightMode.LAND)),
        ("imu", ImuSample(t, (0.001, -0.002, 0.003), (0.1, 0.2, -9.81))),
        ("gnss", GnssFix(t, (1.0, 2.0, -3.0))),
        ("fc/motor_commands", MotorCommands(t, (5.0, 5.1, 5.2, 5.3, 5.4, 5.5), (0.0,) * 6)),
        ("truth/motor_thrusts", MotorThrusts(t, (5.0, 0.0, 5.2, 5.3, 5.4, 5.5), (0.0, 0.0, 0.3, 0.0, 0.0, 0.0))),
        (
            "fc/allocation",
            AllocationStatus(t, 2, 3, 0.35, (0.1, -0.2, 0.03, -24.5), (0.0, 0.0, 0.01, 0.0),
                             (False, True, False, False, False, False)),
        ),
        ("fc/allocation_nominal", AllocationStatus(t, None, None, 0.0, (0.0,) * 4, (0.0,) * 4, (False,) * 6)),
        ("fc/position_setpoint", PositionSetpoint(t, (0.0, 0.0, -10.0), 1.5707963267948966)),
        ("cc/velocity_setpoint", VelocitySetpoint(t, (0.5, -0.5, 0.2), -0.1)),
        ("truth/wind", Wind(t, (3.0, -1.0, 0.0))),
        ("truth/fault", FaultEvent(t, 2, FaultKind.LOE, 0.4)),
        ("truth/fault_clear", FaultEvent(t, None, None, 1.0, cleared=True)),
        ("fc/fdi", FdiStatus(t, True, 2, None, (0.1, 5.0, 0.2, 0.3, 0.4, 0.5, 0.6), (1.0,) * 7)),
        (
            "vision/marker",
            MarkerObservation(t, 7, 0.4, ((10.5, 20.25), (110.0, 20.0), (110.0, 120.0), (10.0, 120.5)),
                              (0.01, -0.02, 3.5), (1.0, 0.0, 0.0, 0.0), 0.31),
        ),
        ("vision/pad", PadObservation(t, (0.01, -0.02, 3.5), (1.0, 0.0, 0.0, 0.0), (0, 16), 3.5, 0.2, "track")),
        ("truth/pad", PadTruth(t, (30.0, 10.0, 0.0), 0.0, 0.8)),
        ("landing/status", LandingStatus(t, LandingPhase.DESCEND, (4.0, 5.0, 0.0), 0.25, retries=1)),
        ("landing/status_idle", LandingStatus(t, LandingPhase.IDLE, None, None)),
        ("events", Event(t, "fault", "rotor 2 lost 60 % of its thrust")),
        ("mission/waypoints", MissionWaypoints(t, ((15.0, 0.0, -10.0), (30.0, 10.0, -6.0)), (30.0, 10.0))),
        (
            "report",
            FlightReport(
                scenario="pad_landing_wind", seed=42, outcome=FlightOutcome.LANDED, landing_error_m=0.12,
                touchdown_speed_m_s=None, max_tilt_deg=12.5, max_position_error_m=0.8, sim_duration_s=t,
                wall_s=1.25, realtime_factor=9.6, wind_m_s=3.0, waypoints_reached=3, waypoints_total=4,
                crash_reason=None, extra={"fdi_latency_s": 0.08, "phases": ["approach", "descend"],
                                          "nested": {"a": 1, "b": None}, "ok": True},
            ),
        ),
    ]


def _json_type_ok(value: object, t: str) -> bool:
    return {
        "null": value is None,
        "boolean": isinstance(value, bool),
        "integer": isinstance(value, int) and not isinstance(value, bool),
        "number": isinstance(value, (int, float)) and not isinstance(value, bool),
        "string": isinstance(value, str),
        "array": isinstance(value, list),
        "object": isinstance(value, dict),
    }[t]


def validate(schema: dict, value: object, where: str = "$") -> None:
    """A tiny JSON-schema checker for the keywords the log's schemas use; AssertionError if invalid."""
    t = schema.get("type")
    if t is not None:
        allowed = t if isinstance(t, list) else [t]
        assert any(_json_type_ok(value, x) for x in allowed), f"{where}: {value!r} is not {t}"
    if "enum" in schema:
        assert any(value == e and type(value) is type(e) for e in schema["enum"]), f"{where}: {value!r} not in enum"
    if isinstance(value, dict):
        props = schema.get("properties", {})
        for name in schema.get("required", []):
            assert name in value, f"{where}: missing {name!r}"
        if schema.get("additionalProperties") is False:
            extra = set(value) - set(props)
            assert not extra, f"{where}: unexpected {sorted(extra)}"
        for k, v in value.items():
            if k in props:
                validate(props[k], v, f"{where}.{k}")
    if isinstance(value, list):
        assert len(value) >= schema.get("minItems", 0), f"{where}: too short"
        assert len(value) <= schema.get("maxItems", math.inf), f"{where}: too long"
        prefix = schema.get("prefixItems", [])
        items = schema.get("items", True)
        for i, x in enumerate(value):
            if i < len(prefix):
                validate(prefix[i], x, f"{where}[{i}]")
            elif items is False:
                raise AssertionError(f"{where}: item {i} not allowed")
            elif isinstance(items, dict):
                validate(items, x, f"{where}[{i}]")


def project_count(summary: dict) -> int:
    """Messages of the project's own topics in a log summary (the Foxglove views' topics start with '/')."""
    return sum(t["count"] for name, t in summary["topics"].items() if not name.startswith("/"))


def same(a: object, b: object) -> bool:
    """Dataclass equality that also treats NaN == NaN."""
    return json.dumps(to_dict(a), sort_keys=True) == json.dumps(to_dict(b), sort_keys=True) and type(a) is type(b)


def write_sequence(path: Path, n: int, *, close: bool = True, **kw) -> tuple[FlightLogWriter, list[tuple[str, object]]]:
    """Write ``n`` ticks at 100 Hz on three topics (IMU every tick, state every 2nd, GNSS every 10th)."""
    written: list[tuple[str, object]] = []
    w = FlightLogWriter(path, {"scenario": "sequence", "seed": 7}, **kw)
    for i in range(n):
        t = i * 0.01
        items = [("imu", ImuSample(t, (0.0, 0.0, float(i)), (0.0, 0.0, -9.81)))]
        if i % 2 == 0:
            items.append(("fc/vehicle_state", vehicle_state(t)))
        if i % 10 == 0:
            items.append(("gnss", GnssFix(t, (float(i), 0.0, -1.0))))
        for topic, msg in items:
            w.write(topic, msg)
            written.append((topic, msg))
    if close:
        w.close()
    return w, written


# ---------------------------------------------------------------- round trip


def test_every_message_type_round_trips(tmp_path: Path) -> None:
    path = tmp_path / "all.mcap"
    written = one_of_each(1.5) + one_of_each(2.0)
    with FlightLogWriter(path, {"scenario": "all_types", "seed": 1}) as w:
        for topic, msg in written:
            w.write(topic, msg)
    assert {type(m) for _, m in written} == set(MESSAGE_TYPES.values())

    back = list(read_log(path))
    assert back == written  # same order: ties in log time keep write order
    marker = dict(back)["vision/marker"]
    assert marker.corners_px[1] == (110.0, 20.0) and isinstance(marker.corners_px, tuple)
    report = next(m for t, m in back if t == "report")
    assert report.extra["nested"] == {"a": 1, "b": None} and report.touchdown_speed_m_s is None
    assert report.outcome is FlightOutcome.LANDED
    fault_clear = next(m for t, m in back if t == "truth/fault_clear")
    assert fault_clear.kind is None and fault_clear.rotor is None and fault_clear.cleared is True


def test_flight_report_is_stamped_with_latest_log_time(tmp_path: Path) -> None:
    path = tmp_path / "report.mcap"
    rep = one_of_each(0.0)[-1][1]
    with FlightLogWriter(path) as w:
        w.write("imu", ImuSample(3.25, (0.0,) * 3, (0.0,) * 3))
        w.write("report", rep)
        w.write("report2", rep, t_s=4.0)
    with open(path, "rb") as f:
        times = {c.topic: m.log_time - w.epoch_ns for _, c, m in make_reader(f).iter_messages()}
    assert times == {"imu": 3_250_000_000, "report": 3_250_000_000, "report2": 4_000_000_000}


def test_many_messages_on_several_topics_come_back_in_log_time_order(tmp_path: Path) -> None:
    path = tmp_path / "many.mcap"
    written: list[tuple[str, object]] = []
    with FlightLogWriter(path, chunk_duration_s=0.5) as w:
        for i in range(3000):
            t = i * 0.005
            items = [("imu", ImuSample(t, (0.0, 0.0, float(i)), (0.0, 0.0, -9.81))),
                     ("fc/vehicle_state", vehicle_state(t))]
            if i % 20 == 10:  # camera frames are stamped at exposure, 30 ms in the past
                items.append(("vision/marker", MarkerObservation(t - 0.03, 1, 0.2, ((0.0, 0.0),) * 4,
                                                                 (0.0, 0.0, 2.0), (1.0, 0.0, 0.0, 0.0), 0.1)))
            for topic, msg in items:
                w.write(topic, msg)
                written.append((topic, msg))
        assert w.chunk_count >= 20  # several chunks, so the order is merged across chunks
    expected = sorted(written, key=lambda tm: round(tm[1].t_s * 1e9))  # stable sort
    assert list(read_log(path)) == expected
    only = list(read_log(path, topics=["vision/marker", "imu"]))
    assert only == [tm for tm in expected if tm[0] in ("vision/marker", "imu")]
    assert list(read_log(path, topics="vision/marker")) == [tm for tm in expected if tm[0] == "vision/marker"]


# ---------------------------------------------------------------- schema and third-party view


def test_vehicle_state_schema_validates_its_serialised_message(tmp_path: Path) -> None:
    path = tmp_path / "schema.mcap"
    with FlightLogWriter(path) as w:
        w.write("fc/vehicle_state", vehicle_state(0.5))
    with open(path, "rb") as f:
        (schema, _channel, message), = make_reader(f).iter_messages(topics=["fc/vehicle_state"])
    stored = json.loads(schema.data)
    assert stored == json_schema(VehicleState)
    assert stored["title"] == "VehicleState"
    assert stored["properties"]["mode"]["enum"] == [m.value for m in FlightMode]
    data = json.loads(message.data)
    validate(stored, data)
    # the checker does reject what the schema forbids
    for bad in (
        {**data, "mode": "hover"},
        {**data, "pos_ned_m": [1.0, 2.0]},
        {**data, "armed": 1},
        {k: v for k, v in data.items() if k != "on_ground"},
        {**data, "extra": 1},
    ):
        with pytest.raises(AssertionError):
            validate(stored, bad)


def test_every_schema_validates_its_messages(tmp_path: Path) -> None:
    for _topic, msg in one_of_each(1.0):
        validate(json_schema(type(msg)), json.loads(json.dumps(to_dict(msg))))
    marker = json_schema(MarkerObservation)["properties"]["corners_px"]
    assert marker["items"] == {"type": "array", "items": {"type": ["number", "null"]}, "minItems": 2, "maxItems": 2}
    fdi = json_schema(FdiStatus)["properties"]["residuals"]
    assert fdi["minItems"] == fdi["maxItems"] == 7
    landing = json_schema(LandingStatus)["properties"]
    assert landing["pad_pos_ned_m"]["type"] == ["array", "null"]
    assert landing["horizontal_error_m"]["type"] == ["number", "null"]


def test_plain_mcap_reader_sees_json_and_jsonschema(tmp_path: Path) -> None:
    path = tmp_path / "viewer.mcap"
    _, written = write_sequence(path, 300)
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        schemas = {s.name: s for s in summary.schemas.values() if not s.name.startswith("foxglove.")}
        assert set(schemas) == {"onboard.msgs.ImuSample", "onboard.msgs.VehicleState", "onboard.msgs.GnssFix"}
        for name, s in schemas.items():
            assert s.encoding == "jsonschema"
            assert json.loads(s.data)["title"] == name.rsplit(".", 1)[1]
        channels = {c.topic: c for c in summary.channels.values() if not c.topic.startswith("/")}
        assert set(channels) == {"imu", "fc/vehicle_state", "gnss"}
        assert {c.message_encoding for c in channels.values()} == {"json"}
        per_channel = summary.statistics.channel_message_counts
        assert sum(per_channel[c.id] for c in channels.values()) == len(written)
        assert {ci.compression for ci in summary.chunk_indexes} == {flightlog.COMPRESSION}
        assert len(summary.chunk_indexes) >= 3  # 3 s of flight, 1 s chunks
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert meta["flight"] == {"scenario": "sequence", "seed": "7"}
        epoch = int(meta["onboard.log.clock"]["epoch_ns"])
        msgs = [(c.topic, json.loads(m.data), m.log_time) for _, c, m in reader.iter_messages(topics=list(channels))]
    assert [(t, d) for t, d, _ in msgs] == [(t, to_dict(m)) for t, m in written]
    assert all(ns == epoch + round(d["t_s"] * 1e9) for _, d, ns in msgs)  # Unix time: epoch + the vehicle clock
    assert flightlog.COMPRESSION == ("zstd" if mcap.writer.zstandard is not None else "lz4")


# ---------------------------------------------------------------- crash safety


def test_unclosed_writer_log_is_readable_up_to_last_chunk(tmp_path: Path) -> None:
    path = tmp_path / "open.mcap"
    w, written = write_sequence(path, 500, close=False)  # 5 s of flight, still open
    with pytest.warns(IncompleteLogWarning, match="not finalised"):
        back = list(read_log(path))
    assert back == written[: len(back)]
    last_written = written[-1][1].t_s
    assert back[-1][1].t_s >= last_written - 1.0 - 1e-9  # at most about a second lost
    summary = log_summary(path)
    assert summary["complete"] is False and project_count(summary) == len(back)
    assert summary["metadata"]["flight"]["scenario"] == "sequence"
    w.close()
    w.close()  # idempotent
    assert list(read_log(path)) == written
    assert log_summary(path)["complete"] is True


def test_killed_writer_process_leaves_a_readable_log(tmp_path: Path) -> None:
    if not hasattr(signal, "SIGKILL"):
        pytest.skip("needs SIGKILL")
    path = tmp_path / "killed.mcap"
    script = textwrap.dedent(
        """
        import os, signal, sys
        from onboard.log import FlightLogWriter
        from onboard.msgs import ImuSample
        w = FlightLogWriter(sys.argv[1], {"scenario": "kill"})
        for i in range(500):  # 5 s at 100 Hz
            w.write("imu", ImuSample(i * 0.01, (0.0, 0.0, float(i)), (0.0, 0.0, -9.81)))
        os.kill(os.getpid(), signal.SIGKILL)
        """
    )
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.run([sys.executable, "-c", script, str(path)], env=env, cwd=REPO, timeout=60)
    assert proc.returncode == -signal.SIGKILL
    with pytest.warns(IncompleteLogWarning):
        back = list(read_log(path))
    assert [m.gyro_frd_rad_s[2] for _, m in back] == [float(i) for i in range(len(back))]
    assert back[-1][1].t_s >= 4.99 - 1.0 - 1e-9
    assert log_summary(path)["metadata"]["flight"] == {"scenario": "kill"}


def test_truncated_file_reads_a_clean_prefix(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    _, written = write_sequence(path, 400, chunk_duration_s=0.25)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    offsets = sorted({*range(8, len(data), max(1, len(data) // 40)), len(data) - 1, len(data) - 30, 9, 20})
    previous = 0
    for n in offsets:
        cut.write_bytes(data[:n])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IncompleteLogWarning)
            back = list(read_log(cut))
            summary = log_summary(cut)
        assert back == written[: len(back)], n
        assert len(back) >= previous  # more bytes never give fewer messages
        assert project_count(summary) == len(back) and summary["complete"] is False
        previous = len(back)
    assert previous == len(written)  # cut inside the summary: every message is still there


def test_damaged_chunk_is_skipped_by_the_scan_and_reported_by_the_index_reader(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    _, written = write_sequence(path, 400, chunk_duration_s=0.25)
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    bad = chunks[len(chunks) // 2]
    data = bytearray(path.read_bytes())
    data[bad.chunk_start_offset + bad.chunk_length // 2] ^= 0xFF
    epoch = log_summary(path)["epoch_ns"]
    lost = {round(m.t_s * 1e9) for _, m in written
            if bad.message_start_time <= epoch + round(m.t_s * 1e9) <= bad.message_end_time}
    survivors = [tm for tm in written if round(tm[1].t_s * 1e9) not in lost]

    finalised = tmp_path / "damaged.mcap"
    finalised.write_bytes(bytes(data))
    with pytest.raises(LogError, match="damaged.mcap.*damaged"):
        list(read_log(finalised))

    unfinalised = tmp_path / "damaged_open.mcap"
    unfinalised.write_bytes(bytes(data[:-1]))
    with pytest.warns(IncompleteLogWarning, match="damaged"):
        back = list(read_log(unfinalised))
    assert back == survivors and 0 < len(survivors) < len(written)
    s = log_summary(unfinalised)
    assert s["complete"] is False and any("damaged CHUNK" in p for p in s["problems"])


def test_fallback_without_writer_flush_still_flushes_chunks(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delattr(mcap.writer.Writer, "flush")  # as with an mcap release without Writer.flush
    path = tmp_path / "old.mcap"
    w, written = write_sequence(path, 500, close=False, chunk_bytes=16 * 1024)
    assert w.chunk_count >= 3
    with pytest.warns(IncompleteLogWarning):
        back = list(read_log(path))
    assert len(back) > 0 and back == written[: len(back)]
    w.close()
    assert list(read_log(path)) == written


# ---------------------------------------------------------------- errors and edge cases


def test_not_an_mcap_file_gives_log_error(tmp_path: Path) -> None:
    text = tmp_path / "notes.txt"
    text.write_text("this is not a flight log\n" * 10)
    with pytest.raises(LogError, match="notes.txt.*not an MCAP file"):
        read_log(text)
    with pytest.raises(LogError, match="notes.txt"):
        log_summary(text)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(LogError, match="empty"):
        list(read_log(empty))
    stub = tmp_path / "stub.mcap"
    stub.write_bytes(b"\x89MCA")
    with pytest.raises(LogError, match="stub.mcap"):
        list(read_log(stub))
    assert issubclass(LogError, ValueError)


def test_foreign_schema_gives_log_error(tmp_path: Path) -> None:
    path = tmp_path / "foreign.mcap"
    with open(path, "wb") as f:
        w = mcap.writer.Writer(f)
        w.start()
        sid = w.register_schema("other.Thing", "jsonschema", b"{}")
        cid = w.register_channel("thing", "json", sid)
        w.add_message(cid, 1, b"{}", 1)
        w.finish()
    with pytest.raises(LogError, match="other.Thing"):
        list(read_log(path))
    assert log_summary(path)["topics"]["thing"]["type"] == "other.Thing"


def test_nonfinite_floats_become_null_and_read_back(tmp_path: Path) -> None:
    path = tmp_path / "nan.mcap"
    nan_state = VehicleState(1.0, (math.nan, 0.0, math.inf), (0.0,) * 3, (1.0, 0.0, 0.0, 0.0), (0.0,) * 3,
                             True, FlightMode.POSITION, False)
    landing = LandingStatus(1.0, LandingPhase.ALIGN, (0.0, -math.inf, 0.0), math.nan)
    report = FlightReport("s", 1, FlightOutcome.CRASHED, None, None, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0,
                          extra={"x": math.nan})
    with FlightLogWriter(path) as w:
        with pytest.warns(NonFiniteWarning, match="pos_ned_m"):
            w.write("s", nan_state)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            w.write("s", nan_state)  # warned once per topic
        with pytest.warns(NonFiniteWarning):
            w.write("landing", landing)
        with pytest.warns(NonFiniteWarning):
            w.write("report", report)
        assert w.nonfinite_count == 2 + 2 + 2 + 1
        with pytest.raises(ValueError, match="finite"):
            w.write("s", vehicle_state(math.nan))
        with pytest.raises(ValueError):
            w.write("s", vehicle_state(-1.0))

    def no_constants(name: str) -> None:
        raise AssertionError(f"invalid JSON constant {name}")

    with open(path, "rb") as f:
        for schema, _, m in make_reader(f).iter_messages():
            validate(json.loads(schema.data), json.loads(m.data, parse_constant=no_constants))
    back = [m for _, m in read_log(path)]
    s = back[0]
    assert math.isnan(s.pos_ned_m[0]) and math.isnan(s.pos_ned_m[2]) and s.pos_ned_m[1] == 0.0
    assert isinstance(s.pos_ned_m, tuple) and same(back[1], s)
    assert math.isnan(back[2].pad_pos_ned_m[1]) and back[2].horizontal_error_m is None  # Optional: None
    assert back[3].extra == {"x": None}


def test_context_manager_closes_on_exception_and_write_after_close_fails(tmp_path: Path) -> None:
    path = tmp_path / "exc.mcap"
    with pytest.raises(RuntimeError, match="boom"):
        with FlightLogWriter(path) as w:
            w.write("imu", ImuSample(0.1, (0.0,) * 3, (0.0,) * 3))
            raise RuntimeError("boom")
    assert w.closed
    w.close()
    with pytest.raises(ValueError, match="closed"):
        w.write("imu", ImuSample(0.2, (0.0,) * 3, (0.0,) * 3))
    with open(path, "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # finalised: no IncompleteLogWarning
        assert len(list(read_log(path))) == 1


def test_bad_writes_are_refused_clearly(tmp_path: Path) -> None:
    import numpy as np

    with FlightLogWriter(tmp_path / "bad.mcap") as w:
        w.write("imu", ImuSample(0.0, (0.0,) * 3, (0.0,) * 3))
        with pytest.raises(TypeError, match="imu.*carries ImuSample"):
            w.write("imu", GnssFix(0.0, (0.0,) * 3))
        with pytest.raises(TypeError, match="not a message type"):
            w.write("x", {"t_s": 1.0})
        w.write("gnss", GnssFix(0.25, np.array([1.0, 2.0, 3.0])))  # an array vector is written as a list
        w.write("gnss", GnssFix(np.float64(0.5), (np.float64(1.0), np.float32(2.0), 3)))  # numpy scalars are fine
    got = [g for _, g in read_log(tmp_path / "bad.mcap", topics=["gnss"])]
    assert got == [GnssFix(0.25, (1.0, 2.0, 3.0)), GnssFix(0.5, (1.0, 2.0, 3.0))]


def test_log_summary(tmp_path: Path) -> None:
    path = tmp_path / "summary.mcap"
    with FlightLogWriter(path, {"scenario": "hover", "seed": 3, "airframe": "params/hexa.yaml"}) as w:
        for i in range(100):
            w.write("imu", ImuSample(0.5 + i * 0.01, (0.0,) * 3, (0.0,) * 3))
        w.write("events", Event(0.75, "mode", "position"))
        w.write_metadata("scenario", {"name": "hover", "wind_m_s": 3.0})
    s = log_summary(path)
    assert s["complete"] is True
    assert project_count(s) == 101 and s["topics"]["/log"]["count"] == 1  # the event, also as foxglove.Log
    assert s["topics"]["imu"] == {"type": "onboard.msgs.ImuSample", "count": 100, "first_t_s": 0.5,
                                  "last_t_s": pytest.approx(1.49)}
    assert s["topics"]["events"]["count"] == 1 and s["topics"]["events"]["first_t_s"] == 0.75
    assert s["first_t_s"] == 0.5 and s["last_t_s"] == pytest.approx(1.49)
    assert s["metadata"]["flight"] == {"scenario": "hover", "seed": "3", "airframe": "params/hexa.yaml"}
    assert s["metadata"]["scenario"] == {"name": "hover", "wind_m_s": "3.0"}
    assert s["metadata"]["onboard.log"]["format_version"] == "2"
