"""The onboard API over real HTTP and WebSocket on 127.0.0.1, against a real `onboard run --sim` process.

One runner serves the module (it flies in real time, so the sequence is planned:
refusals first, then a mission, a fault in flight, its detection on the stream).
A second one serves reads publicly over TLS; the last test stops a third one
mid-flight and reads its log. The schemathesis run is in test_api_schema.py.
"""

from __future__ import annotations

import base64
import json
import os
import re
import socket
import ssl
import subprocess
import time
import warnings

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from apiproc import ONBOARD, RunnerProcess, self_signed_cert
from cliproc import FTGROUND, free_port, wait_for
from onboard.client import VehicleError
from onboard.log import IncompleteLogWarning, read_log
from onboard.msgs import FaultEvent, FaultKind, FdiStatus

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
#: everything that only reads, the documentation included (and a path that is not there: refused unread too)
READS = [("GET", "/api/status"), ("GET", "/api/mission"), ("GET", "/api/params"), ("GET", "/openapi.json"),
         ("GET", "/docs"), ("GET", "/redoc"), ("GET", "/docs/assets/swagger-ui-bundle.js"), ("HEAD", "/api/status"),
         ("GET", "/no/such/route")]
WRONG = "wrong-token-0123456789"


@pytest.fixture(scope="module")
def runner(tmp_path_factory):
    # --api-timeout-s 5: the half-sent requests' test waits that long, not the default 10 s
    r = RunnerProcess(tmp_path_factory.mktemp("api"), "--api-timeout-s", "5")
    yield r
    r.stop()


@pytest.fixture(scope="module")
def public_tls(tmp_path_factory):
    """A runner serving reads publicly, over TLS with a certificate made here."""
    tmp = tmp_path_factory.mktemp("api-tls")
    cert, key = self_signed_cert(tmp)
    r = RunnerProcess(tmp, "--api-public-read", "--tls-cert", str(cert), "--tls-key", str(key),
                      "--api-hostname", "Drone.Local", ca_file=cert, camera="none")
    yield r
    r.stop()


def raw_exchange(port: int, request: bytes, timeout_s: float = 10.0) -> bytes:
    """Send ``request`` as it is on a fresh connection; everything the server answers until it closes (or for
    ``timeout_s`` s of silence)."""
    with socket.create_connection(("127.0.0.1", port), timeout=timeout_s) as s:
        s.sendall(request)
        s.shutdown(socket.SHUT_WR)
        data = b""
        while chunk := s.recv(65536):
            data += chunk
    return data


def status_of(answer: bytes) -> int:
    m = re.match(rb"HTTP/1\.[01] (\d{3}) ", answer)
    assert m, answer[:200]
    return int(m.group(1))


# --------------------------------------------------------------------------- the token

def test_token_is_stored_owner_only_and_never_printed(runner) -> None:
    path = runner.state / "api_token"
    assert path.stat().st_mode & 0o777 == 0o600 and len(runner.token) >= 16
    out, err = runner.printed()
    assert runner.token not in out and runner.token not in err
    assert f"token in {path}" in out  # where it is, instead
    assert "warning" not in err  # 127.0.0.1: nothing to warn about


@pytest.mark.parametrize("method,path", READS, ids=[f"{m} {p}" for m, p in READS])
@pytest.mark.parametrize("auth", ["none", "wrong bearer", "wrong basic"])
def test_every_read_needs_the_token(runner, method, path, auth) -> None:
    headers = {"none": {}, "wrong bearer": {"Authorization": f"Bearer {WRONG}"},
               "wrong basic": {"Authorization": "Basic " + base64.b64encode(f"op:{WRONG}".encode()).decode()}}[auth]
    resp = httpx.request(method, runner.url + path, headers=headers, timeout=5.0)
    assert resp.status_code == 401, (resp.status_code, resp.text[:200])
    if method != "HEAD":
        assert "token" in resp.json()["detail"]
    # a browser is asked to log in to the documentation (HTTP Basic, the token as password), nowhere else
    basic = path in ("/docs", "/redoc", "/openapi.json") or path.startswith("/docs/")
    assert resp.headers["www-authenticate"].startswith("Basic" if basic else "Bearer")


