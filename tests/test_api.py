"""The onboard API over real HTTP and WebSocket on 127.0.0.1, against a real `onboard run --sim` process.

One runner serves the module (it flies in real time, so the sequence is planned:
refusals first, then a mission, a fault in flight, its detection on the stream).
The last test stops a second runner mid-flight and reads its log.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from onboard.client import VehicleClient, VehicleError
from onboard.log import IncompleteLogWarning, read_log
from onboard.msgs import FaultEvent, FaultKind, FdiStatus
from cliproc import free_port, wait_for

ONBOARD = str(Path(sys.executable).parent / "onboard")

MISSION_YAML = """frame: local
items:
  - takeoff: {alt_m: 4}
  - waypoint: {north_m: 2, east_m: 1, alt_m: 4, speed_m_s: 2, acceptance_m: 0.5, hold_s: 30}
  - land: {north_m: 2, east_m: 1, precision: true}
"""

#: every route that changes something, with a body that would be accepted
MUTATING = [
    ("PUT", "/api/mission?format=yaml", MISSION_YAML),
    ("POST", "/api/mission/start", None),
    ("POST", "/api/land", None),
    ("POST", "/api/abort", None),
    ("POST", "/api/hold", None),
    ("POST", "/api/fault/inject", {"rotor": 3, "kind": "loss"}),
    ("POST", "/api/fault/clear", {"rotor": None}),
    ("PATCH", "/api/params", {"landing.gain_h_1_s": 2.0}),
]



class RunnerProcess:
    """`onboard run --sim` on a free port with its own state folder; stopped with SIGINT."""

    def __init__(self, tmp: Path, *extra: str):
        self.port = free_port()
        self.state = tmp / "state"
        self.url = f"http://127.0.0.1:{self.port}"
        self.out = open(tmp / "runner.out", "w+")
        self.err = open(tmp / "runner.err", "w+")
        self.proc = subprocess.Popen([ONBOARD, "run", "--sim", "--api", f"127.0.0.1:{self.port}", "--state-dir",
                                      str(self.state), "--json", *extra], stdout=self.out, stderr=self.err,
                                     env=dict(os.environ, COLUMNS="200"))
        try:
            self._wait_ready(tmp, 120.0)
        except BaseException:
            self.stop(timeout_s=5.0)  # never leave a runner behind
            raise
        self.token = (self.state / "api_token").read_text().strip()

    def _wait_ready(self, tmp: Path, timeout_s: float) -> None:
        t_end = time.monotonic() + timeout_s
        while True:
            assert self.proc.poll() is None, f"runner exited early: {(tmp / 'runner.err').read_text()}"
            try:
                if httpx.get(self.url + "/api/status", timeout=1.0).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            assert time.monotonic() < t_end, f"runner did not answer within {timeout_s:g} s"
            time.sleep(0.2)

    def client(self, token: str | None = "own") -> VehicleClient:
        return VehicleClient(self.url, self.token if token == "own" else token)

    def stop(self, timeout_s: float = 90.0) -> tuple[int, str, str]:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for f in (self.out, self.err):
            f.seek(0)
        out, err = self.out.read(), self.err.read()
        self.out.close()
        self.err.close()
        return self.proc.returncode, out, err


@pytest.fixture(scope="module")
def runner(tmp_path_factory):
    r = RunnerProcess(tmp_path_factory.mktemp("api"))
    yield r
    r.stop()



# --------------------------------------------------------------------------- authentication and refusals

def test_token_is_stored_owner_only(runner) -> None:
    mode = (runner.state / "api_token").stat().st_mode & 0o777
    assert mode == 0o600 and len(runner.token) >= 16


@pytest.mark.parametrize("method,path,body", MUTATING, ids=[f"{m} {p}" for m, p, _ in MUTATING])
@pytest.mark.parametrize("token", [None, "wrong-token-0123456789"], ids=["no token", "wrong token"])
def test_every_mutating_route_needs_the_token(runner, method, path, body, token) -> None:
    headers = {} if token is None else {"Authorization": f"Bearer {token}"}
    kw = {"content": body} if isinstance(body, str) else {"json": body}
    resp = httpx.request(method, runner.url + path, headers=headers, timeout=5.0, **kw)
    assert resp.status_code == 401, (resp.status_code, resp.text)
    assert "token" in resp.json()["detail"]
    # and nothing changed: no mission was loaded, nothing injected
    status = httpx.get(runner.url + "/api/status").json()
    assert status["mission"]["loaded"] is False and status["fdi"]["handled_rotor"] is None


def test_a_token_that_is_not_ascii_is_refused_not_a_server_error(runner) -> None:
    resp = httpx.post(runner.url + "/api/hold", headers={"Authorization": b"Bearer \xe9\xff token"}, timeout=5.0)
    assert resp.status_code == 401 and "bearer token" in resp.json()["detail"], resp.text


@pytest.mark.parametrize("chunked", [False, True], ids=["content-length", "chunked"])
def test_a_body_over_the_limit_is_refused_before_it_is_parsed(runner, chunked) -> None:
    big = b"items:\n" + b"  - waypoint: {north_m: 1, east_m: 1, alt_m: 5}\n" * 30_000  # about 1.4 MB
    assert len(big) > 1024 * 1024
    content = iter([big[i:i + 65536] for i in range(0, len(big), 65536)]) if chunked else big
    resp = httpx.put(runner.url + "/api/mission?format=yaml", content=content, timeout=30.0,
                     headers={"Authorization": f"Bearer {runner.token}"})
    # 413, not the parser's "more than the limit of 100" items: refused unread
    assert resp.status_code == 413 and "larger than 1024 KiB" in resp.json()["detail"], resp.text
    assert httpx.get(runner.url + "/api/status", timeout=5.0).status_code == 200


def test_openapi_schema_lists_the_routes(runner) -> None:
    schema = httpx.get(runner.url + "/openapi.json").json()
    paths = schema["paths"]
    for route in ("/api/status", "/api/mission", "/api/mission/start", "/api/land", "/api/abort", "/api/hold",
                  "/api/fault/inject", "/api/fault/clear", "/api/params"):
        assert route in paths, route
    assert set(paths["/api/mission"]) == {"get", "put"}


@pytest.mark.parametrize("body,status,words", [
    ({"rotor": 0}, 400, "rotor 0 is not a rotor number"), ({"rotor": 7}, 400, "rotor"),
    ({"rotor": "three"}, 400, "rotor"), ({"rotor": True}, 400, "rotor True is not"), ({"rotor": 2.5}, 400, "rotor"),
    ({"rotor": 3, "kind": "melt"}, 400, "kind"), ({"rotor": 3, "kind": "loe"}, 400, "factor"),
    ({"rotor": 3, "kind": "loe", "factor": 1.5}, 400, "factor"), ({"rotor": 3, "kind": "loe", "factor": 0}, 400,
                                                                  "strictly between"),
    ({"rotor": 3, "kind": "loss", "factor": 0.5}, 400, "no thrust factor"),
    ({"rotor": 3, "colour": "red"}, 422, "colour"), ({}, 422, "rotor"),
])
def test_bad_fault_bodies_get_a_reason(runner, body, status, words) -> None:
    resp = httpx.post(runner.url + "/api/fault/inject", json=body, timeout=5.0,
                      headers={"Authorization": f"Bearer {runner.token}"})
    assert resp.status_code == status, resp.text
    assert words in json.dumps(resp.json()["detail"])


@pytest.mark.parametrize("text,fmt,words", [
    ("", "yaml", "empty"), ("items: [1, 2", "yaml", "uploaded mission"), ("{}", "plan", "uploaded mission"),
    (MISSION_YAML, "kml", "unknown mission format"),
    ("frame: local\nitems:\n  - takeoff: {alt_m: 4000}\n  - land: {north_m: 0, east_m: 0}\n", "yaml", "alt"),
])
def test_bad_missions_get_a_reason(runner, text, fmt, words) -> None:
    resp = httpx.put(runner.url + f"/api/mission?format={fmt}", content=text, timeout=5.0,
                     headers={"Authorization": f"Bearer {runner.token}"})
    assert resp.status_code == 400, resp.text
    assert words in resp.json()["detail"]


def test_commands_that_make_no_sense_on_the_ground_are_refused(runner) -> None:
    with runner.client() as c:
        for call in (c.land, c.abort, c.hold):
            with pytest.raises(VehicleError) as info:
                call()
            assert info.value.status == 409 and "on the ground" in str(info.value)
        with pytest.raises(VehicleError) as info:
            c.start_mission()
        assert info.value.status == 404 and "no mission" in str(info.value)
        with pytest.raises(VehicleError) as info:
            c.download_mission()
        assert info.value.status == 404


def test_params_read_and_set_all_or_nothing(runner) -> None:
    with runner.client() as c:
        ps = c.params()
        assert ps["landing.gain_h_1_s"]["unit"] == "1/s" and "range" in ps["landing.gain_h_1_s"]
        with pytest.raises(VehicleError) as info:
            c.set_params({"landing.gain_h_1_s": 2.2, "landing.final_speed_m_s": 50.0})
        assert info.value.status == 400 and "final_speed_m_s" in str(info.value)
        assert c.params()["landing.gain_h_1_s"]["value"] == ps["landing.gain_h_1_s"]["value"]
        with pytest.raises(VehicleError) as info:
            c.set_params({"airframe.mass_kg": 3.0})
        assert info.value.status == 400 and "cannot be set" in str(info.value)
        assert c.set_params({"landing.gain_h_1_s": 2.2}) == {"landing.gain_h_1_s": 2.2}
        assert c.params()["landing.gain_h_1_s"]["value"] == 2.2
        c.set_params({"landing.gain_h_1_s": ps["landing.gain_h_1_s"]["value"]})


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(body=st.one_of(st.none(), st.booleans(), st.integers(), st.text(max_size=20),
                      st.lists(st.integers(), max_size=3),
                      st.dictionaries(st.sampled_from(["rotor", "kind", "factor", "x"]),
                                      st.one_of(st.none(), st.integers(-10, 10),
                                                st.floats(allow_nan=False, allow_infinity=False),  # JSON: no inf
                                                st.text(max_size=5)), max_size=4)),
       route=st.sampled_from(["/api/fault/inject", "/api/fault/clear", "/api/params"]))
def test_random_bodies_never_crash_the_api(runner, body, route) -> None:
    """Whatever JSON arrives, the answer is a 2xx or a 4xx with a reason, never a 5xx; the API keeps serving."""
    method = "PATCH" if route == "/api/params" else "POST"
    resp = httpx.request(method, runner.url + route, json=body, timeout=5.0,
                         headers={"Authorization": f"Bearer {runner.token}"})
    assert resp.status_code < 500, (route, body, resp.status_code, resp.text)
    if resp.status_code >= 400:
        assert resp.json()["detail"]
    if route == "/api/fault/inject" and resp.status_code == 200:  # a valid fault on the ground: take it back
        httpx.post(runner.url + "/api/fault/clear", json={"rotor": None},
                   headers={"Authorization": f"Bearer {runner.token}"})


# --------------------------------------------------------------------------- flying: mission, stream, fault

def test_mission_round_trip_and_flight_with_a_fault_on_the_stream(runner) -> None:
    with runner.client() as c:
        c.set_params({"landing.gain_h_1_s": 2.0})
        c.clear_fault()
        up = c.upload_mission(MISSION_YAML, "yaml")
        assert up["items"] == 3 and up["waypoints"] == 1 and up["precision_landing"] is True
        back = c.download_mission("yaml")
        assert "takeoff" in back and "north_m: 2" in back
        c.start_mission()
        with pytest.raises(VehicleError) as info:
            c.start_mission()
        assert info.value.status == 409
        # wall-clock waits are generous: on a loaded machine the paced world runs behind the wall clock
        wait_for(lambda: c.status()["vehicle"]["pos_ned_m"][2] < -3.0 and c.status()["mission"]["state"] ==
                 "waypoint", 120, "the vehicle at 3 m on its way to the waypoint")

        stream = c.telemetry(["fdi/status", "events", "faults", "fc/vehicle_state"], rate_hz=50)
        seen: dict[str, list] = {"fdi/status": [], "events": [], "faults": [], "fc/vehicle_state": []}
        t0 = time.monotonic()
        for topic, msg in stream:  # typed messages (onboard.topics.decode)
            seen[topic].append(msg)
            if time.monotonic() - t0 > 1.5:
                break
        fdi = seen["fdi/status"]
        assert len(fdi) >= 25, len(fdi)  # about 50 Hz asked
        assert all(isinstance(s, FdiStatus) and len(s.residuals) == 7 and len(s.thresholds) == 7 for s in fdi)
        assert not any(s.detected for s in fdi)  # no false alarm while flying the mission

        ev = c.inject_fault(3, "loss")
        assert isinstance(ev, FaultEvent) and ev.rotor == 3 and ev.kind == FaultKind.LOSS
        handled = None
        texts = []
        t0 = time.monotonic()
        for topic, msg in stream:
            if topic == "events":
                texts.append(msg.text)
            if topic == "fdi/status" and msg.handled_rotor is not None:
                handled = msg
            if (handled and any("reconfigure" in t or "allocation switched" in t for t in texts)) \
                    or time.monotonic() - t0 > 30:
                break
        stream.close()
        assert handled is not None and handled.handled_rotor == 3 and handled.detected
        assert any("rotor 3: total loss injected" in t for t in texts)
        assert any("rotor 3 identified" in t for t in texts)
        s = c.status()
        assert s["fdi"]["handled_rotor"] == 3 and s["crash"] is None
        # the vehicle keeps flying on five rotors
        assert s["vehicle"]["pos_ned_m"][2] < -2.0 and s["armed"]
        c.abort()
        assert c.status()["mission"]["state"] == "aborted"


def test_telemetry_rejects_a_bad_rate(runner) -> None:
    from websockets.sync.client import connect

    with connect(runner.url.replace("http", "ws") + "/api/telemetry?rate_hz=1000") as ws:
        with pytest.raises(Exception) as info:
            ws.recv(timeout=5)
    assert "rate_hz" in str(info.value)


# --------------------------------------------------------------------------- stopping mid-flight

def test_stopping_mid_flight_lands_and_leaves_a_readable_log(tmp_path) -> None:
    r = RunnerProcess(tmp_path)
    try:
        with r.client() as c:
            c.upload_mission(MISSION_YAML, "yaml")
            c.start_mission()
            wait_for(lambda: c.status()["vehicle"]["pos_ned_m"][2] < -2.5, 120, "the vehicle above 2.5 m")
    finally:
        rc, out, err = r.stop()
    assert rc == 0, err
    report = json.loads(out.strip().splitlines()[-1])
    assert report["mission_state"] == "landed" and report["crash"] is None
    assert report["touchdown_speed_m_s"] < 1.0  # landed, not dropped
    with warnings.catch_warnings():
        warnings.simplefilter("error", IncompleteLogWarning)  # the log was closed properly
        msgs = list(read_log(report["log"], topics={"fc/vehicle_state", "events"}))
    states = [m for t, m in msgs if t == "fc/vehicle_state"]
    texts = [m.text for t, m in msgs if t == "events"]
    assert any("runner stopping" in t for t in texts)
    assert min(s.pos_ned_m[2] for s in states) < -2.5  # it flew
    assert not states[-1].armed and states[-1].on_ground  # and ended on the ground, disarmed
