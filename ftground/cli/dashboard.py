"""`ftground dashboard`: the browser dashboard of a running vehicle (viser; web/dashboard.py)."""

from __future__ import annotations

import ipaddress
import signal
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
) -> None:
    """Serve the live dashboard of the vehicle at --vehicle on http://HOST:PORT until Ctrl-C.

    3D world (east-north-up, 1 m grid): the pad at true size, the vehicle with its rotors coloured
    normal / injected / failed / tilted, its trail, the mission's waypoints, the camera frustum, and the pad
    as vision sees it against the simulator's truth. Charts: FDI residuals with the detection threshold
    (rad/s), altitude (m), velocity (m/s, NED). The latest camera image with the detected markers.
    Controls: upload and start a mission, land, abort, hold, inject a rotor failure.

    It only reads the vehicle's telemetry stream, so it works the same with a real vehicle, and it never
    opens a tunnel to the outside.
    """
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if host != "localhost":
            fail(f"--host {host!r} is not an IP address (e.g. 127.0.0.1, 0.0.0.0)")
    try:
        client = VehicleClient(vehicle, token if token is not None else read_token())
    except VehicleError as exc:
        fail(str(exc))
    dash = build_dashboard(client, host, port, rate_hz, window_s, airframe, camera, pad_file)
    shown = "127.0.0.1" if host in ("0.0.0.0", "::") else host
    typer.echo(f"dashboard of {client.url} on http://{shown}:{dash.port} (Ctrl-C to stop)", err=True)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    dash.start()
    try:
        done.wait()
    except KeyboardInterrupt:
        pass
    finally:
        dash.stop()
        client.close()


def build_dashboard(client: VehicleClient, host: str = "127.0.0.1", port: int = 8080, rate_hz: float = 50.0,
                    window_s: float = 30.0, airframe: Optional[Path] = None, camera: Optional[Path] = None,
                    pad_file: Optional[Path] = None):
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
                         window_s=window_s, gear_height_m=af["gear_height_m"], rotor_height_m=af["rotor_height_m"])
    except OSError as exc:
        fail(f"cannot serve on {host}:{port}: {exc.strerror or exc}")
