"""The `onboard` command: what runs on the vehicle's companion computer.

`onboard run` is the real-time runner (onboard.rt) with its API (onboard.api);
`onboard sitl` serves the simulated vehicle as a PX4-like MAVLink autopilot
(onboard.sim.autopilot); `onboard params check` validates parameter files.
"""

from __future__ import annotations

import json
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
    """Validate FILE against the definitions of its kind and print every value with its unit and range."""
    try:
        ps = params.load(kind, file)
    except params.ParamError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2)
    table = Table("parameter", "value", "unit", "allowed", title=f"{file} ({kind}): valid")
    for key, value in ps.values.items():
        spec = ps.specs[key]
        table.add_row(key, str(list(value) if isinstance(value, tuple) else value), spec.unit, spec.range_text())
    Console().print(table)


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
                            "port 0 picks a free port. Bind 0.0.0.0 only on a trusted network."),
    no_api: bool = typer.Option(False, "--no-api", help="Run without the API."),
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
                                               "FileStorage or ROS camera_info YAML; default: the SR305's)."),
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
    fc_mission: bool = typer.Option(False, "--fc-mission", help="MAVLink: hand each mission's waypoints to the "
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
    flown down before the runner exits), the log is closed, and the report is printed.
    """
    from onboard.api import ApiServer, create_app
    from onboard.mission import MissionError, load_mission, validate
    from onboard.log import FlightLogWriter
    from onboard.topics import TOPICS
    from onboard.commands import CommandError, StartMission, UploadMission
    from onboard.sim.realtime import build_sim_runner
    from onboard.sources.opencv import CameraSourceError
    from onboard.sources.stream import FrameStreamError, parse_stream_url
    from onboard.statedir import load_or_create_token, state_dir as default_state_dir
    from onboard.vision.camera_files import CameraFileError, default_camera_path, load_camera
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
        cam = load_camera(camera_file or default_camera_path())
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
        writer = FlightLogWriter(log_path, metadata={"runner": "onboard run", "seed": str(seed),
                                                     "simulated": str(sim)})
    except OSError as exc:
        _fail(f"{exc.filename or sdir}: {exc.strerror or exc}")
    log_lock = threading.Lock()

    def to_log(topic: str, msg) -> None:
        if not TOPICS[topic].logged:
            return  # camera frames are for the stream, not the log
        with log_lock:
            if not writer.closed:
                writer.write(topic, msg)

    bus.subscribe_all(to_log)

    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    server = None
    if world is not None:
        world.start()
    runner.start()
    try:
        if not no_api:
            token, created = load_or_create_token(sdir)
            server = ApiServer(create_app(runner, token), host, port)
            try:
                port = server.start()
            except OSError as exc:
                stop.set()
                raise typer.Exit(_early_error(str(exc)))
            typer.echo(f"api: http://{host}:{port}  (token in {sdir / 'api_token'})")
            if created:
                typer.echo(f"token (printed once, stored owner-only): {token}")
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
        runner.stop()
        if world is not None:
            world.stop()
        else:
            runner.link.close()
        if server is not None:
            server.stop()
        with log_lock:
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


def _hardware_runner(link, bus, cam, camera, pad, allow_faults, airframe, controller, fdi, landing, fdi_enabled,
                     fc_mission=False):
    """A Runner over a connected flight link (closed again on a camera error), its camera stamped on the link's
    clock: a camera on this computer, or the frame stream of `onboard sitl` / `onboard fc-sim`."""
    from onboard.rt import Runner
    from onboard.sources import open_source
    from onboard.sources.opencv import CameraSourceError
    from onboard.sources.stream import FrameStreamError

    try:
        source = open_source(camera, link.now, (cam.width, cam.height))
    except (CameraSourceError, FrameStreamError, OSError) as exc:
        link.close()
        _fail(str(exc))
    return Runner(link, cam, source, bus, airframe=airframe, controller=controller, fdi=fdi, landing=landing,
                  pad=pad, allow_faults=allow_faults, fdi_enabled=fdi_enabled, fc_mission=fc_mission)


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
                                               "simulated camera (default: the SR305's)."),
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
            cam = load_camera(camera_file or default_camera_path())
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
