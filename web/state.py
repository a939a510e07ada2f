"""What the dashboard knows, built only from telemetry messages (API.md "Telemetry stream").

:class:`DashboardState` ingests the stream's typed messages (``(topic, message)`` as
:meth:`onboard.client.VehicleClient.telemetry` yields them, the dataclasses of
:mod:`onboard.msgs`) and answers what to draw: the trail, the chart series over a
bounded time window, the state of every rotor, and the notifications to raise,
each exactly once per event. It holds no sockets, threads or viser objects, so
every rule here is tested without a browser. It is not thread-safe: the wiring
(``web.dashboard``) holds a lock around it.

Frames and units: NED positions (m), vehicle time ``t_s`` (s), residuals (rad/s),
rotors numbered 1..6 (CONVENTIONS.md); display-frame conversion lives in
``web.frames``.
"""

from __future__ import annotations

import base64
import enum
import math
from collections import deque
from dataclasses import dataclass

import cv2
import numpy as np

from onboard.msgs import fault_text
from onboard.flight.geometry import N_ROTORS, rotor_index
from onboard.msgs import (AllocationStatus, CameraFrame, Event, FaultEvent, FdiStatus, LandingPhase, LandingStatus,
                          MissionWaypoints, MotorThrusts, PadObservation, PadTruth, VehicleState)
from onboard.topics import check


class RotorState(str, enum.Enum):
    """How a rotor is drawn."""

    NORMAL = "normal"
    INJECTED = "injected"  # a fault was injected (simulation) but the allocation does not know yet
    FAILED = "failed"  # the allocation treats it as failed
    TILTED = "tilted"  # its servo tilts it to recover yaw authority


#: colour (RGB) of each rotor state, also used in the legend
ROTOR_COLOURS: dict[RotorState, tuple[int, int, int]] = {
    RotorState.NORMAL: (60, 160, 80),
    RotorState.INJECTED: (240, 170, 0),
    RotorState.FAILED: (220, 40, 40),
    RotorState.TILTED: (40, 110, 230),
}


@dataclass(frozen=True)
class Notice:
    """A notification to raise once; ``key`` identifies the event it belongs to."""

    key: tuple
    title: str
    body: str
    color: str = "blue"  # a Mantine colour name
    auto_close_s: float | None = None


class Window:
    """Time series of ``n`` values sharing one time axis, keeping the last ``window_s`` seconds
    and at most ``max_points`` samples (the chart's bounded window)."""

    def __init__(self, n: int, window_s: float, max_points: int):
        if window_s <= 0 or max_points < 2:
            raise ValueError("a chart window needs window_s > 0 and max_points >= 2")
        self.n = n
        self.window_s = float(window_s)
        self._t: deque[float] = deque(maxlen=max_points)
        self._v: deque[tuple[float, ...]] = deque(maxlen=max_points)
        self.version = 0  # changes whenever the content does

    def append(self, t_s: float, values: tuple[float, ...] | list[float]) -> None:
        if len(values) != self.n:
            raise ValueError(f"expected {self.n} values, got {len(values)}")
        if self._t and t_s <= self._t[-1]:
            return  # a repeat (the first frames after a reconnect) or out of order
        self._t.append(float(t_s))
        self._v.append(tuple(math.nan if v is None else float(v) for v in values))
        while self._t and self._t[0] < t_s - self.window_s:
            self._t.popleft()
            self._v.popleft()
        self.version += 1

    def clear(self) -> None:
        self._t.clear()
        self._v.clear()
        self.version += 1

    def __len__(self) -> int:
        return len(self._t)

    def arrays(self) -> tuple[np.ndarray, ...]:
        """``(t, series_1, ..., series_n)`` as float arrays of equal length."""
        t = np.fromiter(self._t, float, len(self._t))
        v = np.array(self._v, dtype=float).reshape(len(self._t), self.n)
        return (t,) + tuple(v[:, i].copy() for i in range(self.n))


