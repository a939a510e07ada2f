"""`ftground status | land | abort | hold | fault | watch`: commands against a running vehicle (API.md).

Every call goes through :class:`onboard.client.VehicleClient`. The options shared by every vehicle
command (`--vehicle`, `--token`) and the one-line error handling live here; `ftground mission
upload|download|start` use them too. Units and rotor numbers are those of CONVENTIONS.md. The lines
and the watch screen read typed messages (:mod:`onboard.msgs`): the telemetry stream's, and the
status object's landing and FDI parts decoded the same way (:func:`onboard.topics.decode`).
"""

from __future__ import annotations

import math
import signal
import threading
import time
from collections import deque
from contextlib import contextmanager
from typing import Annotated, Any, Callable, Iterator, Mapping, Optional, Sequence

import typer
from rich import box
from rich.console import Console, Group, RenderableType
from rich.live import Live
from rich.table import Table
from rich.text import Text

from ftground.cli.common import fail, print_json
from onboard import commands
from onboard.client import DEFAULT_URL, TOKEN_FILE_NAME, VehicleClient, VehicleError, read_token
from onboard.constants import N_ROTORS
from onboard.msgs import (AllocationStatus, Event, FaultEvent, FaultKind, FdiStatus, LandingStatus, VehicleState,
                          to_dict)
from onboard.topics import decode

# --------------------------------------------------------------------------- shared options and errors

VehicleUrl = Annotated[str, typer.Option(
    "--vehicle", metavar="URL", help="The vehicle's onboard API, http://HOST:PORT; the default is the local "
    "runner (`onboard run --api`).")]
Token = Annotated[Optional[str], typer.Option(
    "--token", help=f"API token (every call needs it, reads too, unless the runner serves reads publicly); "
    f"default: the one the runner stored in its state "
    f"dir ($ONBOARD_STATE_DIR, else $XDG_STATE_HOME/onboard, else ~/.local/state/onboard)/{TOKEN_FILE_NAME}.")]

HYPOTHESES = ("nominal", *(f"rotor {n}" for n in range(1, N_ROTORS + 1)))


def _one_line(text: str) -> str:
    return " ".join(text.split())


@contextmanager
def vehicle_client(url: str, token: Optional[str] = None) -> Iterator[VehicleClient]:
    """A client of the vehicle at ``url`` (token: ``token``, else the stored one); a :class:`VehicleError`
    inside becomes one `error:` line and exit status 1."""
    try:
        with VehicleClient(url, token if token is not None else read_token()) as client:
            yield client
    except VehicleError as exc:
        fail(_one_line(str(exc)), code=1)


def check_rotor(text: str, option: str = "--rotor") -> int:
    """The rotor number 1..6 (CONVENTIONS.md) that ``text`` names (the one rule, onboard.commands), else exit
    with one line."""
    try:
        return commands.check_rotor(text, option)
    except commands.CommandError as exc:
        fail(str(exc))


def _fmt(x: Any, spec: str = ".2f", none: str = "-") -> str:
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return none
    return format(x, spec)


def _rotor(n: Any) -> str:
    return "none" if n is None else f"rotor {n}"


# --------------------------------------------------------------------------- status

