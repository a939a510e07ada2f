"""The runner reconnects (issue 14, item 1): `onboard run` over MAVLink (`onboard sitl`) and UART (`onboard fc-sim`)
with its flight computer killed and restarted on the same port or device, stopped and continued in flight, or
its serial adapter pulled out and plugged in again; and SIGTERM in each link state ends it with its log finalised.

What the runner does and does not do after a recovery (onboard/rt.py, API.md "link_state"): it says "link
recovered after X s", takes commands again and flies nothing on its own; a flight it was flying when the link
went is left to the flight computer's failsafe (mission state ``holding``) until the operator commands it.
The links' own part (the port reopened, MAVSDK's close) is in tests/test_reconnect_links.py; the times are
scripts/bench_reliability.py's.
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cliproc import wait_for  # noqa: E402
from test_link_loss import FarEnd, RunnerProcess, check_log, events  # noqa: E402

#: take off to 3 m and hold a point for a minute (long enough to lose the link on the way), then land
HOVER_YAML = """frame: local
items:
  - takeoff: {alt_m: 3}
  - waypoint: {north_m: 1, east_m: 0, alt_m: 3, speed_m_s: 1.0, acceptance_m: 0.5, hold_s: 60}
  - land: {north_m: 1, east_m: 0}
"""

pytestmark = pytest.mark.slow  # each starts a flight computer (twice) and a runner: 40-120 s on a loaded machine


def _flying(runner: RunnerProcess, states: tuple[str, ...], timeout_s: float = 90.0) -> dict:
    def up():
        s = runner.status()
        assert s["mission"]["state"] not in ("crashed", "aborted"), s["mission"]
        return (s["mission"]["state"] in states and s["armed"] and -s["vehicle"]["pos_ned_m"][2] > 1.0) and s
    return wait_for(up, timeout_s, f"the vehicle flying (mission {' or '.join(states)})")


@pytest.mark.parametrize("kind", ["mavlink", "uart"])
def test_the_runner_reconnects_to_a_restarted_flight_computer(tmp_path, kind):
    fc = FarEnd(kind)
    runner = RunnerProcess(fc.link, tmp_path)
    try:
        runner.wait_link(lambda ls: ls["state"] == "up", 90.0, "telemetry from the flight computer")
        fc.kill()
        runner.wait_link(lambda ls: ls["state"] == "lost", 20.0, "the link lost")
        assert runner.post("/api/mission/start").status_code == 503

        fc.start()  # a new flight computer on the same port / device
        st = runner.wait_link(lambda ls: ls["state"] == "up", 60.0, "the link recovered")
        ls = st["link_state"]
        assert ls["outages"] == 1 and ls["last_outage_s"] >= 1.0 and ls["transport_error"] is None, ls
        assert not st["armed"] and st["vehicle"]["on_ground"], st  # a new vehicle, which nobody re-armed

        # commands are taken again, and reach the new flight computer: it takes off
        with runner.client() as c:
            assert c.upload_mission(HOVER_YAML, "yaml")["items"] == 3
            assert c.start_mission() == {"ok": True}
        _flying(runner, ("takeoff", "waypoint"))
        rc = runner.signal(signal.SIGTERM)  # link up, flying: hold and land commanded, then the exit
    finally:
        runner.close()
        fc.close()
    assert rc == 0, runner.text()
    assert runner.report()["log"] == str(runner.log)
    texts = events(check_log(runner.log), "link")
    assert any(t.startswith("link to the flight computer lost") for t in texts), texts
    recovered = [t for t in texts if t.startswith("link recovered after ")]
    assert len(recovered) == 1 and "disarmed, on the ground" in recovered[0], texts
    assert any("runner stopping: hold, then land" in t for t in events(check_log(runner.log), "mode"))


@pytest.mark.parametrize("kind", ["mavlink", "uart"])
def test_a_flight_cut_by_an_outage_is_left_to_the_flight_computer_until_the_operator_commands(tmp_path, kind):
    """The flight computer stopped (SIGSTOP) and continued in flight: the vehicle comes back in the air. The runner
    interrupted its mission when the link went and resumes nothing: the mission is ``holding``, the flight
    computer flies its failsafe (`onboard sitl`: hold, then land after COM_FAIL_ACT_T; `fc-sim`: hold until a
    command), and the operator's landing is taken."""
    fc = FarEnd(kind)
    runner = RunnerProcess(fc.link, tmp_path)
    try:
        runner.wait_link(lambda ls: ls["state"] == "up", 90.0, "telemetry from the flight computer")
        with runner.client() as c:
            c.upload_mission(HOVER_YAML, "yaml")
            c.start_mission()
        _flying(runner, ("waypoint",))
        os.kill(fc.proc.proc.pid, signal.SIGSTOP)
        try:
            lost = runner.wait_link(lambda ls: ls["state"] == "lost", 20.0, "the link lost")
        finally:
            os.kill(fc.proc.proc.pid, signal.SIGCONT)
        assert lost["mission"]["state"] == "holding", lost["mission"]
        back = runner.wait_link(lambda ls: ls["state"] == "up", 30.0, "the link recovered")
        assert back["link_state"]["outages"] == 1 and back["mission"]["state"] == "holding", back
        assert back["armed"] and not back["vehicle"]["on_ground"], back  # still flying: the FC's failsafe

        resp = runner.post("/api/land")
        # onboard sitl may have landed on its own meanwhile (COM_FAIL_ACT_T, 5 s): then it is on the ground
        assert resp.status_code == 200 or (kind == "mavlink" and resp.status_code == 409
                                           and "on the ground" in resp.json()["detail"]), resp.text
        wait_for(lambda: (s := runner.status())["mission"]["state"] == "landed" and not s["armed"], 60.0,
                 "the landing")
        rc = runner.signal(signal.SIGTERM)
    finally:
        runner.close()
        fc.close()
    assert rc == 0, runner.text()
    msgs = check_log(runner.log)
    assert any(t.startswith("mission interrupted (waypoint) by the link loss") for t in events(msgs, "mode"))
    assert any(t.startswith("link recovered after ") and "in the air" in t for t in events(msgs, "link"))