def _vec(msg: object, name: str, n: int) -> np.ndarray | None:
    """The vector field ``name`` of ``msg`` as an array of ``n`` finite numbers (None stays None)."""
    v = getattr(msg, name)
    if v is None:
        return None
    a = np.asarray(v, dtype=float)
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} needs {n} finite numbers")
    return a


class DashboardState:
    """Everything the dashboard draws, from the telemetry stream alone.

    ``window_s`` / ``max_points``: the charts' window (s) and the most samples per chart;
    ``trail_points`` / ``trail_step_m``: the trail's length and the distance (m) between its points.
    """

    def __init__(self, window_s: float = 30.0, max_points: int = 3000, trail_points: int = 4000,
                 trail_step_m: float = 0.05):
        self.window_s = window_s
        self.max_points = max_points
        self.trail_step_m = trail_step_m
        self.trail_points = trail_points
        self.bad_messages = 0  # messages that did not make sense (counted, never fatal)
        self.messages = 0
        self._notice_keys: set[tuple] = set()
        self._pending: list[Notice] = []
        self.events: deque[tuple[float, str, str]] = deque(maxlen=12)  # (t_s, kind, text), newest last
        self._seen_events: set[tuple] = set()
        self.link_up = False
        self._link_episode = 0
        self.run = 0  # bumped when the vehicle clock jumps back (a new simulated flight, a reboot)
        self._reset_vehicle()

    def _reset_vehicle(self) -> None:
        self.t_s: float | None = None
        self.fc_state: VehicleState | None = None
        self.truth_state: VehicleState | None = None
        self.allocation: AllocationStatus | None = None
        self.thrusts: MotorThrusts | None = None
        self.fdi: FdiStatus | None = None
        self.landing: LandingStatus | None = None
        self.pad_truth: PadTruth | None = None
        self.pad_observation: PadObservation | None = None
        self.waypoints_ned_m: np.ndarray | None = None
        self.land_ne_m: tuple[float, float] | None = None
        self.waypoints_version = 0
        self.camera_frame: CameraFrame | None = None
        self.camera_seq = 0
        self.faults: dict[int, FaultEvent] = {}  # injected and not cleared, by rotor number
        self._trail: deque[tuple[float, float, float]] = deque(maxlen=self.trail_points)
        self._trail_t: deque[float] = deque(maxlen=self.trail_points)  # vehicle time of each trail point
        self.trail_version = 0
        self.residuals = Window(8, self.window_s, self.max_points)  # nominal, rotors 1..6, threshold
        self.altitude = Window(2, self.window_s, self.max_points)  # estimate, truth (m)
        self.velocity = Window(3, self.window_s, self.max_points)  # north, east, down (m/s)
        self._fdi_episode = 0
        self._flight = 0
        self._was_airborne = False

    # ------------------------------------------------------------------ intake
    def ingest(self, topic: str, msg: object) -> None:
        """One message of the stream; topics not drawn are ignored, messages that make no sense counted.

        A message must be its topic's class (:func:`onboard.topics.check`); one with values the
        dashboard cannot draw (a rotor 7, a non-finite position) is counted in ``bad_messages``."""
        self.messages += 1
        handler = self._HANDLERS.get(topic)
        if handler is None:
            return
        try:
            check(topic, msg)
            if topic in self._CLOCK_TOPICS:
                self._clock(msg)
            handler(self, msg)
        except (TypeError, ValueError, IndexError):
            self.bad_messages += 1

    def _clock(self, msg: VehicleState | AllocationStatus | MotorThrusts | FdiStatus) -> None:
        t = float(msg.t_s)
        if self.t_s is not None and t < self.t_s - 1.0:  # the vehicle clock restarted: a new flight
            self._reset_vehicle()
            self.run += 1
        self.t_s = t if self.t_s is None else max(self.t_s, t)

    def _on_fc_state(self, msg: VehicleState) -> None:
        pos = _vec(msg, "pos_ned_m", 3)
        vel = _vec(msg, "vel_ned_m_s", 3)
        _vec(msg, "q_ned_frd", 4)
        self.fc_state = msg
        t = float(msg.t_s)
        truth_alt = -float(self.truth_state.pos_ned_m[2]) if self.truth_state is not None else None
        self.altitude.append(t, (-float(pos[2]), truth_alt))
        self.velocity.append(t, tuple(vel.tolist()))
        if not self._trail or float(np.linalg.norm(pos - np.asarray(self._trail[-1]))) >= self.trail_step_m:
            self._trail.append(tuple(pos.tolist()))
            self._trail_t.append(t)
            self.trail_version += 1
        airborne = not msg.on_ground
        if airborne and not self._was_airborne:
            self._flight += 1
        self._was_airborne = airborne

    def _on_truth_state(self, msg: VehicleState) -> None:
        _vec(msg, "pos_ned_m", 3)
        _vec(msg, "q_ned_frd", 4)
        self.truth_state = msg

    def _on_allocation(self, msg: AllocationStatus) -> None:
        for rotor in (msg.failed_rotor, msg.tilted_rotor):
            if rotor is not None:
                rotor_index(rotor)
        self.allocation = msg

    def _on_thrusts(self, msg: MotorThrusts) -> None:
        _vec(msg, "tilt_rad", N_ROTORS)
        self.thrusts = msg

    def _on_fdi(self, msg: FdiStatus) -> None:
        r = _vec(msg, "residuals", N_ROTORS + 1)
        thr = _vec(msg, "thresholds", N_ROTORS + 1)
        prev = self.fdi
        self.fdi = msg
        t = float(msg.t_s)
        self.residuals.append(t, tuple(r.tolist()) + (float(thr[0]),))
        was = prev is not None and prev.detected
        if was and not msg.detected:
            self._fdi_episode += 1  # withdrawn or cleared: a later detection is a new event
        ep = (self.run, self._fdi_episode)
        if msg.detected and not was:
            self._notify(("detected",) + ep, "Failure detected",
                         f"Nominal residual {r[0]:.3f} rad/s (threshold {thr[0]:.3f} rad/s) at t = {t:.1f} s.",
                         "orange")
        rotor = msg.detected_rotor
        if rotor is not None:
            rotor_index(rotor)
            self._notify(("identified", rotor) + ep, f"Rotor {rotor} identified",
                         f"The FDI bank explains the residuals by a failure of rotor {rotor} (t = {t:.1f} s).", "red")
        handled = msg.handled_rotor
        if handled is not None:
            rotor_index(handled)
            self._notify(("handled", handled) + ep, "Failure handled",
                         f"The allocation flies without rotor {handled}{self._tilt_text()} (t = {t:.1f} s).", "green")

    def _tilt_text(self) -> str:
        a = self.allocation
        if a is not None and a.tilted_rotor is not None:
            return f"; rotor {a.tilted_rotor} tilts {math.degrees(float(a.tilt_rad)):+.1f} deg"
        return ""

    def _on_landing(self, msg: LandingStatus) -> None:
        _vec(msg, "pad_pos_ned_m", 3)
        self.landing = msg
        if msg.phase in (LandingPhase.TOUCHDOWN, LandingPhase.DISARM):
            self._landed(float(msg.t_s), "Touchdown on the pad"
                         + (f", {msg.horizontal_error_m:.2f} m from its centre"
                            if msg.horizontal_error_m is not None else "") + ".")

    def _landed(self, t: float, body: str) -> None:
        self._notify(("landed", self.run, self._flight), "Landed", f"{body} (t = {t:.1f} s)", "green")

    def _on_pad_truth(self, msg: PadTruth) -> None:
        _vec(msg, "pos_ned_m", 3)
        if not math.isfinite(msg.yaw_rad):
            raise ValueError("truth/pad: yaw_rad is not finite")
        self.pad_truth = msg

    def _on_pad_observation(self, msg: PadObservation) -> None:
        self.pad_observation = msg

    def _on_waypoints(self, msg: MissionWaypoints) -> None:
        wps = np.asarray(msg.waypoints_ned_m, dtype=float).reshape(-1, 3)
        land = msg.land_ne_m
        self.waypoints_ned_m = wps
        self.land_ne_m = None if land is None else (float(land[0]), float(land[1]))
        self.waypoints_version += 1

    def _on_camera(self, msg: CameraFrame) -> None:
        self.camera_frame = msg
        self.camera_seq += 1

    def _on_event(self, msg: Event) -> None:
        key = (msg.t_s, msg.kind, msg.text)
        if key in self._seen_events:  # the replayed latest event after a reconnect
            return
        self._seen_events.add(key)
        t, kind, text = float(msg.t_s), str(msg.kind), str(msg.text)
        self.events.append((t, kind, text))
        if kind == "landed":
            self._landed(t, text[:1].upper() + text[1:])
        elif kind == "crash":
            self._notify(("crash", self.run, t), "Crash", f"{text} (t = {t:.1f} s)", "red")

    def _on_fault(self, msg: FaultEvent) -> None:
        rotor = msg.rotor
        if msg.cleared:
            if rotor is None:
                self.faults.clear()
            else:
                self.faults.pop(int(rotor), None)
            return
        if rotor is None or msg.kind is None:
            raise ValueError("faults: an injection needs a rotor and a kind")
        rotor_index(rotor)
        key = ("fault", self.run, msg.t_s, rotor)
        if key in self._notice_keys:
            return
        self.faults[int(rotor)] = msg
        # the flight core's own sentence for it, the one its event carries (onboard.msgs.fault_text)
        text = fault_text(msg)
        self._notify(key, f"Fault injected: rotor {rotor}",
                     f"{text[:1].upper()}{text[1:]} (t = {float(msg.t_s):.1f} s).", "gray", 6.0)

    #: the topics sent at the runner's rate, so always fresh: only they move the vehicle clock. The
    #: others may be legitimately old: a new stream starts with the latest message of every topic
    #: (API.md), e.g. the mission uploaded a minute ago, the last pad detection, a replayed event;
    #: taken for a clock jump, that would clear the flight on every reconnect.
    _CLOCK_TOPICS = frozenset({"fc/vehicle_state", "truth/vehicle_state", "fc/allocation_status",
                               "truth/motor_thrusts", "fdi/status"})

    _HANDLERS = {
        "fc/vehicle_state": _on_fc_state,
        "truth/vehicle_state": _on_truth_state,
        "fc/allocation_status": _on_allocation,
        "truth/motor_thrusts": _on_thrusts,
        "fdi/status": _on_fdi,
        "landing/status": _on_landing,
        "truth/pad": _on_pad_truth,
        "vision/pad": _on_pad_observation,
        "mission/waypoints": _on_waypoints,
        "camera/frame": _on_camera,
        "events": _on_event,
        "faults": _on_fault,
    }

    # ------------------------------------------------------------------ the link (told by the wiring)
    def link_lost(self, reason: str) -> None:
        if self.link_up or self._link_episode == 0:
            self._link_episode += 1
            self._notify(("link lost", self._link_episode), "Link lost",
                         f"{reason} Reconnecting...", "red")
        self.link_up = False

    def link_restored(self) -> None:
        if not self.link_up and self._link_episode > 0:
            self._notify(("link restored", self._link_episode), "Link restored",
                         "Telemetry is flowing again.", "green", 5.0)
        self.link_up = True

    # ------------------------------------------------------------------ notifications
    def _notify(self, key: tuple, title: str, body: str, color: str = "blue",
                auto_close_s: float | None = None) -> None:
        if key in self._notice_keys:
            return
        self._notice_keys.add(key)
        self._pending.append(Notice(key, title, body, color, auto_close_s))

    def pop_notices(self) -> list[Notice]:
        """The notifications raised since the last call, oldest first; each event appears once ever."""
        out, self._pending = self._pending, []
        return out

    # ------------------------------------------------------------------ what to draw
    def rotor_states(self) -> list[RotorState]:
        """State of rotors 1..6 (list index = array index, CONVENTIONS.md "Rotor numbers in code")."""
        states = [RotorState.NORMAL] * N_ROTORS
        for rotor in self.faults:
            states[rotor_index(rotor)] = RotorState.INJECTED
        a = self.allocation
        failed = a.failed_rotor if a is not None else None
        if failed is None and self.fdi is not None:
            failed = self.fdi.handled_rotor
        if a is not None and a.tilted_rotor is not None:
            states[rotor_index(a.tilted_rotor)] = RotorState.TILTED
        if failed is not None:
            states[rotor_index(failed)] = RotorState.FAILED
        return states

    def rotor_tilts_rad(self) -> np.ndarray:
        """Tilt of each rotor about its arm (rad): the servos' truth when simulated, else the allocation's."""
        if self.thrusts is not None:
            return np.asarray(self.thrusts.tilt_rad, dtype=float)
        tilt = np.zeros(N_ROTORS)
        a = self.allocation
        if a is not None and a.tilted_rotor is not None:
            tilt[rotor_index(a.tilted_rotor)] = float(a.tilt_rad)
        return tilt

    def trail_ned(self, last_s: float | None = None) -> np.ndarray:
        """(n, 3) estimated positions along the flown path (NED, m), oldest first; ``last_s``: only those of the
        last ``last_s`` seconds of vehicle time (a short history behind the vehicle)."""
        pts = np.array(self._trail, dtype=float).reshape(-1, 3)
        if last_s is None or not len(pts):
            return pts
        t = np.fromiter(self._trail_t, float, len(self._trail_t))
        return pts[t >= t[-1] - float(last_s)]

    def pad_estimate_ned(self) -> np.ndarray | None:
        """Where vision puts the pad (NED, m): the vehicle's estimate plus the landing controller's offset."""
        if self.landing is None or self.landing.pad_pos_ned_m is None or self.fc_state is None:
            return None
        return np.asarray(self.fc_state.pos_ned_m, float) + np.asarray(self.landing.pad_pos_ned_m, float)

    def residual_series(self) -> tuple[np.ndarray, ...]:
        """``(t_s, nominal, rotor 1, ..., rotor 6, threshold)`` over the window (rad/s)."""
        return self.residuals.arrays()

    def altitude_series(self) -> tuple[np.ndarray, ...]:
        """``(t_s, estimated altitude, true altitude)`` (m above the take-off point; truth NaN when not simulated)."""
        return self.altitude.arrays()

    def velocity_series(self) -> tuple[np.ndarray, ...]:
        """``(t_s, v_north, v_east, v_down)`` of the estimate (m/s)."""
        return self.velocity.arrays()


