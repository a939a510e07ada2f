"""The `onboard` command: what runs on the vehicle's companion computer.

`onboard run` is the real-time runner (onboard.rt) with its API (onboard.api);
`onboard sitl` serves the simulated vehicle as a PX4-like MAVLink autopilot
(onboard.sim.autopilot); `onboard params check` validates parameter files.
"""

from __future__ import annotations

import json
import math
import re
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from onboard import params

app = typer.Typer(name="onboard", help="Onboard software of the fault-tolerant hexarotor.",
                  no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)
params_app = typer.Typer(help="Parameter files (airframe, controller, sim): units, ranges, values.",
                         no_args_is_help=True)
app.add_typer(params_app, name="params")


@params_app.command("check")
def check(
    file: Path = typer.Argument(..., help="Parameter file (YAML) to validate."),
    kind: str = typer.Option("airframe", "--kind", help=f"Kind of file: {', '.join(params.DEFINITIONS)}."),
) -> None:
    """Validate FILE against the definitions of its kind and print every value with its unit and range.

    An airframe is also checked for what makes it flyable (spins, rotor places, steering, hover thrust,
    the reconfiguration table): the same check every command that takes an airframe runs."""
    try:
        if kind == "airframe":
            from onboard.flight.airframe import load_airframe  # scipy: only when an airframe is checked

            ps = load_airframe(file)
        else:
            ps = params.load(kind, file)
    except params.ParamError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2)
    table = Table("parameter", "value", "unit", "allowed", title=f"{file} ({kind}): valid")
    for key, value in ps.values.items():
        spec = ps.specs[key]
        table.add_row(key, str(list(value) if isinstance(value, tuple) else value), spec.unit, spec.range_text())
    Console().print(table)


#: `onboard run` stopping: the link (or the simulated world) and the API get this long to close (s)
_CLOSE_S = 2.0


def _fail(message: str) -> None:
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(2)


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        _fail(f"--api must be HOST:PORT (e.g. 127.0.0.1:8765; port 0 picks a free one), got {text!r}")
    return host, int(port)


def _pair(text: str, what: str) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in text.split(","))
    except ValueError:
        _fail(f"{what} must be two numbers NORTH,EAST in metres, got {text!r}")
    return a, b