def status_lines(st: Mapping[str, Any]) -> list[str]:
    """The status object of API.md as lines for a person (positions m NED from the take-off point)."""
    lines = [f"t = {_fmt(st.get('t_s'), '.1f')} s, {'simulated' if st.get('simulated') else 'real'} vehicle, "
             f"link {st.get('link', '-')}, fault injection {'allowed' if st.get('faults_allowed') else 'not allowed'}"]
    ls = st.get("link_state") or {}
    if ls.get("state") == "lost":
        port = f" (its port: {ls['transport_error']}; reopening it)" if ls.get("transport_error") else ""
        lines.append(f"LINK LOST: no telemetry from the flight computer for {_fmt(ls.get('age_s'), '.1f')} s{port}; "
                     "commands are refused until it comes back")
    elif ls.get("outages"):
        lines.append(f"link up again: {ls['outages']} outage(s), the last {_fmt(ls.get('last_outage_s'), '.1f')} s "
                     "long; nothing was resumed")
    v = st.get("vehicle") or {}
    where = "on the ground" if v.get("on_ground") else "in the air"
    mode = st.get("mode", v.get("mode", "-"))
    armed = "" if mode == "disarmed" else ("armed, " if st.get("armed") else "disarmed, ")
    lines.append(f"mode {mode}, {armed}{where}")
    pos, vel = v.get("pos_ned_m"), v.get("vel_ned_m_s")
    if pos and vel:
        lines.append(f"position N {_fmt(pos[0], '+.2f')} m, E {_fmt(pos[1], '+.2f')} m, altitude "
                     f"{_fmt(-pos[2], '.2f')} m; speed {_fmt(math.hypot(vel[0], vel[1]), '.2f')} m/s horizontal, "
                     f"{_fmt(-vel[2], '+.2f')} m/s up")
    m = st.get("mission") or {}
    if m.get("loaded"):
        lines.append(f"mission: {m.get('items')} items, {m.get('state')}, leg {m.get('leg')} of {m.get('legs')}")
    else:
        lines.append(f"mission: none loaded ({m.get('state', '-')})")
    lines.append(_decoded_line(landing_line, "landing", "landing/status", st.get("landing")))
    lines.append(_decoded_line(failure_line, "failure", "fdi/status", st.get("fdi")))
    r = st.get("report")
    if r:
        lines.append(f"flight report: {r.get('outcome')}, landing error {_fmt(r.get('landing_error_m'))} m, "
                     f"max tilt {_fmt(r.get('max_tilt_deg'), '.1f')} deg")
    return lines


def _decoded_line(line: Callable[[Any], str], what: str, topic: str, data: Optional[Mapping[str, Any]]) -> str:
    """``line`` of the status object's part ``data`` decoded as the message of ``topic`` (None: none yet)."""
    if data is None:
        return line(None)
    try:
        return line(decode(topic, dict(data)))
    except (ValueError, TypeError) as exc:
        return f"{what}: unreadable {topic} in the status ({_one_line(str(exc))})"


def landing_line(ls: Optional[LandingStatus]) -> str:
    """LandingStatus as one line: phase and the pad estimate (pad minus vehicle, NED, m)."""
    if ls is None:
        return "landing: no landing status"
    pad = ls.pad_pos_ned_m
    seen = "pad not seen" if not pad else (
        f"pad at N {_fmt(pad[0], '+.2f')} E {_fmt(pad[1], '+.2f')} D {_fmt(pad[2], '+.2f')} m from the vehicle, "
        f"{_fmt(ls.horizontal_error_m)} m horizontally")
    retries = ls.retries or 0
    return f"landing: phase {ls.phase.value}, {seen}" + (f", {retries} retries" if retries else "")


def failure_line(fdi: Optional[FdiStatus]) -> str:
    """FdiStatus as one line: the detected and the handled failure."""
    if fdi is None:
        return "failure: no FDI status"
    if not fdi.detected:
        return "failure: none detected"
    det = fdi.detected_rotor
    what = _rotor(det) if det is not None else "inconsistent with the nominal vehicle, rotor not yet identified"
    return f"failure: detected {what}, handled {_rotor(fdi.handled_rotor)}"


def status(
    vehicle: VehicleUrl = DEFAULT_URL,
    token: Token = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the status object of API.md (m, m/s, s, rad) as "
                                           "one JSON line instead.")] = False,
) -> None:
    """Show what the vehicle is doing: mode, position, mission, landing, rotor failure.

    Position in m north/east of the take-off point and altitude in m above it, speeds m/s; the landing's
    phase and pad estimate (m, NED, pad minus vehicle); the detected and the handled rotor failure.

    Reads with the stored token. Exit status: 0 answered, 1 the vehicle could not be reached or refused.
    """
    with vehicle_client(vehicle, token) as client:
        st = client.status()
    if json_out:
        print_json(st)
        return
    typer.echo(f"vehicle {client.url}")
    for line in status_lines(st):
        typer.echo(line)


# --------------------------------------------------------------------------- land, abort, hold

