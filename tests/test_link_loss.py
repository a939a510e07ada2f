"""A flight computer that falls silent is noticed: `onboard run` over MAVLink (`onboard sitl`) and UART
(`onboard fc-sim`), with the flight computer killed under it.

The runner says so (an event, ``link_state`` lost with the age in its status), refuses commands with 503
and the reason, and still stops cleanly on Ctrl-C with its log finalised (issue 14, item 1). Reconnecting
is in tests/test_reconnect.py, which uses the helpers here: the far ends as restartable processes, the
runner as a process, the log read by both readers.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from mcap.reader import make_reader

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cliproc import free_port, wait_for  # noqa: E402
from runnerproc import ONBOARD, FlightComputerProcess  # noqa: E402
from test_mavlink_sitl import free_udp_port  # noqa: E402

from onboard.client import VehicleClient  # noqa: E402
from onboard.log import read_log  # noqa: E402
from onboard.sim.uart_fc import PtyNullModem  # noqa: E402

#: a generous bound on a runner's exit after SIGTERM/SIGINT, to catch a hang (the figure: scripts/bench_reliability.py)
EXIT_BOUND_S = 15.0


class Cable(PtyNullModem):
    """A null-modem cable owned by the test, so that the runner's device outlives a killed `fc-sim`; it may be
    unplugged (closed) more than once."""

    closed = False

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            super().close()


class FarEnd:
    """The flight computer behind ``kind``'s link as its own process, restartable on the same port or device:
    `onboard sitl` on a UDP port, or `onboard fc-sim` on one end of a :class:`Cable` (``link``: the runner's
    ``--link``). ``device``: the name the runner opens instead of the cable's end (a symlink the test points)."""

    def __init__(self, kind: str, *extra: str, device: Path | None = None):
        self.kind, self.extra, self.proc, self.cable = kind, extra, None, None
        if kind == "mavlink":
            self.port = free_udp_port()
            self.link = f"mavlink://udpin:127.0.0.1:{self.port}"
        else:
            self.device = device
            self.plug()
            self.link = f"uart://{device or self.cable.port_names[1]}"
        self.start()

    def plug(self) -> None:
        """A new cable; the device name (if any) pointed at it, atomically (as udev names an adapter)."""
        self.cable = Cable()
        if self.device is not None:
            tmp = self.device.with_suffix(".new")
            tmp.unlink(missing_ok=True)
            os.symlink(self.cable.port_names[1], tmp)
            os.replace(tmp, self.device)

    def unplug(self) -> None:
        """The adapter pulled out: its name goes first, then the cable (the runner's port fails)."""
        if self.device is not None:
            self.device.unlink(missing_ok=True)
        self.cable.close()

    def start(self) -> None:
        if self.kind == "mavlink":
            self.proc = FlightComputerProcess("sitl", "--mavlink-port", str(self.port), "--gcs-port", "0",
                                              "--no-camera", *self.extra, ready="sitl: MAVLink autopilot")
        else:
            self.proc = FlightComputerProcess("fc-sim", self.cable.port_names[0], "--no-camera", *self.extra,
                                              ready="fc-sim: UART flight computer")

    def kill(self) -> None:
        self.proc.proc.kill()
        self.proc.proc.wait()

    def close(self) -> None:
        if self.proc is not None:
            self.proc.stop()
        if self.cable is not None:
            self.cable.close()


