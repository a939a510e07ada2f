"""`ftground analyze`: offline analysis of an airframe file (units: CONVENTIONS.md)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Optional

import typer
from rich.console import Console
from rich.table import Table

from ftground.cli.common import print_json, user_errors
from onboard import params
from onboard.params import ParamError

app = typer.Typer(
    help="Analyse an airframe: reconfiguration after rotor failures. Angles in degrees, "
    "torques in N m, thrust in N; rotors are numbered 1..6 as in CONVENTIONS.md.",
    no_args_is_help=True,
    add_completion=False,
)

#: stored tilts may differ from the computed ones by this much (deg) and still match
MATCH_TOLERANCE_DEG = 0.5


def _stored_report(airframe: params.ParamSet, table) -> dict[str, Any]:
    from onboard.flight import reconfig

    """What the airframe file stores, and whether it agrees with ``table``."""
    if reconfig.SECTION not in airframe.sections:
        return {"present": False, "matches": False, "differences": [],
                "error": f"{airframe.path}: no '{reconfig.SECTION}' section"}
    try:
        stored = reconfig.stored_table(airframe)
    except ParamError as exc:
        return {"present": True, "matches": False, "differences": [], "error": str(exc)}
    if len(stored.servo_rotors) != len(table.servo_rotors):
        return {"present": True, "matches": False, "error": None, "differences": [
            f"stored table uses {len(stored.servo_rotors)} servo rotor(s) {list(stored.servo_rotors)}, "
            f"computed with {len(table.servo_rotors)}"]}
    cmp = reconfig.compare_tables(stored, table, MATCH_TOLERANCE_DEG)
    return {"present": True, "matches": cmp.matches, "differences": list(cmp.differences), "error": None}


ALLOCATION_HELP = (
    "Choose, for each single rotor failure, which servo rotor tilts and by how much.\n\n"
    "For every failed rotor 1..6 the tilt of each candidate rotor (degrees about its arm, within "
    "+-tilt_servo_max_deg; sign as in CONVENTIONS.md) is chosen to maximise the torque margin: the "
    "radius in N m of the largest ball of roll/pitch/yaw torques around zero that stays attainable "
    "while the rotors hold the hover thrust (mass_kg * 9.80665 N, each rotor between 0 and "
    "max_thrust_n N). A negative margin is minus the distance (N m) from zero torque to the "
    "attainable set: the vehicle cannot even hold zero torque. The servo rotors are chosen to "
    "maximise the worst margin over the six failures.\n\n"
    "Yaw range: the least and largest pure yaw torque (N m, positive = nose to the right) at "
    "hover. The result is compared with the `reconfiguration` section of the airframe file "
    "(match: same rotors, tilts within 0.5 deg)."
)


def _margin(value: float) -> str:
    return f"{value:+.3f}" if math.isfinite(value) else "no hover"


@app.callback()
def _analyze() -> None:
    """Analyse an airframe file."""


@app.command("allocation", help=ALLOCATION_HELP)
def allocation(
    airframe_file: Optional[Path] = typer.Option(
        None, "--airframe", metavar="FILE",
        help="Airframe parameter file (YAML); default: the shipped onboard/params/f550_hex.yaml."),
    servos: int = typer.Option(
        2, "--servos", min=1, max=2,
        help="How many rotors may carry a tilt servo (1 or 2)."),
    as_json: bool = typer.Option(
        False, "--json", help="Also print the result as one JSON object on the last line (SI units: "
        "rad, N m, N)."),
) -> None:
    """Choose, per rotor failure, the servo rotor to tilt and its tilt (see ALLOCATION_HELP)."""
    with user_errors():
        from onboard.flight import reconfig  # scipy: imported when needed, not at every ftground start
        from onboard.flight.airframe import load_airframe

        airframe = load_airframe(airframe_file, need_table=False)  # this command computes the table

        table = reconfig.compute_table_for_airframe(airframe, servos)
    stored = _stored_report(airframe, table)

    console = Console(highlight=False)
    console.print(f"airframe: {airframe.path}")
    console.print(f"hover thrust {table.total_thrust_n:.2f} N, "
                  f"servo tilt limit +-{math.degrees(table.tilt_max_rad):.1f} deg")
    grid = Table(title="Reconfiguration after one rotor failure")
    for header in ("failed\nrotor", "tilted\nrotor", "tilt\n(deg)", "margin\nnominal\n(N m)",
                   "margin\nno tilt\n(N m)", "margin\nreconf.\n(N m)", "yaw min\nreconf.\n(N m)",
                   "yaw max\nreconf.\n(N m)"):
        grid.add_column(header, justify="right")
    for e in table.entries:
        yaw = e.yaw_range_reconfigured_n_m
        grid.add_row(str(e.failed_rotor), "-" if e.tilted_rotor is None else str(e.tilted_rotor),
                     f"{e.tilt_deg:+.1f}", _margin(e.margin_nominal_n_m),
                     _margin(e.margin_failed_untilted_n_m), _margin(e.margin_reconfigured_n_m),
                     "-" if yaw is None else f"{yaw[0]:+.3f}", "-" if yaw is None else f"{yaw[1]:+.3f}")
    console.print(grid)
    console.print(f"servo rotors (need a tilt servo): {', '.join(map(str, table.servo_rotors))}; "
                  f"worst reconfigured margin {table.worst_margin_n_m:+.3f} N m")
    if not math.isfinite(table.worst_margin_n_m):
        typer.echo("warning: after some failure the remaining rotors cannot hold the hover thrust",
                   err=True)
    elif table.worst_margin_n_m <= 0.0:
        typer.echo("warning: some failure leaves no torque margin even after tilting", err=True)
    if stored["matches"]:
        console.print(f"stored table in {airframe.path} matches (within {MATCH_TOLERANCE_DEG} deg)")
    else:
        reasons = [stored["error"]] if stored["error"] else stored["differences"]
        typer.echo(f"warning: the stored reconfiguration table in {airframe.path} does not match "
                   f"the computation: {'; '.join(reasons)}", err=True)
        console.print("to update it, replace the section at the end of the airframe file with:")
        console.print(reconfig.table_yaml(table), markup=False, end="")
    if as_json:
        print_json({
            "airframe": str(airframe.path),
            "total_thrust_n": table.total_thrust_n,
            "tilt_max_rad": table.tilt_max_rad,
            "servo_rotors": list(table.servo_rotors),
            "worst_margin_n_m": (table.worst_margin_n_m if math.isfinite(table.worst_margin_n_m)
                                 else None),
            "entries": [e.as_dict() for e in table.entries],
            "stored_table": stored,
        })