def _command(vehicle: str, token: Optional[str], json_out: bool, call: Callable[[VehicleClient], Any],
             done: str) -> None:
    with vehicle_client(vehicle, token) as client:
        answer = call(client)
    if json_out:
        print_json(answer if isinstance(answer, dict) else {"result": answer})
        return
    typer.echo(done)


JsonAnswer = Annotated[bool, typer.Option("--json", help="Print the vehicle's answer as one JSON line.")]


def land(vehicle: VehicleUrl = DEFAULT_URL, token: Token = None, json_out: JsonAnswer = False) -> None:
    """Land now: a precision landing on the pad below, a plain descent where no pad is seen.

    Exit status: 0 done, 1 the vehicle refused the call or could not be reached, 2 bad input (one
    `error:` line on stderr).
    """
    _command(vehicle, token, json_out, VehicleClient.land, "land: accepted")


def abort(vehicle: VehicleUrl = DEFAULT_URL, token: Token = None, json_out: JsonAnswer = False) -> None:
    """Stop the landing or the mission: climb by the vehicle's abort_climb_m (m) and hold there.

    Exit status: 0 done, 1 the vehicle refused the call or could not be reached, 2 bad input (one
    `error:` line on stderr).
    """
    _command(vehicle, token, json_out, VehicleClient.abort, "abort: accepted (climbing, then holding)")


def hold(vehicle: VehicleUrl = DEFAULT_URL, token: Token = None, json_out: JsonAnswer = False) -> None:
    """Hold the present position.

    Exit status: 0 done, 1 the vehicle refused the call or could not be reached, 2 bad input (one
    `error:` line on stderr).
    """
    _command(vehicle, token, json_out, VehicleClient.hold, "hold: accepted")


# --------------------------------------------------------------------------- faults

fault_app = typer.Typer(help="Inject or clear rotor faults (a simulated vehicle, or a real one whose runner "
                        "allows faults). Rotors are numbered 1..6 as in CONVENTIONS.md.", no_args_is_help=True)


def fault_line(ev: FaultEvent) -> str:
    """A FaultEvent as one line."""
    at = f"at t = {_fmt(ev.t_s, '.2f')} s"
    if ev.cleared:
        return f"fault cleared: {'all rotors' if ev.rotor is None else _rotor(ev.rotor)} {at}"
    if ev.kind == FaultKind.LOE:
        return f"fault injected: {_rotor(ev.rotor)} keeps {_fmt(ev.factor, '.0%')} of its thrust {at}"
    return f"fault injected: {_rotor(ev.rotor)} lost {at}"


@fault_app.command("inject")
def fault_inject(
    rotor: Annotated[Optional[str], typer.Option("--rotor", metavar="1..6", help="Rotor to fail (required).")] = None,
    kind: Annotated[str, typer.Option("--kind", help="loss (no thrust at all) or loe (partial loss of "
                                      "effectiveness: the rotor keeps --factor of its thrust).")] = "loss",
    factor: Annotated[Optional[float], typer.Option("--factor", help="For --kind loe: the fraction of its thrust "
                                                    "the rotor keeps, strictly between 0 and 1 (required with loe; "
                                                    "0 would be a loss, 1 no fault).")] = None,
    vehicle: VehicleUrl = DEFAULT_URL,
    token: Token = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the fault event (t_s, rotor, kind, factor, "
                                           "cleared) as one JSON line.")] = False,
) -> None:
    """Fail a rotor now (total loss, or a partial loss of effectiveness).

    The rotor number, kind and factor are checked here before any call.

    Exit status: 0 done, 1 the vehicle refused the call or could not be reached, 2 bad input (one
    `error:` line on stderr).
    """
    if rotor is None:
        fail("--rotor is required: the rotor to fail, 1..6")
    number = check_rotor(rotor)
    try:  # the one rule for a fault's kind and factor (onboard.commands), as the API applies it
        cmd = commands.InjectFault.of(number, kind, factor)
    except commands.CommandError as exc:
        fail(f"--kind {kind} --factor {factor}: {exc}" if factor is not None else f"--kind {kind}: {exc}")
    with vehicle_client(vehicle, token) as client:
        ev = client.inject_fault(cmd.rotor, cmd.kind.value, factor)
    if json_out:
        print_json(to_dict(ev))
        return
    typer.echo(fault_line(ev))


