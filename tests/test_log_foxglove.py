"""The flight log's Foxglove views (onboard/log_foxglove.py), in real logs of a lockstep and a runner flight,
checked against Foxglove's published protobuf schemas (the ``foxglove-schemas-protobuf`` package), not a copy."""

from __future__ import annotations

import importlib
import json
import math
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, unknown_fields
from mcap.reader import make_reader

from ftground.foxglove_layout import LAYOUT_PATH, SHOWN_TOPICS, layout_json
from onboard.bus import Bus
from onboard.flight.rotations import quat_to_dcm, quat_to_euler
from onboard.log import FlightLogWriter, IncompleteLogWarning, log_summary, read_log
from onboard.log_foxglove import FOXGLOVE_TOPICS, Q_WORLD_NED_XYZW, pad_quat_wxyz
from onboard.mission import local_to_global
from onboard.msgs import CameraFrame, Event, ImuSample, MissionWaypoints, PadTruth, VehicleState
from onboard.sim.autopilot.common import DEFAULT_HOME
from onboard.sim.scenarios import run_scenario

ONBOARD = str(Path(sys.executable).parent / "onboard")
MISSION_YAML = """frame: local
items:
  - takeoff: {alt_m: 3}
  - waypoint: {north_m: 2, east_m: 1, alt_m: 3}
  - land: {north_m: 2, east_m: 1, precision: true}
"""


def published(schema_name: str):
    """Foxglove's published protobuf class of a schema name (``foxglove.FrameTransform``)."""
    short = schema_name.split(".", 1)[1]
    module = importlib.import_module(f"foxglove_schemas_protobuf.{'GeoJSON' if short == 'GeoJson' else short}_pb2")
    return getattr(module, short)


def _fields(desc) -> dict:
    return {f.name: (f.number, f.type, f.label, f.type_name.lstrip(".")) for f in desc.field}  # DescriptorProto


def check_schema(schema) -> type:
    """The logged schema describes the same message (and nested messages) as Foxglove's published one."""
    assert schema.encoding == "protobuf"
    cls = published(schema.name)
    logged = descriptor_pb2.FileDescriptorSet.FromString(schema.data)
    logged_msgs = {f"{f.package}.{m.name}": m for f in logged.file for m in f.message_type}
    todo, seen = [cls.DESCRIPTOR], set()
    while todo:
        d = todo.pop()
        if d.full_name in seen:
            continue
        seen.add(d.full_name)
        proto = descriptor_pb2.DescriptorProto()
        d.CopyToProto(proto)
        assert d.full_name in logged_msgs, f"{schema.name}: the log's schema lacks {d.full_name}"
        assert _fields(logged_msgs[d.full_name]) == _fields(proto), f"{schema.name}: {d.full_name} differs"
        todo += [f.message_type for f in d.fields if f.message_type is not None]
    return cls


def no_unknown_fields(msg) -> bool:
    if len(unknown_fields.UnknownFieldSet(msg)):
        return False
    for fd, value in msg.ListFields():
        if fd.message_type is None:
            continue
        values = value if fd.is_repeated else [value]
        if not all(no_unknown_fields(v) for v in values):
            return False
    return True


def foxglove_messages(path: Path) -> list[tuple[str, int, object]]:
    """(topic, log_time, decoded message) of every Foxglove view, each checked against the published schema."""
    out = []
    classes: dict[int, type] = {}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            if not channel.topic.startswith("/"):
                continue
            assert channel.message_encoding == "protobuf" and FOXGLOVE_TOPICS[channel.topic] == schema.name
            cls = classes.get(schema.id) or classes.setdefault(schema.id, check_schema(schema))
            msg = cls.FromString(message.data)
            assert no_unknown_fields(msg), channel.topic
            out.append((channel.topic, message.log_time, msg))
    return out


def stamp_ns(msg) -> int:
    if msg.DESCRIPTOR.name == "SceneUpdate":
        return msg.entities[0].timestamp.ToNanoseconds()
    return msg.timestamp.ToNanoseconds()


