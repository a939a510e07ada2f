"""The browser dashboard: viser wiring around :class:`web.state.DashboardState`.

A pure subscriber of the onboard API (API.md): one thread reads the telemetry
stream through :class:`onboard.client.VehicleClient` into the state as typed
messages (:mod:`onboard.msgs`; reconnecting when the link drops), one polls
``/api/status`` for the mission and the fault permission, and one pushes what
changed to the page: notices at ``redraw_hz``, charts and the status text at
``chart_hz`` (decimated to ``chart_points``), the 3D scene at
``scene_hz`` and only when the vehicle moved visibly. Every scene change makes the
browser render the WebGL view for a while; on a machine without a GPU (software
WebGL) rendering at the telemetry rate starves the whole page, so the scene is kept
cheap: no shadows, few updates. The buttons
call the client's REST methods with the operator's token; the failure form builds its
command through :class:`onboard.commands.InjectFault` first, so it refuses what the CLI and
the API refuse, in the same words. Nothing here knows
whether the vehicle is simulated, except that it draws the truth topics when they
come.

The page is served on ``host:port`` only (127.0.0.1 by default). viser's share
button is hidden and its share tunnel is refused even when a page asks for it.
Display frame: east-north-up (``web.frames``).

The view follows the flight (``web.view``): the camera frames the whole mission with the vehicle in
it (the default), chases the vehicle or looks down on it, or is left to the operator; far away the
vehicle is drawn as a marker that keeps a minimum size on screen, and the labels are placed so that
none overlaps another (the others are hidden until there is room). The operator plans a mission on
the ground (``web.planner``): a click on the ground adds a waypoint, its gizmo drags it (position
and height); the plan is checked as ``ftground mission validate`` checks a file, uploaded to the
vehicle, or saved as a QGroundControl ``.plan``. With a :class:`web.replay.Replay` instead of a
vehicle the same page replays a finished flight on a timeline (play, pause, speed, scrub; the
events jump to their time); the vehicle's controls are then left out.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import viser
import viser.uplot as uplot

from onboard import mission as mm
from onboard import params as params_mod
from onboard.client import VehicleClient, VehicleError
from onboard.commands import CommandError, InjectFault
from onboard.flight.geometry import N_ROTORS, RotorGeometry, rotor_axes, rotor_number
from onboard.flight.rotations import quat_to_dcm
from onboard.msgs import CameraFrame, FaultKind, LandingPhase, VehicleState
from onboard.vision.camera import CameraModel
from onboard.vision.pad import PadLayout
from web.frames import R_ZUP_NED, ned_to_zup, wxyz_of_matrix, wxyz_pad_zup, wxyz_z_to, wxyz_zup_frd
from web.planner import DEFAULT_ALT_M, GroundPlan, parse_home
from web.replay import Replay
from web.state import ROTOR_COLOURS, DashboardState, Notice, RotorState, camera_image
from web.view import CameraPose, Label, ViewMode, camera_pose, declutter, heading_zup, marker_scale

log = logging.getLogger(__name__)

#: topics the dashboard subscribes to (API.md "Telemetry stream")
TOPICS = ("fc/vehicle_state", "truth/vehicle_state", "fc/allocation_status", "truth/motor_thrusts", "fdi/status",
          "landing/status", "vision/pad", "camera/frame", "truth/pad", "mission/waypoints", "events", "faults")
#: residual series colours: nominal, rotors 1..6, threshold
_RES_COLOURS = ("#111111", "#e6194b", "#3cb44b", "#f58231", "#4363d8", "#911eb4", "#42d4f4", "#ff0000")
#: colour of the vehicle's far marker (nothing else in the scene is this teal)
MARKER_COLOUR = (0, 200, 200)
#: colour of the planned mission (waypoints, path)
PLAN_COLOUR = (250, 130, 0)
#: the view modes in the order of the panel's buttons
VIEW_BUTTONS = {"Mission": ViewMode.MISSION, "Chase": ViewMode.CHASE, "Top-down": ViewMode.TOP,
                "Free": ViewMode.FREE}
#: replay speeds offered (x real time)
REPLAY_SPEEDS = ("0.5x", "1x", "2x", "5x", "10x", "20x")
#: most events listed as buttons that jump the replay to their time
MAX_EVENT_BUTTONS = 40
_MISSION_FORMATS = {".plan": "plan", ".waypoints": "wpl", ".wpl": "wpl", ".txt": "wpl", ".yaml": "yaml",
                    ".yml": "yaml"}


def fault_command(rotor: str, kind: str, thrust_left: float) -> InjectFault:
    """The fault the failure form asks for (its rotor, kind and "Thrust left" slider; the slider counts for
    ``loe`` only), checked by the one rule (:meth:`onboard.commands.InjectFault.of`): CommandError otherwise."""
    return InjectFault.of(rotor, kind, thrust_left if kind == FaultKind.LOE.value else None)


class _LocalOnlyServer(viser.ViserServer):
    """A viser server that never opens viser's outside share tunnel, whoever asks."""

    def request_share_url(self, verbose: bool = True) -> str | None:
        log.warning("a page asked for a public share URL; refused (the dashboard never opens an outside tunnel)")
        return None


