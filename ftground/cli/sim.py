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
    duration_s: Optional[float] = typer.Option(None, "--duration-s", min=0.1,
                                               help="Time limit in simulated seconds; default: the scenario's."),
    airframe: Optional[Path] = typer.Option(None, "--airframe", help="Airframe parameter file (YAML); "
                                            "default: the paper's F550 hexarotor."),
    log: Optional[Path] = typer.Option(None, "--log", help="Write every topic of the flight to this MCAP file."),
    json_out: bool = typer.Option(False, "--json", help="End with the flight report as one JSON line."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
) -> None:
    """Fly SCENARIO in simulation and print its flight report.

    Distances are in metres, speeds in m/s, angles in degrees, times in seconds.
    Exit status: 0 landed, 1 any other outcome, 2 bad input.
    """
    from onboard import params
    from onboard.msgs import FlightOutcome, to_dict
    from onboard.runner import Bus
    from onboard.sim.scenarios import SCENARIOS, run_scenario

    if scenario not in SCENARIOS:
        fail(f"unknown scenario '{scenario}' (known: {', '.join(SCENARIOS)})")
    if log is not None and log.parent and not log.parent.exists():
        fail(f"cannot write the log: folder {log.parent} does not exist")
    with user_errors():
        af = params.load("airframe", airframe)
        bus = Bus()
        writer = None
        if log is not None:
            from onboard.log import FlightLogWriter

            writer = FlightLogWriter(log, metadata={"scenario": scenario, "seed": str(seed),
                                                    "airframe": str(af.path)})
            bus.subscribe_all(writer.write)
        err = Console(stderr=True)
        show = not quiet and err.is_terminal
        try:
            with Progress(TextColumn(f"[bold]{scenario}[/]"), BarColumn(),
                          TextColumn("{task.fields[t]:6.1f} s sim"), TimeRemainingColumn(),
                          console=err, disable=not show, transient=True) as bar:
                task = bar.add_task("sim", total=1.0, t=0.0)
                report = run_scenario(scenario, seed=seed, wind_m_s=wind_m_s, duration_s=duration_s,
                                      airframe=af, bus=bus,
                                      progress=lambda t, d: bar.update(task, completed=t / d, t=t))
        finally:
            if writer is not None:
                writer.close()
    d = to_dict(report)
    if json_out:
        print_json(d)
    else:
        table = Table("field", "value", title=f"flight report: {scenario}, seed {seed}")
        for key, value in d.items():
            if key == "extra":
                continue
            table.add_row(key, _fmt(value))
        for key, value in d["extra"].items():
            table.add_row(f"  {key}", _fmt(value))
        Console().print(table)
        if log is not None:
            Console().print(f"log written to {log}")
    raise typer.Exit(0 if report.outcome == FlightOutcome.LANDED else 1)


def _fmt(value) -> str:
    if isinstance(value, float):
        return "inf" if math.isinf(value) else f"{value:.4g}"
    if isinstance(value, list):
        return ", ".join(_fmt(v) for v in value)
    return "-" if value is None else str(value)
