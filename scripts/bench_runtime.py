"""Benchmark of the real-time runner and its API (issue 7). The last stdout line is one JSON object.

Two parts, on 127.0.0.1:

1. Stream: the simulated runner and its API in this process (built as `onboard run --sim` builds
   them, without a camera), and ten WebSocket clients in threads of this process subscribed to
   `fdi/status` and `fc/vehicle_state` at 50 Hz each for ``--stream-s`` seconds: the rate each
   client receives (target: 50 Hz held by all ten). Then fault inject / clear pairs through the API
   make `faults` messages; a bus subscriber notes when each is published and each client when it
   arrives, on one clock: the event-to-client latency (target p95 <= 50 ms). The clients share the
   interpreter with the runner, so this is a pessimistic figure.
2. Landing, against a real `onboard run --sim` process: a mission that ends in a precision landing, with the simulated camera at 60 FPS; the
   runner's own frame-to-command latency (a frame ready from the camera to the velocity setpoint that
   used its observation; target median <= 15 ms, p95 <= 30 ms), its stages (exposure to ready, detection,
   estimate, command sent: the status's ``frame_stages_ms``, API.md) and the CPU the runner process used
   (from /proc). ``landing-udp``: the same over the frame stream, `onboard fc-sim --pty` serving its camera as
   JPEG over UDP to `onboard run --link uart:// --camera udp://`.
3. FDI (``fdi``): ``--faults`` flights per link (the in-process simulated world, the UART link to the simulated
   flight computer over a pseudo-terminal cable, `onboard sitl` over MAVLink (MAVSDK), all in this process),
   each hovering at 4 m and losing one rotor: detection and identification latencies on the vehicle's clock,
   from the fault to the moment the bank concluded (target median <= 40 ms), median and max; beside them the
   bank's own identification latency (on the samples' times) and how far behind the vehicle clock the samples
   were when the bank took them. Each link's figures carry the part's wall time (s) and the 1-minute load average
   at its start and end: on a loaded machine the paced worlds fall behind and the sample lag grows.

One command reproduces every figure: ``nice -n 5 python scripts/bench_runtime.py`` (``--parts``, ``--fdi-links``
and ``--faults`` for a part of it).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from onboard.client import VehicleClient  # noqa: E402

ONBOARD = str(Path(sys.executable).parent / "onboard")
LAND_MISSION = """frame: local
items:
  - takeoff: {alt_m: 6}
  - waypoint: {north_m: 0, east_m: 0, alt_m: 6, speed_m_s: 2, acceptance_m: 0.5, hold_s: 1}
  - land: {north_m: 0, east_m: 0, precision: true}
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_runner(tmp: Path, *extra: str, sim: bool = True) -> tuple[subprocess.Popen, VehicleClient]:
    port = free_port()
    proc = subprocess.Popen([ONBOARD, "run", *(["--sim"] if sim else []), "--api", f"127.0.0.1:{port}",
                             "--state-dir", str(tmp), "--json", *extra], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    t_end = time.monotonic() + 60
    while True:
        try:
            auth = {"Authorization": f"Bearer {(tmp / 'api_token').read_text().strip()}"}  # reads need it too
            if httpx.get(url + "/api/status", headers=auth, timeout=1.0).status_code == 200:
                break
        except (httpx.TransportError, FileNotFoundError):
            pass
        if proc.poll() is not None or time.monotonic() > t_end:
            raise SystemExit("the runner did not start")
        time.sleep(0.2)
    return proc, VehicleClient(url, (tmp / "api_token").read_text().strip())


def stop_runner(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(120)
    except subprocess.TimeoutExpired:
        proc.kill()


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q / 100 * (len(s) - 1))))]


def stream_part(n_clients: int, seconds: float, n_events: int) -> dict:
    from websockets.sync.client import connect

    from onboard.api import ApiServer, create_app
    from onboard.bus import Bus
    from onboard.sim.realtime import build_sim_runner

    bus = Bus()
    published: dict[tuple, float] = {}
    bus.subscribe("faults", lambda topic, ev: published.__setitem__((ev.t_s, ev.cleared), time.monotonic()))
    world, runner = build_sim_runner(bus, camera_source="none")
    world.start()
    runner.start()
    server = ApiServer(create_app(runner, "bench-token-0123456789"), "127.0.0.1", 0)
    port = server.start()
    client = VehicleClient(f"http://127.0.0.1:{port}", "bench-token-0123456789")
    try:
        return _stream(client, connect, published, n_clients, seconds, n_events)
    finally:
        client.close()
        runner.stop()
        world.stop()
        server.stop()