def rot(q_xyzw) -> np.ndarray:
    x, y, z, w = q_xyzw
    return quat_to_dcm(np.array([w, x, y, z]))


# ---------------------------------------------------------------- a lockstep flight


@pytest.fixture(scope="module")
def lockstep(tmp_path_factory) -> tuple[Path, int, int]:
    """A short lockstep flight of mission-land (take-off, the pad), logged as `ftground sim run --log` does."""
    path = tmp_path_factory.mktemp("fox") / "lockstep.mcap"
    bus = Bus()
    before = time.time_ns()
    with FlightLogWriter(path, metadata={"scenario": "mission-land"}, home=DEFAULT_HOME) as w:
        bus.subscribe_all(w.write)
        run_scenario("mission-land", duration_s=3.0, bus=bus)
    return path, before, time.time_ns()


def test_every_view_matches_foxglove_published_schemas(lockstep) -> None:
    path, _, _ = lockstep
    msgs = foxglove_messages(path)
    topics = {t for t, _, _ in msgs}
    assert {"/tf", "/vehicle/pose", "/truth/pose", "/vehicle/location", "/log", "/scene"} <= topics, topics


def test_views_are_stamped_in_epoch_time_like_the_projects_topics(lockstep) -> None:
    path, before, after = lockstep
    s = log_summary(path)
    epoch = s["epoch_ns"]
    assert before <= epoch <= after  # t_s = 0 was when the flight started, in Unix time (not 1970)
    for topic, log_time, msg in foxglove_messages(path):
        assert stamp_ns(msg) == log_time, topic  # the message's own timestamp is its log time
        assert epoch <= log_time <= epoch + round(3.1e9), topic
    with open(path, "rb") as f:
        for _, channel, m in make_reader(f).iter_messages(topics=["fc/vehicle_state"]):
            assert m.log_time == epoch + round(json.loads(m.data)["t_s"] * 1e9)
    # the project's reader and summary still speak the vehicle clock
    states = [m for _, m in read_log(path, topics=["fc/vehicle_state"])]
    assert s["topics"]["fc/vehicle_state"]["first_t_s"] == pytest.approx(states[0].t_s, abs=1e-9)
    assert not any(t.startswith("/") for t, _ in read_log(path))  # the views are not project topics


def test_vehicle_poses_are_the_states_in_ned_under_an_enu_world(lockstep) -> None:
    path, _, _ = lockstep
    epoch = log_summary(path)["epoch_ns"]
    states = {epoch + round(m.t_s * 1e9): m for _, m in read_log(path, topics=["fc/vehicle_state"])}
    tfs = [(t, m) for topic, t, m in foxglove_messages(path) if topic == "/tf"]
    world = [m for _, m in tfs if m.child_frame_id == "ned"]
    assert world and all(m.parent_frame_id == "world" for m in world)
    R_world_ned = rot([world[0].rotation.x, world[0].rotation.y, world[0].rotation.z, world[0].rotation.w])
    assert np.allclose(R_world_ned @ [1, 0, 0], [0, 1, 0])  # north is ENU y
    assert np.allclose(R_world_ned @ [0, 1, 0], [1, 0, 0])  # east is ENU x
    assert np.allclose(R_world_ned @ [0, 0, 1], [0, 0, -1])  # down is -up
    assert tuple(Q_WORLD_NED_XYZW) == pytest.approx((world[0].rotation.x, world[0].rotation.y,
                                                     world[0].rotation.z, world[0].rotation.w))
    bodies = [(t, m) for t, m in tfs if m.child_frame_id == "body"]
    assert len(bodies) >= 25  # 10 Hz over 3 s
    gaps = np.diff([t for t, _ in bodies]) / 1e9
    assert gaps.min() >= 0.1 - 1e-9 and gaps.max() <= 0.1 + 0.02 + 1e-9  # 10 Hz from 50 Hz states
    for t, m in bodies:
        st = states[t]
        assert m.parent_frame_id == "ned"
        assert (m.translation.x, m.translation.y, m.translation.z) == pytest.approx(st.pos_ned_m)
        w, x, y, z = st.q_ned_frd
        assert (m.rotation.x, m.rotation.y, m.rotation.z, m.rotation.w) == pytest.approx((x, y, z, w))
    poses = [(t, m) for topic, t, m in foxglove_messages(path) if topic == "/vehicle/pose"]
    assert [t for t, _ in poses] == [t for t, _ in bodies] and all(m.frame_id == "ned" for _, m in poses)
    assert any(m.child_frame_id == "truth_body" for _, m in tfs)


