"""`ftground demo`: the whole system on one machine, in real time.

Starts the simulated vehicle (`onboard run --sim`, a separate process as on a real
companion computer), its API and the dashboard; flies a mission to the pad, fails
a rotor on the way (in cruise, ``--fault-after-s`` into the last leg: during the
pitch-over that begins the leg the failing rotor may be commanded little thrust,
and the bank's allowance for model error is raised, so a failure there takes
longer to see), lets the FDI bank detect, identify and reconfigure, lands on
the pad on five rotors, prints the flight report, and keeps the dashboard up until
Ctrl-C (or exits with --exit-after-landing).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Optional

import typer

from ftground.cli.common import fail, print_json

#: the demo's mission: mission-land's (take off to 10 m, two waypoints, the pad 30 m north and 10 m east)
DEMO_MISSION = """frame: local
items:
  - takeoff: {alt_m: 10}
  - waypoint: {north_m: 15, east_m: 0, alt_m: 10, speed_m_s: 4, acceptance_m: 1, hold_s: 1}
  - waypoint: {north_m: 30, east_m: 10, alt_m: 6, speed_m_s: 3, acceptance_m: 0.5, hold_s: 2}
  - land: {north_m: 30, east_m: 10, precision: true}
"""
#: the mission leg during which the rotor fails (0 take-off, 1 hold, 2 first waypoint, 3 second waypoint)
FAULT_LEG = 3
#: how often the demo asks the vehicle for its status while it waits to fail the rotor, and otherwise (s)
POLL_FAULT_S, POLL_S = 0.05, 0.5


def demo(
    fault_rotor: int = typer.Option(3, "--fault-rotor", min=1, max=6, help="Rotor (1..6) that fails on the way "
                                    "to the last waypoint."),
    fault_after_s: float = typer.Option(2.0, "--fault-after-s", min=0.0, max=5.0, help="Seconds of vehicle time "
                                        "after the last leg begins at which the rotor fails (0 to 5 s; the default "
                                        "2 s is in cruise, after the pitch-over toward the waypoint; 0: as the leg "
                                        "begins, during the pitch-over)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the simulated world."),
    api_port: int = typer.Option(8765, "--api-port", min=0, max=65535, help="Port of the onboard API on "
                                 "127.0.0.1 (0: a free one)."),
    port: int = typer.Option(8080, "--port", min=1, max=65535, help="Port of the dashboard page on 127.0.0.1."),
    no_dashboard: bool = typer.Option(False, "--no-dashboard", help="Fly without the dashboard."),
    exit_after_landing: bool = typer.Option(False, "--exit-after-landing", help="Exit once the vehicle has "
                                            "landed (for scripts) instead of keeping the dashboard up."),
    state_dir: Optional[Path] = typer.Option(None, "--state-dir", help="Folder for the runner's token and log "
                                             "(default: a new temporary folder)."),
    timeout_s: float = typer.Option(300.0, "--timeout-s", help="Give up when the flight is not over after this "
                                    "many seconds."),
    json_out: bool = typer.Option(False, "--json", help="Print the flight report as one JSON object, last."),
) -> None:
    """Fly the full demo in real time: mission, rotor failure, recovery, precision landing on the pad."""
    from onboard.client import VehicleError

    sdir = state_dir or Path(tempfile.mkdtemp(prefix="ftground-demo-"))
    if api_port == 0:
        import socket

        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            api_port = s.getsockname()[1]
    onboard = str(Path(sys.executable).parent / "onboard")
    out_path = sdir / "runner.out"
    sdir.mkdir(parents=True, exist_ok=True)
    out_f = open(out_path, "w+")
    proc = subprocess.Popen([onboard, "run", "--sim", "--seed", str(seed), "--api", f"127.0.0.1:{api_port}",
                             "--state-dir", str(sdir), "--json"], stdout=out_f, stderr=subprocess.STDOUT,
                            env=dict(os.environ))
    url = f"http://127.0.0.1:{api_port}"
    dash = None
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    client = None
    report = None
    try:
        client = _wait_for_runner(proc, url, sdir, out_path)
        typer.echo(f"onboard runner: {url} (log and token in {sdir})")
        if not no_dashboard:
            from ftground.cli.dashboard import build_dashboard

            dash = build_dashboard(client, port=port)
            dash.start()
            typer.echo(f"dashboard: http://127.0.0.1:{dash.port}")
        client.upload_mission(DEMO_MISSION, "yaml")
        client.start_mission()
        typer.echo("mission started: take-off to 10 m, two waypoints, precision landing 30 m north, 10 m east")
        report = _fly(client, fault_rotor, fault_after_s, timeout_s, stop)
        if report is not None:
            _print_report(report, json_out)
        if not exit_after_landing and not stop.is_set():
            typer.echo("the dashboard stays up: Ctrl-C to stop")
            while not stop.is_set():
                stop.wait(0.5)
    except KeyboardInterrupt:
        typer.echo("stopping")
    except VehicleError as exc:
        typer.echo(f"error: {exc}", err=True)
        report = None
    finally:
        if dash is not None:
            dash.stop()
        if client is not None:
            client.close()
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(90)
            except subprocess.TimeoutExpired:
                proc.kill()
        out_f.close()
    if report is None or report.get("mission", {}).get("state") != "landed":
        raise typer.Exit(1)


def _wait_for_runner(proc: subprocess.Popen, url: str, sdir: Path, out_path: Path):
    from onboard.client import VehicleClient, VehicleError, read_token

    t_end = time.monotonic() + 60.0
    while True:
        if proc.poll() is not None:
            fail(f"the onboard runner exited: {out_path.read_text().strip().splitlines()[-1:]}")
        token = read_token(sdir / "api_token")
        if token:
            client = VehicleClient(url, token)
            try:
                client.status()
                return client
            except VehicleError:
                client.close()
        if time.monotonic() > t_end:
            fail(f"the onboard runner did not answer at {url} within 60 s")
        time.sleep(0.2)


def _fly(client, fault_rotor: int, fault_after_s: float, timeout_s: float, stop: threading.Event) -> dict | None:
    """Follow the flight, fail the rotor ``fault_after_s`` (s, vehicle clock) into the leg to the last waypoint (or
    as the vehicle leaves that leg, if it is shorter); the final status when the flight is over."""
    t_end = time.monotonic() + timeout_s
    injected = False
    leg_seen_t_s = None  # vehicle time at which the demo first saw the last leg (at most one poll late)
    last_line = ""
    while not stop.is_set():
        s = client.status()
        m = s["mission"]
        if not injected and leg_seen_t_s is None and m["state"] == "waypoint" and m["leg"] >= FAULT_LEG:
            leg_seen_t_s = s["t_s"]
        if not injected and leg_seen_t_s is not None and (s["t_s"] >= leg_seen_t_s + fault_after_s
                                                          or m["state"] != "waypoint"):
            client.inject_fault(fault_rotor, "loss")
            injected = True
            typer.echo(f"rotor {fault_rotor} failed (total loss) at t = {s['t_s']:.2f} s, "
                       f"{s['t_s'] - leg_seen_t_s:.2f} s into the last leg")
        fdi = s.get("fdi") or {}
        landing = s.get("landing") or {}
        line = (f"t {s['t_s']:6.1f} s  {m['state']:<9} alt {-s['vehicle']['pos_ned_m'][2]:5.1f} m"
                + (f"  landing {landing.get('phase')}" if landing else "")
                + (f"  FDI: rotor {fdi['handled_rotor']} handled" if fdi.get("handled_rotor") else
                   ("  FDI: detected" if fdi.get("detected") else "")))
        if line.split("s  ", 1)[1] != last_line:
            typer.echo(line)
            last_line = line.split("s  ", 1)[1]
        if m["state"] in ("landed", "crashed"):
            time.sleep(1.0)
            return client.status()
        if time.monotonic() > t_end:
            typer.echo(f"error: the flight was not over after {timeout_s:g} s", err=True)
            return client.status()
        stop.wait(POLL_S if injected else POLL_FAULT_S)
    return None


def _print_report(status: dict, json_out: bool) -> None:
    r = status.get("report") or {}
    if json_out:
        print_json(r)
        return
    typer.echo("flight report:")
    typer.echo(json.dumps(r, indent=2, default=str))