@app.command("run")
def run(
    sim: bool = typer.Option(False, "--sim", help="Fly the simulated vehicle (world, flight computer and camera "
                             "paced by the wall clock)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the simulated world (sensor noise, wind)."),
    api: str = typer.Option("127.0.0.1:8765", "--api", help="HOST:PORT to serve the onboard API on (API.md); "
                            "port 0 picks a free port. Any address but loopback (e.g. 0.0.0.0) makes it reachable "
                            "from other machines: a warning says so; serve it with --tls-cert/--tls-key there."),
    no_api: bool = typer.Option(False, "--no-api", help="Run without the API."),
    api_public_read: bool = typer.Option(False, "--api-public-read", help="Serve the API's reads (GET routes, the "
                                         "telemetry stream, the docs) to anyone who can reach it, without the token; "
                                         "changes still need it (API.md \"Authentication\")."),
    api_hostname: Optional[list[str]] = typer.Option(None, "--api-hostname", help="A name clients reach the API by "
                                                     "(e.g. drone.local; IP addresses and localhost always work); "
                                                     "a request whose Host names anything else is refused "
                                                     "(DNS rebinding). Repeatable."),
    tls_cert: Optional[Path] = typer.Option(None, "--tls-cert", help="PEM certificate to serve the API over HTTPS "
                                            "(and the stream over WSS) with; needs --tls-key."),
    tls_key: Optional[Path] = typer.Option(None, "--tls-key", help="PEM private key of --tls-cert."),
    api_timeout_s: float = typer.Option(10.0, "--api-timeout-s", help="Seconds a client has to send a request's "
                                        "headers, and again its body; a half-sent request is answered 408 and "
                                        "closed."),
    state_dir: Optional[Path] = typer.Option(None, "--state-dir", help="Folder of the API token and the logs "
                                             "(default $ONBOARD_STATE_DIR, $XDG_STATE_HOME/onboard or "
                                             "~/.local/state/onboard)."),
    log: Optional[Path] = typer.Option(None, "--log", help="Flight log to write (MCAP; default "
                                       "STATE_DIR/logs/flight-DATE-TIME.mcap)."),
    camera: str = typer.Option("sim", "--camera", help="Camera source: sim (with --sim), none (no vision: a "
                               "precision landing becomes a plain landing), udp://HOST:PORT (the frame stream of "
                               "`onboard sitl`, JPEG over UDP, PROTOCOL.md), a device number or /dev/videoN (V4L2), "
                               "or a video file."),
    camera_file: Optional[Path] = typer.Option(None, "--camera-file", help="Camera calibration file (OpenCV "
                                               "FileStorage YAML or XML, ROS camera_info, Kalibr, EuRoC; default: "
                                               "the SR305's), as FILE, FILE#CAMERA or FILE#CAMERA@WIDTHxHEIGHT: #CAMERA picks one "
                                               "camera of a stereo file (#1 for M1/D1, #cam0, #left); a file that "
                                               "states no image size takes the --camera's frame size, or "
                                               "@WIDTHxHEIGHT (px)."),
    accept_poor_calibration: bool = typer.Option(
        False, "--accept-poor-calibration", help="Fly with a camera file whose calibration is marked POOR "
        "(`ftground calibrate run` writes the verdict into it); without this such a file is refused. Status "
        "reports the file's verdict either way."),
    camera_fps: float = typer.Option(60.0, "--camera-fps", help="Frames per second of the simulated camera "
                                     "(the SR305 gives 60)."),
    link: str = typer.Option("sim", "--link", help="Flight link: sim (with --sim); mavlink://MAVSDK-URL (e.g. "
                             "mavlink://udpin:127.0.0.1:14540 for `onboard sitl` or PX4 SITL, "
                             "mavlink://serial:/dev/ttyTHS2:921600): MAVSDK, the flight computer runs its own FDI "
                             "(the runner's bank is off); or uart://DEVICE[:BAUD] (the paper's protocol, PROTOCOL.md; "
                             "default 921600 bit/s; `onboard fc-sim --pty` simulates the far end): the runner's FDI "
                             "bank runs on the flight computer's 250 Hz stream."),
    pad_ne_m: Optional[str] = typer.Option(None, "--pad-ne-m", help="Simulation: where the pad lies, NORTH,EAST "
                                           "in m from the take-off point (default: at each uploaded mission's "
                                           "landing point, else 0,0)."),
    wind_m_s: Optional[float] = typer.Option(None, "--wind-m-s", help="Simulation: mean wind speed in m/s "
                                             "(default: the sim parameter file's)."),
    allow_faults: bool = typer.Option(False, "--allow-faults", help="Allow fault injection through the API on "
                                      "a real vehicle (always allowed in simulation)."),
    no_fdi: bool = typer.Option(False, "--no-fdi", help="Run without the FDI observer bank (no reconfiguration)."),
    fc_mission: bool = typer.Option(False, "--fc-mission", help="MAVLink: hand each mission's waypoints, with its "
                                    "payload items (camera, gimbal, gripper, servo, relay) in their place, to the "
                                    "flight computer, which flies them in its own mission mode; the runner takes "
                                    "over for the landing (default: the runner flies them with offboard setpoints)."),
    mission: Optional[Path] = typer.Option(None, "--mission", help="Mission file to load at start (.plan, "
                                           ".waypoints, .yaml)."),
    start_mission: bool = typer.Option(False, "--start", help="Start the loaded --mission at once."),
    exit_after_landing: bool = typer.Option(False, "--exit-after-landing", help="Stop once the vehicle has "
                                            "landed (for scripts)."),
    duration_s: Optional[float] = typer.Option(None, "--duration-s", help="Stop after this many seconds."),
    json_out: bool = typer.Option(False, "--json", help="Print the final report as one JSON object, last."),
) -> None:
    """Run the onboard software in real time: camera acquisition, vision, control and FDI threads, the log, the API.

    Ctrl-C or SIGTERM stops it cleanly: a flying vehicle is commanded to hold and land (a simulated one is
    flown down before the runner exits), the log is closed, and the report is printed; within a few seconds
    on a real link in every link state (nothing is sent over a lost link). A flight computer silent for 1 s
    is a lost link (API.md "link_state"): the runner refuses commands, keeps reconnecting and says when the
    link has recovered; it resumes nothing by itself.
    """
    if (tls_cert is None) != (tls_key is None):
        _fail("--tls-cert and --tls-key go together: give both PEM files, or neither")
    if tls_cert is not None:
        import ssl

        try:  # first (before the imports), so that a bad file is one line now, not a server that does not start
            ssl.create_default_context(ssl.Purpose.CLIENT_AUTH).load_cert_chain(tls_cert, tls_key)
        except (OSError, ssl.SSLError) as exc:
            _fail(f"--tls-cert {tls_cert} / --tls-key {tls_key}: {getattr(exc, 'strerror', None) or exc}")
    if not (0.5 <= api_timeout_s <= 600):
        _fail(f"--api-timeout-s must be in [0.5, 600] s, got {api_timeout_s}")
    for name in api_hostname or ():
        if not re.fullmatch(r"[A-Za-z0-9]([A-Za-z0-9.-]*[A-Za-z0-9])?", name):
            _fail(f"--api-hostname {name!r} is not a host name (letters, digits, dots and dashes; no port)")
    from onboard.api import ApiServer, create_app, is_local_address
    from onboard.mission import MissionError, load_mission, validate
    from onboard.log import FlightLogWriter, LogPump
    from onboard.commands import CommandError, StartMission, UploadMission
    from onboard.sim.realtime import build_sim_runner
    from onboard.sources.opencv import CameraSourceError
    from onboard.sources.stream import FrameStreamError, parse_stream_url
    from onboard.statedir import TOKEN_FILE_NAME, load_or_create_token, state_dir as default_state_dir
    from onboard.vision.camera_files import CameraFileError, default_camera_path, read_camera_file
    from onboard.vision.pad import PadLayout


    if not sim and (link == "sim" or camera == "sim"):
        _fail("--link sim and --camera sim need --sim; a real vehicle needs --link and --camera")
    mavsdk_url = None
    if link.startswith("mavlink://"):
        from onboard.links.mavsdk_link import mavsdk_url as to_mavsdk_url

        if sim:
            _fail("--sim flies the simulated link: leave out --link mavlink://..., or fly `onboard sitl` without --sim")
        try:
            mavsdk_url = to_mavsdk_url(link)
        except ValueError as exc:
            _fail(str(exc))
    uart = None
    if link.startswith("uart://"):
        if sim:
            _fail("--sim flies the simulated link: leave out --link uart://..., or fly `onboard fc-sim` without --sim")
        uart = _uart_device(link)
    elif link != "sim" and mavsdk_url is None:
        _fail(f"--link {link!r}: sim, mavlink://MAVSDK-URL or uart://DEVICE[:BAUD]")
    if camera.startswith("udp://"):
        try:
            parse_stream_url(camera)
        except FrameStreamError as exc:
            _fail(str(exc))
    if not (camera_fps > 0 and camera_fps <= 240):
        _fail(f"--camera-fps must be in (0, 240], got {camera_fps}")
    if duration_s is not None and not duration_s > 0:
        _fail(f"--duration-s must be positive, got {duration_s}")
    if start_mission and mission is None:
        _fail("--start needs --mission FILE")
    host, port = _host_port(api)
    sdir = state_dir or default_state_dir()
    try:
        camfile = read_camera_file(camera_file or default_camera_path(), on_warning=_warn)
        calibration = _calibration_quality(camera_file or default_camera_path(), camfile.extra,
                                           accept_poor_calibration)
        # a file without an image size waits for the frames of a real camera (_hardware_runner)
        cam = camfile if camfile.size is None and not sim and camera != "none" else camfile.model()
        landing = params.load("landing")
        airframe, controller, fdi = params.load("airframe"), params.load("controller"), params.load("fdi")
        plan = None
        if mission is not None:
            plan = load_mission(mission)
            validate(plan)
    except (CameraFileError, params.ParamError, MissionError, OSError) as exc:
        _fail(str(exc))
    pad = PadLayout()
    pad_fixed = pad_ne_m is not None
    pad_ne = _pair(pad_ne_m, "--pad-ne-m") if pad_fixed else None

    from onboard.bus import Bus

    bus = Bus()
    if fc_mission and mavsdk_url is None:
        _fail("--fc-mission needs --link mavlink://... (the flight computer's mission mode)")
    if mavsdk_url is not None:
        world, runner = _mavsdk_runner(mavsdk_url, bus, cam, camera, pad, allow_faults, airframe, controller, fdi,
                                       landing, fc_mission)
    elif uart is not None:
        world, runner = _uart_runner(uart, bus, cam, camera, pad, allow_faults, airframe, controller, fdi, landing,
                                     not no_fdi)
    else:
        try:
            world, runner = build_sim_runner(
                bus, seed=seed, camera=cam, camera_source=camera, camera_fps=camera_fps, pad=pad,
                pad_ne_m=pad_ne, wind_m_s=wind_m_s,
                allow_faults=allow_faults, fdi_enabled=not no_fdi,
                params={"airframe": airframe, "controller": controller, "fdi": fdi, "landing": landing})
        except (CameraSourceError, FrameStreamError) as exc:
            _fail(str(exc))
    try:
        sdir.mkdir(parents=True, exist_ok=True)
        log_path = log or sdir / "logs" / time.strftime("flight-%Y%m%d-%H%M%S.mcap")
        log_path.parent.mkdir(parents=True, exist_ok=True)
        # the log's place on the globe (foxglove.LocationFix): the mission's home, else the simulator's
        log_home = getattr(plan, "home", None)
        if log_home is None and sim:
            from onboard.sim.autopilot.common import DEFAULT_HOME as log_home
        writer = FlightLogWriter(log_path, metadata={"runner": "onboard run", "seed": str(seed),
                                                     "simulated": str(sim), "home": str(log_home)}, home=log_home)
    except OSError as exc:
        _fail(f"{exc.filename or sdir}: {exc.strerror or exc}")
    log_lock = threading.Lock()
    log_pump = LogPump(writer, log_lock)
    bus.subscribe_all(log_pump.put)  # camera frames: the writer logs them only as foxglove images, thinned

    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    server = None
    if world is not None:
        world.start()
    runner.camera_calibration = calibration
    runner.start()
    try:
        if not no_api:
            token, _ = load_or_create_token(sdir)
            server = ApiServer(create_app(runner, token, public_read=api_public_read, hostnames=api_hostname or ()),
                               host, port, tls_cert=tls_cert, tls_key=tls_key, request_timeout_s=api_timeout_s)
            try:
                port = server.start()
            except OSError as exc:
                stop.set()
                raise typer.Exit(_early_error(str(exc)))
            # the token itself is never printed (logs and terminals are read by others): its file is owner-only
            typer.echo(f"api: {server.scheme}://{host}:{port}  (token in {sdir / TOKEN_FILE_NAME}"
                       + ("; reads are public" if api_public_read else "") + ")")
            if not is_local_address(host):
                typer.echo(f"warning: the API on {host}:{port} is reachable from other machines; anyone there who "
                           + ("can reach it reads the vehicle's telemetry, and anyone who " if api_public_read
                              else "") + "has the token commands it"
                           + ("" if tls_cert else "; without --tls-cert/--tls-key the token and the telemetry cross "
                              "the network in clear text (or keep --api on 127.0.0.1 behind an SSH tunnel or a TLS "
                              "reverse proxy, API.md)"), err=True)
        typer.echo(f"log: {log_path}")
        sys.stdout.flush()
        if plan is not None:
            runner.command(UploadMission(plan))
            if start_mission:
                runner.command(StartMission())
        t_end = None if duration_s is None else time.monotonic() + duration_s
        while not stop.is_set():
            if runner.error is not None:
                typer.echo(f"error: the runner stopped: {runner.error}", err=True)
                break
            if exit_after_landing and runner.mission_state in ("landed", "crashed"):
                time.sleep(1.0)
                break
            if t_end is not None and time.monotonic() >= t_end:
                break
            stop.wait(0.1)
    except CommandError as exc:
        typer.echo(f"error: {exc}", err=True)
    finally:
        runner.stop()  # bounded on a real vehicle, in every link state (onboard.rt); a simulated one is flown down
        # the link (or the world) and the API close side by side, within _CLOSE_S; the log is finalised after them
        closers = [threading.Thread(target=world.stop if world is not None else runner.link.close, daemon=True)]
        if server is not None:
            closers.append(threading.Thread(target=server.stop, daemon=True))
        t_closed = time.monotonic() + _CLOSE_S
        for th in closers:
            th.start()
        for th in closers:
            th.join(max(0.0, t_closed - time.monotonic()))
        log_pump.close()  # what was published so far is written
        with log_lock:
            try:  # the runner's own figures (frames, overruns, FDI latencies) for `ftground log summary`
                writer.write_metadata("onboard.run.report", {"json": json.dumps(runner.report(), default=str)})
            except Exception as exc:  # a report that cannot be built must not cost the log its summary
                typer.echo(f"warning: the runner's report is not in the log ({type(exc).__name__}: {exc})", err=True)
            writer.close()
    report = runner.report()
    report["log"] = str(log_path)
    if json_out:
        sys.stdout.write(json.dumps(report, default=str) + "\n")
    else:
        typer.echo(f"stopped: mission {report['mission_state']}"
                   + (f", landing error {100 * report['landing_error_m']:.1f} cm" if "landing_error_m" in report
                      else "") + f"; log {log_path}")
    if runner.error is not None:
        raise typer.Exit(1)