def _stream(client, connect, published, n_clients: int, seconds: float, n_events: int) -> dict:
    url = client.telemetry_url(["fdi/status", "fc/vehicle_state", "faults"], 50)
    counts = [{"fdi/status": 0, "fc/vehicle_state": 0} for _ in range(n_clients)]
    arrivals: list[dict[tuple, float]] = [{} for _ in range(n_clients)]
    counting = threading.Event()
    done = threading.Event()
    ready = threading.Barrier(n_clients + 1)

    def reader(i: int) -> None:
        with connect(url, max_size=2 ** 23, additional_headers={"Authorization": f"Bearer {client.token}"}) as ws:
            ready.wait()
            while not done.is_set():
                try:
                    text = ws.recv(timeout=1.0)
                except TimeoutError:
                    continue
                now = time.monotonic()
                m = json.loads(text)
                if m["topic"] == "faults":
                    arrivals[i][(m["msg"]["t_s"], m["msg"]["cleared"])] = now
                elif counting.is_set():
                    counts[i][m["topic"]] += 1

    threads = [threading.Thread(target=reader, args=(i,), daemon=True) for i in range(n_clients)]
    for th in threads:
        th.start()
    ready.wait()
    time.sleep(1.0)
    counting.set()
    t0 = time.monotonic()
    time.sleep(seconds)
    counting.clear()
    span = time.monotonic() - t0
    # events: inject and clear on the ground (a simulated vehicle takes faults any time)
    for k in range(n_events):
        client.inject_fault(1 + k % 6, "loss")
        client.clear_fault()
        time.sleep(0.05)
    time.sleep(1.0)
    done.set()
    for th in threads:
        th.join(timeout=5)
    lat = []
    lost = 0
    for arr in arrivals:
        for key, t_pub in published.items():
            if key in arr:
                lat.append((arr[key] - t_pub) * 1000.0)
            else:
                lost += 1
    rates = {topic: [c[topic] / span for c in counts] for topic in ("fdi/status", "fc/vehicle_state")}
    return {
        "clients": n_clients,
        "asked_rate_hz": 50,
        "fdi_status_rate_hz": {"min": round(min(rates["fdi/status"]), 2),
                               "median": round(statistics.median(rates["fdi/status"]), 2)},
        "vehicle_state_rate_hz": {"min": round(min(rates["fc/vehicle_state"]), 2),
                                  "median": round(statistics.median(rates["fc/vehicle_state"]), 2)},
        "event_to_client_ms": {"median": round(statistics.median(lat), 2), "p95": round(pct(lat, 95), 2),
                               "max": round(max(lat), 2), "n": len(lat), "lost": lost},
    }


def landing_part(tmp: Path, fps: float, seconds: float, *link_args: str) -> dict:
    """The landing against `onboard run --sim` with its simulated camera, or (``link_args``) over another link
    and camera (stream_landing_part)."""
    if link_args:
        proc, client = start_runner(tmp, *link_args, sim=False)
    else:
        proc, client = start_runner(tmp, "--camera-fps", f"{fps:g}", "--pad-ne-m", "0,0")
    try:
        client.upload_mission(LAND_MISSION, "yaml")
        client.start_mission()
        t_end = time.monotonic() + 90
        while client.status()["mission"]["state"] != "landing":
            if time.monotonic() > t_end:
                raise SystemExit("the landing did not start within 90 s")
            time.sleep(0.5)
        c0, w0 = cpu_s(proc.pid), time.monotonic()
        f0 = client.status()["frames"]
        time.sleep(seconds)
        c1, w1 = cpu_s(proc.pid), time.monotonic()
        s = client.status()
        f1 = s["frames"]
        lat = s["frame_to_command_ms"]
        result = {
            "camera_fps_asked": fps,
            "frames_read_per_s": round((f1["read"] - f0["read"]) / (w1 - w0), 1),
            "frames_processed_per_s": round((f1["processed"] - f0["processed"]) / (w1 - w0), 1),
            "frames_skipped": f1["skipped"] - f0["skipped"],
            "runner_cpu_percent_of_one_core": round(100.0 * (c1 - c0) / (w1 - w0), 1),
            "frame_to_command_ms": lat,
            "frame_stages_ms": s.get("frame_stages_ms"),
            "fdi_sample_lag_ms": s.get("fdi_sample_lag_ms"),
            "control_overruns": s["control_overruns"],
            "landing_phase": (s.get("landing") or {}).get("phase"),
            "loadavg_1min": round(os.getloadavg()[0], 2),
        }
    finally:
        stop_runner(proc)
        client.close()
    return result