@pytest.mark.parametrize("method,path,body", MUTATING, ids=[f"{m} {p}" for m, p, _ in MUTATING])
@pytest.mark.parametrize("token", [None, WRONG], ids=["no token", "wrong token"])
def test_every_mutating_route_needs_the_token(runner, method, path, body, token) -> None:
    headers = {} if token is None else {"Authorization": f"Bearer {token}"}
    kw = {"content": body} if isinstance(body, str) else {"json": body}
    resp = httpx.request(method, runner.url + path, headers=headers, timeout=5.0, **kw)
    assert resp.status_code == 401, (resp.status_code, resp.text)
    assert "token" in resp.json()["detail"]
    # and nothing changed: no mission was loaded, nothing injected
    status = httpx.get(runner.url + "/api/status", headers=runner.auth).json()
    assert status["mission"]["loaded"] is False and status["fdi"]["handled_rotor"] is None


def test_basic_login_opens_the_docs_only(runner) -> None:
    basic = ("operator", runner.token)
    assert httpx.get(runner.url + "/openapi.json", auth=basic, timeout=5.0).status_code == 200
    for path in ("/api/status", "/api/params"):  # no ambient browser credentials for the vehicle itself
        assert httpx.get(runner.url + path, auth=basic, timeout=5.0).status_code == 401
    assert httpx.post(runner.url + "/api/hold", auth=basic, timeout=5.0).status_code == 401


def test_a_token_that_is_not_ascii_is_refused_not_a_server_error(runner) -> None:
    for route in ("/api/hold", "/api/status"):
        resp = httpx.request("POST" if route == "/api/hold" else "GET", runner.url + route, timeout=5.0,
                             headers={"Authorization": b"Bearer \xe9\xff token"})
        assert resp.status_code == 401 and "bearer token" in resp.json()["detail"], resp.text


def test_client_reads_without_a_token_say_what_is_missing(runner) -> None:
    with runner.client(token=None) as c:
        with pytest.raises(VehicleError) as info:
            c.status()
        assert info.value.status == 401 and "token" in str(info.value)
        with pytest.raises(VehicleError) as info:
            next(c.telemetry(["events"]))
        assert info.value.status == 401 and "token" in str(info.value)


# --------------------------------------------------------------------------- the stream: token and Origin

def test_telemetry_needs_the_token_and_a_page_of_our_own(runner) -> None:
    ws_url = runner.url.replace("http", "ws", 1) + "/api/telemetry?topics=fc/vehicle_state"
    own = f"http://127.0.0.1:{runner.port}"

    def first_frame(**kw) -> tuple[str | None, dict]:
        with connect(ws_url, open_timeout=10, **kw) as ws:
            return ws.subprotocol, json.loads(ws.recv(timeout=10))

    refused = [({}, 401), ({"subprotocols": ["onboard", f"bearer.{WRONG}"]}, 401),
               ({"additional_headers": runner.auth, "origin": "http://evil.example"}, 403),
               ({"additional_headers": runner.auth, "origin": f"http://evil.example:{runner.port}"}, 403),
               ({"additional_headers": runner.auth, "origin": "null"}, 403)]
    for kw, status in refused:
        with pytest.raises(InvalidStatus) as info:
            first_frame(**kw)
        assert info.value.response.status_code == status, kw
    # the token as a header (our client), or as a subprotocol (a browser); a page of the API's own origin
    proto, frame = first_frame(additional_headers=runner.auth)
    assert proto is None and frame["topic"] == "fc/vehicle_state"
    proto, frame = first_frame(subprotocols=["onboard", f"bearer.{runner.token}"], origin=own)
    assert proto == "onboard" and frame["topic"] == "fc/vehicle_state"  # the token is not echoed back


def test_telemetry_rejects_a_bad_rate(runner) -> None:
    with connect(runner.url.replace("http", "ws", 1) + "/api/telemetry?rate_hz=1000",
                 additional_headers=runner.auth) as ws:
        with pytest.raises(Exception) as info:
            ws.recv(timeout=5)
    assert "rate_hz" in str(info.value)


# --------------------------------------------------------------------------- Host, Origin, malformed bytes