def _mavsdk_runner(url, bus, cam, camera, pad, allow_faults, airframe, controller, fdi, landing, fc_mission):
    """(None, a Runner over a connected MavsdkLink): no world; the runner's FDI bank is off (the FC runs its own)."""
    from onboard.links.mavsdk_link import MavsdkLink

    typer.echo(f"link: MAVSDK {url}: waiting for the autopilot")
    sys.stdout.flush()
    try:
        link = MavsdkLink(url).connect()
    except Exception as exc:
        _fail(f"--link mavlink://{url}: {exc}")
    return None, _hardware_runner(link, bus, cam, camera, pad, allow_faults, airframe, controller, fdi, landing,
                                  fdi_enabled=False, fc_mission=fc_mission)


def _calibration_quality(path, extra: dict, accept_poor: bool) -> dict:
    """What the camera file says of its calibration; a POOR one is refused unless the operator accepts it."""
    from onboard.vision.camera_files import CameraFileError

    verdict = extra.get("calibration_verdict")
    verdict = verdict if verdict in ("good", "usable", "poor") else None
    rms = extra.get("rms_reprojection_error_px")
    rms = float(rms) if isinstance(rms, (int, float)) and math.isfinite(float(rms)) else None
    if verdict == "poor" and not accept_poor:
        raise CameraFileError(f"{path}: the calibration in this file is marked POOR"
                              + ("" if rms is None else f" (RMS reprojection error {rms:.3f} px)")
                              + ": recalibrate (`ftground calibrate run`) or start with --accept-poor-calibration")
    if verdict == "poor":
        _warn(f"{path}: flying with a calibration marked POOR (--accept-poor-calibration)")
    return {"file": str(path), "verdict": verdict, "rms_px": rms, "accepted": verdict != "poor" or accept_poor}


