"""`ftground mission`: check and convert mission files (.plan, QGC WPL 110, YAML; onboard/mission/)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Optional

import typer
from rich.console import Console
from rich.table import Table

from ftground.cli.common import fail, print_json, user_errors
from ftground.cli.vehicle import Token, VehicleUrl, vehicle_client
from onboard.client import DEFAULT_URL
from onboard.files import write_atomic
from onboard import mission as mm
from onboard import params as params_mod

app = typer.Typer(
    help="Missions: a take-off, waypoints, loiters, headings, loops, payload items and the end (the precision "
    "landing at the pad, a return to launch, or landing.mission_end), in QGroundControl .plan, "
    "QGC WPL 110 (.waypoints, .txt) or YAML (.yaml, .yml) files. Altitudes are m above home (the take-off point), "
    "distances m, speeds m/s, times s, latitude/longitude degrees; local positions are m north/east of the "
    "take-off point (CONVENTIONS.md).",
    no_args_is_help=True,
    add_completion=False,
)

_LIMITS = mm.MissionLimits()
FORMAT_NAMES = {"plan": "QGroundControl .plan", "wpl": "QGC WPL 110", "yaml": "YAML"}


def _parse_home(text: str) -> mm.Home:
    parts = text.split(",")
    try:
        if len(parts) != 3:
            raise ValueError
        lat, lon, alt = (float(p) for p in parts)
        home = mm.Home(lat, lon, alt)
        mm.Mission((), home)  # range checks
    except (ValueError, mm.MissionError) as exc:
        detail = f": {exc}" if isinstance(exc, mm.MissionError) else ""
        raise mm.MissionError(f"--home {text!r} is not LAT,LON,ALT (degrees, degrees, m above sea level){detail}") \
            from None
    return home


def _load(path: Path) -> tuple[mm.Mission, str]:
    text, fmt = mm.read_mission_text(path)
    return mm.parse_mission(text, fmt, str(path)), fmt


def _item_row(mission: mm.Mission, it: mm.MissionItem) -> dict[str, Any]:
    row: dict[str, Any] = {"kind": it.kind.value, "alt_m": it.alt_m, "source": it.source}
    if it.position is not None:
        north, east = mission.local_ne_m(it)
        north, east = round(north, mm.LOCAL_DECIMALS) + 0.0, round(east, mm.LOCAL_DECIMALS) + 0.0
        row.update(north_m=north, east_m=east, distance_m=math.hypot(north, east))
        if isinstance(it.position, mm.GlobalPosition):
            row.update(lat_deg=it.position.lat_deg, lon_deg=it.position.lon_deg)
    if it.kind in (mm.ItemKind.WAYPOINT, mm.ItemKind.LOITER):
        row.update(speed_m_s=it.speed_m_s, acceptance_m=it.acceptance_radius_m, hold_s=it.hold_s)
    if it.kind == mm.ItemKind.DELAY:
        row["hold_s"] = it.hold_s
    if it.yaw_deg is not None:
        row.update(yaw_deg=it.yaw_deg, yaw_relative=it.yaw_relative)
    if it.kind == mm.ItemKind.JUMP:
        row.update(jump_to=it.jump_to, repeat=it.repeat)
    if it.kind == mm.ItemKind.LAND:
        row["precision"] = it.precision
    if it.kind == mm.ItemKind.PAYLOAD:
        row.update(command=it.command, frame=it.frame)
    return row


def _opt(x: float | None, fmt: str = "{:g}", none: str = "default") -> str:
    return none if x is None else fmt.format(x)


def _json_safe(x: Any) -> Any:
    """inf/NaN (a loiter until the operator, an unset param) as null: JSON has neither."""
    if isinstance(x, float) and not math.isfinite(x):
        return None
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    return x


@app.command("validate")
def validate_cmd(
    file: Path = typer.Argument(..., help="Mission file: .plan, .waypoints/.txt (QGC WPL 110) or .yaml/.yml; "
                                "a file starting 'QGC WPL' is read as such whatever its name."),
    max_alt_m: float = typer.Option(_LIMITS.max_alt_m, "--max-alt-m", help="Highest allowed altitude, m above home."),
    min_alt_m: float = typer.Option(_LIMITS.min_alt_m, "--min-alt-m",
                                    help="Lowest allowed take-off and waypoint altitude, m above home."),
    max_distance_m: float = typer.Option(_LIMITS.max_distance_m, "--max-distance-m",
                                         help="Farthest allowed position, m horizontally from home."),
    max_items: int = typer.Option(_LIMITS.max_items, "--max-items", help="Most items allowed (speed changes of a "
                                  ".plan are not items: they become waypoint speeds)."),
    speed_m_s: float = typer.Option(mm.DEFAULT_SPEED_M_S, "--speed-m-s",
                                    help="Speed (m/s) assumed for waypoints without one, for the time estimate."),
    mission_end: Optional[str] = typer.Option(None, "--mission-end", help="What a mission without a landing or "
                                              "return does at its end: hold, return or land; default: the "
                                              "landing.mission_end parameter (onboard/params/landing.yaml)."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object (valid, error, items, flown, "
                                  "passed_through, skipped, notes, end, ranges, flight time) as the last line."),
) -> None:
    """Check a mission file against the limits and print what will be flown, what is passed through to the
    flight computer, what is skipped and why, how the mission ends, its ranges and an estimated flight time.

    Checks: the file's format; something to fly; a take-off only first, a landing or a return to launch only
    last; altitudes between --min-alt-m and --max-alt-m; every position within --max-distance-m of home; at
    most --max-items items; speeds at least 0.5 m/s (above 12 m/s: flown at 12 m/s, said in the notes),
    acceptance radii 0.1..50 m, holds 0..600 s where given; DO_JUMP loops unrolled (at most 100 repeats each,
    1000 items flown). Item numbers are 1-based, as QGroundControl shows them. Altitudes above terrain are
    flown as above home (there is no terrain model); the notes say so.

    The flight time is rough: climb at 1.2 m/s, legs at the waypoints' speeds, holds, descent at 0.5 m/s;
    no acceleration, wind or alignment over the pad.

    Exit status: 0 valid, 2 invalid (one line on stderr says which item and why).
    """
    limits = mm.MissionLimits(min_alt_m=min_alt_m, max_alt_m=max_alt_m, max_distance_m=max_distance_m,
                              max_items=max_items)
    if mission_end is not None and mission_end not in mm.END_ACTIONS:
        fail(f"--mission-end {mission_end!r} is not one of {', '.join(mm.END_ACTIONS)}")
    with user_errors():
        end_action = mission_end or params_mod.load("landing")["mission_end"]
        try:
            mission, fmt = _load(file)
        except mm.MissionError as exc:
            if json_out:
                print_json({"file": str(file), "valid": False, "error": str(exc)})
            fail(str(exc))
    error: str | None = None
    try:
        mm.validate(mission, limits)
    except mm.MissionError as exc:
        error = f"{file}: {exc}"
    rows = [_item_row(mission, it) for it in mission.items]
    summary: dict[str, Any] = {"file": str(file), "format": fmt, "valid": error is None, "error": error,
                               "frame": mission.frame.value,
                               "home": None if mission.home is None else list(mission.home), "items": rows}
    alts = [r["alt_m"] for r, it in zip(rows, mission.items)
            if r["alt_m"] is not None and it.kind in (mm.ItemKind.TAKEOFF, mm.ItemKind.WAYPOINT, mm.ItemKind.LOITER)]
    summary["min_alt_m"] = min(alts) if alts else None
    summary["max_alt_m"] = max(alts) if alts else None
    summary["max_distance_m"] = max((r["distance_m"] for r in rows if "distance_m" in r), default=None)
    summary["path_length_m"] = summary["flight_time_s"] = None
    try:
        fences, rally = mm.review_geofence(mission)
    except mm.MissionError:  # a fence that cannot be placed: the error says why
        fences, rally = [], []
    summary.update(flown=[], passed_through=[], skipped=list(mission.skipped), notes=list(mission.notes), end=None,
                   geofence=fences, rally=rally)
    if error is None:
        summary.update(mm.review(mission, limits, end_action))
        plan = mission.to_local(default_speed_m_s=speed_m_s, end_action=end_action)
        summary["path_length_m"] = plan.path_length_m()
        summary["flight_time_s"] = plan.flight_time_s(default_speed_m_s=speed_m_s)
    if json_out:
        print_json(_json_safe(summary))
    else:
        _print_summary(mission, fmt, summary)
    if error is not None:
        fail(error)


def _print_summary(mission: mm.Mission, fmt: str, s: dict[str, Any]) -> None:
    console = Console(highlight=False)
    if not console.is_terminal:
        console = Console(highlight=False, width=120)
    where = "local (m from the take-off point)" if mission.frame == mm.MissionFrame.LOCAL else "latitude/longitude"
    console.print(f"{s['file']}: {FORMAT_NAMES[fmt]}, {len(mission.items)} items, positions {where}")
    if mission.home is not None:
        h = mission.home
        console.print(f"home: {h.lat_deg:.7f} deg, {h.lon_deg:.7f} deg, {h.alt_amsl_m:g} m above sea level")
    table = Table("#", "kind", "north m", "east m", "alt m", "speed m/s", "accept m", "hold s", "from home m")
    for i, r in enumerate(s["items"], 1):
        pos = "north_m" in r
        kind = r["kind"]
        if kind == "land":
            kind = "land (pad)" if r["precision"] else "land (plain)"
        elif kind == "payload":
            kind = mm.mavlink.command_name(r["command"])
        hold = r.get("hold_s", "")
        table.add_row(str(i), kind,
                      f"{r['north_m']:.2f}" if pos else "", f"{r['east_m']:.2f}" if pos else "",
                      _opt(r["alt_m"], "{:.2f}", ""),
                      _opt(r.get("speed_m_s"), "{:g}") if "speed_m_s" in r else "",
                      _opt(r.get("acceptance_m"), "{:g}") if "acceptance_m" in r else "",
                      "until commanded" if "hold_s" in r and hold is None else _opt(hold or None, "{:g}", ""),
                      f"{r['distance_m']:.1f}" if pos else "")
    console.print(table)
    console.print("default: the vehicle's own speed / acceptance radius; land (pad): precision landing on the pad")
    if s["flown"]:
        console.print(f"flown ({s['flown_items']} items once the jumps are unrolled):")
        for f in s["flown"]:
            console.print(f"  {f['item']:>3}  {f['what']}")
    if s["passed_through"]:
        console.print("passed through (payload items: kept in the mission and its files, uploaded in their place "
                      "to the flight computer, which carries them out):")
        for f in s["passed_through"]:
            console.print(f"  {f['item']:>3}  {f['name']}")
    if s["geofence"]:
        console.print("geofence (the vehicle must stay inside an inclusion fence and out of every exclusion fence):")
        for f in s["geofence"]:
            console.print(f"  - {f['fence']}: {f['what']}")
    if s["rally"]:
        console.print("rally points (a return goes to the nearest of home and these):")
        for r in s["rally"]:
            console.print(f"  {r['rally']:>3}  {r['what']}")
    for title, key in (("skipped", "skipped"), ("notes", "notes")):
        if s[key]:
            console.print(f"{title}:")
            for line in s[key]:
                console.print(f"  - {line}")
    if s["end"] is not None:
        console.print(f"end: {s['end']['what']} ({s['end']['by']})")
    if s["min_alt_m"] is not None:
        console.print(f"altitude {s['min_alt_m']:g}..{s['max_alt_m']:g} m above home, "
                      f"up to {(s['max_distance_m'] or 0.0):.1f} m from home")
    if s["flight_time_s"] is not None:
        t = s["flight_time_s"]
        if math.isfinite(t):
            console.print(f"path {s['path_length_m']:.0f} m, about {int(t // 60)} min {t % 60:02.0f} s of flight "
                          "(rough: constant speeds, no wind)")
        else:
            console.print(f"path {s['path_length_m']:.0f} m; the flight time has no end (a loiter until commanded)")
        console.print("valid")


@app.command("convert")
def convert_cmd(
    src: Path = typer.Argument(..., metavar="IN", help="Mission file to read (.plan, .waypoints/.txt, .yaml/.yml)."),
    dst: Path = typer.Argument(..., metavar="OUT", help="File to write; its extension picks the format: .plan, "
                               ".waypoints/.txt (QGC WPL 110) or .yaml/.yml. An existing file is kept unless --force."),
    force: bool = typer.Option(False, "--force", help="Replace OUT if it exists."),
    home: Optional[str] = typer.Option(None, "--home", metavar="LAT,LON,ALT",
                                       help="Home of a local mission: latitude and longitude in degrees, altitude "
                                       "in m above sea level, e.g. 47.397742,8.545594,488. Needed to write a local "
                                       "mission without a home as .plan or .waypoints."),
    frame: Optional[str] = typer.Option(None, "--frame", help="Positions of a YAML output: local (m north/east of "
                                        "the take-off point) or global (latitude/longitude; needs a home). "
                                        "Default: as in IN. .plan and .waypoints are always latitude/longitude."),
    no_limits: bool = typer.Option(False, "--no-limits", help="Convert even a mission outside the default limits "
                                   "of `ftground mission validate` (the format is always checked)."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object (in, out, formats, items) as the "
                                  "last line."),
) -> None:
    """Convert a mission file from one format to another (by OUT's extension).

    Speeds become DO_CHANGE_SPEED items in .plan and .waypoints files, and waypoint speeds again when read.
    Altitudes stay m above home. Exit status: 0 written, 2 bad input (one line on stderr).
    """
    with user_errors():
        out_fmt = mm.format_for_path(dst)
        if out_fmt is None:
            fail(f"{dst}: unknown mission file extension {dst.suffix!r} (use .plan, .waypoints, .txt, .yaml or .yml)")
        mission, in_fmt = _load(src)
        if home is not None:
            if mission.frame == mm.MissionFrame.GLOBAL:
                fail(f"{src}: positions are already latitude/longitude around the file's home; --home only places "
                     "a local mission")
            mission = mission.with_home(_parse_home(home))
        if not no_limits:
            try:
                mm.validate(mission)
            except mm.MissionError as exc:
                fail(f"{src}: {exc} (--no-limits converts anyway)")
        if frame is not None:
            if frame not in ("local", "global"):
                fail(f"--frame {frame!r} is not local or global")
            if out_fmt != "yaml":
                fail(f"--frame applies to a YAML output; {FORMAT_NAMES[out_fmt]} is always latitude/longitude")
        if mission.home is None and (out_fmt in ("plan", "wpl") or frame == "global"):
            what = FORMAT_NAMES[out_fmt] if out_fmt != "yaml" else "latitudes/longitudes"
            fail(f"{src} is a local mission without a home: give --home LAT,LON,ALT (degrees, degrees, "
                 f"m above sea level) to write {what}")
        if frame is not None:
            mission = mission.in_frame(frame)
        mm.save_mission(mission, dst, overwrite=force)
    if json_out:
        print_json({"in": str(src), "out": str(dst), "in_format": in_fmt, "out_format": out_fmt,
                    "items": len(mission.items), "frame": mission.frame.value if out_fmt == "yaml" else "global"})
        return
    typer.echo(f"wrote {dst} ({FORMAT_NAMES[out_fmt]}, {len(mission.items)} items)")


# --------------------------------------------------------------------------- against a vehicle (API.md)

def _check_format(fmt: Optional[str], option: str = "--format") -> Optional[str]:
    if fmt is not None and fmt not in mm.FORMATS:
        fail(f"{option} {fmt!r} is not one of {', '.join(mm.FORMATS)}")
    return fmt


@app.command("upload")
def upload_cmd(
    file: Path = typer.Argument(..., help="Mission file: .plan, .waypoints/.txt (QGC WPL 110) or .yaml/.yml."),
    fmt: Optional[str] = typer.Option(None, "--format", help="plan, wpl or yaml; default: from the file's "
                                      "extension and content, as `mission validate` reads it."),
    vehicle: VehicleUrl = DEFAULT_URL,
    token: Token = None,
    json_out: bool = typer.Option(False, "--json", help="Print the vehicle's answer (items, waypoints, "
                                  "precision_landing, summary) and the file as one JSON line."),
) -> None:
    """Load a mission file into the vehicle, replacing the mission it has.

    The file is parsed here first (one that does not parse is refused before any call); the vehicle then
    checks it against its own limits.

    Exit status: 0 loaded, 1 the vehicle refused it or could not be reached, 2 bad input (one `error:` line).
    """
    _check_format(fmt)
    with user_errors():
        text, found = mm.read_mission_text(file)
        mm.parse_mission(text, fmt or found, str(file))
    with vehicle_client(vehicle, token) as client:
        answer = client.upload_mission(text, fmt or found)
    if json_out:
        print_json({"file": str(file), "format": fmt or found, **answer})
        return
    landing = "precision landing on the pad" if answer.get("precision_landing") else "plain landing"
    typer.echo(f"uploaded {file} to {client.url}: {answer.get('items')} items, {answer.get('waypoints')} "
               f"waypoints, {landing}")
    for line in answer.get("summary") or ():
        typer.echo(f"  {line}")


@app.command("download")
def download_cmd(
    fmt: Optional[str] = typer.Option(None, "--format", help="plan, wpl or yaml; default: from --out's "
                                      "extension, else yaml. .plan and WPL need the mission to have a home."),
    out: Optional[Path] = typer.Option(None, "--out", help="File to write (an existing one is kept unless "
                                       "--force); default: print the mission on stdout."),
    force: bool = typer.Option(False, "--force", help="Replace --out if it exists."),
    vehicle: VehicleUrl = DEFAULT_URL,
    token: Token = None,
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object (format, out, items; the text "
                                  "itself when there is no --out) as the last line."),
) -> None:
    """Fetch the vehicle's loaded mission as a file or on stdout.

    Altitudes are m above home; positions as the vehicle holds them (local m north/east, or latitude and
    longitude in degrees).

    Reads with the stored token. Exit status: 0 written, 1 no mission loaded, refused or not reachable, 2 bad input.
    """
    _check_format(fmt)
    by_name = mm.format_for_path(out) if out is not None else None
    if fmt is not None and by_name is not None and fmt != by_name:
        fail(f"--format {fmt} does not match --out {out} (a {FORMAT_NAMES[by_name]} file name)")
    fmt = fmt or by_name or "yaml"
    with vehicle_client(vehicle, token) as client:
        text = client.download_mission(fmt)
    with user_errors():
        mission = mm.parse_mission(text, fmt, f"the vehicle's mission ({FORMAT_NAMES[fmt]})")
        if out is not None:
            write_atomic(out, text, overwrite=force)
    if json_out:
        extra = {} if out is not None else {"text": text}
        print_json({"format": fmt, "out": None if out is None else str(out), "items": len(mission.items), **extra})
    elif out is not None:
        typer.echo(f"wrote {out} ({FORMAT_NAMES[fmt]}, {len(mission.items)} items)")
    else:
        typer.echo(text, nl=not text.endswith("\n"))


@app.command("start")
def start_cmd(
    vehicle: VehicleUrl = DEFAULT_URL,
    token: Token = None,
    json_out: bool = typer.Option(False, "--json", help="Print the vehicle's answer as one JSON line."),
) -> None:
    """Fly the vehicle's loaded mission: take-off, waypoints, landing.

    The landing is a precision landing on the pad where the mission says so. Refused while flying or with no
    mission loaded.

    Exit status: 0 started, 1 the vehicle refused or could not be reached.
    """
    with vehicle_client(vehicle, token) as client:
        answer = client.start_mission()
    if json_out:
        print_json(answer)
        return
    typer.echo(f"mission started on {client.url}")