@pytest.mark.parametrize("host,ok", [
    ("evil.example", False), ("evil.example:{port}", False), ("127.0.0.1.evil.example", False), ("", False),
    ("127.0.0.1:{port}", True), ("localhost:{port}", True), ("[::1]:{port}", True), ("127.0.0.1", True),
])
def test_the_host_must_be_one_this_server_serves(runner, host, ok) -> None:
    """DNS rebinding: a page of another site whose name now points here still sends its own name as Host."""
    resp = httpx.get(runner.url + "/api/status", timeout=5.0,
                     headers={**runner.auth, "Host": host.format(port=runner.port)})
    assert resp.status_code == (200 if ok else 400), resp.text
    if not ok:
        assert "Host" in resp.json()["detail"]


def test_the_stream_checks_the_host_too(runner) -> None:
    key = base64.b64encode(os.urandom(16)).decode()
    hello = (f"GET /api/telemetry HTTP/1.1\r\nHost: evil.example:{runner.port}\r\nUpgrade: websocket\r\n"
             f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
             f"Authorization: Bearer {runner.token}\r\n\r\n").encode()
    assert status_of(raw_exchange(runner.port, hello)) == 400


def test_a_foreign_origin_is_refused_on_rest_too(runner) -> None:
    evil = httpx.post(runner.url + "/api/hold", timeout=5.0, headers={**runner.auth, "Origin": "http://evil.example"})
    assert evil.status_code == 403 and "Origin" in evil.json()["detail"]
    own = httpx.get(runner.url + "/api/status", timeout=5.0,
                    headers={**runner.auth, "Origin": f"http://127.0.0.1:{runner.port}"})
    assert own.status_code == 200


@pytest.mark.parametrize("request_bytes", [
    b"GARBAGE\r\n\r\n",
    b"GET /\xff\xfe HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n",
    b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nno colon here\r\n\r\n",
    b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: ten\r\n\r\n",
    b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1:port\r\n\r\n",
    b"GET /api/status HTTP/1.1\r\nHost: [::1\r\n\r\n",
    b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nHost: 127.0.0.2\r\n\r\n",
    b"GET /api/status HTTP/1.1\r\nHost: \xe9\xff\r\n\r\n",
    b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Basic !!!\r\n\r\n",
    b"GET /docs HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Basic \xff\xfe\r\n\r\n",
    b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer\r\n\r\n",
    b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nOrigin: \xe9\r\n\r\n",
    b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " + b"a" * 40_000 + b"\r\n\r\n",
    b"GET /api/status HTTP/1.0\r\n\r\n",
], ids=["no request line", "non-ASCII path", "header without colon", "bad content-length", "bad port",
        "bad IPv6 host", "two hosts", "non-ASCII host", "bad basic", "non-ASCII basic", "empty bearer",
        "non-ASCII origin", "40 kB header", "HTTP/1.0 without host"])
def test_malformed_requests_get_a_4xx_never_a_5xx(runner, request_bytes) -> None:
    status = status_of(raw_exchange(runner.port, request_bytes))
    assert 400 <= status < 500, status
    assert httpx.get(runner.url + "/api/status", headers=runner.auth, timeout=5.0).status_code == 200


def test_half_sent_requests_are_closed_while_others_are_answered(runner) -> None:
    """Slowloris: 20 connections stop halfway through their headers, 10 halfway through their bodies."""
    half: list[socket.socket] = []
    try:
        for i in range(30):
            s = socket.create_connection(("127.0.0.1", runner.port), timeout=30.0)
            if i < 20:
                s.sendall(b"GET /api/status HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: ")
            else:
                s.sendall(f"PUT /api/mission HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer {runner.token}"
                          "\r\nContent-Type: text/plain\r\nContent-Length: 1000\r\n\r\nframe: local\n".encode())
            half.append(s)
        with httpx.Client(headers=runner.auth, timeout=5.0) as c:  # meanwhile, the API answers everyone else
            assert all(c.get(runner.url + "/api/status").status_code == 200 for _ in range(20))
        for s in half:  # and then closes each half-sent one, saying why (the socket gives up after 30 s)
            answer = b""
            while chunk := s.recv(4096):
                answer += chunk
            assert status_of(answer) == 408 and b"did not arrive within 5 s" in answer, answer
    finally:
        for s in half:
            s.close()
    assert httpx.get(runner.url + "/api/status", headers=runner.auth, timeout=5.0).status_code == 200