def test_location_fix_places_the_flight_on_the_globe(lockstep) -> None:
    path, _, _ = lockstep
    epoch = log_summary(path)["epoch_ns"]
    states = {epoch + round(m.t_s * 1e9): m for _, m in read_log(path, topics=["fc/vehicle_state"])}
    fixes = [(t, m) for topic, t, m in foxglove_messages(path) if topic == "/vehicle/location"]
    assert len(fixes) >= 12  # 5 Hz over 3 s
    for t, fix in fixes:
        st = states[t]
        lat, lon = local_to_global(st.pos_ned_m[0], st.pos_ned_m[1], DEFAULT_HOME)
        assert (fix.latitude, fix.longitude) == pytest.approx((lat, lon), abs=1e-9)
        assert fix.altitude == pytest.approx(DEFAULT_HOME.alt_amsl_m - st.pos_ned_m[2])
        yaw = quat_to_euler(np.array(st.q_ned_frd))[2] % (2 * math.pi)
        assert fix.heading == pytest.approx(yaw, abs=1e-9) or abs(fix.heading - yaw) == pytest.approx(2 * math.pi)
        vn, ve, vd = st.vel_ned_m_s
        assert (fix.velocity.x, fix.velocity.y, fix.velocity.z) == pytest.approx((ve, vn, -vd))  # ENU
    assert fixes[-1][1].altitude > DEFAULT_HOME.alt_amsl_m + 1.0  # it climbed


def test_the_pad_is_a_frame_and_a_scene_entity(lockstep) -> None:
    path, _, _ = lockstep
    pad = next(m for _, m in read_log(path, topics=["truth/pad"]))
    msgs = foxglove_messages(path)
    tf = next(m for topic, _, m in msgs if topic == "/tf" and m.child_frame_id == "pad")
    assert (tf.translation.x, tf.translation.y, tf.translation.z) == pytest.approx(pad.pos_ned_m)
    pose = next(m for topic, _, m in msgs if topic == "/pad/pose")
    assert pose.frame_id == "ned" and (pose.pose.position.x, pose.pose.position.y) == pytest.approx(pad.pos_ned_m[:2])
    q = pose.pose.orientation
    assert np.allclose(rot([q.x, q.y, q.z, q.w]), quat_to_dcm(np.array(pad_quat_wxyz(pad.yaw_rad))))
    scene = next(m for topic, _, m in msgs if topic == "/scene")
    entity = scene.entities[0]
    assert entity.id == "pad" and entity.frame_id == "pad" and entity.cubes[0].size.x == pytest.approx(pad.size_m)


def test_pad_frame_axes_follow_the_conventions() -> None:
    for yaw in (0.0, 0.4, -2.0, math.pi):
        R = quat_to_dcm(np.array(pad_quat_wxyz(yaw)))
        top = np.array([math.cos(yaw), math.sin(yaw), 0.0])  # the sheet's top (+y) toward yaw (0 north, + east)
        assert np.allclose(R[:, 1], top) and np.allclose(R[:, 2], [0, 0, -1])  # z up out of the pad
        assert np.allclose(R[:, 0], np.cross(top, [0, 0, -1]))  # x to the right of the sheet
    assert np.allclose(quat_to_dcm(np.array(pad_quat_wxyz(0.0)))[:, 0], [0, 1, 0])  # top north: x east


