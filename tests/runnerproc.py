"""`onboard run` against a flight computer in another process (`onboard sitl`, `onboard fc-sim`): a mission loaded
and started with `ftground mission upload/start`, a rotor failure injected through the API during the descent,
and what the runner (and `ftground status`) and the flight computer's truth report."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx

from cliproc import free_port, ftground, interrupt, wait_for
from onboard.client import VehicleClient

ONBOARD = str(Path(sys.executable).parent / "onboard")

#: take-off to 4 m, 3 m north, a precision landing there; the flight computer's pad lies 0.72 m from that point
#: (--pad-ne-m 3.6,-0.4), so that only a landing guided by the camera ends on it
MISSION_YAML = """frame: local
items:
  - takeoff: {alt_m: 4}
  - waypoint: {north_m: 3, east_m: 0, alt_m: 4, speed_m_s: 1.5, acceptance_m: 0.5, hold_s: 1}
  - land: {north_m: 3, east_m: 0, precision: true}
"""
PAD_NE = "3.6,-0.4"

#: bounds of a landing by the frame stream, the in-process scenarios' own (tests/test_landing.py)
MISSION_LAND_BOUND_M, FAULT_LANDING_BOUND_M = 0.05, 0.10


def check_landing(report: dict, seen: list[str], ground: dict, truth: dict, fault: bool) -> None:
    """mission-land / fault-landing outcomes against the in-process bounds (MAVLink and UART)."""
    assert seen[:1] == ["takeoff"] or seen[:2] == ["idle", "takeoff"], seen
    assert "waypoint" in seen and "landing" in seen and seen[-1] == "landed", seen
    assert not ground["armed"] and report["mission_state"] == "landed" and truth["crash"] is None, (report, truth)
    landing = report["landing"]
    # the camera saw the pad: on a loaded machine fewer frames are processed and fewer hold a detection
    # (0.53 once in CI), so this only says vision ran; the landing error below says it guided the vehicle
    assert ground["frames"]["processed"] > 100 and landing["vision_fraction"] > 0.3, (ground["frames"], landing)
    assert landing["estimator"]["accepted"] > 50 and landing["fallback"] is None, landing  # not a plain landing
    if not fault:
        assert landing["aborts"] == 0
        assert truth["landing_error_m"] <= MISSION_LAND_BOUND_M, truth
    else:
        assert landing["aborts"] == 1 and landing["restarts"] == 1, landing
        assert truth["landing_error_m"] <= FAULT_LANDING_BOUND_M, truth
    assert truth["touchdown"]["vertical_speed_m_s"] < 0.5, truth


class FlightComputerProcess:
    """A flight computer command (``onboard sitl ...`` or ``onboard fc-sim ...``), started and waited for until it
    prints a line starting with ``ready``; ``lines`` collects what it prints."""

    def __init__(self, *args: str, ready: str, timeout_s: float = 90.0):
        self.proc = subprocess.Popen([ONBOARD, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines: list[str] = []
        self._printed = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        t_end = time.monotonic() + timeout_s  # a first start compiles / loads the numba caches
        while not any(line.startswith(ready) for line in self.lines):
            assert time.monotonic() < t_end and self.proc.poll() is None, "\n".join(self.lines)
            self._printed.wait(0.5)
            self._printed.clear()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            self._printed.set()

    def word_after(self, prefix: str, index: int) -> str:
        """Word ``index`` of the first printed line that starts with ``prefix``."""
        return next(line for line in self.lines if line.startswith(prefix)).split()[index]

    def stop(self) -> int:
        """SIGINT (killed after 30 s); its exit status, once everything it printed is in ``lines``."""
        interrupt(self.proc)
        self._reader.join(timeout=5.0)
        return self.proc.returncode

    def report(self) -> dict:
        """The JSON object it printed last (its ``--json`` report)."""
        return json.loads(self.lines[-1])


def fly_mission(link: str, camera: str, tmp_path: Path, fault_alt_m: float | None,
                *extra: str) -> tuple[dict, list[str], dict]:
    """Run `onboard run --link LINK --camera CAMERA EXTRA...`, fly :data:`MISSION_YAML` through the API, and with
    ``fault_alt_m`` lose rotor 3 once the landing descends through that height.

    Returns (the runner's final JSON report, the mission states seen, the last status on the ground).
    """
    port = free_port()
    state = tmp_path / "state"
    out = open(tmp_path / "runner.out", "w+")
    proc = subprocess.Popen([ONBOARD, "run", "--link", link, "--camera", camera, "--api", f"127.0.0.1:{port}",
                             "--state-dir", str(state), "--allow-faults", "--json", *extra], stdout=out,
                            stderr=subprocess.STDOUT, env=dict(os.environ, COLUMNS="200"))
    url = f"http://127.0.0.1:{port}"
    seen: list[str] = []
    injected = False
    try:
        def up() -> bool:
            assert proc.poll() is None, (tmp_path / "runner.out").read_text()
            try:  # every read needs the token (API.md): the runner writes its file before the API answers
                token = (state / "api_token").read_text().strip()
                return httpx.get(url + "/api/status", headers={"Authorization": f"Bearer {token}"},
                                 timeout=1.0).status_code == 200
            except (httpx.TransportError, FileNotFoundError):
                return False
        wait_for(up, 60.0, "the runner's API", 0.2)
        token = (state / "api_token").read_text().strip()
        with VehicleClient(url, token) as c:
            st = c.status()
            assert not st["simulated"] and st["mission"]["state"] == "idle", st
            # the operator's commands, as on any other link: ftground mission upload / start (and status below)
            plan = tmp_path / "mission.yaml"
            plan.write_text(MISSION_YAML)
            for args in (["mission", "upload", str(plan)], ["mission", "start"]):
                done = ftground(*args, "--vehicle", url, "--token", token, cwd=tmp_path)
                assert done.returncode == 0, (args, done.stdout, done.stderr)
            assert c.status()["mission"]["items"] == 3

            def progressed() -> bool:
                nonlocal injected
                s = c.status()
                now = s["mission"]["state"]
                if not seen or seen[-1] != now:
                    seen.append(now)
                assert now not in ("crashed", "aborted"), seen
                phase = (s["landing"] or {}).get("phase")
                if (fault_alt_m is not None and not injected and phase == "descend"
                        and -s["vehicle"]["pos_ned_m"][2] <= fault_alt_m):
                    # through the API at once (`ftground fault inject` takes a second to start, by when the
                    # vehicle is too low to climb away: a different branch of the landing)
                    assert c.inject_fault(3).rotor == 3
                    injected = True
                return now == "landed"
            wait_for(progressed, 120.0, "the mission to land", 0.1)
            status = ftground("status", "--vehicle", url, "--token", token, "--json", cwd=tmp_path)
            assert status.returncode == 0 and json.loads(status.stdout.strip().splitlines()[-1])["mission"][
                "state"] == "landed", (status.returncode, status.stdout[-2000:], status.stderr[-2000:])
            # the landed state may follow the disarm by a moment (MAVLink: EXTENDED_SYS_STATE at 2 Hz)
            ground = wait_for(lambda: (s := c.status())["vehicle"]["on_ground"] and s, 5.0, "the landed state")
        assert fault_alt_m is None or injected, seen
    finally:
        interrupt(proc)
        out.seek(0)
        text = out.read()
        out.close()
    assert proc.returncode == 0 and "Traceback" not in text, text
    return json.loads(text.strip().splitlines()[-1]), seen, ground
