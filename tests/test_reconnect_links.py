"""The links' own part of reconnecting (issue 14, item 1): the UART companion reopens a serial port that failed
and goes on there; the MAVSDK link's close, with a command still waiting on a dead flight computer, lets the
process exit (MAVSDK's blocking calls run on daemon threads).

The runner's part (events, status, the flight interrupted, SIGTERM in each state) is in tests/test_reconnect.py.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cliproc import wait_for  # noqa: E402

from onboard.links.uart import UartCompanionLink, open_port  # noqa: E402
from onboard.links.uart_protocol import Attitude, FrameEncoder, FrameParser, Heartbeat  # noqa: E402
from onboard.sim.uart_fc import PtyNullModem  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


class AttitudeTalker:
    """The flight computer's end at its simplest: ATTITUDE frames at 100 Hz on one end of a cable, and the
    companion's frames read back from it."""

    def __init__(self, device: str):
        self.port = open_port(device)
        self.received: list = []
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._talk, daemon=True),
                         threading.Thread(target=self._listen, daemon=True)]
        for th in self._threads:
            th.start()

    def _talk(self) -> None:
        enc, t = FrameEncoder(), 0.0
        while not self._stop.wait(0.01):
            t += 0.01
            self.port.write(enc.encode(Attitude(t, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))[1])

    def _listen(self) -> None:
        parser = FrameParser()
        while not self._stop.is_set():
            self.received += [d.msg for d in parser.feed(self.port.read(self.port.in_waiting or 1))]

    def close(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(timeout=5.0)
        self.port.close()


class Cable(PtyNullModem):
    """A null-modem cable that may be unplugged (closed) more than once."""

    closed = False

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            super().close()


def _plug(link_path: Path, cable: PtyNullModem) -> None:
    """Point the fixed name at the cable's companion end (as /dev/serial/by-id/... names an adapter), atomically."""
    tmp = link_path.with_suffix(".new")
    tmp.unlink(missing_ok=True)
    os.symlink(cable.port_names[1], tmp)
    os.replace(tmp, link_path)


def test_the_uart_companion_reopens_a_port_that_failed_and_goes_on_there(tmp_path):
    device = tmp_path / "ttyFC"
    cable = Cable()
    _plug(device, cable)
    fc = AttitudeTalker(cable.port_names[0])
    link = UartCompanionLink.open(str(device))
    try:
        wait_for(lambda: link.telemetry_age_s() < 0.2, 10.0, "ATTITUDE from the first cable")
        assert link.transport_error() is None

        # unplugged: the name goes first (as udev removes it), then the cable
        device.unlink()
        fc.close()
        cable.close()
        err = wait_for(link.transport_error, 10.0, "the port's failure to be reported")
        assert f"serial port {device} failed" in err and "reopening it every 0.5 s" in err, err
        assert link.error is None  # not the end of the link: it is being reopened
        heartbeats_sent = link.tx_bytes

        # plugged in again (another pseudo-terminal behind the same name), the flight computer talking again
        cable = Cable()
        _plug(device, cable)
        fc = AttitudeTalker(cable.port_names[0])
        wait_for(lambda: link.transport_error() is None and link.telemetry_age_s() < 0.2, 10.0,
                 "the port reopened and ATTITUDE again")
        assert link.reopens == 1
        # the companion's heartbeat goes on, on the new port (it keeps the FC out of its link-loss failsafe)
        wait_for(lambda: any(isinstance(m, Heartbeat) for m in fc.received), 5.0, "a heartbeat on the new cable")
        assert link.tx_bytes > heartbeats_sent

        # unplugged again, and closed while it is reopening: close returns (bounded: a hang fails here)
        device.unlink()
        fc.close()
        cable.close()
        wait_for(link.transport_error, 10.0, "the second failure")
        t0 = time.monotonic()
        link.close()
        assert time.monotonic() - t0 < 10.0
        assert not link._reader.is_alive() and link.error is None
    finally:
        link.close()
        fc.close()
        cable.close()


def test_a_link_made_on_an_open_port_is_not_reopened(tmp_path):
    """Only a link made by UartCompanionLink.open knows its device: one handed a port stops reading when it fails
    (what the flight-computer end and the tests that hand ports in rely on)."""
    cable = Cable()
    link = UartCompanionLink(open_port(cable.port_names[1])).start()
    try:
        cable.close()
        wait_for(lambda: link.error is not None, 10.0, "the reader to stop on the failed port")
        assert link.transport_error() is None and link.reopens == 0
    finally:
        link.close()


SCRIPT = textwrap.dedent("""
    import os, socket, threading, time
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil
    from onboard.links.mavsdk_link import MavsdkLink

    M = mavutil.mavlink
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    alive = threading.Event()
    alive.set()

    def autopilot():  # an autopilot at its simplest (pymavlink): HEARTBEAT and LOCAL_POSITION_NED, no answers
        fc = mavutil.mavlink_connection(f"udpout:127.0.0.1:{{port}}", source_system=1, source_component=1)
        t0 = time.monotonic()
        while alive.is_set():
            fc.mav.heartbeat_send(M.MAV_TYPE_HEXAROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, M.MAV_STATE_STANDBY)
            for _ in range(10):
                fc.mav.local_position_ned_send(int(1000 * (time.monotonic() - t0)), 0, 0, 0, 0, 0, 0)
                time.sleep(0.02)
    threading.Thread(target=autopilot, daemon=True).start()
    link = MavsdkLink(f"udpin://127.0.0.1:{{port}}", connect_timeout_s=20.0).connect()
    while link.telemetry_age_s() > 0.5:
        time.sleep(0.05)
    link.set_velocity((0.0, 0.0, 0.0))  # a setpoint stream, whose offboard start waits for an answer
    alive.clear()  # the flight computer dies
    while link.telemetry_age_s() < 0.5:
        time.sleep(0.05)
    threading.Thread(target=link.land, daemon=True).start()  # a command waiting for an answer that never comes
    time.sleep(0.5)
    t0 = time.monotonic()
    link.close()
    print("closed in", round(time.monotonic() - t0, 3), "s", flush=True)
    try:
        link.hold()
    except ValueError as exc:
        print("after close:", exc, flush=True)
""")


def test_the_mavsdk_link_closes_and_the_process_exits_with_a_command_waiting_on_a_dead_link(tmp_path):
    """A MAVSDK call waiting for a dead flight computer's answer never returns once MAVSDK is destroyed; in
    asyncio's standard executor its thread would be joined at exit, for ever (issue 14: SIGTERM did not exit)."""
    script = tmp_path / "close_dead.py"
    script.write_text(SCRIPT.format())
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "closed in" in proc.stdout, proc.stdout + proc.stderr
    assert "after close: the link to the flight computer is closed" in proc.stdout, proc.stdout