def test_events_become_foxglove_logs_with_levels(tmp_path: Path) -> None:
    from foxglove_schemas_protobuf.Log_pb2 import Log

    path = tmp_path / "events.mcap"
    with FlightLogWriter(path) as w:
        w.write("events", Event(1.0, "mode", "position"))
        w.write("events", Event(2.0, "error", "control: boom"))
        w.write("events", Event(3.0, "fdi", "failure detected"))
    logs = [m for topic, _, m in foxglove_messages(path) if topic == "/log"]
    assert [(m.level, m.message, m.name) for m in logs] == [
        (Log.INFO, "position", "onboard.mode"), (Log.ERROR, "control: boom", "onboard.error"),
        (Log.WARNING, "failure detected", "onboard.fdi")]


def test_waypoints_scene_and_camera_images_at_a_reduced_rate(tmp_path: Path) -> None:
    """Frames as the runner publishes them (camera/frame, 5 Hz): logged as CompressedImage at most 2 Hz, and the
    project's own camera/frame topic not at all."""
    import base64

    import cv2

    img = np.zeros((120, 160, 3), np.uint8)
    cv2.rectangle(img, (40, 30), (120, 90), (255, 255, 255), -1)
    jpeg = cv2.imencode(".jpg", img)[1].tobytes()
    path = tmp_path / "frames.mcap"
    with FlightLogWriter(path, epoch_ns=1_700_000_000_000_000_000) as w:
        w.write("mission/waypoints", MissionWaypoints(0.0, ((2.0, 1.0, -3.0), (4.0, 1.0, -3.0)), (4.0, 1.0)))
        for i in range(50):  # 10 s at 5 Hz
            w.write("camera/frame", CameraFrame(i * 0.2, 320, 240, base64.b64encode(jpeg).decode()))
        w.write("sensors/imu", ImuSample(10.0, (0.0,) * 3, (0.0,) * 3))
    s = log_summary(path)
    assert "camera/frame" not in s["topics"] and s["epoch_ns"] == 1_700_000_000_000_000_000
    images = [(t, m) for topic, t, m in foxglove_messages(path) if topic == "/camera/image"]
    assert len(images) == 20 and all(m.format == "jpeg" and m.data == jpeg for _, m in images)  # 2 Hz over 10 s
    decoded = cv2.imdecode(np.frombuffer(images[0][1].data, np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == (120, 160, 3)
    assert set(np.diff([t for t, _ in images]).tolist()) == {400_000_000, 600_000_000}  # 2 Hz from a 5 Hz source
    scene = next(m for topic, _, m in foxglove_messages(path) if topic == "/scene")
    wp = scene.entities[0]
    assert wp.id == "waypoints" and wp.frame_id == "ned" and len(wp.spheres) == 3  # two waypoints and the land point
    assert [(p.x, p.y, p.z) for p in wp.lines[0].points] == [(2.0, 1.0, -3.0), (4.0, 1.0, -3.0), (4.0, 1.0, 0.0)]


def test_foxglove_false_writes_only_the_projects_topics(tmp_path: Path) -> None:
    path = tmp_path / "plain.mcap"
    with FlightLogWriter(path, foxglove=False) as w:
        w.write("fc/vehicle_state", VehicleState(0.5, (0.0,) * 3, (0.0,) * 3, (1.0, 0.0, 0.0, 0.0), (0.0,) * 3,
                                                 True, "position", False))
    assert set(log_summary(path)["topics"]) == {"fc/vehicle_state"}


def test_a_version_1_log_that_starts_at_0_still_reads(tmp_path: Path) -> None:
    """Logs written before the epoch clock (format version 1): log_time = t_s, no clock record."""
    import mcap.writer

    from onboard.log import json_schema
    from onboard.msgs import to_dict

    path = tmp_path / "v1.mcap"
    with open(path, "wb") as f:
        w = mcap.writer.Writer(f)
        w.start(profile="", library="onboard.log/1")
        w.add_metadata("onboard.log", {"format_version": "1"})
        sid = w.register_schema("onboard.msgs.ImuSample", "jsonschema", json.dumps(json_schema(ImuSample)).encode())
        cid = w.register_channel("sensors/imu", "json", sid)
        for i in range(10):
            m = ImuSample(0.5 + 0.1 * i, (0.0,) * 3, (0.0,) * 3)
            w.add_message(cid, round(m.t_s * 1e9), json.dumps(to_dict(m)).encode(), round(m.t_s * 1e9))
        w.finish()
    s = log_summary(path)
    assert s["epoch_ns"] == 0 and s["first_t_s"] == 0.5 and s["last_t_s"] == pytest.approx(1.4)
    with warnings.catch_warnings():
        warnings.simplefilter("error", IncompleteLogWarning)
        assert [m.t_s for _, m in read_log(path)] == pytest.approx([0.5 + 0.1 * i for i in range(10)])


# ---------------------------------------------------------------- a runner flight (`onboard run`), camera included


def test_runner_log_has_camera_images_waypoints_and_location(tmp_path: Path) -> None:
    (tmp_path / "m.yaml").write_text(MISSION_YAML)
    log = tmp_path / "run.mcap"
    proc = subprocess.run([ONBOARD, "run", "--sim", "--no-api", "--state-dir", str(tmp_path / "state"),
                           "--duration-s", "3", "--mission", str(tmp_path / "m.yaml"), "--log", str(log), "--json"],
                          capture_output=True, text=True, timeout=180, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    msgs = foxglove_messages(log)
    topics = {t for t, _, _ in msgs}
    assert {"/camera/image", "/scene", "/vehicle/location", "/tf"} <= topics, topics
    images = [(t, m) for topic, t, m in msgs if topic == "/camera/image"]
    assert len(images) >= 2 and np.diff([t for t, _ in images]).min() >= 0.25e9  # about 2 Hz of the runner's 5 Hz
    import cv2

    frame = cv2.imdecode(np.frombuffer(images[0][1].data, np.uint8), cv2.IMREAD_COLOR)
    assert frame is not None and frame.shape[1] == 480  # the runner's reduced frame (CAMERA_TOPIC_WIDTH_PX)
    scene = [m for topic, _, m in msgs if topic == "/scene"]
    ids = {e.id for m in scene for e in m.entities}
    assert {"waypoints", "pad"} <= ids
    assert "camera/frame" not in log_summary(log)["topics"]
    epoch = log_summary(log)["epoch_ns"]
    assert abs(epoch - time.time_ns()) < 600e9  # today, not 1970


# ---------------------------------------------------------------- the layout


def test_shipped_layout_is_the_sdks_and_names_logged_topics(lockstep, tmp_path: Path) -> None:
    assert LAYOUT_PATH.read_text() == layout_json(), "re-write it: python -m ftground.foxglove_layout"
    text = LAYOUT_PATH.read_text()
    panels = {line.split('"panelType": ')[1].strip(' ",') for line in text.splitlines() if '"panelType"' in line}
    assert panels == {"ThreeDee", "Image", "Map", "Log", "Plot"}
    assert '"topicToRender": "/log"' in text and '"imageTopic": "/camera/image"' in text
    logged = set(log_summary(lockstep[0])["topics"]) | {"/camera/image", "/camera/markers", "/pad/estimate"}
    for topic in SHOWN_TOPICS:
        assert topic in text and topic in logged, topic


def test_log_layout_command(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from ftground.cli.main import app

    res = CliRunner().invoke(app, ["log", "layout"])
    assert res.exit_code == 0 and res.stdout.strip() == str(LAYOUT_PATH)
    res = CliRunner().invoke(app, ["log", "layout", "-o", str(tmp_path)])
    assert res.exit_code == 0 and (tmp_path / LAYOUT_PATH.name).read_text() == LAYOUT_PATH.read_text()
    res = CliRunner().invoke(app, ["log", "layout", "-o", str(tmp_path / "no" / "x.json")])
    assert res.exit_code == 2 and res.stderr.strip().startswith("error: ") and "no such folder" in res.stderr