def _hardware_runner(link, bus, cam, camera, pad, allow_faults, airframe, controller, fdi, landing, fdi_enabled,
                     fc_mission=False):
    """A Runner over a connected flight link (closed again on a camera error), its camera stamped on the link's
    clock: a camera on this computer, or the frame stream of `onboard sitl` / `onboard fc-sim`."""
    from onboard.rt import Runner
    from onboard.sources import open_source
    from onboard.sources.opencv import CameraSourceError
    from onboard.sources.stream import FrameStreamError
    from onboard.vision.camera_files import CameraFile, CameraFileError

    source = None
    try:
        source = open_source(camera, link.now, None if isinstance(cam, CameraFile) else (cam.width, cam.height))
        if isinstance(cam, CameraFile):  # the camera file states no image size: the camera's frames give it
            cam = cam.model(_frame_size(source, camera))
    except (CameraSourceError, FrameStreamError, CameraFileError, OSError) as exc:
        if source is not None:
            source.close()
        link.close()
        _fail(str(exc))
    return Runner(link, cam, source, bus, airframe=airframe, controller=controller, fdi=fdi, landing=landing,
                  pad=pad, allow_faults=allow_faults, fdi_enabled=fdi_enabled, fc_mission=fc_mission)


def _frame_size(source, spec: str, timeout_s: float = 30.0) -> tuple[int, int]:
    """(width, height) px of a camera source's frames: an OpenCV camera or video says it when opened, a frame
    stream with its first frame (waited for up to ``timeout_s``)."""
    from onboard.sources.opencv import CameraSourceError, OpenCvSource

    if isinstance(source, OpenCvSource):
        return source.frame_size
    box: list = []
    reader = threading.Thread(target=lambda: box.append(source.read()), daemon=True)
    reader.start()
    reader.join(timeout_s)
    if not box or box[0] is None:
        raise CameraSourceError(f"--camera {spec}: no frame came in {timeout_s:g} s to take the image size from "
                                "(the camera file states none): give it as --camera-file FILE@WIDTHxHEIGHT")
    height, width = box[0].image.shape[:2]
    source.size = (width, height)  # later frames of another size are an error, as with a stated size
    return width, height


