"""`ftground sim`: run simulated flights in lockstep and print their flight reports."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from ftground.cli.common import fail, print_json, user_errors

app = typer.Typer(help="Simulated flights: the world, the flight computer and the mission in one process.",
                  no_args_is_help=True)


@app.command("list")
def list_scenarios(json_out: bool = typer.Option(False, "--json", help="Print one JSON object instead of a table.")) -> None:
    """List the scenarios `sim run` knows."""
    from onboard.sim.scenarios import SCENARIOS

    if json_out:
        print_json({name: s.description for name, s in SCENARIOS.items()})
        return
    table = Table("scenario", "what it flies", "time limit (s)")
    for name, s in SCENARIOS.items():
        table.add_row(name, s.description, f"{s.duration_s:g}")
    Console().print(table)


@app.command("run")
def run(
    scenario: str = typer.Argument(..., help="Scenario name (see `ftground sim list`)."),
    seed: int = typer.Option(0, "--seed", help="Seed of every random thing in the flight; the same seed "
                             "gives the same report."),
    wind_m_s: Optional[float] = typer.Option(None, "--wind-m-s", min=0.0, max=30.0,
                                             help="Mean wind speed in m/s (gusts scale with it); "
                                             "default: the sim parameter file's."),
    gust_intensity: Optional[float] = typer.Option(None, "--gust-intensity", min=0.0, max=2.0,
                                                   help="Gust standard deviation as a fraction of the mean wind "
                                                   "(dimensionless, each axis); default: the sim parameter file's."),
    duration_s: Optional[float] = typer.Option(None, "--duration-s", min=0.1,
                                               help="Time limit in simulated seconds; default: the scenario's."),
    airframe: Optional[Path] = typer.Option(None, "--airframe", help="Airframe parameter file (YAML); "
                                            "default: the paper's F550 hexarotor."),
    fault_rotor: Optional[int] = typer.Option(None, "--fault-rotor", min=1, max=6,
                                              help="Fail this rotor (1..6, numbering in CONVENTIONS.md); "
                                              "fault-hover fails rotor 1 unless told otherwise."),
    fault_at_s: Optional[float] = typer.Option(None, "--fault-at-s", min=0.0,
                                               help="Sim time of the fault in seconds (default: the scenario's, "
                                               "15 s for fault-hover)."),
    fault_below_m: Optional[float] = typer.Option(None, "--fault-below-m", min=0.01,
                                                  help="Instead of a time: fail the rotor when the vehicle "
                                                  "descends through this height in metres above the take-off point."),
    fault_kind: str = typer.Option("loss", "--fault-kind", help="loss (total loss of thrust) or loe (partial "
                                   "loss of effectiveness, see --fault-factor)."),
    fault_factor: float = typer.Option(0.5, "--fault-factor", min=0.0, max=1.0,
                                       help="For --fault-kind loe: the fraction of its thrust the rotor keeps."),
    fault_alt_m: Optional[float] = typer.Option(None, "--fault-alt-m", min=0.01,
                                                help="Same as --fault-below-m (the fault-landing scenario's name for it)."),
    no_fdi: bool = typer.Option(False, "--no-fdi", help="Fly without fault detection: nothing reconfigures, as on "
                                "a standard hexarotor."),
    pad_offset_m: Optional[str] = typer.Option(None, "--pad-offset-m", help="NORTH,EAST in metres: the pad lies this "
                                               "far from where the mission's last waypoint expects it "
                                               "(precision-landing scenarios)."),
    camera: str = typer.Option("mild", "--camera-degradation", help="How bad the camera frames are: clean, mild "
                               "(some blur, noise, JPEG) or random (a bad day, drawn per frame)."),
    blind_below_m: Optional[float] = typer.Option(None, "--blind-below-m", min=0.1,
                                                  help="Blind the camera (over-exposed) once the vision height "
                                                  "drops below this many metres ..."),
    blind_s: float = typer.Option(2.0, "--blind-s", min=0.0, help="... for this many seconds."),
    camera_mode: str = typer.Option("rendered", "--camera-mode", help="rendered: every camera frame rendered and "
                                    "run through the pad detector; model: the measured camera model (the pad's "
                                    "corners projected, with the detector's measured noise and dropout; fast)."),
    mission: Optional[Path] = typer.Option(None, "--mission", help="Fly this mission file (.plan, QGC WPL "
                                           "or YAML) instead of the scenario's own; a precision landing item lands "
                                           "on a pad at its position. Faults and options still apply."),
    log: Optional[Path] = typer.Option(None, "--log", help="Write every topic of the flight to this MCAP file."),
    json_out: bool = typer.Option(False, "--json", help="End with the flight report as one JSON line."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Fly SCENARIO in simulation and print its flight report.

    Distances are in metres, speeds in m/s, angles in degrees, times in seconds.
    Exit status: 0 landed, 1 any other outcome, 2 bad input.
    """
    from onboard.msgs import FlightOutcome, to_dict
    from onboard.bus import Bus
    from onboard.msgs import FaultKind
    from onboard.sim.scenarios import SCENARIOS, FaultPlan, run_scenario

    if scenario not in SCENARIOS:
        fail(f"unknown scenario '{scenario}' (known: {', '.join(SCENARIOS)})")
    flown = scenario
    if mission is not None:
        from onboard.mission import MissionError, load_mission, validate
        from onboard.sim.scenarios import scenario_from_mission

        try:
            m = load_mission(mission)
            validate(m)
        except MissionError as exc:
            fail(str(exc))
        import dataclasses

        flown = dataclasses.replace(scenario_from_mission(m, name=f"{scenario}:{mission.name}"),
                                    faults=SCENARIOS[scenario].faults)
    kinds = [k.value for k in FaultKind]
    if fault_kind not in kinds:
        fail(f"--fault-kind must be one of {', '.join(kinds)}, got '{fault_kind}'")
    if fault_alt_m is not None:
        if fault_below_m is not None and fault_below_m != fault_alt_m:
            fail("give --fault-alt-m or --fault-below-m, not both")
        fault_below_m = fault_alt_m
    if fault_at_s is not None and fault_below_m is not None:
        fail("give --fault-at-s or --fault-below-m, not both")
    from onboard.sim.lockstep_camera import DEGRADATIONS, Blinding

    if camera not in DEGRADATIONS:
        fail(f"--camera-degradation must be one of {', '.join(DEGRADATIONS)}, got '{camera}'")
    from onboard.sim.camera_model import CAMERA_MODES, check_camera_mode

    try:
        check_camera_mode(camera_mode)
    except ValueError:
        fail(f"--camera-mode must be one of {', '.join(CAMERA_MODES)}, got '{camera_mode}'")
    offset = (0.0, 0.0)
    if pad_offset_m is not None:
        try:
            offset = tuple(float(v) for v in pad_offset_m.split(","))
            assert len(offset) == 2 and all(abs(v) < 1e4 for v in offset)
        except (ValueError, AssertionError):
            fail(f"--pad-offset-m must be NORTH,EAST in metres, got '{pad_offset_m}'")
    blinding = None if blind_below_m is None else Blinding(blind_below_m, blind_s)
    faults = None
    default = SCENARIOS[scenario].faults
    if (fault_rotor is not None or fault_at_s is not None or fault_below_m is not None or fault_kind != "loss"):
        rotor = fault_rotor if fault_rotor is not None else (default[0].rotor if default else None)
        if rotor is None:
            fail(f"scenario '{scenario}' has no fault of its own: say which rotor fails with --fault-rotor")
        at = fault_at_s
        if at is None and fault_below_m is None:
            if default and default[0].below_alt_m is not None:
                fault_below_m = default[0].below_alt_m
            else:
                at = default[0].at_t_s if default and default[0].at_t_s is not None else 15.0
        kind = FaultKind(fault_kind)
        if kind == FaultKind.LOE and not 0.0 < fault_factor < 1.0:
            fail(f"--fault-factor must be strictly between 0 and 1 for a loss of effectiveness, got {fault_factor}")
        faults = [FaultPlan(rotor=rotor, at_t_s=at, below_alt_m=fault_below_m, kind=kind,
                            factor=fault_factor if kind == FaultKind.LOE else 0.0)]
    if log is not None and log.parent and not log.parent.exists():
        fail(f"cannot write the log: folder {log.parent} does not exist")
    with user_errors():
        from onboard.flight.airframe import load_airframe

        af = load_airframe(airframe)
        bus = Bus()
        writer = None
        if log is not None:
            from onboard.log import FlightLogWriter
            from onboard.sim.autopilot.common import DEFAULT_HOME  # the simulated world's place on the globe

            writer = FlightLogWriter(log, metadata={"scenario": scenario, "seed": str(seed),
                                                    "airframe": str(af.path), "home": str(DEFAULT_HOME)},
                                     home=DEFAULT_HOME)
            bus.subscribe_all(writer.write)
        err = Console(stderr=True)
        show = not quiet and err.is_terminal
        try:
            with Progress(TextColumn(f"[bold]{scenario}[/]"), BarColumn(),
                          TextColumn("{task.fields[t]:6.1f} s sim"), TimeRemainingColumn(),
                          console=err, disable=not show, transient=True) as bar:
                task = bar.add_task("sim", total=1.0, t=0.0)
                sim_p = None
                if gust_intensity is not None:
                    from onboard import params as params_mod

                    sim_p = params_mod.load("sim").with_values(gust_intensity=gust_intensity)
                report = run_scenario(flown, seed=seed, wind_m_s=wind_m_s, duration_s=duration_s,
                                      airframe=af, sim=sim_p, faults=faults, fdi_enabled=not no_fdi, bus=bus,
                                      pad_offset_m=offset, camera_degradation=camera, blinding=blinding,
                                      camera_mode=camera_mode, progress=lambda t, d: bar.update(task, completed=t / d, t=t))
        finally:
            if writer is not None:
                writer.close()
    d = to_dict(report)
    if json_out:
        print_json(d)
    else:
        table = Table("field", "value", title=f"flight report: {scenario}, seed {seed}")
        for key, value in d.items():
            if isinstance(value, dict):
                table.add_row(key, "" if value else "-")
                _rows(table, value, "  ")
            else:
                table.add_row(key, _fmt(value))
        Console().print(table)
        if log is not None:
            Console().print(f"log written to {log}")
    raise typer.Exit(0 if report.outcome == FlightOutcome.LANDED else 1)


def _rows(table: Table, d: dict, indent: str) -> None:
    for key, value in d.items():
        if isinstance(value, dict):
            table.add_row(f"{indent}{key}", "")
            _rows(table, value, indent + "  ")
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            table.add_row(f"{indent}{key}", "; ".join(" ".join(_fmt(v) for v in item.values()) for item in value))
        else:
            table.add_row(f"{indent}{key}", _fmt(value))


def _fmt(value) -> str:
    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:.4g}"
    if isinstance(value, list):
        return ", ".join(_fmt(v) for v in value)
    return "-" if value is None else str(value)