# --------------------------------------------------------------------------- bodies

@pytest.mark.parametrize("chunked", [False, True], ids=["content-length", "chunked"])
def test_a_body_over_the_limit_is_refused_before_it_is_parsed(runner, chunked) -> None:
    big = b"items:\n" + b"  - waypoint: {north_m: 1, east_m: 1, alt_m: 5}\n" * 30_000  # about 1.4 MB
    assert len(big) > 1024 * 1024
    content = iter([big[i:i + 65536] for i in range(0, len(big), 65536)]) if chunked else big
    resp = httpx.put(runner.url + "/api/mission?format=yaml", content=content, timeout=30.0, headers=runner.auth)
    # 413, not the parser's "more than the limit of 100" items: refused unread
    assert resp.status_code == 413 and "larger than 1024 KiB" in resp.json()["detail"], resp.text
    assert httpx.get(runner.url + "/api/status", headers=runner.auth, timeout=5.0).status_code == 200


def test_openapi_schema_lists_the_routes_and_the_token(runner) -> None:
    schema = httpx.get(runner.url + "/openapi.json", headers=runner.auth).json()
    paths = schema["paths"]
    for route in ("/api/status", "/api/mission", "/api/mission/start", "/api/land", "/api/abort", "/api/hold",
                  "/api/fault/inject", "/api/fault/clear", "/api/params"):
        assert route in paths, route
    assert set(paths["/api/mission"]) == {"get", "put"}
    assert schema["components"]["securitySchemes"]["bearer"]["scheme"] == "bearer"
    assert all(op["security"] == [{"bearer": []}] and "401" in op["responses"]
               for ops in paths.values() for op in ops.values())
    assert "text/plain" in paths["/api/mission"]["put"]["requestBody"]["content"]  # the upload's body


def test_the_docs_load_nothing_from_outside(runner) -> None:
    basic = ("operator", runner.token)
    with httpx.Client(auth=basic, timeout=10.0) as c:
        for page in ("/docs", "/redoc"):
            resp = c.get(runner.url + page)
            # and the browser may load nothing from elsewhere, whatever the scripts ask for (ReDoc: a logo)
            assert "default-src 'self'" in resp.headers["content-security-policy"]
            html = resp.text
            assert not re.search(r"https?://", html), html  # every script, style and icon from this server
            refs = re.findall(r"""(?:src|href)=["']([^"']+)["']""", html)
            assert refs and all(ref.startswith("/") for ref in refs), refs
            for ref in refs:
                assert c.get(runner.url + ref).status_code == 200, ref
        assert '"validatorUrl": null' in c.get(runner.url + "/docs").text  # no badge from validator.swagger.io


@pytest.mark.parametrize("route,body", [
    ("/api/fault/inject", b'{"rotor": NaN}'), ("/api/fault/inject", b'{"rotor": 3, "kind": "loe", "factor": Infinity}'),
    ("/api/fault/clear", b'{"rotor": -Infinity}'), ("/api/params", b'{"landing.gain_h_1_s": NaN}'),
])
def test_nan_and_infinity_are_not_json(runner, route, body) -> None:
    resp = httpx.request("PATCH" if route == "/api/params" else "POST", runner.url + route, content=body,
                         headers={**runner.auth, "Content-Type": "application/json"}, timeout=5.0)
    assert resp.status_code == 400 and "is not a JSON number" in resp.json()["detail"], resp.text


@pytest.mark.parametrize("route,body,words", [
    ("/api/params", b"[" * 200_000, "nested too deeply"),
    ("/api/mission?format=plan", b"[" * 200_000, "nested too deeply"),
    ("/api/mission?format=yaml", b"[" * 5_000, "uploaded mission"),  # PyYAML is slow on deep nesting
])
def test_deeply_nested_bodies_are_refused(runner, route, body, words) -> None:
    resp = httpx.request("PATCH" if route == "/api/params" else "PUT", runner.url + route, content=body, timeout=30.0,
                         headers={**runner.auth, "Content-Type": "application/json"})
    assert resp.status_code == 400 and words in resp.json()["detail"], resp.text[:300]


