"""`ftground status | mission upload/download/start | land | abort | hold | fault | watch` against a real runner.

One simulated real-time runner (`onboard run --sim --api ...`) serves the whole module: it flies at wall-clock
speed, so the tests run in file order as one flight (upload, start, fault, clear, land, abort, hold) and the last
one kills the runner to see `watch` report the lost link. The refusals that need no vehicle come first.

The one-shot commands run in this process (Typer's runner: the same code, stdout and stderr apart), because a
`ftground` process spends seconds importing every command group; `watch` runs as real processes, which is
where signals, the live screen and a link that drops matter.
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import pytest
from typer.testing import CliRunner

from ftground.cli import vehicle as vcli
from ftground.cli.main import app
from onboard.client import VehicleClient, VehicleError, decode_frame, read_token
from onboard import mission as mm
from onboard.msgs import (AllocationStatus, Event, FaultEvent, FaultKind, FdiStatus, FlightMode, LandingPhase,
                          LandingStatus, VehicleState, to_dict)
from onboard.topics import TopicError, decode
from cliproc import FTGROUND, free_port, last_json, one_error_line

ONBOARD = str(Path(sys.executable).parent / "onboard")
HOME = mm.Home(47.397742, 8.545594, 488.0)
HYPOTHESES = ["nominal"] + [f"rotor {n}" for n in range(1, 7)]



def wait_for(what: str, cond: Callable[[], object], timeout_s: float, every_s: float = 0.1):
    """Poll ``cond`` until it returns something truthy; fail naming ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = cond()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"{what}: not within {timeout_s:g} s")
        time.sleep(every_s)


def altitude_m(st: dict) -> float:
    return -st["vehicle"]["pos_ned_m"][2]


def hover_mission() -> mm.Mission:
    """Take off to 6 m, fly 3 m north and hold there a long time (the tests land or abort it), land on the pad."""
    return mm.Mission((
        mm.MissionItem.takeoff(6.0),
        mm.MissionItem.waypoint(mm.LocalPosition(3.0, 0.0), 6.0, speed_m_s=2.0, acceptance_radius_m=0.5, hold_s=300.0),
        mm.MissionItem.land(mm.LocalPosition(0.0, 0.0), precision=True),
    ), home=HOME, frame="local")


def same_plan(a: mm.Mission, b: mm.Mission) -> None:
    pa, pb = a.to_local(), b.to_local()
    assert pa.takeoff_alt_m == pytest.approx(pb.takeoff_alt_m, abs=1e-3)
    assert pa.precision_landing == pb.precision_landing
    assert pa.land_ne_m == pytest.approx(pb.land_ne_m, abs=1e-3)
    assert len(pa.waypoints) == len(pb.waypoints)
    for wa, wb in zip(pa.waypoints, pb.waypoints):
        assert tuple(wa) == pytest.approx(tuple(wb), abs=1e-3)


@dataclass
class Runner:
    url: str
    token: str
    state_dir: Path
    proc: subprocess.Popen
    log: Path

    def client(self) -> VehicleClient:
        return VehicleClient(self.url, self.token)

    def status(self) -> dict:
        with VehicleClient(self.url, self.token) as c:  # reads need the token too (API.md)
            return c.status()


@pytest.fixture(scope="module")
def runner(tmp_path_factory) -> Runner:
    """`onboard run --sim` on a free port; the CLI processes find its token through $ONBOARD_STATE_DIR."""
    tmp = tmp_path_factory.mktemp("runner")
    state = tmp / "state"
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    log = tmp / "runner.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen([ONBOARD, "run", "--sim", "--api", f"127.0.0.1:{port}", "--state-dir", str(state)],
                                stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)

    def up() -> bool:
        if proc.poll() is not None:
            pytest.fail(f"onboard run exited with {proc.returncode}:\n{log.read_text()[-3000:]}")
        try:
            with VehicleClient(url, read_token(state / "api_token"), timeout_s=1.0) as c:
                c.status()
            return True
        except VehicleError:
            return False

    mp = pytest.MonkeyPatch()
    try:
        wait_for("the runner answering /api/status", up, timeout_s=90, every_s=0.2)
        token = (state / "api_token").read_text().strip()
        assert (state / "api_token").stat().st_mode & 0o077 == 0, "the token file must be owner-only (API.md)"
        mp.setenv("ONBOARD_STATE_DIR", str(state))
        yield Runner(url, token, state, proc, log)
    finally:
        mp.undo()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()