@fault_app.command("clear")
def fault_clear(
    rotor: Annotated[Optional[str], typer.Option("--rotor", metavar="1..6", help="Rotor to repair; default: "
                                                 "all.")] = None,
    vehicle: VehicleUrl = DEFAULT_URL,
    token: Token = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print the fault event (t_s, rotor, kind, factor, "
                                           "cleared) as one JSON line.")] = False,
) -> None:
    """Clear the injected fault of one rotor, or of all.

    The FDI and the allocation keep their state until the vehicle itself decides otherwise.

    Exit status: 0 done, 1 the vehicle refused the call or could not be reached, 2 bad input (one
    `error:` line on stderr).
    """
    number = None if rotor is None else check_rotor(rotor)
    with vehicle_client(vehicle, token) as client:
        ev = client.clear_fault(number)
    if json_out:
        print_json(to_dict(ev))
        return
    typer.echo(fault_line(ev))


# --------------------------------------------------------------------------- watch: the pure view

WATCH_TOPICS = ("fdi/status", "landing/status", "fc/vehicle_state", "fc/allocation_status", "faults", "events")
REFRESH_HZ = 15
HISTORY_S = 2.0  # the sparklines' span, s
BAR_WIDTH = 20
SPARK_WIDTH = 20
SPARK = " ▁▂▃▄▅▆▇█"


def _finite(x: Any) -> Optional[float]:
    return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else None


def _bar(value: Optional[float], scale: float, mark: Optional[float] = None, width: int = BAR_WIDTH) -> str:
    """``value`` as a bar of ``width`` cells on 0..scale, with a `|` where ``mark`` is."""
    cells = ["·"] * width
    n = 0 if value is None else min(width, round(value / scale * width))
    for i in range(n):
        cells[i] = "█"
    if mark is not None and mark > 0:
        cells[min(width - 1, round(mark / scale * width))] = "|"
    return "".join(cells)