@pytest.mark.parametrize("route,body", [
    ("/api/params", json.dumps(list(range(120_000)))),  # a 422 that used to list every element
    ("/api/params", json.dumps({"x" * 900_000: 1})),  # a 400 naming the key
    ("/api/fault/inject", json.dumps({"rotor": "x" * 900_000})),  # a 400 naming the value
    ("/api/fault/inject", json.dumps({f"k{i}": i for i in range(50_000)})),  # 50 000 unknown fields
])
def test_an_answer_never_echoes_megabytes(runner, route, body) -> None:
    assert len(body) > 500_000
    resp = httpx.request("PATCH" if route == "/api/params" else "POST", runner.url + route, content=body,
                         headers={**runner.auth, "Content-Type": "application/json"}, timeout=30.0)
    assert resp.status_code in (400, 422) and len(resp.content) < 8_000, (resp.status_code, len(resp.content))
    assert resp.json()["detail"]


@pytest.mark.parametrize("body,status,words", [
    ({"rotor": 0}, 400, "rotor 0 is not a rotor number"), ({"rotor": 7}, 400, "rotor"),
    ({"rotor": "three"}, 400, "rotor"), ({"rotor": True}, 400, "rotor True is not"), ({"rotor": 2.5}, 400, "rotor"),
    ({"rotor": 3, "kind": "melt"}, 400, "kind"), ({"rotor": 3, "kind": "loe"}, 400, "factor"),
    ({"rotor": 3, "kind": "loe", "factor": 1.5}, 400, "factor"), ({"rotor": 3, "kind": "loe", "factor": 0}, 400,
                                                                  "strictly between"),
    ({"rotor": 3, "kind": "loss", "factor": 0.5}, 400, "no thrust factor"),
    ({"rotor": 3, "colour": "red"}, 422, "colour"), ({}, 422, "rotor"), ({"rotor": "\u00b3"}, 400, "rotor"),
    ({"rotor": "\u0663"}, 400, "rotor"), ({"rotor": [3]}, 400, "rotor"), ({"rotor": {"n": 3}}, 400, "rotor"),
])
def test_bad_fault_bodies_get_a_reason(runner, body, status, words) -> None:
    resp = httpx.post(runner.url + "/api/fault/inject", json=body, timeout=5.0,
                      headers=runner.auth)
    assert resp.status_code == status, resp.text
    assert words in json.dumps(resp.json()["detail"])


@pytest.mark.parametrize("text,fmt,words", [
    ("", "yaml", "empty"), ("items: [1, 2", "yaml", "uploaded mission"), ("{}", "plan", "uploaded mission"),
    (MISSION_YAML, "kml", "unknown mission format"),
    ("frame: local\nitems:\n  - takeoff: {alt_m: 4000}\n  - land: {north_m: 0, east_m: 0}\n", "yaml", "alt"),
])
def test_bad_missions_get_a_reason(runner, text, fmt, words) -> None:
    resp = httpx.put(runner.url + f"/api/mission?format={fmt}", content=text, timeout=5.0,
                     headers=runner.auth)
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
                         headers=runner.auth)
    assert resp.status_code < 500, (route, body, resp.status_code, resp.text)
    if resp.status_code >= 400:
        assert resp.json()["detail"]
    if route == "/api/fault/inject" and resp.status_code == 200:  # a valid fault on the ground: take it back
        httpx.post(runner.url + "/api/fault/clear", json={"rotor": None},
                   headers=runner.auth)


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
            if len(seen["fdi/status"]) >= 25 or time.monotonic() - t0 > 60:  # half a second at 50 Hz, unloaded
                break
        fdi = seen["fdi/status"]
        assert len(fdi) >= 25, len(fdi)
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


# --------------------------------------------------------------------------- public reads, TLS, other addresses