def invoke(*args: str) -> subprocess.CompletedProcess:
    """`ftground ARGS` in this process (the CLI's start-up costs seconds a process; see the real ones below)."""
    res = CliRunner().invoke(app, list(args), env={"COLUMNS": "200", "NO_COLOR": "1", "TERM": "dumb"})
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return subprocess.CompletedProcess(["ftground", *args], res.exit_code, res.stdout, res.stderr)


def cli(r: Runner, *args: str) -> subprocess.CompletedProcess:
    return invoke(*args, "--vehicle", r.url)


def start_watch(r: Runner, *args: str, wait: bool = True) -> subprocess.Popen:
    """`ftground watch` in the background, returned (with ``wait``) once it says it is watching on stderr."""
    env = dict(os.environ, COLUMNS="200", NO_COLOR="1", TERM="dumb")
    p = subprocess.Popen([FTGROUND, "watch", "--vehicle", r.url, *args], env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    if wait:
        first = p.stderr.readline()
        assert first.startswith("watching "), first + p.stderr.read()
    return p



def residual_rows(text: str) -> dict[str, float]:
    """Hypothesis -> residual (rad/s) from the residual table that `watch` printed last."""
    rows = {}
    for line in text.splitlines():
        m = re.match(r"^\W*(nominal|rotor [1-6])\W+([0-9.]+)\s", line)
        if m:
            rows[m.group(1)] = float(m.group(2))
    return rows


# --------------------------------------------------------------------------- refused here, before any call

DEAD_URL = f"http://127.0.0.1:{free_port()}"  # nothing listens: a call that went out would fail differently


@pytest.mark.parametrize("args, says", [
    (["fault", "inject", "--rotor", "0"], "--rotor 0 is not a rotor number 1..6"),
    (["fault", "inject", "--rotor", "7"], "--rotor 7 is not a rotor number 1..6"),
    (["fault", "clear", "--rotor", "7"], "--rotor 7 is not a rotor number 1..6"),
    (["fault", "clear", "--rotor", "three"], "--rotor three is not a rotor number 1..6"),
    (["fault", "inject"], "--rotor is required"),
    (["fault", "inject", "--rotor", "2", "--kind", "loe"], "--kind loe: a loss of effectiveness (kind loe) needs a thrust factor"),
    (["fault", "inject", "--rotor", "2", "--kind", "loe", "--factor", "1.5"], "got 1.5"),
    (["fault", "inject", "--rotor", "2", "--factor", "0.5"], "takes no thrust factor"),
    (["fault", "inject", "--rotor", "2", "--kind", "half"], "fault kind 'half' is not one of loss, loe"),
    (["fault", "inject", "--rotor", "2", "--kind", "loe", "--factor", "0"], "strictly between 0 and 1"),
    (["mission", "download", "--format", "kml"], "--format 'kml' is not one of plan, wpl, yaml"),
    (["mission", "download", "--format", "yaml", "--out", "m.plan"], "does not match --out"),
    (["watch", "--rate-hz", "500"], "--rate-hz 500 is outside 1..100 Hz"),
])
def test_bad_input_is_refused_before_any_call(args, says, tmp_path):
    token = ["--token", "x"] if args[0] == "fault" else []  # the reading ones use the stored token
    res = CliRunner().invoke(app, [*args, "--vehicle", DEAD_URL, *token])
    assert res.exit_code == 2, res.output
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], res.stderr
    assert "cannot reach" not in res.stderr


def test_a_mission_file_that_does_not_parse_is_refused_before_any_call(tmp_path):
    bad = tmp_path / "bad.plan"
    bad.write_text('{"fileType": "Plan", "mission": {"items": "no"}}')
    res = CliRunner().invoke(app, ["mission", "upload", str(bad), "--vehicle", DEAD_URL, "--token", "x"])
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith("error: ") and str(bad) in res.stderr and "cannot reach" not in res.stderr


def test_unreachable_vehicle_and_bad_url_give_one_line():
    status = invoke("status", "--vehicle", DEAD_URL)
    watch = invoke("watch", "--duration-s", "1", "--vehicle", DEAD_URL)
    land = invoke("land", "--vehicle", DEAD_URL, "--token", "x")
    bad_url = invoke("status", "--vehicle", "127.0.0.1:8765")
    for proc in (status, watch, land):
        assert proc.returncode == 1
        line = one_error_line(proc)
        assert DEAD_URL.split("//")[1] in line and ("cannot reach" in line or "cannot open" in line), line
    assert bad_url.returncode == 1
    assert "must look like http://HOST:PORT" in one_error_line(bad_url)