def test_the_uart_runner_reopens_its_port_and_exits_on_sigterm_while_reopening(tmp_path):
    """The serial adapter pulled out (its /dev name gone) and plugged in again, with `fc-sim` restarted on it; then
    pulled out again, and SIGTERM while the runner is reopening the port ("reconnecting")."""
    device = tmp_path / "ttyFC"
    fc = FarEnd("uart", device=device)
    runner = RunnerProcess(fc.link, tmp_path)
    try:
        runner.wait_link(lambda ls: ls["state"] == "up", 90.0, "telemetry from the flight computer")
        fc.kill()
        fc.unplug()
        st = runner.wait_link(lambda ls: ls["state"] == "lost" and ls["transport_error"], 20.0,
                              "the port's failure")
        assert f"serial port {device} failed" in st["link_state"]["transport_error"], st["link_state"]

        fc.plug()
        fc.start()
        st = runner.wait_link(lambda ls: ls["state"] == "up", 60.0, "the port reopened and the link recovered")
        assert st["link_state"]["transport_error"] is None and st["link_state"]["outages"] == 1, st["link_state"]
        assert runner.post("/api/land").status_code == 409  # taken again (and refused: the vehicle is on the ground)

        fc.kill()
        fc.unplug()
        runner.wait_link(lambda ls: ls["transport_error"], 20.0, "the second failure")
        rc = runner.signal(signal.SIGTERM)  # while reopening
    finally:
        runner.close()
        fc.close()
    assert rc == 0, runner.text()
    texts = events(check_log(runner.log), "link")
    assert sum(t.startswith(f"link to the flight computer: serial port {device} failed") for t in texts) == 2, texts
    assert "link to the flight computer: its port is open again" in texts, texts
    assert any(t.startswith("link recovered after ") for t in texts), texts