def test_public_read_opens_reads_only_and_tls_serves_them(public_tls) -> None:
    r, verify = public_tls, public_tls.verify()
    with httpx.Client(verify=verify, timeout=10.0) as c:  # no token
        for path in ("/api/status", "/api/params", "/openapi.json", "/docs"):
            assert c.get(r.url + path).status_code == 200, path
        for method, path, body in MUTATING:
            kw = {"content": body} if isinstance(body, str) else {"json": body}
            assert c.request(method, r.url + path, **kw).status_code == 401, path
        assert c.post(r.url + "/api/hold", headers=r.auth).status_code == 409  # with it: on the ground
    ctx = ssl.create_default_context(cafile=str(r.ca_file))
    with connect(r.url.replace("https", "wss", 1) + "/api/telemetry?topics=fc/vehicle_state", ssl=ctx) as ws:
        assert json.loads(ws.recv(timeout=10))["topic"] == "fc/vehicle_state"
    with r.client(token=None) as c:  # the operator's client: reads over TLS; changes say what is missing
        assert c.status()["simulated"] is True
        assert next(c.telemetry(["fc/vehicle_state"], open_timeout_s=10))[0] == "fc/vehicle_state"
        with pytest.raises(VehicleError) as info:
            c.land()
        assert "no API token" in str(info.value)
    with httpx.Client(verify=verify, timeout=10.0) as c:  # a name given with --api-hostname, as Host and Origin
        assert c.get(r.url + "/api/status", headers={"Host": f"drone.local:{r.port}",
                                                     "Origin": "https://drone.local"}).status_code == 200
        assert c.get(r.url + "/api/status", headers={"Host": "other.local"}).status_code == 400
    with pytest.raises(httpx.TransportError):  # plain HTTP is not served on a TLS port
        httpx.get(r.url.replace("https", "http", 1) + "/api/status", timeout=10.0)
    with pytest.raises(httpx.TransportError):  # and a client that does not trust the certificate stops
        httpx.get(r.url + "/api/status", timeout=10.0)


def test_ftground_reads_a_tls_vehicle_with_ssl_cert_file(public_tls, tmp_path) -> None:
    env = dict(os.environ, SSL_CERT_FILE=str(public_tls.ca_file), ONBOARD_STATE_DIR=str(tmp_path), COLUMNS="200")
    done = subprocess.run([FTGROUND, "status", "--vehicle", public_tls.url, "--json"], capture_output=True, text=True,
                          env=env, timeout=120)
    assert done.returncode == 0 and json.loads(done.stdout.splitlines()[-1])["simulated"] is True, done.stderr


@pytest.mark.parametrize("args,says", [
    (["--tls-cert", "cert.pem"], "--tls-cert and --tls-key go together"),
    (["--tls-cert", "cert.pem", "--tls-key", "cert.pem"], "--tls-cert cert.pem / --tls-key cert.pem"),
    (["--api-timeout-s", "0"], "--api-timeout-s must be in"),
    (["--api-hostname", "evil.example:80"], "is not a host name"),
])
def test_bad_tls_and_timeout_options_are_one_line(tmp_path, args, says) -> None:
    (tmp_path / "cert.pem").write_text("not a certificate\n")
    done = subprocess.run([ONBOARD, "run", "--sim", "--api", "127.0.0.1:0", "--state-dir", str(tmp_path), *args],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    lines = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2 and len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], \
        done.stderr


def test_serving_beyond_loopback_warns_and_says_how_to_protect_it(tmp_path) -> None:
    done = subprocess.run([ONBOARD, "run", "--sim", "--camera", "none", "--api", f"0.0.0.0:{free_port()}",
                           "--state-dir", str(tmp_path / "state"), "--log", str(tmp_path / "f.mcap"),
                           "--duration-s", "0.5"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    warning = next(line for line in done.stderr.splitlines() if line.startswith("warning:"))
    assert "reachable from other machines" in warning and "--tls-cert" in warning and "clear text" in warning
    token = (tmp_path / "state" / "api_token").read_text().strip()
    assert token not in done.stdout and token not in done.stderr


# --------------------------------------------------------------------------- stopping mid-flight

@pytest.mark.slow  # over 15 s; the default run keeps a faster flight of the same path (README: -m slow)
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