def _warn(message: str) -> None:
    typer.echo(f"warning: {message}", err=True)


def _uart_device(link: str) -> tuple[str, int]:
    """``uart:///dev/ttyTHS2:921600`` -> (device, baud); the baud defaults to 921600."""
    rest = link[len("uart://"):]
    device, sep, baud = rest.rpartition(":")
    if not sep or not baud.isdigit():
        device, baud = rest, "921600"
    if not device or int(baud) <= 0:
        _fail(f"--link {link!r}: expected uart://DEVICE[:BAUD], e.g. uart:///dev/ttyTHS2:921600")
    return device, int(baud)


def _uart_runner(uart, bus, cam, camera, pad, allow_faults, airframe, controller, fdi, landing, fdi_enabled):
    """(None, a Runner over the paper's UART link): the runner's FDI bank runs on the FC's 250 Hz stream."""
    from onboard.links.uart import LinkError, UartCompanionLink

    device, baud = uart
    typer.echo(f"link: UART {device} at {baud} bit/s: waiting for the flight computer")
    sys.stdout.flush()
    try:
        link = UartCompanionLink.open(device, baud)
    except OSError as exc:  # serial.SerialException is an OSError
        _fail(f"--link uart://{device}: {exc}")
    try:
        link.wait_for_telemetry(20.0)
    except LinkError as exc:
        link.close()
        _fail(f"--link uart://{device}: {exc}")
    return None, _hardware_runner(link, bus, cam, camera, pad, allow_faults, airframe, controller, fdi, landing,
                                  fdi_enabled)


