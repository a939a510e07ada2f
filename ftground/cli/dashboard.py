"""`ftground dashboard`: the browser dashboard of a running vehicle, or the replay of a flight log (viser;
web/dashboard.py)."""

from __future__ import annotations

import ipaddress
import signal
import tempfile
import threading
from pathlib import Path
from typing import Optional

import typer

from ftground.cli.common import fail
from ftground.cli.vehicle import Token, VehicleUrl
from onboard.client import DEFAULT_URL, VehicleClient, VehicleError, read_token


def dashboard(
    vehicle: VehicleUrl = DEFAULT_URL,
    token: Token = None,
    port: int = typer.Option(8080, "--port", min=1, max=65535, help="TCP port of the page."),
    host: str = typer.Option("127.0.0.1", "--host", help="Address to serve the page on. The default keeps it on "
                             "this machine; 0.0.0.0 (or this machine's address) lets other machines reach it, "
                             "with the controls of the token given here."),
    rate_hz: float = typer.Option(50.0, "--rate-hz", min=1.0, max=100.0, help="Rate asked of the vehicle for each "
                                  "periodic telemetry topic, Hz (FDI residuals, state); events are never limited."),
    window_s: float = typer.Option(30.0, "--window-s", min=2.0, max=600.0, help="Time span of the charts, s of "
                                   "vehicle time."),
    airframe: Optional[Path] = typer.Option(None, "--airframe", help="Airframe parameter file for the rotor "
                                            "positions (default: the shipped F550 hexarotor)."),
    camera: Optional[Path] = typer.Option(None, "--camera", help="Camera file for the frustum's field of view and "
                                          "mounting (default: the shipped SR305 file), as "
                                          "FILE, FILE#CAMERA or FILE#CAMERA@WIDTHxHEIGHT: #CAMERA picks one camera of a stereo "
                                          "file, @WIDTHxHEIGHT (px) gives the image size of a file that states "
                                          "none."),
    pad_file: Optional[Path] = typer.Option(None, "--pad", help="Pad layout (pad.yaml) drawn at true size where "
                                            "the simulator puts it (default: the paper's 0.8 m pad)."),
    replay: Optional[Path] = typer.Option(None, "--replay", metavar="LOG", help="Replay this flight log instead of "
                                          "showing a vehicle: the project's MCAP log (.mcap) or a PX4 ULog (.ulg, "
                                          "imported first as `ftground log import` does). No vehicle is needed; "
                                          "--vehicle and --token are not used."),
    home: Optional[str] = typer.Option(None, "--home", metavar="LAT,LON,ALT", help="Home of the take-off point for "
                                       "saving the planned mission as a .plan: latitude and longitude in degrees, "
                                       "altitude in m above sea level (the panel's field can give it too)."),
) -> None:
    """Serve the live dashboard of the vehicle at --vehicle (or the replay of --replay LOG) on http://HOST:PORT
    until Ctrl-C.

    3D world (east-north-up, 1 m grid): the pad at true size, the vehicle with its rotors coloured
    normal / injected / failed / tilted, its trail, the mission's waypoints, the camera frustum, and the pad
    as vision sees it against the simulator's truth. Charts: FDI residuals with the detection threshold
    (rad/s), altitude (m), velocity (m/s, NED). The latest camera image with the detected markers.
    Controls: upload and start a mission, land, abort, hold, inject a rotor failure. View: frame the mission,
    chase the vehicle, look down on it, or orbit freely. Plan on the ground: click to add waypoints, drag their
    gizmos (position and height, m), land on the pad; checked as `ftground mission validate` checks a file,
    uploaded to the vehicle or saved as a QGroundControl .plan. A replay has a timeline (play, pause, speed,
    scrub, s of vehicle time) and events that jump to their time.

    It only reads the vehicle's telemetry stream, so it works the same with a real vehicle, and it never
    opens a tunnel to the outside.
    """
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if host != "localhost":
            fail(f"--host {host!r} is not an IP address (e.g. 127.0.0.1, 0.0.0.0)")
    if home is not None:
        from onboard.mission import MissionError
        from web.planner import parse_home
        try:
            parse_home(home)
        except MissionError as exc:
            fail(f"--home: {exc}")
    client = rep = None
    tmp = None
    try:
        if replay is not None:
            tmp = tempfile.TemporaryDirectory(prefix="ftground-replay-")
            rep = load_replay(replay, window_s, Path(tmp.name))
        else:
            try:
                client = VehicleClient(vehicle, token if token is not None else read_token())
            except VehicleError as exc:
                fail(str(exc))
        dash = build_dashboard(client, host, port, rate_hz, window_s, airframe, camera, pad_file, replay=rep,
                               home=home)
        shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
        what = client.url if client is not None else f"the replay of {replay}"
        typer.echo(f"dashboard of {what} on http://{shown}:{dash.port} (Ctrl-C to stop)", err=True)
        _serve(dash)
    finally:
        if client is not None:
            client.close()
        if tmp is not None:
            tmp.cleanup()


def load_replay(path: Path, window_s: float = 30.0, workdir: Optional[Path] = None):
    """The replay of the flight log ``path`` (.mcap, or a PX4 .ulg imported into ``workdir`` first); a file that
    cannot be replayed exits with a one-line error."""
    from web.dashboard import TOPICS
    from web.replay import Replay, ReplayError

    if not path.is_file():
        fail(f"--replay {path}: no such file")
    if path.suffix.lower() == ".ulg":
        from ftground.logimport import UlogImportError, import_ulog
        out = (workdir or Path(tempfile.mkdtemp(prefix="ftground-replay-"))) / (path.stem + ".mcap")
        try:
            import_ulog(path, out)
        except UlogImportError as exc:
            fail(f"--replay: {exc}")
        except OSError as exc:
            fail(f"--replay {path}: {exc.strerror or exc}")
        path = out
    try:
        return Replay(path, TOPICS, window_s=window_s)
    except ReplayError as exc:
        fail(f"--replay: {exc}")


def _serve(dash) -> None:
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    dash.start()
    try:
        done.wait()
    except KeyboardInterrupt:
        pass
    finally:
        dash.stop()


def build_dashboard(client: Optional[VehicleClient], host: str = "127.0.0.1", port: int = 8080, rate_hz: float = 50.0,
                    window_s: float = 30.0, airframe: Optional[Path] = None, camera: Optional[Path] = None,
                    pad_file: Optional[Path] = None, replay=None, home: Optional[str] = None):
    """The dashboard of ``client``'s vehicle, serving (not yet started); bad files exit with a one-line error."""
    from onboard import params
    from onboard.flight.airframe import check_airframe
    from onboard.vision.camera_files import CameraFileError, default_camera_path, load_camera
    from onboard.vision.pad import PadError, PadLayout
    from web.dashboard import Dashboard

    try:
        af = params.load("airframe", airframe)
        geometry = check_airframe(af)
        cam = load_camera(camera or default_camera_path(),
                          on_warning=lambda m: typer.echo(f"warning: {m}", err=True))
        pad = PadLayout.load(pad_file) if pad_file is not None else PadLayout()
    except (params.ParamError, CameraFileError, PadError) as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"{exc.filename or ''}: {exc.strerror or exc}".lstrip(": "))
    try:
        return Dashboard(client, geometry=geometry, camera=cam, pad=pad, host=host, port=port, rate_hz=rate_hz,
                         window_s=window_s, gear_height_m=af["gear_height_m"], rotor_height_m=af["rotor_height_m"],
                         replay=replay, home=home)
    except OSError as exc:
        fail(f"cannot serve on {host}:{port}: {exc.strerror or exc}")