class Dashboard:
    """Serve the dashboard of the vehicle behind ``client`` on ``host:port`` until :meth:`stop`.

    ``geometry`` places the rotors (FRD, m); ``camera`` gives the frustum's field of view and
    mounting; ``pad`` the pad's layout (drawn at true size where ``truth/pad`` puts it).
    ``rate_hz`` is the stream rate asked of the vehicle per periodic topic; ``redraw_hz`` how
    often the page is updated at most (notices); ``chart_hz`` how often the charts and the
    status text are, with at most ``chart_points`` points a series; ``scene_hz`` how often
    the 3D scene is, where the vehicle is moved only by ``scene_step_m`` / ``scene_step_rad``
    or more.

    ``replay`` (with ``client`` None) replays a finished flight instead of showing a vehicle;
    ``home`` ("LAT,LON,ALT") fills the panel's home for saving the plan as a .plan;
    ``trail_s`` is how much of the flown path (s) the trail shows.
    """

    def __init__(self, client: VehicleClient | None, *, geometry: RotorGeometry, camera: CameraModel,
                 pad: PadLayout | None = None, host: str = "127.0.0.1", port: int = 8080,
                 rate_hz: float = 50.0, redraw_hz: float = 10.0, window_s: float = 30.0,
                 gear_height_m: float = 0.2, rotor_height_m: float = 0.05, chart_hz: float = 4.0,
                 chart_points: int = 600, scene_hz: float = 5.0, scene_step_m: float = 0.05,
                 scene_step_rad: float = 0.035, replay: Replay | None = None, home: str | None = None,
                 trail_s: float = 30.0):
        if min(redraw_hz, chart_hz, scene_hz) <= 0 or chart_points < 2:
            raise ValueError("redraw_hz, chart_hz and scene_hz must be > 0 and chart_points >= 2")
        if (client is None) == (replay is None):
            raise ValueError("a dashboard shows either a vehicle (client) or a replay, one of them")
        self.client = client
        self.replay = replay
        self.trail_s = float(trail_s)
        self._home_text = home or ""
        self.geometry = geometry
        self.camera = camera
        self.pad = pad or PadLayout()
        self.rate_hz = rate_hz
        self.redraw_s = 1.0 / redraw_hz
        self.chart_s = 1.0 / min(chart_hz, redraw_hz)
        self.scene_s = 1.0 / min(scene_hz, redraw_hz)
        self.chart_points = int(chart_points)
        self.scene_step_m = float(scene_step_m)
        self.scene_step_rad = float(scene_step_rad)
        self._next_chart = self._next_scene = 0.0
        self._pose_drawn: tuple[np.ndarray, np.ndarray] | None = None
        self._pad_est_drawn: np.ndarray | None = None
        self.state = replay.state if replay is not None else DashboardState(window_s=window_s)
        self.lock = threading.Lock()
        self.plan = GroundPlan()
        self.view_mode = ViewMode.MISSION
        self._sent_pose: dict[int, CameraPose] = {}  # per page: the camera last sent
        self._labels_shown: dict[str, bool] = {}
        self._marker_size = -1.0
        self._playing = False
        self._speed = 1.0
        self._play_t: float | None = None
        self._timeline_drawn = -1.0
        self._mission_end = params_mod.load("landing")["mission_end"]
        self._stop = threading.Event()
        self._status: dict | None = None
        self._link_notices: list = []  # the "Link lost" notifications on the pages now
        self._threads: list[threading.Thread] = []
        self._gear_height_m = gear_height_m
        self._rotor_height_m = rotor_height_m
        self.server = _LocalOnlyServer(host=host, port=port, label="Hexarotor", verbose=False)
        self.port = self.server.get_port()
        self.server.gui.configure_theme(show_share_button=False, show_logo=False, control_width="large",
                                        dark_mode=False)
        self.server.initial_camera.position = (-6.0, -8.0, 6.0)
        self.server.initial_camera.look_at = (0.0, 0.0, 1.0)
        self._model_size_m = 2.0 * 1.45 * geometry.arm_length_m  # across the rotor discs
        self._build_scene()
        self._build_gui()

    # ------------------------------------------------------------------ the scene
    def _build_scene(self) -> None:
        sc = self.server.scene
        sc.set_up_direction("+z")
        # shadow maps are the dearest part of a frame in software WebGL (no GPU): none
        sc.configure_default_lights(enabled=True, cast_shadow=False)
        # nor an HDRI environment: prefiltering it (PMREM) blocks the page for tens of seconds there
        sc.configure_environment_map(None)
        sc.add_grid("/ground", width=40.0, height=40.0, cell_size=1.0, section_size=5.0, plane="xy",
                    plane_color=(235, 240, 230), plane_opacity=0.6, shadow_opacity=0.0)
        # every label, by key: (handle, priority); web.view.declutter decides which are shown
        self._labels: dict[str, tuple[Any, int]] = {}
        for key, text, ned in (("north", "N", [5.0, 0.0, 0.0]), ("east", "E", [0.0, 5.0, 0.0])):
            self._labels[key] = (sc.add_label(f"/ground/{key}", text, position=tuple(ned_to_zup(ned))), 0)
        sc.add_frame("/ground/takeoff", axes_length=0.3, axes_radius=0.01)

        board = self.pad.board_size_m
        tex = self.pad.texture(px_per_m=640.0)
        self._pad_truth = sc.add_image("/pad_truth", np.stack([tex] * 3, axis=-1), board, board,
                                       format="png", position=(0.0, 0.0, 0.003), visible=False)
        self._pad_est = sc.add_icosphere("/pad_estimate", radius=0.06, color=(250, 120, 0), visible=False)
        self._pad_est_label = sc.add_label("/pad_estimate/label", "pad (vision)", position=(0.0, 0.0, 0.15),
                                           visible=False)
        self._labels["pad"] = (self._pad_est_label, 3)

        # the vehicle, drawn in its own FRD frame
        self._vehicle = sc.add_frame("/vehicle", show_axes=False, position=(0.0, 0.0, self._gear_height_m))
        sc.add_box("/vehicle/body", dimensions=(0.22, 0.14, 0.06), color=(70, 70, 80))
        sc.add_box("/vehicle/nose", dimensions=(0.08, 0.03, 0.03), color=(230, 40, 40),
                   position=(0.15, 0.0, 0.0))
        pos = self.geometry.positions_frd_m.copy()
        pos[:, 2] = -self._rotor_height_m
        arms = np.stack([np.zeros_like(pos), pos], axis=1)
        sc.add_line_segments("/vehicle/arms", arms, (60, 60, 60), thickness=0.02)
        prop_r = 0.45 * self.geometry.arm_length_m
        self._rotor_nodes = []
        self._rotor_discs = []
        for i in range(N_ROTORS):
            node = sc.add_frame(f"/vehicle/rotor{rotor_number(i)}", show_axes=False, position=tuple(pos[i]))
            disc = sc.add_cylinder(f"/vehicle/rotor{rotor_number(i)}/disc", radius=prop_r, height=0.015,
                                   color=ROTOR_COLOURS[RotorState.NORMAL], opacity=0.85)
            label = sc.add_label(f"/vehicle/rotor{rotor_number(i)}/number", str(rotor_number(i)),
                                 position=(0.0, 0.0, -0.06))
            self._labels[f"rotor{rotor_number(i)}"] = (label, 2)
            self._rotor_nodes.append(node)
            self._rotor_discs.append(disc)
        self._rotor_drawn: list | None = None
        self._set_rotors([RotorState.NORMAL] * N_ROTORS, np.zeros(N_ROTORS))

        cam = self.camera
        fov_v = 2.0 * np.arctan(cam.height / (2.0 * cam.fy))
        sc.add_camera_frustum("/vehicle/camera", fov=float(fov_v), aspect=cam.width / cam.height, scale=0.25,
                              thickness=0.008, color=(30, 90, 200), wxyz=wxyz_of_matrix(cam.R_b_c),
                              position=tuple(cam.t_b_c_m))

        # far away the vehicle is this marker (a flat arrow along its heading), scaled to stay visible
        self._marker = sc.add_frame("/marker", show_axes=False, visible=False)
        arrow = np.array([[1.0, 0.0, 0.0], [-0.6, 0.55, 0.0], [-0.25, 0.0, 0.0], [-0.6, -0.55, 0.0]])
        sc.add_mesh_simple("/marker/arrow", arrow, np.array([[0, 1, 2], [0, 2, 3]]), color=MARKER_COLOUR,
                           material="toon3", side="double", cast_shadow=False, receive_shadow=False)

        # the mission planned on the ground: a gizmo per waypoint, the path, the land point
        self._plan_gizmos: list = []
        self._plan_path = sc.add_line_segments("/plan/path", np.zeros((1, 2, 3)), PLAN_COLOUR, thickness=0.02,
                                               visible=False)
        self._plan_land = sc.add_cylinder("/plan/land", radius=0.45, height=0.01, color=PLAN_COLOUR,
                                          opacity=0.5, visible=False)
        self._plan_drawn = -1

        self._trail = sc.add_line_segments("/trail", np.zeros((1, 2, 3)), (30, 100, 220), thickness=0.03,
                                           visible=False)
        self._trail_drawn = -1
        self._wp_points = sc.add_point_cloud("/waypoints/points", np.zeros((1, 3)), (200, 0, 160), point_size=0.25,
                                             point_shape="circle", visible=False)
        self._wp_path = sc.add_line_segments("/waypoints/path", np.zeros((1, 2, 3)), (200, 0, 160), thickness=0.015,
                                             visible=False)
        self._wp_labels: list = []
        self._land_marker = sc.add_cylinder("/waypoints/land", radius=0.5, height=0.01, color=(200, 0, 160),
                                            opacity=0.3, visible=False)
        self._wp_drawn = -1

    def _set_rotors(self, states: list[RotorState], tilts_rad: np.ndarray) -> None:
        key = (tuple(states), tuple(np.round(tilts_rad, 3)))
        if key == self._rotor_drawn:
            return
        self._rotor_drawn = key
        axes = rotor_axes(self.geometry, tilts_rad)  # thrust axes in FRD (up = -z)
        for i in range(N_ROTORS):
            self._rotor_discs[i].color = ROTOR_COLOURS[states[i]]
            self._rotor_nodes[i].wxyz = wxyz_z_to(-axes[i])

    # ------------------------------------------------------------------ the panel
    def _build_gui(self) -> None:
        gui = self.server.gui
        self._status_md = gui.add_markdown("**Vehicle**: connecting..." if self.replay is None else "**Replay**")
        legend = " ".join(f"<span style='color:rgb{c}'>&#9679;</span> {s.value}" for s, c in ROTOR_COLOURS.items())
        gui.add_html(f"<div style='font-size:0.8em'>rotors: {legend}</div>")
        self._view_buttons = gui.add_button_group("View", tuple(VIEW_BUTTONS),
                                                  hint="Mission: the whole mission and the vehicle; Chase: behind "
                                                       "the vehicle; Top-down: above it, north up; Free: your own")
        self._view_buttons.on_click(self._on_view)
        if self.replay is not None:
            self._build_timeline(gui)
        else:
            self._build_controls(gui)
        self._build_planner(gui)
        self._build_charts(gui)

    def _build_timeline(self, gui) -> None:
        r = self.replay
        with gui.add_folder("Replay"):
            gui.add_markdown(f"`{Path(r.path).name}`: {r.t1_s - r.t0_s:.1f} s of flight, {len(r)} messages")
            self._play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self._play.on_click(self._on_play)
            self._speed_dd = gui.add_dropdown("Speed", REPLAY_SPEEDS, initial_value="1x",
                                              hint="Replay speed, times real time")
            self._speed_dd.on_update(lambda _e: self._set_speed(self._speed_dd.value))
            step = 0.1 if r.t1_s - r.t0_s <= 3600 else 1.0
            self._timeline = gui.add_slider("Time (s)", min=round(r.t0_s, 1), max=round(r.t1_s, 1) + 0.1, step=step,
                                            initial_value=round(r.t0_s, 1), hint="Vehicle time of the flight (s)")
            self._timeline.on_update(self._on_scrub)

    def _build_controls(self, gui) -> None:
        with gui.add_folder("Mission"):
            self._upload = gui.add_upload_button("Upload mission file", icon=viser.Icon.UPLOAD,
                                                 hint="A QGroundControl .plan, a MAVLink .waypoints/.txt list "
                                                      "or a YAML mission")
            self._upload.on_upload(self._on_upload)
            buttons = gui.add_button_group("Command", ("Start", "Land", "Abort", "Hold"))
            buttons.on_click(self._on_command)
            self._command_buttons = buttons
        with gui.add_folder("Failure injection"):
            self._fault_rotor = gui.add_dropdown("Rotor", tuple(str(rotor_number(i)) for i in range(N_ROTORS)),
                                                 hint="Rotor number (CONVENTIONS.md)")
            self._fault_kind = gui.add_dropdown("Kind", ("loss", "loe"),
                                                hint="loss: the rotor stops; loe: it keeps a fraction of its thrust")
            self._fault_factor = gui.add_slider("Thrust left", min=0.0, max=1.0, step=0.05, initial_value=0.5,
                                                hint="Fraction of thrust the rotor keeps (loe only)")
            self._inject = gui.add_button("Inject failure", color="red", icon=viser.Icon.BOLT)
            self._inject.on_click(self._on_inject)
            self._clear = gui.add_button("Clear faults")
            self._clear.on_click(self._on_clear)

    def _build_planner(self, gui) -> None:
        with gui.add_folder("Plan on the ground"):
            self._plan_click = gui.add_checkbox("Click to add waypoints", initial_value=False,
                                                hint="While on, a click on the ground adds a waypoint there; "
                                                     "drag its gizmo to move it (position and height)")
            self._plan_click.on_update(self._on_plan_click_mode)
            self._plan_alt = gui.add_number("New waypoint altitude (m)", initial_value=DEFAULT_ALT_M, min=0.0,
                                            max=1000.0, step=0.5, hint="m above the take-off point")
            self._plan_sel = gui.add_dropdown("Waypoint", ("none",), hint="The waypoint the buttons below act on")
            self._plan_height = gui.add_number("Its altitude (m)", initial_value=DEFAULT_ALT_M, min=0.0, max=1000.0,
                                               step=0.5, hint="m above the take-off point")
            self._plan_height.on_update(self._on_plan_height)
            edit = gui.add_button_group("Edit", ("Delete", "Land on pad", "Clear"))
            edit.on_click(self._on_plan_edit)
            self._plan_edit = edit
            self._plan_md = gui.add_markdown("_no waypoint yet: tick the box above and click on the ground_")
            self._plan_upload = gui.add_button("Upload plan to the vehicle", icon=viser.Icon.UPLOAD,
                                               disabled=self.client is None)
            self._plan_upload.on_click(self._on_plan_upload)
            self._plan_home = gui.add_text("Home (lat, lon, alt)", initial_value=self._home_text,
                                           hint="Where the take-off point is on the globe, for the .plan: "
                                                "latitude and longitude in degrees, altitude in m above sea level")
            self._plan_save = gui.add_button("Save as .plan (QGroundControl)", icon=viser.Icon.DOWNLOAD)
            self._plan_save.on_click(self._on_plan_save)

    def _build_charts(self, gui) -> None:
        with gui.add_folder("FDI residuals"):
            series = [uplot.Series(label="t (s)")]
            series.append(uplot.Series(label="nominal", stroke=_RES_COLOURS[0], width=2))
            series += [uplot.Series(label=f"rotor {rotor_number(i)}", stroke=_RES_COLOURS[1 + i], width=1)
                       for i in range(N_ROTORS)]
            series.append(uplot.Series(label="threshold", stroke=_RES_COLOURS[7], width=1.5, dash=[6, 4]))
            self._res_chart = gui.add_uplot(self._empty(9), tuple(series), title="residuals (rad/s)",
                                            scales={"x": uplot.Scale(time=False), "y": uplot.Scale(auto=True)},
                                            aspect=1.6)
        with gui.add_folder("Altitude and velocity"):
            self._alt_chart = gui.add_uplot(
                self._empty(3), (uplot.Series(label="t (s)"), uplot.Series(label="estimate", stroke="#1f77b4", width=2),
                                 uplot.Series(label="truth", stroke="#888888", width=1, dash=[4, 3])),
                title="altitude (m)", scales={"x": uplot.Scale(time=False)}, aspect=2.0)
            self._vel_chart = gui.add_uplot(
                self._empty(4), (uplot.Series(label="t (s)"), uplot.Series(label="north", stroke="#d62728", width=1.5),
                                 uplot.Series(label="east", stroke="#2ca02c", width=1.5),
                                 uplot.Series(label="down", stroke="#1f77b4", width=1.5)),
                title="velocity (m/s, NED)", scales={"x": uplot.Scale(time=False)}, aspect=2.0)
        with gui.add_folder("Camera"):
            self._image = gui.add_image(np.full((90, 160, 3), 40, np.uint8), label="no image yet", format="jpeg")
            self._camera_drawn = 0
        with gui.add_folder("Events"):
            self._events_md = gui.add_markdown("_none yet_")
            self._events_drawn: tuple = ()
            if self.replay is not None:  # every event of the log, a click jumps the timeline to it
                for t, kind, text in self.replay.events[:MAX_EVENT_BUTTONS]:
                    b = gui.add_button(f"{t:.1f} s  {kind}: {text[:48]}")
                    b.on_click(lambda _e, t=t: self._jump(t))
        self._charts_drawn = (-1, -1, -1)

    @staticmethod
    def _empty(n: int) -> tuple[np.ndarray, ...]:
        return tuple(np.zeros(0) for _ in range(n))

    # ------------------------------------------------------------------ controls (REST, with the token)
    def _tell(self, client: viser.ClientHandle | None, title: str, body: str, color: str) -> None:
        targets = [client] if client is not None else list(self.server.get_clients().values())
        for c in targets:
            c.add_notification(title, body, color=color, auto_close_seconds=6.0 if color != "red" else 12.0)

    def _call(self, event: viser.GuiEvent, what: str, fn, *args) -> Any:
        """``fn(*args)``'s answer (None when the vehicle refused it: a red notification says why)."""
        try:
            answer = fn(*args)
        except VehicleError as exc:
            self._tell(event.client, f"{what} refused", str(exc), "red")
            return None
        return answer

    def _on_upload(self, event: viser.GuiEvent) -> None:
        f = self._upload.value
        try:
            text = f.content.decode("utf-8")
        except UnicodeDecodeError:
            self._tell(event.client, "Mission upload refused", f"{f.name}: not a text file (UTF-8)", "red")
            return
        fmt = _MISSION_FORMATS.get(Path(f.name).suffix.lower())
        answer = self._call(event, "Mission upload", self.client.upload_mission, text, fmt)
        if answer is not None:
            summary = "; ".join(answer.get("summary") or []) or f"{answer.get('items')} items"
            self._tell(event.client, f"Mission {f.name} loaded",
                       f"{answer.get('waypoints')} waypoints, precision landing "
                       f"{'on' if answer.get('precision_landing') else 'off'}. {summary}", "green")

    def _on_command(self, event: viser.GuiEvent) -> None:
        which = self._command_buttons.value
        fn = {"Start": self.client.start_mission, "Land": self.client.land, "Abort": self.client.abort,
              "Hold": self.client.hold}[which]
        if self._call(event, which, fn) is not None:
            self._tell(event.client, f"{which}: sent", "The vehicle accepted the command.", "blue")

    def _on_inject(self, event: viser.GuiEvent) -> None:
        rotor = self._fault_rotor.value
        try:
            cmd = fault_command(rotor, self._fault_kind.value, self._fault_factor.value)
        except CommandError as exc:  # the sentence the CLI and the API give for the same values
            self._tell(event.client, f"Fault on rotor {rotor} refused", str(exc), "red")
            return
        factor = cmd.factor if cmd.kind == FaultKind.LOE else None
        self._call(event, f"Fault on rotor {cmd.rotor}", self.client.inject_fault, cmd.rotor, cmd.kind.value, factor)
        # success shows up as the "faults" event of the stream, like any other client's injection

    def _on_clear(self, event: viser.GuiEvent) -> None:
        if self._call(event, "Clear faults", self.client.clear_fault, None) is not None:
            self._tell(event.client, "Faults cleared", "Every injected fault was removed.", "blue")

    # ------------------------------------------------------------------ the view
    def _on_view(self, event: viser.GuiEvent) -> None:
        self.view_mode = VIEW_BUTTONS[self._view_buttons.value]
        self._sent_pose.clear()  # send the new mode's camera at the next scene update
        self._next_scene = 0.0

    # ------------------------------------------------------------------ the replay timeline
    def _on_play(self, event: viser.GuiEvent) -> None:
        with self.lock:
            if not self._playing and self.replay.at_end:
                self._seek(self.replay.t0_s)
            self._playing = not self._playing
        self._play.label = "Pause" if self._playing else "Play"
        self._play.icon = viser.Icon.PLAYER_PAUSE if self._playing else viser.Icon.PLAYER_PLAY

    def _set_speed(self, text: str) -> None:
        self._speed = float(text.rstrip("x"))

    def _on_scrub(self, event: viser.GuiEvent) -> None:
        if event.client is None:  # the dashboard moving the slider along while playing
            return
        with self.lock:
            self._seek(float(self._timeline.value))

    def _jump(self, t_s: float) -> None:
        """Move the replay to ``t_s`` (an event's time), a little before it so that it is seen happening."""
        with self.lock:
            self._seek(t_s - 0.5)
        self._timeline.value = round(self.replay.t_s, 1)
        self._timeline_drawn = self.replay.t_s

    def _seek(self, t_s: float) -> None:
        """Replay to ``t_s`` (hold the lock); a step back rebuilds the state: everything is drawn again."""
        r = self.replay
        if r.seek(t_s):
            self.state = r.state
            self.state.pop_notices()  # raised once already, or skipped over: not again
            self._forget_drawn()
        self._play_t = r.t_s
        self._next_chart = self._next_scene = 0.0

    def _forget_drawn(self) -> None:
        self._charts_drawn = (-1, -1, -1)
        self._camera_drawn = -1
        self._events_drawn = ()
        self._trail_drawn = self._wp_drawn = -1
        self._pose_drawn = self._pad_est_drawn = self._rotor_drawn = None

    def _replay_loop(self) -> None:
        last = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            dt, last = now - last, now
            if self._playing:
                with self.lock:
                    r = self.replay
                    self._seek((self._play_t if self._play_t is not None else r.t_s) + dt * self._speed)
                    done = r.at_end
                if done:
                    self._playing = False
                    self._play.label, self._play.icon = "Play", viser.Icon.PLAYER_PLAY
            self._stop.wait(0.05)

    # ------------------------------------------------------------------ planning on the ground
    def _on_plan_click_mode(self, event: viser.GuiEvent) -> None:
        sc = self.server.scene
        if self._plan_click.value:
            sc.on_click()(self._on_ground_click)
        else:
            sc.remove_click_callback(self._on_ground_click)

    def _on_ground_click(self, event) -> None:
        """A click in the scene: where its ray meets the ground (z = 0) becomes a new waypoint."""
        o, d = np.asarray(event.ray_origin, float), np.asarray(event.ray_direction, float)
        if not d[2] < -1e-6:
            return  # the sky: no ground there
        g = o - (o[2] / d[2]) * d
        with self.lock:
            k = self.plan.add(north_m=float(g[1]), east_m=float(g[0]), alt_m=float(self._plan_alt.value))
        self._draw_plan(select=k)

    def _selected(self) -> int | None:
        v = self._plan_sel.value
        return int(v) - 1 if v.isdigit() and int(v) - 1 < len(self.plan.waypoints) else None

    def _on_plan_height(self, event: viser.GuiEvent) -> None:
        k = self._selected()
        if event.client is None or k is None:
            return
        w = self.plan.waypoints[k]
        with self.lock:
            self.plan.move(k, w.north_m, w.east_m, float(self._plan_height.value))
        self._draw_plan(select=k)

    def _on_plan_edit(self, event: viser.GuiEvent) -> None:
        which = self._plan_edit.value
        k = self._selected()
        with self.lock:
            if which == "Delete" and k is not None:
                self.plan.delete(k)
                k = min(k, len(self.plan.waypoints) - 1) if self.plan.waypoints else None
            elif which == "Land on pad":
                ne, where = self._pad_ne()
                self.plan.set_land(*ne)
                self._tell(event.client, "Land point set", f"Precision landing at {where}: {ne[0]:.1f} m north, "
                                                           f"{ne[1]:.1f} m east of the take-off point.", "blue")
            elif which == "Clear":
                self.plan.clear()
                k = None
        self._draw_plan(select=k)

    def _pad_ne(self) -> tuple[tuple[float, float], str]:
        """Where the pad is (north, east m): the simulator's truth, vision's estimate, the vehicle mission's
        land point, or the take-off point (hold the lock)."""
        s = self.state
        if s.pad_truth is not None:
            return (float(s.pad_truth.pos_ned_m[0]), float(s.pad_truth.pos_ned_m[1])), "the pad"
        est = s.pad_estimate_ned()
        if est is not None:
            return (float(est[0]), float(est[1])), "the pad as vision sees it"
        if s.land_ne_m is not None:
            return s.land_ne_m, "the vehicle mission's land point"
        return (0.0, 0.0), "the take-off point (no pad seen yet)"

    def _on_gizmo(self, k: int, event) -> None:
        p = np.asarray(event.target.position, float)
        with self.lock:
            if k >= len(self.plan.waypoints):
                return
            self.plan.move(k, float(p[1]), float(p[0]), float(p[2]))
            self._draw_plan_path()
        if event.phase == "start":
            self._plan_sel.value = str(k + 1)
        if event.phase == "end":
            self._draw_plan(select=k, gizmos=False)

    def _draw_plan_path(self) -> None:
        plan = self.plan
        if not plan.waypoints:
            self._plan_path.visible = self._plan_land.visible = False
            return
        pts = [np.array([0.0, 0.0, 0.0]), np.array([0.0, 0.0, plan.waypoints[0].alt_m])]
        pts += [np.array([w.east_m, w.north_m, w.alt_m]) for w in plan.waypoints]
        if plan.land_ne_m is not None:
            n, e = plan.land_ne_m
            pts.append(np.array([e, n, 0.0]))
            self._plan_land.position = (e, n, 0.006)
        self._plan_land.visible = plan.land_ne_m is not None
        p = np.array(pts)
        self._plan_path.points = np.stack([p[:-1], p[1:]], axis=1).astype(np.float32)
        self._plan_path.colors = np.broadcast_to(np.array(PLAN_COLOUR, np.uint8), (len(p) - 1, 2, 3)).copy()
        self._plan_path.visible = True

    def _draw_plan(self, select: int | None = None, gizmos: bool = True) -> None:
        """Redraw the planned mission (its gizmos unless ``gizmos`` is False: one is being dragged) and check it."""
        sc = self.server.scene
        with self.lock:
            plan = self.plan
            wps = list(plan.waypoints)
            check = plan.check(self._mission_end) if wps else None
            self._draw_plan_path()
            if gizmos:
                for g in self._plan_gizmos:
                    g.remove()
                self._plan_gizmos = []
                for key in [k for k in self._labels if k.startswith("plan")]:
                    del self._labels[key]
                    self._labels_shown.pop(key, None)
                for k, w in enumerate(wps):
                    g = sc.add_transform_controls(f"/plan/wp{k + 1}", scale=90.0, fixed=True, disable_rotations=True,
                                                  line_width=3.0, depth_test=False,
                                                  position=(w.east_m, w.north_m, w.alt_m))
                    sc.add_icosphere(f"/plan/wp{k + 1}/dot", radius=0.18, color=PLAN_COLOUR, subdivisions=1,
                                     cast_shadow=False, receive_shadow=False)
                    label = sc.add_label(f"/plan/wp{k + 1}/label", f"P{k + 1}", position=(0.0, 0.0, 0.35))
                    self._labels[f"plan{k + 1}"] = (label, 5)
                    g.on_update(lambda e, k=k: self._on_gizmo(k, e))
                    self._plan_gizmos.append(g)
        options = tuple(str(k + 1) for k in range(len(wps))) or ("none",)
        self._plan_sel.options = options
        if select is not None and 0 <= select < len(wps):
            self._plan_sel.value = str(select + 1)
            self._plan_height.value = round(wps[select].alt_m, 2)
        self._plan_md.content = self._plan_text(wps, plan.land_ne_m, check)
        self._next_scene = 0.0  # the mission view frames the new plan

    @staticmethod
    def _plan_text(wps, land, check) -> str:
        if not wps:
            return "_no waypoint yet: tick the box above and click on the ground_"
        lines = [f"- **P{k + 1}**: N {w.north_m:+.1f} m, E {w.east_m:+.1f} m, alt {w.alt_m:.1f} m"
                 for k, w in enumerate(wps)]
        lines.append(f"- land: N {land[0]:+.1f} m, E {land[1]:+.1f} m (on the pad)" if land is not None
                     else "- no land point (the mission ends as landing.mission_end says)")
        if check.valid:
            lines.append("\n**valid**" + (f"; ends: {check.end}" if check.end else ""))
        else:
            lines.append(f"\n**invalid**: {check.error}")
        lines += [f"- note: {n}" for n in check.notes]
        return "\n".join(lines)

    def _checked_plan(self, event: viser.GuiEvent, what: str) -> bool:
        with self.lock:
            check = self.plan.check(self._mission_end) if self.plan.waypoints else None
        if check is None or not check.valid:
            why = check.error if check is not None else "the plan has no waypoint: click on the ground to add one"
            self._tell(event.client, f"{what} refused", why, "red")
            return False
        return True

    def _on_plan_upload(self, event: viser.GuiEvent) -> None:
        if self.client is None or not self._checked_plan(event, "Plan upload"):
            return
        with self.lock:
            text, n = self.plan.yaml_text(), len(self.plan.waypoints)
        answer = self._call(event, "Plan upload", self.client.upload_mission, text, "yaml")
        if answer is not None:
            self._tell(event.client, "Plan uploaded", f"{n} waypoint(s) sent to the vehicle; Start flies it.", "green")

    def _on_plan_save(self, event: viser.GuiEvent) -> None:
        if not self._checked_plan(event, "Saving the plan"):
            return
        try:
            home = parse_home(self._plan_home.value)
        except mm.MissionError as exc:
            self._tell(event.client, "Saving the plan refused", str(exc), "red")
            return
        with self.lock:
            text = self.plan.plan_text(home)
        if event.client is not None:
            event.client.send_file_download("mission.plan", text.encode("utf-8"), save_immediately=True)

    # ------------------------------------------------------------------ threads
    def start(self) -> None:
        loops = (((self._telemetry_loop, "telemetry"), (self._status_loop, "status")) if self.replay is None
                 else ((self._replay_loop, "replay"),))
        for target, name in loops + ((self._redraw_loop, "redraw"),):
            t = threading.Thread(target=target, name=f"dashboard-{name}", daemon=True)
            t.start()
            self._threads.append(t)

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=5.0)
        self.server.stop()

    def _telemetry_loop(self) -> None:
        backoff = 0.5
        while not self._stop.is_set():
            try:
                for topic, msg in self.client.telemetry(list(TOPICS), rate_hz=self.rate_hz, idle_timeout_s=3.0):
                    with self.lock:
                        if not self.state.link_up:
                            self.state.link_restored()
                        self.state.ingest(topic, msg)
                    backoff = 0.5
                    if self._stop.is_set():
                        return
                reason = f"The vehicle at {self.client.url} closed the telemetry stream."
            except VehicleError as exc:
                reason = f"{exc}."
            with self.lock:
                self.state.link_lost(reason.replace("..", "."))
            self._stop.wait(backoff)
            backoff = min(2 * backoff, 4.0)

    def _status_loop(self) -> None:
        while not self._stop.is_set():
            try:
                status = self.client.status()
            except VehicleError:
                status = None
            with self.lock:
                self._status = status
            self._stop.wait(1.0)

    def _redraw_loop(self) -> None:
        while not self._stop.is_set():
            t0 = time.monotonic()
            try:
                self.redraw()
            except Exception:  # a drawing bug must not stop the telemetry view; log it and carry on
                log.exception("dashboard redraw failed")
            self._stop.wait(max(0.0, self.redraw_s - (time.monotonic() - t0)))

    # ------------------------------------------------------------------ drawing
    def redraw(self, now: float | None = None) -> None:
        """Push what changed since the last call to the page (called at ``redraw_hz``).

        Notices go out at once; charts and the status text at most every ``1 / chart_hz`` s;
        the scene at most every ``1 / scene_hz`` s (``now``: ``time.monotonic()`` by default).
        """
        now = time.monotonic() if now is None else now
        charts_due, scene_due = now >= self._next_chart, now >= self._next_scene
        if charts_due:
            self._next_chart = now + self.chart_s
        if scene_due:
            self._next_scene = now + self.scene_s
        res = alt = vel = trail = wp = frame = status_md = None
        with self.lock:
            s = self.state
            notices = s.pop_notices()
            if charts_due:
                # versions restart with a new flight (s.run): key them by it
                charts = ((s.run, s.residuals.version), (s.run, s.altitude.version), (s.run, s.velocity.version))
                res = s.residual_series() if charts[0] != self._charts_drawn[0] else None
                alt = s.altitude_series() if charts[1] != self._charts_drawn[1] else None
                vel = s.velocity_series() if charts[2] != self._charts_drawn[2] else None
                events = tuple(s.events)
                status_md = self._status_text()
                camera_seq = (s.run, s.camera_seq)
                frame = s.camera_frame if camera_seq != self._camera_drawn else None
            if scene_due:
                fc = s.fc_state
                rotors = (s.rotor_states(), s.rotor_tilts_rad())
                trail_version = (s.run, s.trail_version)
                trail = s.trail_ned(self.trail_s) if trail_version != self._trail_drawn else None
                wp_version = (s.run, s.waypoints_version)
                wp = (s.waypoints_ned_m, s.land_ne_m, wp_version) if wp_version != self._wp_drawn else None
                pad_truth, pad_est = s.pad_truth, s.pad_estimate_ned()
                frame_pts = self._framed_points_ned()
            replay_t = self.replay.t_s if self.replay is not None else None
        for n in notices:
            self._raise(n)
        if charts_due:
            self._draw_charts(charts, res, alt, vel)
            if frame is not None:
                self._draw_camera(frame)
            self._camera_drawn = camera_seq
            if events != self._events_drawn:
                self._events_md.content = "\n".join(f"- `{t:7.1f} s` **{k}**: {txt}" for t, k, txt in reversed(events))
                self._events_drawn = events
            self._status_md.content = status_md
            if replay_t is not None and abs(replay_t - self._timeline_drawn) >= 0.05:
                self._timeline.value = round(min(max(replay_t, self._timeline.min), self._timeline.max), 1)
                self._timeline_drawn = replay_t
        if scene_due:
            if fc is not None:
                self._move_vehicle(fc)
            self._set_rotors(*rotors)
            if trail is not None:
                if len(trail) >= 2:
                    p = ned_to_zup(trail)
                    self._trail.points = np.stack([p[:-1], p[1:]], axis=1).astype(np.float32)
                    self._trail.colors = np.broadcast_to(np.array([30, 100, 220], np.uint8),
                                                         (len(p) - 1, 2, 3)).copy()
                    self._trail.visible = True
                self._trail_drawn = trail_version
            if wp is not None:
                self._draw_waypoints(*wp)
            if pad_truth is not None:
                self._pad_truth.position = tuple(ned_to_zup(pad_truth.pos_ned_m) + np.array([0.0, 0.0, 0.003]))
                self._pad_truth.wxyz = wxyz_pad_zup(pad_truth.yaw_rad)
                self._pad_truth.visible = True
            if pad_est is not None:
                p = ned_to_zup(pad_est)
                if self._pad_est_drawn is None or np.linalg.norm(p - self._pad_est_drawn) >= self.scene_step_m:
                    self._pad_est.position = tuple(p)
                    self._pad_est_drawn = p
                self._pad_est.visible = True
            self._update_view(fc, frame_pts, pad_est is not None)

    def _framed_points_ned(self) -> np.ndarray:
        """What the mission view holds (NED, m; hold the lock): the take-off point, the vehicle mission's waypoints
        and land point, the pad, the planned waypoints and land point, the trail's extent."""
        s = self.state
        pts = [np.zeros((1, 3))]
        if s.waypoints_ned_m is not None and len(s.waypoints_ned_m):
            pts.append(np.asarray(s.waypoints_ned_m, float).reshape(-1, 3))
        if s.land_ne_m is not None:
            pts.append(np.array([[s.land_ne_m[0], s.land_ne_m[1], 0.0]]))
        if s.pad_truth is not None:
            pts.append(np.asarray(s.pad_truth.pos_ned_m, float).reshape(1, 3))
        for w in self.plan.waypoints:
            pts.append(np.array([[w.north_m, w.east_m, -w.alt_m]]))
        if self.plan.land_ne_m is not None:
            pts.append(np.array([[self.plan.land_ne_m[0], self.plan.land_ne_m[1], 0.0]]))
        trail = s.trail_ned(self.trail_s)
        if len(trail):
            pts.append(np.vstack([trail.min(axis=0), trail.max(axis=0)]))
        return np.vstack(pts)

    def _page_camera(self, client: viser.ClientHandle) -> tuple[float, float, float] | None:
        """(vertical fov rad, width px, height px) of a page's camera; None before the page reported it."""
        try:
            cam = client.camera
            h = int(cam.image_height)
            w = int(cam.image_width)
            fov = float(cam.fov)
        except (AssertionError, AttributeError):
            return None
        if h <= 0 or w <= 0 or not fov > 0:
            return None
        return fov, float(w), float(h)

    def _update_view(self, fc: VehicleState | None, frame_pts_ned: np.ndarray, pad_seen: bool) -> None:
        """Move every page's camera as the view mode says; size the far marker and place the labels for the first
        page's camera (labels and marker are one scene for all pages)."""
        if fc is not None:
            vehicle = ned_to_zup(fc.pos_ned_m)
            R = R_ZUP_NED @ quat_to_dcm(np.asarray(fc.q_ned_frd, float))  # body FRD -> display
            nose = R @ np.array([1.0, 0.0, 0.0])
            yaw = float(np.arctan2(nose[0], nose[1]))
        else:
            vehicle, R, yaw = None, None, 0.0
        ref: tuple[CameraPose, float, float, float] | None = None
        for cid, c in list(self.server.get_clients().items()):
            cam_info = self._page_camera(c)
            if cam_info is None:
                continue
            fov, w, h = cam_info
            pose = camera_pose(self.view_mode, vehicle, yaw, ned_to_zup(frame_pts_ned), fov, w / h)
            if pose is not None and pose.differs(self._sent_pose.get(cid)):
                with c.atomic():
                    c.camera.up_direction = (0.0, 0.0, 1.0)
                    c.camera.position = tuple(pose.position)
                    c.camera.look_at = tuple(pose.look_at)
                self._sent_pose[cid] = pose
            if pose is None:
                pose = CameraPose(np.asarray(c.camera.position, float), np.asarray(c.camera.look_at, float))
            if ref is None:
                ref = (pose, fov, w, h)
        for cid in [k for k in self._sent_pose if k not in self.server.get_clients()]:
            del self._sent_pose[cid]
        if ref is None:
            return
        pose, fov, w, h = ref
        # the far marker: shown where the true-scale model would be under ~20 px across
        size = marker_scale(pose.distance_to(vehicle), fov, h, self._model_size_m) if vehicle is not None else 0.0
        if vehicle is not None and size > 0.0:
            self._marker.position = tuple(vehicle)
            self._marker.wxyz = (float(np.cos(0.5 * (np.pi / 2 - yaw))), 0.0, 0.0,
                                 float(np.sin(0.5 * (np.pi / 2 - yaw))))
            if abs(size - self._marker_size) > 0.1 * max(size, self._marker_size):
                self._marker.scale = 0.5 * size
                self._marker_size = size
        visible = vehicle is not None and size > 0.0
        if self._marker.visible != visible:
            self._marker.visible = visible
        # the labels: none overlapping another; the rotor numbers all or none
        labels = []
        for key, (handle, prio) in list(self._labels.items()):
            if key == "pad" and not pad_seen:
                continue
            if key.startswith("rotor"):
                if R is None:
                    continue
                i = int(key[5:]) - 1
                point = vehicle + R @ self.geometry.positions_frd_m[i]
            else:
                point = self._label_anchor(handle)
            labels.append(Label(key, prio, tuple(point)))
        rotor_labels = [lb for lb in labels if lb.key.startswith("rotor")]
        if rotor_labels and len(declutter(rotor_labels, pose, fov, w, h)) < len(rotor_labels):
            labels = [lb for lb in labels if not lb.key.startswith("rotor")]  # too close together: none
        shown = declutter(labels, pose, fov, w, h)
        if rotor_labels and not all(lb.key in shown for lb in rotor_labels):
            shown -= {lb.key for lb in rotor_labels}
        for key, (handle, _prio) in list(self._labels.items()):
            want = key in shown
            if self._labels_shown.get(key) != want:
                handle.visible = want
                self._labels_shown[key] = want

    def _label_anchor(self, handle) -> np.ndarray:
        """A label's position in the display frame (labels sit under a fixed node, the pad estimate or a gizmo)."""
        name = handle.name
        local = np.asarray(handle.position, float)
        if name.startswith("/pad_estimate/"):
            return np.asarray(self._pad_est.position, float) + local
        if name.startswith("/plan/wp"):
            k = int(name.split("/")[2][2:]) - 1
            if k < len(self.plan.waypoints):
                w = self.plan.waypoints[k]
                return np.array([w.east_m, w.north_m, w.alt_m]) + local
        return local

    def _decimated(self, series: tuple[np.ndarray, ...]) -> tuple[np.ndarray, ...]:
        """At most ``chart_points`` samples of each series, evenly strided, the newest always kept."""
        n = len(series[0])
        if n <= self.chart_points:
            return series
        idx = np.linspace(0, n - 1, self.chart_points).round().astype(int)
        return tuple(np.ascontiguousarray(a[idx]) for a in series)

    def _draw_charts(self, charts: tuple, res, alt, vel) -> None:
        if res is not None:
            self._res_chart.data = self._decimated(res)
        if alt is not None:
            self._alt_chart.data = self._decimated(alt)
        if vel is not None:
            self._vel_chart.data = self._decimated(vel)
        self._charts_drawn = charts

    def _draw_camera(self, frame: CameraFrame) -> None:
        try:
            self._image.image = camera_image(frame)
            self._image.label = f"t = {float(frame.t_s):.1f} s, {len(frame.markers)} marker(s)"
        except (ValueError, TypeError) as exc:
            log.warning("camera frame not shown: %s", exc)

    def _move_vehicle(self, fc: VehicleState) -> None:
        """Move the vehicle only when it moved visibly: each scene update costs the page a render."""
        pos, wxyz = ned_to_zup(fc.pos_ned_m), np.asarray(wxyz_zup_frd(fc.q_ned_frd), float)
        if self._pose_drawn is not None:
            pos0, wxyz0 = self._pose_drawn
            angle = 2.0 * np.arccos(min(1.0, abs(float(np.dot(wxyz, wxyz0)))))
            if np.linalg.norm(pos - pos0) < self.scene_step_m and angle < self.scene_step_rad:
                return
        self._pose_drawn = (pos, wxyz)
        self._vehicle.position = tuple(pos)
        self._vehicle.wxyz = tuple(wxyz)

    def _draw_waypoints(self, wps: np.ndarray | None, land_ne: tuple[float, float] | None,
                        version: tuple[int, int]) -> None:
        self._wp_drawn = version
        for label in self._wp_labels:
            label.remove()
        self._wp_labels = []
        for key in [k for k in self._labels if k.startswith("wp")]:
            del self._labels[key]
            self._labels_shown.pop(key, None)
        if wps is None or len(wps) == 0:
            self._wp_points.visible = self._wp_path.visible = self._land_marker.visible = False
            return
        p = ned_to_zup(wps)
        self._wp_points.points = p.astype(np.float32)
        self._wp_points.colors = np.broadcast_to(np.array([200, 0, 160], np.uint8), p.shape).copy()
        self._wp_points.visible = True
        path = np.vstack([np.zeros((1, 3)), p])
        if land_ne is not None:
            path = np.vstack([path, ned_to_zup([land_ne[0], land_ne[1], 0.0])])
            self._land_marker.position = tuple(ned_to_zup([land_ne[0], land_ne[1], 0.0]) + np.array([0, 0, 0.005]))
            self._land_marker.visible = True
        self._wp_path.points = np.stack([path[:-1], path[1:]], axis=1).astype(np.float32)
        self._wp_path.colors = np.broadcast_to(np.array([200, 0, 160], np.uint8), (len(path) - 1, 2, 3)).copy()
        self._wp_path.visible = True
        for i, q in enumerate(p):
            label = self.server.scene.add_label(f"/waypoints/wp{i + 1}", f"WP{i + 1}",
                                                position=tuple(q + np.array([0.0, 0.0, 0.3])))
            self._wp_labels.append(label)
            self._labels[f"wp{i + 1}"] = (label, 4)

    def _raise(self, n: Notice) -> None:
        handles = [c.add_notification(n.title, n.body, color=n.color, auto_close_seconds=n.auto_close_s)
                   for c in self.server.get_clients().values()]
        # a "Link lost" stays up while the link is down, and goes when it is restored: a flapping link must not
        # stack up notifications (the page shows 10 at most; later ones, a failure or the landing, would wait)
        if n.key[0] == "link lost":
            self._link_notices += [h for h in handles if h is not None]
        elif n.key[0] == "link restored":
            for h in self._link_notices:
                h.remove()
            self._link_notices = []

    def _status_text(self) -> str:
        s, st = self.state, self._status
        lines = []
        if self.replay is not None:
            r = self.replay
            lines.append(f"**Replay** of `{Path(r.path).name}`: t = {r.t_s:.1f} s of {r.t0_s:.1f}..{r.t1_s:.1f} s"
                         + (" (playing)" if self._playing else ""))
        else:
            link = "up" if s.link_up else "**LOST**"
            lines.append(f"**Vehicle** {self.client.url}: link {link}"
                         + (f", t = {s.t_s:.1f} s" if s.t_s is not None else ""))
        if st:
            m = st.get("mission") or {}
            lines.append(f"mode **{st.get('mode')}**, {'armed' if st.get('armed') else 'disarmed'}, "
                         f"{'simulated' if st.get('simulated') else 'real vehicle'}; mission "
                         + (f"**{m.get('state')}** (leg {m.get('leg')}/{m.get('legs')})" if m.get("loaded")
                            else "none loaded"))
            if not st.get("faults_allowed"):
                lines.append("fault injection not allowed on this vehicle")
        fc = s.fc_state
        if fc is not None:
            pos, vel = np.asarray(fc.pos_ned_m), np.asarray(fc.vel_ned_m_s)
            lines.append(f"altitude {-pos[2]:.2f} m, N {pos[0]:+.2f} m, E {pos[1]:+.2f} m, "
                         f"speed {np.linalg.norm(vel):.2f} m/s")
        f = s.fdi
        if f is not None:
            lines.append("FDI: " + ("**failure detected**" if f.detected else "nominal")
                         + (f", rotor {f.detected_rotor} identified" if f.detected_rotor is not None else "")
                         + (f", handled (rotor {f.handled_rotor})" if f.handled_rotor is not None else ""))
        if s.landing is not None and s.landing.phase != LandingPhase.IDLE:
            e = s.landing.horizontal_error_m
            lines.append(f"landing: {s.landing.phase.value}" + (f", pad {e:.2f} m off" if e is not None else ""))
        if self.client is not None and self.client.token is None:
            lines.append("_no API token: view only (the vehicle serves reads publicly)_")
        return "  \n".join(lines)