def _wait_first_step(stepped, stop: threading.Event, timeout_s: float = 300.0) -> None:
    """Say "ready" only once the simulated vehicle has stepped: on a fresh checkout the first step compiles
    the simulator (numba, 15 s or more), and a ground station would hear nothing meanwhile."""
    t_end = time.monotonic() + timeout_s
    while not stepped() and not stop.is_set() and time.monotonic() < t_end:
        stop.wait(0.05)


def _early_error(message: str) -> int:
    typer.echo(f"error: {message}", err=True)
    return 2


@app.command("sitl")
def sitl(
    mavlink_port: int = typer.Option(14540, "--mavlink-port", help="UDP port on 127.0.0.1 to send to for the "
                                     "offboard API (MAVSDK: udpin://127.0.0.1:PORT); 0: none."),
    gcs_port: int = typer.Option(14550, "--gcs-port", help="UDP port on 127.0.0.1 to send to for a ground "
                                 "station (QGroundControl, MAVProxy, pymavlink udpin:127.0.0.1:PORT); 0: none."),
    seed: int = typer.Option(0, "--seed", help="Seed of the simulated world (sensor noise, wind)."),
    home: str = typer.Option("47.397742,8.545594,488.0", "--home", help="Take-off point LAT,LON,ALT (degrees, "
                             "degrees, m above sea level); PX4 SITL's by default."),
    bind: str = typer.Option("127.0.0.1:0", "--bind", help="HOST:PORT the MAVLink socket listens on (port 0: a "
                             "free one); it also answers whoever sends to it."),
    wind_m_s: Optional[float] = typer.Option(None, "--wind-m-s", help="Mean wind speed in m/s (default: the sim "
                                             "parameter file's)."),
    no_fdi: bool = typer.Option(False, "--no-fdi", help="Run without the FDI observer bank (no reconfiguration)."),
    camera_port: int = typer.Option(5600, "--camera-port", help="UDP port (on the --bind host) of the simulated "
                                    "camera's frame stream, for `onboard run --camera udp://HOST:PORT` (JPEG over "
                                    "UDP, PROTOCOL.md); 0: a free one (printed). Frames are rendered only while a "
                                    "receiver listens."),
    no_camera: bool = typer.Option(False, "--no-camera", help="Serve no camera frames."),
    camera_fps: float = typer.Option(30.0, "--camera-fps", help="Frames per second of the frame stream."),
    camera_file: Optional[Path] = typer.Option(None, "--camera-file", help="Camera calibration file of the "
                                               "simulated camera (default: the SR305's), as "
                                               "FILE, FILE#CAMERA or FILE#CAMERA@WIDTHxHEIGHT: #CAMERA picks one camera of a "
                                               "stereo file, @WIDTHxHEIGHT (px) gives the image size of a file "
                                               "that states none."),
    pad_ne_m: str = typer.Option("0,0", "--pad-ne-m", help="Where the landing pad lies, NORTH,EAST in m from the "
                                 "take-off point (what the camera sees; the report's landing error is from it)."),
    json_out: bool = typer.Option(False, "--json", help="Print the final report (truth: touchdown, landing error "
                                  "from the pad, faults, FDI) as one JSON object, last."),
) -> None:
    """Run the simulated vehicle as a PX4-like MAVLink autopilot (onboard.sim.autopilot) until Ctrl-C.

    With the camera on (the default), the simulated downward camera is served as a frame stream that
    `onboard run --link mavlink://udpin:127.0.0.1:14540 --camera udp://127.0.0.1:5600` lands by.
    """
    from onboard.sim.autopilot import build_sitl, parse_home
    from onboard.vision.camera_files import CameraFileError, default_camera_path, load_camera

    try:
        home_pos = parse_home(home)
    except ValueError as exc:
        _fail(str(exc))
    host, _, port_text = bind.rpartition(":")
    if not host or not port_text.isdigit() or int(port_text) > 65535:
        _fail(f"--bind must be HOST:PORT (e.g. 127.0.0.1:0), got {bind!r}")
    port = int(port_text)
    for what, p in (("--mavlink-port", mavlink_port), ("--gcs-port", gcs_port), ("--camera-port", camera_port)):
        if not 0 <= p <= 65535:
            _fail(f"{what} must be a UDP port 0..65535, got {p}")
    if not 0 < camera_fps <= 120:
        _fail(f"--camera-fps must be in (0, 120], got {camera_fps}")
    pad = _pair(pad_ne_m, "--pad-ne-m")
    cam = None
    if not no_camera:
        try:
            cam = load_camera(camera_file or default_camera_path(), on_warning=_warn)
        except CameraFileError as exc:
            _fail(str(exc))
    try:
        node = build_sitl(seed=seed, home=home_pos, mavlink_port=mavlink_port, gcs_port=gcs_port, bind=(host, port),
                          fdi_enabled=not no_fdi, wind_m_s=wind_m_s, pad_ne_m=pad,
                          camera_bind=None if no_camera else (host, camera_port), camera_fps=camera_fps, camera=cam)
    except OSError as exc:
        _fail(f"cannot open the MAVLink socket on {bind} or the camera's on port {camera_port}: {exc}")
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    node.start()
    _wait_first_step(lambda: node.world.ticks > 0, stop)
    if node.frames is not None:
        a = node.frames.address
        typer.echo(f"sitl: camera frame stream on udp://{a[0]}:{a[1]} ({camera_fps:g} fps, {cam.width}x{cam.height} "
                   f"JPEG), pad at {pad[0]:g},{pad[1]:g} m north,east")
    targets = ", ".join(f"127.0.0.1:{p}" for p in (mavlink_port, gcs_port) if p) or "nobody"
    typer.echo(f"sitl: MAVLink autopilot (system 1, PX4 modes) on udp {node.address[0]}:{node.address[1]}, "
               f"sending to {targets}; home {home_pos.lat_deg:.7f},{home_pos.lon_deg:.7f},{home_pos.alt_amsl_m:g}")
    sys.stdout.flush()
    try:
        while not stop.is_set():
            stop.wait(0.2)
    finally:
        node.stop()
        node.world.stop()
    typer.echo(f"sitl: stopped at t={node.vehicle.t_s:.1f} s, {node.setpoints_received} setpoints, "
               f"{len(node.injected)} faults injected, {node.errors} errors")
    if json_out:
        sys.stdout.write(json.dumps(node.report(), default=str) + "\n")