# ---------------------------------------------------------------------- FDI at the flight computer's rate (issue 18)
HOVER_MISSION = """frame: local
items:
  - takeoff: {alt_m: 4}
  - waypoint: {north_m: 0, east_m: 0, alt_m: 4, hold_s: 60}
  - land: {north_m: 0, east_m: 0}
"""


def _wait(cond, timeout_s: float, what: str) -> None:
    t_end = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > t_end:
            raise TimeoutError(f"{what}: not within {timeout_s:g} s")
        time.sleep(0.01)


def _fdi_flight(kind: str, i: int) -> dict:
    """One flight over ``kind`` (sim, uart, mavlink): hover at 4 m, lose rotor 1 + i % 6, wait for the
    reconfiguration. The latencies are read outside the runner: the vehicle's clock when the "failure detected" and
    "identified" events were published (the runner's bank; over MAVLink the SITL's own, from its STATUSTEXT log),
    minus the fault's time; the bank's own figures (on the samples' times) beside them."""
    from onboard import params as params_mod
    from onboard.bus import Bus
    from onboard.commands import InjectFault, StartMission, UploadMission
    from onboard.mission import parse_mission
    from onboard.rt import Runner
    from onboard.vision.camera_files import default_camera_path, load_camera

    rotor = 1 + i % 6
    bus = Bus()
    seen: dict[str, float] = {}
    clock = None
    closers: list = []
    ps = {k: params_mod.load(k) for k in ("airframe", "controller", "fdi", "landing")}

    def heard(_t, e) -> None:
        for key, pat in (("detection", "failure detected"), ("identification", "identified as failed")):
            if pat in e.text and key not in seen:
                seen[key] = clock()
    bus.subscribe("events", heard)
    world = None
    try:
        if kind == "sim":
            from onboard.sim.realtime import build_sim_runner

            world, runner = build_sim_runner(bus, camera_source="none", seed=i)
            clock = lambda: world.vehicle.t_s  # noqa: E731
            world.start()
            closers.append(world.stop)
        elif kind == "uart":
            from onboard.links.uart import UartCompanionLink, open_port
            from onboard.sim.uart_fc import PtyNullModem, UartFlightComputer

            cable = PtyNullModem()
            closers.append(cable.close)
            fc = UartFlightComputer.simulated(open_port(cable.port_names[0], 921600, 0.05), i).start(realtime=True)
            closers.insert(0, fc.close)
            link = UartCompanionLink.open(cable.port_names[1])
            closers.insert(0, link.close)
            link.wait_for_telemetry(60.0)
            clock = lambda: fc.vehicle.t_s  # noqa: E731
            runner = Runner(link, load_camera(default_camera_path()), None, bus, airframe=ps["airframe"],
                            controller=ps["controller"], fdi=ps["fdi"], landing=ps["landing"], allow_faults=True)
        else:
            from onboard.links.mavsdk_link import MavsdkLink
            from onboard.sim.autopilot import build_sitl

            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.bind(("127.0.0.1", 0))
                port = s.getsockname()[1]
            node = build_sitl(seed=i, mavlink_port=port, gcs_port=0)
            world = node.world
            node.start()
            closers.append(node.stop)
            link = MavsdkLink(f"udpin://127.0.0.1:{port}").connect()
            closers.insert(0, link.close)
            clock = lambda: world.vehicle.t_s  # noqa: E731
            runner = Runner(link, load_camera(default_camera_path()), None, bus, airframe=ps["airframe"],
                            controller=ps["controller"], fdi=ps["fdi"], landing=ps["landing"], allow_faults=True,
                            fdi_enabled=False)
        runner.start()
        closers.insert(0, lambda: runner.stop(land_timeout_s=0.0))
        _wait(lambda: runner.link.telemetry_age_s() < 0.5, 60.0, "telemetry")
        runner.command(UploadMission(parse_mission(HOVER_MISSION, "yaml", "hover")))
        runner.command(StartMission())
        if world is not None:
            world.speed = 4.0  # the climb in a quarter of the time; the fault at the real-time pace
        _wait(lambda: runner.core.state == "waypoint" and -runner.link.vehicle_state().pos_ned_m[2] > 3.7, 60.0,
              "the hover at 4 m")
        if world is not None:
            world.speed = 1.0
        time.sleep(0.5)
        if hasattr(runner, "fdi_lag_s"):
            runner.fdi_lag_s.clear()  # the lag at the real-time pace only
        time.sleep(1.0)
        ev = runner.command(InjectFault(rotor))
        t_f = ev["t_s"]
        if kind == "mavlink":  # the SITL's own bank and its STATUSTEXTs, stamped on its clock
            t_f = node.injected[0].t_s
            _wait(lambda: node.bank.decision.handled_rotor is not None, 5.0, "the SITL's reconfiguration")
            for t, _sev, text in list(node.events):
                for key, pat in (("detection", "failure detected"), ("identification", "identified as failed")):
                    if pat in text and key not in seen:
                        seen[key] = t
            d = node.bank.decision
            bank = {"detection_latency_s": d.detected_t_s - t_f, "identification_latency_s": d.identified_t_s - t_f}
            lag = None
        else:
            _wait(lambda: runner.core.bank.decision.handled_rotor is not None, 5.0, "the reconfiguration")
            fdi = runner.core.fdi_summary()
            bank = {k: fdi[k] for k in ("detection_latency_s", "identification_latency_s")}
            lag = runner.fdi_lag_summary_ms() if hasattr(runner, "fdi_lag_summary_ms") else None
        _wait(lambda: "identification" in seen, 2.0, "the identification event")
        return {"rotor": rotor, "identified": (node.bank.decision if kind == "mavlink" else
                                               runner.core.bank.decision).identified_rotor,
                "detection_s": seen["detection"] - t_f, "identification_s": seen["identification"] - t_f,
                "bank": bank, "sample_lag_ms": lag}
    finally:
        for close in closers:
            try:
                close()
            except Exception as exc:  # noqa: BLE001 (one flight's teardown must not end the benchmark)
                print(f"teardown: {exc}", file=sys.stderr)


