"""The simulated world paced by the wall clock, behind the flight-link interface.

:class:`PacedWorld` steps a :class:`SimVehicle` (with its flight-computer model and
wind) in its own thread, one FDI period (4 ms) at a time, sleeping to keep sim time
with the wall clock; the modes and the wind move each runner period, as in lockstep. It stands where a real flight computer would: the onboard
runner reaches it only through :class:`RealtimeSimLink`, whose calls take the
world's lock, and through the stream of FDI samples (gyro and commands at
the FDI rate) that a real link would carry. The camera source reads the true
pose with :meth:`PacedWorld.truth_snapshot`.
"""

from __future__ import annotations

import collections
import math
import threading
import time

import numpy as np

from onboard import params as params_mod
from onboard.flight.reconfig import table_from_airframe
from onboard.links import FdiSample, LinkCapabilities
from onboard.sim.link import SimFlightLink
from onboard.msgs import Wind
from onboard.params import ParamSet
from onboard.sim.vehicle import SimVehicle
from onboard.sim.wind import WindModel

#: behind the wall clock by more than this, the world stops trying to catch up (counted as an overrun)
MAX_LAG_S = 0.25


class PacedWorld:
    """The simulated vehicle and its flight computer, stepped in real time by :meth:`start`'s thread."""

    def __init__(self, seed: int = 0, airframe: ParamSet | None = None, controller: ParamSet | None = None,
                 sim: ParamSet | None = None, fdi_rate_hz: int = 250, wind_m_s: float | None = None,
                 speed: float = 1.0):
        airframe = airframe or params_mod.load("airframe")
        controller = controller or params_mod.load("controller")
        sim = sim or params_mod.load("sim")
        if wind_m_s is not None:
            sim = sim.with_values(wind_speed_m_s=float(wind_m_s))
        if not speed > 0:
            raise ValueError(f"speed must be positive, got {speed}")
        seeds = np.random.SeedSequence(seed).spawn(2)
        self.vehicle = v = SimVehicle(airframe, controller, sim, np.random.default_rng(seeds[0]),
                                      reconfiguration=table_from_airframe(airframe))
        self.wind = WindModel.from_params(sim, v.block_steps * v.dt_s, np.random.default_rng(seeds[1]))
        self.sub_steps = sim["physics_rate_hz"] // fdi_rate_hz
        if self.sub_steps * fdi_rate_hz != sim["physics_rate_hz"] or v.block_steps % self.sub_steps:
            raise ValueError(f"FDI rate {fdi_rate_hz} Hz must divide the physics rate and be a multiple of the "
                             f"runner rate")
        self.period_s = v.block_steps * v.dt_s
        self.speed = speed
        self.lock = threading.RLock()
        self.samples: collections.deque[FdiSample] = collections.deque(maxlen=10_000)
        self.samples_dropped = 0
        self.overruns = 0
        self.ticks = 0
        self.tick_wall_s = time.monotonic()  # wall clock (time.monotonic) when the vehicle clock last moved
        self.crashed: str | None = None
        self._link = SimFlightLink(v)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._on_tick: list = []
        self._on_sample: list = []
        self._after_sample: list = []

    # ------------------------------------------------------------------ running
    def start(self) -> None:
        self._thread = threading.Thread(target=self._run, name="sim-world", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def on_tick(self, callback) -> None:
        """Call ``callback(world)`` after every world period, on the world's thread (under its lock)."""
        self._on_tick.append(callback)

    def on_sample(self, callback) -> None:
        """Call ``callback(sample)`` with every FDI sample as the flight computer makes it (each FDI period), on the
        world's thread (under its lock): a consumer that must not wait for the period's end (the SITL's own bank)."""
        self._on_sample.append(callback)

    def after_sample(self, callback) -> None:
        """Call ``callback(sample)`` with every FDI sample on the world's thread right after the world has let its lock
        go (the runner's bank takes the sample there: the world's other callers do not wait for it)."""
        self._after_sample.append(callback)

    def _run(self) -> None:
        """Each FDI period (4 ms at 250 Hz) on the wall clock: advance the vehicle by it and release its sample,
        so that whoever reads the samples has each as the flight computer makes it; the modes and the wind each
        world period, as the lockstep flight steps them. Between two FDI periods the lock is free: a command
        (a reconfiguration among them) takes effect at the next FDI period, not at the next world period."""
        v = self.vehicle
        n_sub = v.block_steps // self.sub_steps
        sub_period_s = self.sub_steps * v.dt_s
        k = 0
        next_wall = time.monotonic()
        while not self._stop.is_set():
            with self.lock:
                if k == 0:
                    v.wind_ned_m_s[:] = self.wind.step()
                v.advance(self.sub_steps)
                sample = self._link.fdi_sample()
                if len(self.samples) == self.samples.maxlen:
                    self.samples_dropped += 1
                self.samples.append(sample)
                k += 1
                if k == n_sub:
                    k = 0
                    v.update_modes(self.period_s)
                    if self.crashed is None and v.rotor_strike:
                        self.crashed = "rotor strike"
                    self.ticks += 1
                self.tick_wall_s = time.monotonic()
                for cb in self._on_sample:
                    cb(sample)
                if k == 0:
                    for cb in self._on_tick:
                        cb(self)
            for cb in self._after_sample:
                cb(sample)
            next_wall += sub_period_s / self.speed
            delay = next_wall - time.monotonic()
            if delay > 0:
                time.sleep(delay)  # at most an FDI period: the stop is seen at the next one (cheaper than Event.wait)
            elif -delay > MAX_LAG_S:
                self.overruns += 1
                next_wall = time.monotonic()

    # ------------------------------------------------------------------ what the outside sees
    def truth_snapshot(self) -> tuple[float, np.ndarray]:
        """(sim time s, a copy of the rigid-body state: position, velocity, quaternion, body rates)."""
        return self.truth_snapshot_wall()[:2]

    def truth_snapshot_wall(self) -> tuple[float, np.ndarray, float]:
        """:meth:`truth_snapshot` and the wall clock (``time.monotonic()``) at which the world reached that time."""
        with self.lock:
            return self.vehicle.t_s, self.vehicle.ws.rb.copy(), self.tick_wall_s

    def wind_message(self) -> Wind:
        with self.lock:
            return Wind(self.vehicle.t_s, tuple(self.vehicle.wind_ned_m_s.tolist()))

    def take_samples(self) -> list[FdiSample]:
        """The FDI samples produced since the last call, oldest first."""
        with self.lock:
            out = list(self.samples)
            self.samples.clear()
        return out

    def link(self) -> RealtimeSimLink:
        return RealtimeSimLink(self)


def _locked(name: str):
    base = getattr(SimFlightLink, name)

    def call(self, *args, **kwargs):
        with self.world.lock:
            return base(self, *args, **kwargs)

    call.__name__ = name
    call.__doc__ = base.__doc__
    return call


class RealtimeSimLink(SimFlightLink):
    """The flight link to a :class:`PacedWorld`: every call is made under the world's lock."""

    name = "sim"
    capabilities = LinkCapabilities(simulated=True, fdi_samples=True, motor_commands=True, telemetry_clock=True,
                                    heading=True, calls_on_arrival=True)

    def __init__(self, world: PacedWorld):
        super().__init__(world.vehicle)
        self.world = world
        self._fresh = threading.Event()
        self._listeners: list = []
        world.on_tick(self._ticked)
        world.after_sample(self._sampled)

    def _ticked(self, _world) -> None:
        self._fresh.set()
        for cb in self._listeners:
            cb("telemetry")

    def _sampled(self, _sample) -> None:
        for cb in self._listeners:
            cb("fdi")

    def on_arrival(self, callback) -> None:
        """``callback("fdi")`` with each FDI sample (outside the world's lock), ``callback("telemetry")`` each world
        period, on the world's thread as they are made (:meth:`onboard.links.FlightLink.on_arrival`)."""
        self._listeners.append(callback)

    def wait_telemetry(self, timeout_s: float) -> bool:
        """Block until the flight computer has sent new state (a world period has passed); False on timeout."""
        got = self._fresh.wait(timeout_s)
        self._fresh.clear()
        return got

    def fdi_samples(self) -> list[FdiSample]:
        return self.world.take_samples()

    def telemetry_age_s(self) -> float:
        """Wall-clock seconds since the world last stepped (a stopped or stalled world shows here)."""
        if self.world.ticks == 0:
            return math.inf  # not stepped yet (the first step may compile the simulator)
        return time.monotonic() - self.world.tick_wall_s

    for _name in ("vehicle_state", "imu", "motor_commands", "fdi_sample", "takeoff", "goto", "hold",
                  "set_velocity", "land", "disarm", "reconfigure", "inject_fault", "clear_fault"):
        locals()[_name] = _locked(_name)
    del _name


class PacedTruth:
    """The truth of a :class:`PacedWorld` for the runner (:class:`onboard.rt.WorldTruth`): the truth topics,
    a crash, the touchdown and landing error, and the pad, laid at each uploaded mission's land point
    unless it was fixed."""

    def __init__(self, world: PacedWorld, sim_camera, pad_fixed: bool):
        self.world, self.sim_camera, self.pad_fixed = world, sim_camera, pad_fixed

    @property
    def pad_ne_m(self) -> tuple[float, float]:
        return tuple(float(x) for x in self.sim_camera.pad_pos_ne_m)

    def publish(self, bus) -> None:
        w, v = self.world, self.world.vehicle
        with w.lock:
            truth, thrusts, alloc = v.truth(), v.motor_thrusts(), v.allocation_status()
        bus.publish("truth/vehicle_state", truth)
        bus.publish("truth/motor_thrusts", thrusts)
        bus.publish("fc/allocation_status", alloc)
        bus.publish("truth/wind", w.wind_message())

    def crashed(self) -> str | None:
        return self.world.crashed

    def touchdown_summary(self) -> dict:
        from onboard.sim.scenarios import landing_error_m

        td = self.world.vehicle.touchdown()
        if td is None:
            return {}
        return {"touchdown_t_s": td.t_s, "touchdown_speed_m_s": abs(td.vertical_speed_m_s),
                "landing_error_m": landing_error_m(td, self.pad_ne_m)}

    def publish_pad(self, bus) -> None:
        bus.publish("truth/pad", self.sim_camera.pad_truth(self.world.vehicle.t_s))

    def on_plan(self, plan, bus) -> None:
        if not self.pad_fixed:  # the operator lays the pad where the mission lands
            self.sim_camera.pad_pos_ne_m = np.array(plan.land_ne_m, dtype=float)
            self.publish_pad(bus)


def build_sim_runner(bus, *, seed: int = 0, camera=None, camera_source: str = "sim", camera_fps: float = 60.0,
                     pad=None, pad_ne_m: tuple[float, float] | None = None, wind_m_s: float | None = None,
                     allow_faults: bool = True, fdi_enabled: bool = True, params: dict | None = None):
    """The onboard runner flying a :class:`PacedWorld` (not started): ``(world, runner)``.

    ``camera`` is the camera model (default: the shipped SR305 file); ``camera_source`` "sim" renders
    the world, anything else is :func:`onboard.sources.open_source`'s (none: no vision, udp://: a frame
    stream, else an OpenCV device or video).
    ``pad_ne_m`` fixes where the simulated pad lies; None lays it at each uploaded mission's landing
    point (at 0, 0 until then). ``params``: parameter sets by kind to use instead of the shipped files.
    """
    from onboard.rt import Runner
    from onboard.sim.camera import SimCamera
    from onboard.sim.camera_source import SimCameraSource
    from onboard.sim.camera import MILD
    from onboard.sources import open_source
    from onboard.vision.camera_files import default_camera_path, load_camera
    from onboard.vision.pad import PadLayout

    ps = {kind: (params or {}).get(kind) or params_mod.load(kind)
          for kind in ("airframe", "controller", "sim", "fdi", "landing")}
    camera = camera or load_camera(default_camera_path())
    pad = pad or PadLayout()
    world = PacedWorld(seed, ps["airframe"], ps["controller"], ps["sim"], wind_m_s=wind_m_s,
                       fdi_rate_hz=ps["fdi"]["fdi_rate_hz"])
    sim_camera = SimCamera(camera, pad, pad_pos_ne_m=pad_ne_m or (0.0, 0.0))
    if camera_source == "sim":
        source = SimCameraSource(world, sim_camera, camera_fps, MILD, np.random.default_rng([seed, 1]))
    else:
        source = open_source(camera_source, lambda: world.vehicle.t_s, (camera.width, camera.height))
    runner = Runner(world.link(), camera, source, bus, airframe=ps["airframe"], controller=ps["controller"],
                    fdi=ps["fdi"], landing=ps["landing"], pad=pad, truth=PacedTruth(world, sim_camera, pad_ne_m is not None),
                    allow_faults=allow_faults, fdi_enabled=fdi_enabled)
    return world, runner