def _sparkline(values: Sequence[Optional[float]], scale: float, width: int = SPARK_WIDTH) -> str:
    """``values`` (oldest first) on 0..scale in at most ``width`` cells, each the largest value of its share."""
    top = len(SPARK) - 1
    n = len(values)
    cells = []
    for k in range(min(n, width)):
        share = [v for v in values[k * n // min(n, width):(k + 1) * n // min(n, width)] if v is not None]
        cells.append(" " if not share else SPARK[max(0, min(top, math.ceil(max(share) / scale * top)))])
    return "".join(cells)


def fdi_rows(fdi: FdiStatus) -> list[dict[str, Any]]:
    """One row per hypothesis (nominal, rotor 1..6): name, residual and threshold (rad/s, None when absent).

    A threshold of 0 (the rotor hypotheses: identification is relative, see FdiStatus) is None."""
    res, thr = list(fdi.residuals), list(fdi.thresholds)
    rows = []
    for i, name in enumerate(HYPOTHESES):
        t = _finite(thr[i]) if i < len(thr) else None
        rows.append({"hypothesis": name, "residual_rad_s": _finite(res[i]) if i < len(res) else None,
                     "threshold_rad_s": t if t else None})
    return rows


def fdi_table(fdi: Optional[FdiStatus], history: Sequence[Sequence[Any]] = ()) -> Table:
    """Residual and threshold of every hypothesis (rad/s) as bars, with a sparkline of ``history`` (oldest
    first, one residual tuple per FDI message) on one scale shared by all rows."""
    table = Table("hypothesis", "residual", "threshold", "0 .. scale", f"last {HISTORY_S:g} s", "",
                  title="FDI residuals, rad/s (| on a bar: the detection threshold)", title_justify="left",
                  box=box.SIMPLE_HEAD)
    if fdi is None:
        table.add_row("(waiting for fdi/status)", "", "", "", "", "")
        return table
    rows = fdi_rows(fdi)
    hist = [[_finite(h[i]) if i < len(h) else None for i in range(len(HYPOTHESES))] for h in history]
    seen = [r["residual_rad_s"] for r in rows] + [r["threshold_rad_s"] for r in rows] + \
        [v for h in hist for v in h]
    scale = max([v for v in seen if v is not None] + [1e-9])
    nominal_thr = rows[0]["threshold_rad_s"]
    for i, r in enumerate(rows):
        value, thr = r["residual_rad_s"], r["threshold_rad_s"]
        marks = []
        if i and fdi.detected_rotor == i:
            marks.append("detected")
        if i and fdi.handled_rotor == i:
            marks.append("handled")
        over = i == 0 and value is not None and thr is not None and value > thr
        style = "bold red" if over else ("bold yellow" if marks else "")
        table.add_row(r["hypothesis"], _fmt(value, ".4f"), _fmt(thr, ".4f"),
                      _bar(value, scale, nominal_thr if i == 0 else None),
                      _sparkline([h[i] for h in hist], scale), ("<- " + " + ".join(marks)) if marks else "",
                      style=style)
    table.caption = f"scale: 0 .. {scale:.4g} rad/s, the same on every bar and sparkline"
    table.caption_justify = "left"
    return table


def _header(latest: Mapping[str, Any]) -> str:
    v: Optional[VehicleState] = latest.get("fc/vehicle_state")
    if v is None:
        return "vehicle: no state yet"
    pos = v.pos_ned_m
    return (f"t = {_fmt(v.t_s, '.2f')} s   mode {v.mode.value}, "
            f"{'armed' if v.armed else 'disarmed'}   N {_fmt(pos[0], '+.1f')} m  E {_fmt(pos[1], '+.1f')} m  "
            f"altitude {_fmt(-pos[2] if _finite(pos[2]) is not None else None, '.2f')} m")


def _allocation_line(a: Optional[AllocationStatus]) -> str:
    if a is None:
        return "allocation: no status yet"
    tilt = _finite(a.tilt_rad)
    tilted = "" if a.tilted_rotor is None else \
        f", {_rotor(a.tilted_rotor)} tilted {_fmt(None if tilt is None else math.degrees(tilt), '.1f')} deg"
    sat = [str(i + 1) for i, s in enumerate(a.saturated) if s]
    failed = "all rotors working" if a.failed_rotor is None else f"failed {_rotor(a.failed_rotor)}"
    return f"allocation: {failed}{tilted}" + \
        (f", saturated rotors {' '.join(sat)}" if sat else "")


def watch_view(latest: Mapping[str, Any], history: Sequence[Sequence[Any]] = (),
               events: Sequence[Event] = (), footer: str = "") -> RenderableType:
    """The `ftground watch` screen from the latest message of each topic (``{"fdi/status": FdiStatus(...), ...}``,
    as the telemetry stream yields them), the recent FDI residual tuples (oldest first) and the recent events."""
    parts: list[RenderableType] = [Text(_header(latest), style="bold"), fdi_table(latest.get("fdi/status"), history)]
    fdi: Optional[FdiStatus] = latest.get("fdi/status")
    fail_text = Text(failure_line(fdi))
    if fdi is not None and fdi.detected:
        fail_text.stylize("bold red")
    parts += [fail_text, Text(_allocation_line(latest.get("fc/allocation_status"))),
              Text(landing_line(latest.get("landing/status")))]
    if latest.get("faults") is not None:
        parts.append(Text("last injected: " + fault_line(latest["faults"])))
    for ev in list(events)[-4:]:
        parts.append(Text(f"event t = {_fmt(ev.t_s, '.2f')} s  {ev.kind}: {ev.text}", style="dim"))
    if footer:
        parts.append(Text(footer, style="dim"))
    return Group(*parts)


# --------------------------------------------------------------------------- watch: the feed and the command

class TelemetryFeed:
    """The telemetry stream read on a background thread: the latest (typed) message per topic, the recent
    FDI residuals and events, and why the stream ended (``error``). Frames that do not decode are skipped
    by the client (``client.bad_frames`` counts them)."""

    def __init__(self, client: VehicleClient, topics: Sequence[str], rate_hz: float, history_len: int):
        self._client, self._topics, self._rate_hz = client, list(topics), rate_hz
        self._lock = threading.Lock()
        self.latest: dict[str, Any] = {}
        self.history: deque[Sequence[Any]] = deque(maxlen=history_len)
        self.events: deque[Event] = deque(maxlen=8)
        self.counts: dict[str, int] = {}
        self.first_rx: Optional[float] = None
        self.last_rx: Optional[float] = None
        self.error: Optional[str] = None
        self.got_first = threading.Event()
        self._thread = threading.Thread(target=self._run, name="telemetry", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        try:
            for topic, msg in self._client.telemetry(self._topics, self._rate_hz):
                self._take(topic, msg)
            self.error = "the vehicle closed the telemetry stream"
        except VehicleError as exc:
            self.error = _one_line(str(exc))
        finally:
            self.got_first.set()

    def _take(self, topic: str, msg: Any) -> None:
        now = time.monotonic()
        with self._lock:
            self.latest[topic] = msg
            self.counts[topic] = self.counts.get(topic, 0) + 1
            if topic == "fdi/status":
                self.history.append(msg.residuals)
            elif topic == "events":
                self.events.append(msg)
            self.first_rx = self.first_rx or now
            self.last_rx = now
        self.got_first.set()

    def snapshot(self) -> tuple[dict[str, Any], list[Sequence[Any]], list[Event], dict[str, int]]:
        """Copies of (latest message per topic, FDI residual history, recent events, messages per topic)."""
        with self._lock:
            return dict(self.latest), list(self.history), list(self.events), dict(self.counts)

    def lost(self, now: float, timeout_s: float) -> Optional[str]:
        """Why the link counts as lost at ``now``, or None while it is alive."""
        if self.error:
            return self.error
        if self.last_rx is not None and now - self.last_rx > timeout_s:
            return f"no telemetry for {now - self.last_rx:.1f} s"
        return None


def watch_summary(latest: Mapping[str, Any], counts: Mapping[str, int], watched_s: float,
                  url: str, stopped: str) -> dict[str, Any]:
    """What `ftground watch` saw, as the JSON object of its last line."""
    fdi: Optional[FdiStatus] = latest.get("fdi/status")
    ls: Optional[LandingStatus] = latest.get("landing/status")
    last = latest.get("fc/vehicle_state") or fdi
    pad = None if ls is None or ls.pad_pos_ned_m is None else list(ls.pad_pos_ned_m)
    return {"vehicle": url, "watched_s": round(watched_s, 3), "stopped": stopped, "messages": dict(counts),
            "t_s": None if last is None else last.t_s,
            "fdi": [] if fdi is None else fdi_rows(fdi), "detected": None if fdi is None else fdi.detected,
            "detected_rotor": None if fdi is None else fdi.detected_rotor,
            "handled_rotor": None if fdi is None else fdi.handled_rotor,
            "landing_phase": None if ls is None else ls.phase.value, "pad_pos_ned_m": pad,
            "horizontal_error_m": None if ls is None else ls.horizontal_error_m}


def watch(
    vehicle: VehicleUrl = DEFAULT_URL,
    token: Token = None,
    rate_hz: Annotated[float, typer.Option("--rate-hz", help="Most messages per second of each periodic topic "
                                           "the vehicle sends (1..100 Hz).")] = 20.0,
    duration_s: Annotated[float, typer.Option("--duration-s", help="Stop after this many seconds and print a "
                                              "summary; 0 watches until Ctrl-C.")] = 0.0,
    once: Annotated[bool, typer.Option("--once", help="Print one screen as soon as an FDI status arrived, "
                                       "then stop.")] = False,
    timeout_s: Annotated[float, typer.Option("--timeout-s", help="Declare the link lost after this many "
                                             "seconds without a message (s).")] = 3.0,
    json_out: Annotated[bool, typer.Option("--json", help="At the end, print a summary (messages per topic, the "
                                           "last residuals and thresholds in rad/s, detected and handled rotor, "
                                           "landing phase, pad estimate in m) as one JSON line.")] = False,
) -> None:
    """Watch the vehicle live: FDI residuals, detected and handled failure, landing phase and pad estimate.

    The FDI residual of every hypothesis (nominal, rotors 1..6) against the detection threshold (rad/s), as
    bars and as sparklines of the last 2 s on one scale; the detected and handled failure; the allocation
    (failed and tilted rotor, tilt in degrees); the landing phase and the pad estimate (m, NED, pad minus
    vehicle); the latest events.

    The screen refreshes 15 times a second. Ctrl-C stops cleanly (exit status 0). Reads with the stored token.
    Exit status: 0 stopped by Ctrl-C, --duration-s or --once; 1 the stream could not be opened or the link to
    the vehicle was lost (no message for --timeout-s, or the stream closed); 2 bad input.
    """
    if not 1.0 <= rate_hz <= 100.0:
        fail(f"--rate-hz {rate_hz:g} is outside 1..100 Hz")
    if duration_s < 0 or not math.isfinite(duration_s):
        fail(f"--duration-s {duration_s:g} must be 0 (until Ctrl-C) or a positive number of seconds")
    if not timeout_s > 0:
        fail(f"--timeout-s {timeout_s:g} must be a positive number of seconds")
    with vehicle_client(vehicle, token) as client:
        feed = TelemetryFeed(client, WATCH_TOPICS, rate_hz, history_len=max(2, round(HISTORY_S * rate_hz)))
        feed.start()
        try:  # the first message (or the reason there is none) before drawing anything
            feed.got_first.wait(timeout_s + 5.0)
        except KeyboardInterrupt:
            typer.echo("watch stopped (Ctrl-C) before any telemetry arrived", err=True)
            return
        if feed.last_rx is None:
            fail(feed.error or f"no telemetry from {client.url} within {timeout_s + 5.0:g} s", code=1)
        interrupted = threading.Event()  # Ctrl-C from now on ends the loop between two screens, never half-way
        previous = signal.signal(signal.SIGINT, lambda *_: interrupted.set())
        try:
            typer.echo(f"watching {client.url} (Ctrl-C to stop)", err=True)
            stopped, lost = _watch_loop(feed, client.url, duration_s, once, timeout_s, interrupted)
        finally:
            signal.signal(signal.SIGINT, previous)
        latest, _, _, counts = feed.snapshot()
        watched_s = (feed.last_rx or 0.0) - (feed.first_rx or 0.0)
        summary = watch_summary(latest, counts, watched_s, client.url, stopped)
    if lost:
        fail(f"link to the vehicle lost after {watched_s:.1f} s of telemetry: {lost}", code=1)
    if stopped == "ctrl-c":
        typer.echo("watch stopped (Ctrl-C)", err=True)
    n_fdi = counts.get("fdi/status", 0)
    typer.echo(f"watched {client.url} for {watched_s:.1f} s: {n_fdi} FDI messages; "
               f"{failure_line(latest.get('fdi/status'))}; {landing_line(latest.get('landing/status'))}")
    if json_out:
        print_json(summary)


def _watch_loop(feed: TelemetryFeed, url: str, duration_s: float, once: bool,
                timeout_s: float, interrupted: threading.Event) -> tuple[str, Optional[str]]:
    """Draw until Ctrl-C, the duration, one screen (``once``) or a lost link; (how it stopped, why lost)."""
    start = time.monotonic()

    def view(now: float) -> RenderableType:
        latest, history, events, _ = feed.snapshot()
        age = now - (feed.last_rx or now)
        return watch_view(latest, history, events, f"{url}: last message {age:.1f} s ago; Ctrl-C to stop")

    stopped, lost = "ctrl-c", None
    console = Console(highlight=False)
    with Live(view(start), console=console, refresh_per_second=REFRESH_HZ) as live:
        while not interrupted.is_set():
            now = time.monotonic()
            lost = feed.lost(now, timeout_s)
            live.update(view(now))
            if once and "fdi/status" in feed.latest:
                stopped = "once"
                break
            if lost:
                stopped = "lost"
                break
            if duration_s and now - start >= duration_s:
                stopped = "duration"
                break
            if once and now - start > timeout_s:
                lost = "no FDI status arrived"
                stopped = "lost"
                break
            interrupted.wait(1.0 / REFRESH_HZ)
        live.update(view(time.monotonic()))  # the last screen shows everything that arrived
    if not console.is_terminal:  # Live printed its last screen without ending the line
        console.line()
    return stopped, lost