def _ms(values: list[float]) -> dict:
    a = sorted(v * 1000.0 for v in values)
    return {"median": round(statistics.median(a), 1), "max": round(a[-1], 1), "min": round(a[0], 1), "n": len(a)}


def fdi_part(kind: str, n_faults: int) -> dict:
    """``n_faults`` flights over ``kind``, one rotor failure each: the latencies' distribution (vehicle clock)."""
    t0, load0 = time.monotonic(), os.getloadavg()[0]
    rows = []
    for i in range(n_faults):
        try:
            rows.append(_fdi_flight(kind, i))
        except (TimeoutError, RuntimeError, OSError) as exc:
            print(f"fdi {kind} flight {i}: {exc}", file=sys.stderr)
            continue
        print(f"fdi {kind} {i}: {json.dumps(rows[-1])}", file=sys.stderr)
    run = {"wall_s": round(time.monotonic() - t0, 1), "loadavg_1min": [round(load0, 2), round(os.getloadavg()[0], 2)]}
    if not rows:
        return {"flights": 0, "asked": n_faults, **run}
    lags = [r["sample_lag_ms"]["median"] for r in rows if r["sample_lag_ms"]]
    return {
        "flights": len(rows), "asked": n_faults, "misidentified": sum(r["identified"] != r["rotor"] for r in rows),
        "detection_ms": _ms([r["detection_s"] for r in rows]),
        "identification_ms": _ms([r["identification_s"] for r in rows]),
        "bank_detection_ms": _ms([r["bank"]["detection_latency_s"] for r in rows]),
        "bank_identification_ms": _ms([r["bank"]["identification_latency_s"] for r in rows]),
        "sample_lag_median_ms": None if not lags else {"median": round(statistics.median(lags), 2),
                                                         "max": round(max(lags), 2)},
        **run,
    }


