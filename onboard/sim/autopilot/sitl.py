"""MAVLink SITL: the simulated vehicle as a PX4-like MAVLink autopilot (``onboard sitl``).

:class:`MavlinkSitl` puts a MAVLink 2 endpoint in front of a :class:`~onboard.sim.realtime.PacedWorld`
(the simulated vehicle and its flight-computer model, stepped in real time), with the FDI
observer bank and the reconfiguration running as in the onboard runner
(:func:`onboard.fdi.handling.fdi_update`). Ground stations and offboard programs connect to it as they
connect to PX4 SITL: MAVSDK (``udpin://127.0.0.1:14540``), QGroundControl, MAVProxy and
pymavlink (``udpin:127.0.0.1:14550``).

It is composed of one mixin per job (the package's docstring, :mod:`onboard.sim.autopilot`, lists
them); this module holds what ties them together: the state, the two threads (the receiver and the
50 Hz autopilot loop, which share ``_lock``), the report, and :func:`build_sitl`.

Camera: :func:`build_sitl` with ``camera_bind`` also serves the simulated downward camera (the pad lying at
``pad_ne_m``) as a frame stream, JPEG over UDP (:mod:`onboard.sources.stream`, PROTOCOL.md), which the
runner reads with ``--camera udp://HOST:PORT``; :meth:`MavlinkSitl.report` gives the truth of the flight
(touchdown, landing error from the pad).
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np

from onboard.mission import Home
from onboard.sim.autopilot.commands import CommandHandlers
from onboard.sim.autopilot.common import DEFAULT_HOME, LOOP_RATE_HZ, Coordinates, mavlink
from onboard.sim.autopilot.executor import MissionExecutor
from onboard.sim.autopilot.fdi import AutopilotFdi
from onboard.sim.autopilot.geofence import GeofenceGuard
from onboard.sim.autopilot.mission import MissionProtocol
from onboard.sim.autopilot.modes import ModeMachine
from onboard.sim.autopilot.navigator import Navigator
from onboard.sim.autopilot.parameters import ParameterProtocol
from onboard.sim.autopilot.telemetry import TelemetryScheduler
from onboard.sim.autopilot.transport import Transport


class MavlinkSitl(Transport, ModeMachine, CommandHandlers, ParameterProtocol, MissionProtocol, MissionExecutor,
                  Navigator, TelemetryScheduler, AutopilotFdi, GeofenceGuard, Coordinates):
    """The MAVLink autopilot in front of a started or not yet started ``world`` (the package's docstring).

    ``targets``: (host, port, profile) always sent to (profile ``onboard``: the offboard API link, ``normal``: a
    ground station; :mod:`~onboard.sim.autopilot.telemetry`); ``bind``: the local address of the socket.
    ``airframe``/``fdi``: the parameter sets of the FDI bank (``fdi_enabled`` False: no bank).
    """

    def __init__(self, world, *, airframe, fdi, home: Home = DEFAULT_HOME,
                 targets=(("127.0.0.1", 14540, "onboard"), ("127.0.0.1", 14550, "normal")), bind=("127.0.0.1", 0),
                 fdi_enabled: bool = True):
        self.world = world
        self.link = world.link()
        self.vehicle = world.vehicle
        self.origin = Home(*home)
        self.home = Home(*home)
        self.home_ned_m = np.zeros(3)
        self._init_fdi(airframe, fdi, fdi_enabled)
        self._init_params(fdi_enabled)
        self._init_transport(targets, bind)
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._init_telemetry()
        self._init_modes()
        self._init_navigator()
        self._init_missions()
        self._init_geofence()
        # faults and errors
        self.injected = []
        self.errors = 0
        self.frames = None  # the camera's frame stream (onboard.sources.stream.FrameStreamServer), if served
        self.pad_ne_m = (0.0, 0.0)  # where the simulated pad lies (north, east, m), for the camera and the report

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> None:
        self.world.on_sample(self._fdi_sample)  # the bank on each sample as it is made (autopilot.fdi)
        if not self.world.running:
            self.world.start()
        for name, target in (("rx", self._rx_loop), ("autopilot", self._autopilot_loop)):
            th = threading.Thread(target=target, name=f"sitl-{name}", daemon=True)
            th.start()
            self._threads.append(th)
        if self.frames is not None:
            self.frames.start()

    def stop(self) -> None:
        self._stop.set()
        if self.frames is not None:
            self.frames.stop()
        for th in self._threads:
            th.join(timeout=5.0)
        self.sock.close()

    def report(self) -> dict:
        """What happened, from the simulated world's truth: touchdown, landing error from the pad, faults, FDI."""
        v = self.vehicle
        out = {"t_s": v.t_s, "crash": self.world.crashed, "armed": self.armed,
               "pad_ne_m": list(self.pad_ne_m), "faults_injected": len(self.injected),
               "setpoints_received": self.setpoints_received, "errors": self.errors,
               "mission_items": len(self.missions[mavlink.MAV_MISSION_TYPE_MISSION]),
               "mission_items_reached": list(self.items_reached),
               "payload_done": list(self.payload_done), "camera_triggers": self.camera_triggers,
               "geofence_breaches": list(self.fence_breaches),
               "frames_sent": None if self.frames is None else self.frames.frames_sent}
        out.update(v.touchdown_report(self.pad_ne_m))
        self._fdi_report(out)
        return out

    # ------------------------------------------------------------------ the world
    def _estimate(self):
        with self.world.lock:
            return self.vehicle.estimate(), self.vehicle.imu.copy(), float(self.vehicle.fs.collective_n[0])

    # ------------------------------------------------------------------ the autopilot loop
    def _autopilot_loop(self) -> None:
        period = 1.0 / LOOP_RATE_HZ
        next_wall = time.monotonic()
        while not self._stop.is_set():
            try:
                with self._lock:
                    self._tick()
            except Exception as exc:  # keep flying; say what went wrong
                self.errors += 1
                self.statustext(mavlink.MAV_SEVERITY_ERROR, f"autopilot: {exc.__class__.__name__}: {exc}")
            next_wall += period
            delay = next_wall - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
            else:
                next_wall = time.monotonic()

    def _tick(self) -> None:
        self._fdi_tick()
        self._flight_logic()
        self._geofence_tick()
        self._step_nav()
        self._upload_timeout()
        self._telemetry()


def parse_home(text: str) -> Home:
    """``LAT,LON,ALT`` (degrees, degrees, m above sea level) as a :class:`Home`; ValueError when malformed."""
    try:
        lat, lon, alt = (float(x) for x in text.split(","))
    except ValueError:
        raise ValueError(f"--home must be LAT,LON,ALT (degrees, degrees, m above sea level), got {text!r}") from None
    if not (-89.0 <= lat <= 89.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
        raise ValueError(f"--home {text!r}: latitude must be within -89..89 deg, longitude -180..180 deg")
    return Home(lat, lon, alt)


def build_sitl(*, seed: int = 0, home: Home = DEFAULT_HOME, mavlink_port: int = 14540, gcs_port: int = 14550,
               bind=("127.0.0.1", 0), fdi_enabled: bool = True, wind_m_s: float | None = None,
               params: dict | None = None, camera_bind: tuple[str, int] | None = None, camera_fps: float = 30.0,
               camera=None, pad_ne_m: tuple[float, float] = (0.0, 0.0)) -> MavlinkSitl:
    """A :class:`MavlinkSitl` in front of a new :class:`PacedWorld` (neither started).

    ``camera_bind`` (host, port; port 0 picks one): serve the simulated downward camera (``camera``,
    default the shipped SR305 model) as a frame stream (:mod:`onboard.sources.stream`) at
    ``camera_fps``, with the pad lying at ``pad_ne_m`` (north, east in m from the take-off point).
    """
    from onboard import params as params_mod
    from onboard.sim.realtime import PacedWorld

    ps = {kind: (params or {}).get(kind) or params_mod.load(kind) for kind in ("airframe", "controller", "sim", "fdi")}
    world = PacedWorld(seed, ps["airframe"], ps["controller"], ps["sim"], fdi_rate_hz=ps["fdi"]["fdi_rate_hz"],
                       wind_m_s=wind_m_s)
    targets = [("127.0.0.1", port, profile) for port, profile in ((mavlink_port, "onboard"), (gcs_port, "normal"))
               if port]
    node = MavlinkSitl(world, airframe=ps["airframe"], fdi=ps["fdi"], home=home, targets=targets, bind=bind,
                       fdi_enabled=fdi_enabled)
    node.pad_ne_m = (float(pad_ne_m[0]), float(pad_ne_m[1]))
    if camera_bind is not None:
        from onboard.sim.camera_source import sim_camera_stream
        from onboard.vision.camera_files import default_camera_path, load_camera

        try:
            node.frames = sim_camera_stream(world, camera or load_camera(default_camera_path()), node.pad_ne_m,
                                            camera_fps, camera_bind, seed)
        except OSError:
            node.sock.close()
            raise
    return node