@app.command("fc-sim")
def fc_sim(
    device: Optional[str] = typer.Argument(None, help="Serial device or pyserial URL of the flight computer's end "
                                           "(e.g. /dev/ttyUSB0); leave it out with --pty."),
    pty: bool = typer.Option(False, "--pty", help="Make a null-modem cable in software (two pseudo-terminals) and "
                             "print the companion's device, for `onboard run --link uart://DEVICE`."),
    baud: int = typer.Option(921600, "--baud", help="Line speed in bit/s (a pseudo-terminal ignores it)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the simulated world (sensor noise, wind)."),
    wind_m_s: Optional[float] = typer.Option(None, "--wind-m-s", help="Mean wind speed in m/s (default: the sim "
                                             "parameter file's)."),
    camera_port: int = typer.Option(5600, "--camera-port", help="UDP port on 127.0.0.1 of the simulated camera's "
                                    "frame stream (`onboard run --camera udp://127.0.0.1:PORT`); 0: a free one."),
    no_camera: bool = typer.Option(False, "--no-camera", help="Serve no camera frames."),
    camera_fps: float = typer.Option(30.0, "--camera-fps", help="Frames per second of the frame stream."),
    pad_ne_m: str = typer.Option("0,0", "--pad-ne-m", help="Where the landing pad lies, NORTH,EAST in m from the "
                                 "take-off point."),
    json_out: bool = typer.Option(False, "--json", help="Print the final report (truth: touchdown, landing error "
                                  "from the pad, failure state) as one JSON object, last."),
) -> None:
    """Run the simulated vehicle behind the paper's UART protocol (PROTOCOL.md), the flight computer's end, until
    Ctrl-C: attitude, velocity, IMU and motor commands at 250 Hz, position at 50 Hz; velocity, reconfiguration and
    flight commands from the companion; the link-loss failsafe (hold after 0.5 s of silence, land 3 s later)."""
    from onboard.links.uart import open_port
    from onboard.links.uart_protocol import PROTOCOL_VERSION
    from onboard.sim.uart_fc import PtyNullModem, UartFlightComputer

    if (device is None) == (not pty):
        _fail("give the flight computer's serial DEVICE, or --pty (not both)")
    if not 0 <= camera_port <= 65535:
        _fail(f"--camera-port must be a UDP port 0..65535, got {camera_port}")
    if not 0 < camera_fps <= 120:
        _fail(f"--camera-fps must be in (0, 120], got {camera_fps}")
    if baud <= 0:
        _fail(f"--baud must be positive, got {baud}")
    pad = _pair(pad_ne_m, "--pad-ne-m")
    cable = PtyNullModem() if pty else None
    fc_device = cable.port_names[0] if cable is not None else device
    try:
        fc = UartFlightComputer.simulated(open_port(fc_device, baud, 0.05), seed, wind_m_s=wind_m_s)
    except (OSError, ValueError) as exc:  # serial.SerialException is an OSError
        if cable is not None:
            cable.close()
        _fail(f"{fc_device}: {exc}")
    frames = None
    if not no_camera:
        from onboard.sim.camera_source import sim_camera_stream
        from onboard.vision.camera_files import default_camera_path, load_camera

        try:
            frames = sim_camera_stream(fc, load_camera(default_camera_path()), pad, camera_fps,
                                       ("127.0.0.1", camera_port), seed)
        except OSError as exc:
            fc.close()
            _fail(f"cannot open the camera's UDP port {camera_port}: {exc}")
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    fc.start(realtime=True)
    _wait_first_step(lambda: fc.vehicle.step_count > 0 or fc.error is not None, stop)
    if frames is not None:
        frames.start()
        typer.echo(f"fc-sim: camera frame stream on udp://{frames.address[0]}:{frames.address[1]} "
                   f"({camera_fps:g} fps), pad at {pad[0]:g},{pad[1]:g} m north,east")
    where = f"companion device {cable.port_names[1]}" if cable is not None else f"on {fc_device}"
    typer.echo(f"fc-sim: UART flight computer (protocol version {PROTOCOL_VERSION}), {where}")
    sys.stdout.flush()
    try:
        while not stop.is_set() and fc.error is None:
            stop.wait(0.2)
    finally:
        if frames is not None:
            frames.stop()
        fc.close()
        if cable is not None:
            cable.close()
    typer.echo(f"fc-sim: stopped at t={fc.vehicle.t_s:.1f} s" + ("" if fc.error is None else f": {fc.error}"))
    if json_out:
        report = fc.report(pad)
        report["frames_sent"] = None if frames is None else frames.frames_sent
        sys.stdout.write(json.dumps(report, default=str) + "\n")
    if fc.error is not None:
        raise typer.Exit(1)


if __name__ == "__main__":
    app()