def stream_landing_part(tmp: Path, fps: float, seconds: float) -> dict:
    """The landing's frame-to-command stages with the frame stream over UDP: `onboard fc-sim --pty` serves its
    camera (JPEG over UDP, PROTOCOL.md) and `onboard run --link uart:// --camera udp://` lands by it."""
    tmp.mkdir(parents=True, exist_ok=True)
    fc = subprocess.Popen([ONBOARD, "fc-sim", "--pty", "--camera-port", "0", "--camera-fps", f"{fps:g}",
                           "--pad-ne-m", "0,0"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    threading.Thread(target=lambda: [lines.append(x) for x in fc.stdout], daemon=True).start()
    try:
        _wait(lambda: any(x.startswith("fc-sim: UART flight computer") for x in lines), 120.0, "fc-sim")
        device = next(x for x in lines if x.startswith("fc-sim: UART flight computer")).split()[-1]
        stream = next(x for x in lines if x.startswith("fc-sim: camera frame stream on ")).split()[5]
        return landing_part(tmp, fps, seconds, "--link", f"uart://{device}", "--camera", stream)
    finally:
        fc.send_signal(signal.SIGINT)
        try:
            fc.wait(30)
        except subprocess.TimeoutExpired:
            fc.kill()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stream-s", type=float, default=10.0, help="seconds of counting the stream rate")
    ap.add_argument("--events", type=int, default=50, help="fault inject/clear pairs for the event latency")
    ap.add_argument("--landing-s", type=float, default=15.0, help="seconds of landing measured")
    ap.add_argument("--fps", type=float, default=60.0, help="simulated camera frame rate (frames/s)")
    ap.add_argument("--stream-fps", type=float, default=30.0, help="frame rate of the UDP frame stream (frames/s)")
    ap.add_argument("--faults", type=int, default=20, help="rotor failures injected per link, one flight each")
    ap.add_argument("--fdi-links", default="sim,uart,mavlink", help="links the FDI latencies are measured over "
                    "(comma-separated: sim, uart, mavlink)")
    ap.add_argument("--parts", default="stream,landing,landing-udp,fdi",
                    help="parts to run (comma-separated: stream, landing, landing-udp, fdi)")
    args = ap.parse_args()
    parts = set(args.parts.split(","))
    links = [k for k in args.fdi_links.split(",") if k]
    if not parts <= {"stream", "landing", "landing-udp", "fdi"} or not set(links) <= {"sim", "uart", "mavlink"}:
        ap.error(f"--parts {args.parts!r} / --fdi-links {args.fdi_links!r}: unknown names")
    if args.faults < 1:
        ap.error(f"--faults must be at least 1, got {args.faults}")
    out: dict = {}
    with tempfile.TemporaryDirectory() as d:
        if "stream" in parts:
            stream = stream_part(10, args.stream_s, args.events)
            print(f"stream: {json.dumps(stream)}", file=sys.stderr)
            out["event_to_client_ms"] = stream["event_to_client_ms"]
            out["stream_10_clients"] = {k: stream[k] for k in ("clients", "asked_rate_hz", "fdi_status_rate_hz",
                                                               "vehicle_state_rate_hz")}
        if "landing" in parts:
            landing = landing_part(Path(d) / "landing", args.fps, args.landing_s)
            print(f"landing: {json.dumps(landing)}", file=sys.stderr)
            out["frame_to_command_ms"] = landing["frame_to_command_ms"]
            out["frame_stages_ms"] = landing["frame_stages_ms"]
            out["runner_at_60fps"] = landing
        if "landing-udp" in parts:
            udp = stream_landing_part(Path(d) / "landing-udp", args.stream_fps, args.landing_s)
            print(f"landing over the frame stream: {json.dumps(udp)}", file=sys.stderr)
            out["frame_stream_udp"] = udp
        if "fdi" in parts:
            out["fdi_latency"] = {k: fdi_part(k, args.faults) for k in links}
    out["cpu_count"] = os.cpu_count()
    out["loadavg_1min_end"] = round(os.getloadavg()[0], 2)
    out["targets"] = {"event_to_client_p95_ms": 50, "stream_rate_hz_each_of_10": 50, "frame_to_command_median_ms": 15,
                      "frame_to_command_p95_ms": 30, "fdi_identification_median_ms": 40}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