class RunnerProcess:
    """`onboard run --link LINK --camera none --json` as a process, with its API (token from the state folder)."""

    def __init__(self, link: str, tmp_path: Path, *extra: str):
        self.tmp_path = tmp_path
        self.state, self.log = tmp_path / "state", tmp_path / "flight.mcap"
        self.url = f"http://127.0.0.1:{free_port()}"
        self._out = open(tmp_path / "runner.out", "w+")
        self.proc = subprocess.Popen([ONBOARD, "run", "--link", link, "--camera", "none", "--api",
                                      self.url.removeprefix("http://"), "--state-dir", str(self.state), "--log",
                                      str(self.log), "--json", *extra], stdout=self._out, stderr=subprocess.STDOUT)
        self.token: str | None = None
        self.exit_s: float | None = None

    def text(self) -> str:
        if not self._out.closed:
            self._out.flush()
        return (self.tmp_path / "runner.out").read_text()

    def _auth(self) -> dict:
        if self.token is None:  # the runner writes its file before the API answers
            self.token = (self.state / "api_token").read_text().strip()
        return {"Authorization": f"Bearer {self.token}"}

    def status(self) -> dict | None:
        """The API's status, None while it does not answer; AssertionError once the runner has ended."""
        assert self.proc.poll() is None, self.text()
        try:
            return httpx.get(self.url + "/api/status", headers=self._auth(), timeout=2.0).json()
        except (httpx.TransportError, FileNotFoundError):
            return None

    def wait_link(self, pred, timeout_s: float, what: str) -> dict:
        """The first status whose ``link_state`` satisfies ``pred``."""
        return wait_for(lambda: (s := self.status()) is not None and pred(s["link_state"]) and s, timeout_s, what)

    def post(self, path: str, **kwargs) -> httpx.Response:
        return httpx.post(self.url + path, headers=self._auth(), timeout=15.0, **kwargs)

    def client(self) -> VehicleClient:
        self._auth()
        return VehicleClient(self.url, self.token)

    def signal(self, sig: int) -> int:
        """Send ``sig``; its exit status within :data:`EXIT_BOUND_S` (killed after, which fails the test)."""
        t0 = time.monotonic()
        os.kill(self.proc.pid, sig)
        try:
            self.proc.wait(timeout=EXIT_BOUND_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise AssertionError(f"the runner did not exit within {EXIT_BOUND_S} s of signal {sig}:\n{self.text()}")
        self.exit_s = time.monotonic() - t0
        return self.proc.returncode

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._out.close()

    def report(self) -> dict:
        """The JSON report, last line of its output, after a clean exit (no traceback)."""
        text = self.text()
        assert "Traceback" not in text, text
        return json.loads(text.strip().splitlines()[-1])


def check_log(path: Path) -> list[tuple[str, object]]:
    """The log is finalised: the project's reader reads it through its index (no warning about an incomplete file)
    and the mcap library's indexed reader agrees on the count; its messages."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # onboard.log.IncompleteLogWarning: not finalised
        msgs = list(read_log(path))
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary is not None and summary.statistics is not None, "no summary section: the log was not finalised"
    ours = {c.id for c in summary.channels.values() if not c.topic.startswith("/")}  # the Foxglove views: "/..."
    count = sum(n for cid, n in summary.statistics.channel_message_counts.items() if cid in ours)
    assert count == len(msgs), (count, len(msgs))
    return msgs


def events(msgs, kind: str | None = None) -> list[str]:
    return [ev.text for topic, ev in msgs if topic == "events" and (kind is None or ev.kind == kind)]


@pytest.mark.parametrize("kind", ["mavlink", "uart"])
def test_a_silent_flight_computer_is_a_state_the_runner_reports(tmp_path, kind):
    fc = FarEnd(kind)
    runner = RunnerProcess(fc.link, tmp_path)
    try:
        st = runner.wait_link(lambda ls: ls["state"] == "up", 90.0, "the runner with telemetry from the FC")
        assert st["link_state"]["age_s"] < 1.0 and st["link_state"]["outages"] == 0

        with runner.client() as c:
            stream = c.telemetry(["events", "fc/vehicle_state"], rate_hz=5.0, idle_timeout_s=15.0)
            assert next(stream)[0] == "fc/vehicle_state"  # the stream is open, and telemetry flows
            fc.kill()  # the flight computer dies
            ev = next(ev for topic, ev in stream if topic == "events" and ev.kind == "link")
            stream.close()
        assert "link to the flight computer lost: no telemetry for" in ev.text, ev
        lost = runner.status()["link_state"]
        assert lost["state"] == "lost" and lost["age_s"] >= 1.0 and lost["outages"] == 1, lost
        assert lost["transport_error"] is None, lost  # the port is open: the far end is silent
        resp = runner.post("/api/hold")
        assert resp.status_code == 503 and "link to the flight computer is lost" in resp.json()["detail"], resp.text
        rc = runner.signal(signal.SIGINT)  # Ctrl-C, with the link lost
    finally:
        runner.close()
        fc.close()
    assert rc == 0, runner.text()
    report = runner.report()
    assert report["mission_state"] == "idle" and report["log"] == str(runner.log)
    msgs = check_log(runner.log)
    topics = {topic for topic, _ in msgs}
    assert "events" in topics and "fc/vehicle_state" in topics
    assert any("link to the flight computer lost" in t for t in events(msgs, "link"))


def test_the_sitl_holds_then_lands_when_the_offboard_program_dies():
    """PX4's offboard-loss failsafe: hold for COM_FAIL_ACT_T, then COM_OBL_RC_ACT (4: land), disarmed on the ground."""
    from onboard.links.mavsdk_link import MavsdkLink
    from onboard.msgs import FlightMode
    from pymavlink import mavutil
    from test_mavlink_sitl import SitlProcess, gcs, recv

    M = mavutil.mavlink
    node = SitlProcess("--no-camera")
    try:
        conn = gcs(node.gcs_port)
        recv(conn, "HEARTBEAT", 30.0)
        conn.mav.param_set_send(1, 1, b"COM_FAIL_ACT_T", 1.5, M.MAV_PARAM_TYPE_REAL32)
        assert recv(conn, "PARAM_VALUE", 3.0, lambda m: m.param_id == "COM_FAIL_ACT_T").param_value == 1.5
        link = MavsdkLink(f"udpin://127.0.0.1:{node.mavlink_port}").connect()
        try:
            link.takeoff(3.0)
            wait_for(lambda: link.vehicle_state().mode == FlightMode.POSITION, 30.0, "take-off done")
            link.set_velocity((0.0, 0.0, 0.0))  # offboard
            wait_for(lambda: link._fc_mode == "OFFBOARD", 10.0, "OFFBOARD")
        finally:
            link.close()  # the offboard program dies: its setpoints stop
        texts = []

        def said(words):
            m = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.5)
            if m is not None:
                texts.append(m.text)
            return any(words in t for t in texts)
        wait_for(lambda: said("offboard setpoints lost, holding"), 10.0, "the hold", 0.0)
        wait_for(lambda: said("offboard still lost, landing"), 10.0, "the landing after COM_FAIL_ACT_T", 0.0)
        hb = recv(conn, "HEARTBEAT", 60.0, lambda m: not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)
        assert not hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
        ext = recv(conn, "EXTENDED_SYS_STATE", 10.0)
        assert ext.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    finally:
        rc = node.stop()
    assert rc == 0 and "Traceback" not in "\n".join(node.lines)