def camera_image(frame: CameraFrame, max_width: int = 480) -> np.ndarray:
    """The RGB picture of a ``camera/frame`` message with the detected markers outlined.

    Marker corners are in the pixels of a ``width`` x ``height`` image; they are scaled to
    the JPEG actually sent (which may be reduced), then the picture to at most ``max_width``.
    """
    data = base64.b64decode(frame.jpeg_b64, validate=False)
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError("camera/frame: the JPEG does not decode")
    h, w = img.shape[:2]
    scale = w / float(frame.width or w)
    if w > max_width:
        f = max_width / w
        img = cv2.resize(img, (max_width, max(1, round(h * f))), interpolation=cv2.INTER_AREA)
        scale *= f
    thick = max(1, round(img.shape[1] / 240))
    for m in frame.markers:
        pts = np.asarray(m.corners_px, dtype=float).reshape(-1, 2) * scale
        p = np.round(pts).astype(np.int32)
        cv2.polylines(img, [p], True, (0, 255, 0), thick, cv2.LINE_AA)
        cv2.circle(img, tuple(int(x) for x in p[0]), 2 * thick, (0, 0, 255), -1, cv2.LINE_AA)  # corner 0
        c = pts.mean(axis=0)
        cv2.putText(img, str(m.id), (int(c[0]) - 6 * thick, int(c[1]) + 4 * thick), cv2.FONT_HERSHEY_SIMPLEX,
                    0.4 * thick, (0, 255, 0), thick, cv2.LINE_AA)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