# --------------------------------------------------------------------------- the watch view (pure)

def test_watch_view_shows_every_hypothesis_and_the_failure():
    """The screen from typed messages, as the client's stream yields them (decoded from the API's JSON)."""
    from rich.console import Console

    fdi = FdiStatus(3.0, True, 3, 3, (0.9, 0.7, 0.8, 0.02, 0.6, 0.75, 0.65), (0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    latest = {"fdi/status": fdi,
              "landing/status": decode("landing/status", {"t_s": 3.0, "phase": "descend",
                                                          "pad_pos_ned_m": [0.4, -0.3, 4.0],
                                                          "horizontal_error_m": 0.5, "retries": 1}),
              "fc/vehicle_state": VehicleState(3.0, (1.0, 2.0, -4.5), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
                                               (0.0, 0.0, 0.0), True, FlightMode.VELOCITY, False),
              "fc/allocation_status": AllocationStatus(3.0, 3, 6, math.radians(20), (0.0,) * 4, (0.0,) * 4,
                                                       (False, False, False, False, True, False)),
              "faults": FaultEvent(2.5, 3, FaultKind.LOSS, 0.0)}
    history = [(0.01,) * 7, fdi.residuals]
    console = Console(width=200, record=True, color_system=None)
    console.print(vcli.watch_view(latest, history, [Event(2.9, "fdi", "rotor 3 identified")]))
    text = console.export_text()
    rows = residual_rows(text)
    assert rows == dict(zip(HYPOTHESES, [0.9, 0.7, 0.8, 0.02, 0.6, 0.75, 0.65]))
    rotor3 = next(line for line in text.splitlines() if "rotor 3 " in line and "0.0200" in line)
    assert "detected + handled" in rotor3
    nominal = next(line for line in text.splitlines() if line.lstrip("│┃ ").startswith("nominal"))
    assert "0.3000" in nominal and "|" in nominal  # the detection threshold, marked on the bar
    assert "failure: detected rotor 3, handled rotor 3" in text
    assert "rotor 6 tilted 20.0 deg" in text
    assert "phase descend" in text and "N +0.40 E -0.30 D +4.00 m" in text and "0.50 m horizontally" in text
    assert "altitude 4.50 m" in text and "mode velocity, armed" in text and "rotor 3 identified" in text
    assert "saturated rotors 5" in text and "last injected: fault injected: rotor 3 lost at t = 2.50 s" in text
    # The bars share one scale (0.9 rad/s here): nominal fills its bar but for the threshold mark at 0.3/0.9.
    bar = {name: re.search(r"[█·|]{20}", line).group() for name, line in (("nominal", nominal), ("rotor 3", rotor3))}
    assert bar["nominal"] == "█" * 7 + "|" + "█" * 12
    assert bar["rotor 3"] == "·" * 20  # 0.02 of 0.9 rad/s: less than half a cell of 20
    assert nominal.rstrip().endswith("▁█") and rotor3.split("·" * 20)[1].split()[0] == "▁▁"  # the sparklines


def test_watch_view_before_any_message_and_with_missing_values():
    from rich.console import Console

    console = Console(width=160, record=True, color_system=None)
    console.print(vcli.watch_view({}))
    assert "waiting for fdi/status" in console.export_text()
    console.print(vcli.watch_view({"fdi/status": FdiStatus(1.0, True, None, None, (float("nan"),) + (1.0,) * 6,
                                                           (0.3,) + (0.0,) * 6)}))
    text = console.export_text()
    assert "rotor not yet identified" in text and "nan" not in text.lower()


def test_watch_summary_is_the_json_of_before():
    """The summary's JSON from typed messages: the values the dicts of the stream gave (enums by value)."""
    latest = {"fdi/status": FdiStatus(4.0, True, 2, None, (0.5,) * 7, (0.2,) + (0.0,) * 6),
              "landing/status": LandingStatus(4.1, LandingPhase.ALIGN, (0.1, 0.2, 3.0), 0.22)}
    got = vcli.watch_summary(latest, {"fdi/status": 3}, 1.23456, "http://v", "duration")
    assert got == {"vehicle": "http://v", "watched_s": 1.235, "stopped": "duration", "messages": {"fdi/status": 3},
                   "t_s": 4.0, "fdi": vcli.fdi_rows(latest["fdi/status"]), "detected": True, "detected_rotor": 2,
                   "handled_rotor": None, "landing_phase": "align", "pad_pos_ned_m": [0.1, 0.2, 3.0],
                   "horizontal_error_m": 0.22}
    assert got["fdi"][0] == {"hypothesis": "nominal", "residual_rad_s": 0.5, "threshold_rad_s": 0.2}
    assert vcli.watch_summary({}, {}, 0.0, "http://v", "lost")["landing_phase"] is None


def test_status_lines_decode_the_landing_and_fdi_parts():
    st = {"t_s": 1.0, "vehicle": {"pos_ned_m": [0.0, 0.0, -2.0], "vel_ned_m_s": [0.0, 0.0, 0.0]},
          "landing": to_dict(LandingStatus(1.0, LandingPhase.DESCEND, None, None, 2)),
          "fdi": to_dict(FdiStatus(1.0, True, 4, 4, (0.1,) * 7, (0.2,) + (0.0,) * 6))}
    lines = vcli.status_lines(st)
    assert "landing: phase descend, pad not seen, 2 retries" in lines
    assert "failure: detected rotor 4, handled rotor 4" in lines
    bad = vcli.status_lines(dict(st, fdi={"t_s": 1.0}))
    assert any(line.startswith("failure: unreadable fdi/status") for line in bad), bad
    assert "failure: no FDI status" in vcli.status_lines(dict(st, fdi=None))
    assert not any("LINK LOST" in line for line in lines)
    lost = vcli.status_lines(dict(st, link_state={"state": "lost", "age_s": 4.25}))
    assert "LINK LOST: no telemetry from the flight computer for 4.2 s; commands are refused" in lost[1], lost
    port = vcli.status_lines(dict(st, link_state={"state": "lost", "age_s": 2.0, "transport_error": "EIO"}))
    assert "for 2.0 s (its port: EIO; reopening it); commands" in port[1], port
    back = vcli.status_lines(dict(st, link_state={"state": "up", "outages": 2, "last_outage_s": 3.04}))
    assert back[1] == "link up again: 2 outage(s), the last 3.0 s long; nothing was resumed", back


# --------------------------------------------------------------------------- the client's stream (typed)

def test_decode_frame_gives_the_typed_message_or_says_why_not():
    fdi = FdiStatus(2.0, False, None, None, (0.01,) * 7, (0.2,) + (0.0,) * 6)
    assert decode_frame(json.dumps({"topic": "fdi/status", "msg": to_dict(fdi)})) == ("fdi/status", fdi)
    with pytest.raises(TopicError):
        decode_frame('{"topic": "some/new_topic", "msg": {}}')
    for text in ("not json", "[1, 2]", '{"topic": "fdi/status"}', '{"topic": 3, "msg": {}}',
                 '{"topic": "fdi/status", "msg": {"t_s": 1.0}}', '{"topic": "faults", "msg": [1]}',
                 '{"topic": "fdi/status", "msg": {"t_s": 1.0, "detected": false, "detected_rotor": null, '
                 '"handled_rotor": null, "residuals": [1, 2], "thresholds": [1, 2]}}'):
        with pytest.raises(ValueError) as info:
            decode_frame(text)
        assert not isinstance(info.value, TopicError), text


def test_the_stream_yields_typed_messages_and_skips_what_does_not_decode():
    """A stream server sending good frames among broken ones: the client yields the good ones, typed, counts
    the others and goes on to the end of the stream."""
    import threading

    from websockets.sync.server import serve

    fdi = FdiStatus(2.0, True, 3, None, (0.4,) * 7, (0.2,) + (0.0,) * 6)
    ev = Event(2.1, "fdi", "rotor 3 identified")
    frames = [json.dumps({"topic": "fdi/status", "msg": to_dict(fdi)}), "not json",
              json.dumps({"topic": "fdi/status", "msg": {"t_s": 1.0}}),
              json.dumps({"topic": "some/new_topic", "msg": {"t_s": 1.0}}),
              json.dumps({"topic": "events", "msg": to_dict(ev)})]
    paths = []

    def handler(ws):
        paths.append(ws.request.path)
        for f in frames:
            ws.send(f)

    port = free_port()
    with serve(handler, "127.0.0.1", port) as server:
        threading.Thread(target=server.serve_forever, daemon=True).start()
        with VehicleClient(f"http://127.0.0.1:{port}") as c:
            got = list(c.telemetry(["fdi/status", "events"], rate_hz=10, idle_timeout_s=5.0))
            assert got == [("fdi/status", fdi), ("events", ev)]
            assert isinstance(got[0][1], FdiStatus) and c.bad_frames == 2 and c.unknown_frames == 1
        server.shutdown()
    assert paths == ["/api/telemetry?topics=fdi%2Fstatus%2Cevents&rate_hz=10"]


# --------------------------------------------------------------------------- against the runner, in flight order

def test_status_human_and_json(runner):
    js, human = cli(runner, "status", "--json"), cli(runner, "status")
    assert js.returncode == 0 and human.returncode == 0, js.stderr + human.stderr
    st = last_json(js)
    assert st["simulated"] is True and st["faults_allowed"] is True
    assert st["mission"]["loaded"] is False and st["mission"]["state"] == "idle"
    assert isinstance(st["t_s"], float) and len(st["vehicle"]["pos_ned_m"]) == 3
    assert altitude_m(st) == pytest.approx(0.0, abs=0.3)
    out = human.stdout
    assert f"vehicle {runner.url}" in out and "simulated vehicle" in out and "mission: none loaded" in out
    assert re.search(r"altitude -?0\.\d\d m", out) and "failure:" in out and "landing:" in out
    contract = {"t_s", "simulated", "faults_allowed", "link", "vehicle", "mode", "armed", "mission", "landing", "fdi",
                "pad_truth", "report"}
    assert contract <= set(st), f"API.md's status keys missing: {sorted(contract - set(st))}"


def test_wrong_token_is_a_one_line_401_and_changes_nothing(runner):
    proc = cli(runner, "fault", "inject", "--rotor", "3", "--token", "not-the-token")
    assert proc.returncode == 1
    assert "401" in one_error_line(proc)
    assert runner.status()["fdi"] is None or runner.status()["fdi"]["detected"] is False


def test_mission_upload_download_round_trip(runner, tmp_path):
    original = hover_mission()
    yaml_file = tmp_path / "hover.yaml"
    mm.save_mission(original, yaml_file)
    up = cli(runner, "mission", "upload", str(yaml_file), "--json")
    assert up.returncode == 0, up.stderr
    answer = last_json(up)
    assert answer["items"] == 3 and answer["waypoints"] == 1 and answer["precision_landing"] is True
    st = runner.status()
    assert st["mission"]["loaded"] is True and st["mission"]["items"] == 3

    plan_file = tmp_path / "back.plan"
    down = cli(runner, "mission", "download", "--out", str(plan_file), "--json")  # the format from .plan
    assert down.returncode == 0, down.stderr
    assert last_json(down) == {"format": "plan", "out": str(plan_file), "items": 3}
    same_plan(mm.load_mission(plan_file), original)

    # The .plan goes back up (the vehicle sniffs nothing: --format comes from the name) and comes down as YAML.
    up2 = cli(runner, "mission", "upload", str(plan_file))
    assert up2.returncode == 0, up2.stderr
    assert f"uploaded {plan_file}" in up2.stdout and "3 items, 1 waypoints, precision landing" in up2.stdout
    down2 = cli(runner, "mission", "download", "--json")
    assert down2.returncode == 0, down2.stderr
    got = last_json(down2)
    assert got["format"] == "yaml" and got["out"] is None
    same_plan(mm.parse_mission(got["text"], "yaml"), original)
    assert len(answer.get("summary", ())) == 3, f"API.md: PUT /api/mission answers a summary, got {answer}"


def test_start_flies_and_a_second_start_is_refused(runner):
    assert runner.status()["mission"]["loaded"], "needs the mission of test_mission_upload_download_round_trip"
    proc = cli(runner, "mission", "start")
    assert proc.returncode == 0, proc.stderr
    assert "mission started" in proc.stdout
    st = wait_for("mission state takeoff/waypoint and 1 m of altitude",
                  lambda: (s := runner.status())["mission"]["state"] in ("takeoff", "waypoint")
                  and altitude_m(s) > 1.0 and s, timeout_s=15)
    assert st["armed"] is True
    again = cli(runner, "mission", "start")
    assert again.returncode == 1
    assert "409" in one_error_line(again)


def test_fault_on_rotor_3_is_detected_and_handled(runner):
    wait_for("3 m of altitude", lambda: altitude_m(runner.status()) > 3.0, timeout_s=20)
    proc = cli(runner, "fault", "inject", "--rotor", "3", "--json")
    assert proc.returncode == 0, proc.stderr
    ev = last_json(proc)
    assert ev["rotor"] == 3 and ev["kind"] == "loss" and ev["cleared"] is False
    watch = start_watch(runner, "--duration-s", "2", "--json", wait=False)
    fdi = wait_for("fdi detected and handled rotor 3",
                   lambda: (f := runner.status()["fdi"]) and f["detected_rotor"] == 3 and f["handled_rotor"] == 3
                   and f, timeout_s=15)
    # Vehicle time, an upper bound of the detection delay that a loaded test machine does not stretch.
    assert fdi["detected"] is True and fdi["t_s"] - ev["t_s"] < 3.0, (fdi["t_s"], ev["t_s"])
    out, err = watch.communicate(timeout=30)
    assert watch.returncode == 0, err
    summary = last_json(subprocess.CompletedProcess([], 0, out, err))
    assert summary["stopped"] == "duration" and summary["watched_s"] >= 1.5
    assert summary["messages"]["fdi/status"] >= 10  # 20 Hz asked for 2 s; a loaded machine may lose some
    assert [r["hypothesis"] for r in summary["fdi"]] == HYPOTHESES
    assert summary["handled_rotor"] == 3 and summary["detected_rotor"] == 3
    assert set(residual_rows(out)) == set(HYPOTHESES)
    assert "failure: detected rotor 3, handled rotor 3" in out
    # The failed rotor's hypothesis explains the data best.
    res = {r["hypothesis"]: r["residual_rad_s"] for r in summary["fdi"]}
    assert res["rotor 3"] == min(res[h] for h in HYPOTHESES[1:])


def test_fault_clear(runner):
    one = cli(runner, "fault", "clear", "--rotor", "3", "--json")
    every = cli(runner, "fault", "clear")
    assert one.returncode == 0 and every.returncode == 0, one.stderr + every.stderr
    ev = last_json(one)
    assert ev["cleared"] is True and ev["rotor"] == 3
    assert "fault cleared: all rotors" in every.stdout


def test_land_then_abort_then_hold(runner):
    before = runner.status()
    assert altitude_m(before) > 2.0, "still in the air after the fault"
    land = cli(runner, "land", "--json")
    assert land.returncode == 0, land.stderr
    last_json(land)
    wait_for("a landing in progress",
             lambda: (s := runner.status())["mission"]["state"] == "landing"
             or (s["landing"] or {}).get("phase") not in (None, "idle"), timeout_s=3)
    abort = cli(runner, "abort")
    assert abort.returncode == 0, abort.stderr
    assert "abort: accepted" in abort.stdout
    at_abort = altitude_m(runner.status())
    st = wait_for("the abort: mission aborted/holding",
                  lambda: (s := runner.status())["mission"]["state"] in ("aborted", "holding") and s, timeout_s=3)
    assert st["armed"] is True
    # wall-clock wait, generous: a loaded machine runs the paced world behind the wall clock
    wait_for("a climb after the abort", lambda: altitude_m(runner.status()) > at_abort + 0.3, timeout_s=30)
    hold = cli(runner, "hold")
    assert hold.returncode == 0, hold.stderr
    assert "hold: accepted" in hold.stdout


def test_watch_stops_cleanly_on_ctrl_c(runner):
    # the stream opens with the latest message of every topic (API.md): with an FDI status on the bus, the
    # first burst that makes watch say "watching" carries the residuals
    wait_for("an FDI status on the runner's bus", lambda: runner.status()["fdi"] is not None, timeout_s=15)
    watch = start_watch(runner)
    watch.send_signal(signal.SIGINT)
    out, err = watch.communicate(timeout=15)
    assert watch.returncode == 0, err
    assert "Traceback" not in err and "watch stopped (Ctrl-C)" in err
    assert set(residual_rows(out)) == set(HYPOTHESES)


def test_watch_says_when_the_link_is_lost(runner):
    """Last: kills the runner."""
    watch = start_watch(runner, "--timeout-s", "2")  # once it said "watching": telemetry flows
    runner.proc.kill()
    runner.proc.wait()
    killed = time.monotonic()
    out, err = watch.communicate(timeout=15)
    assert watch.returncode == 1
    line = one_error_line(subprocess.CompletedProcess([], 1, out, err))
    assert "link to the vehicle lost" in line
    assert time.monotonic() - killed < 5.0
