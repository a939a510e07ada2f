"""`ftground campaign`: many simulated flights from one spec file, on Dask, with their rows and a report."""

from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console

from ftground.cli.common import fail, print_json

app = typer.Typer(help="Campaigns: a spec file's grid and random draws of flights, flown on a local or a given "
                  "Dask cluster, one Parquet row per flight, resumable, with a report.", no_args_is_help=True)


def _spec(path: Path):
    from ftground.campaign.spec import SpecError, load_spec

    try:
        return load_spec(path)
    except SpecError as exc:
        fail(str(exc))


@app.command("validate")
def validate(spec: Path = typer.Argument(..., help="Campaign spec (YAML)."),
             json_out: bool = typer.Option(False, "--json", help="One JSON object instead of text.")) -> None:
    """Check SPEC (every grid point, every random draw) and say how many flights it means. Exit 2 when bad."""
    from ftground.campaign.spec import replay_command

    s = _spec(spec)
    out = {"name": s.name, "flights": s.n_flights, "grid_points": s.grid_points, "repeats": s.repeats,
           "grid": {k: len(v) for k, v in s.grid.items()}, "random": list(s.random), "camera_mode": s.camera_mode,
           "first_replay": replay_command(s.flight(0))}
    if json_out:
        print_json(out)
        return
    axes = " x ".join(f"{k} {n}" for k, n in out["grid"].items()) or "no grid"
    typer.echo(f"{spec}: campaign '{s.name}', {s.n_flights} flights ({axes}, {s.repeats} repeats"
               f"{', random: ' + ', '.join(s.random) if s.random else ''}; camera {s.camera_mode})")
    typer.echo(f"flight 0: {out['first_replay']}")


@app.command("run")
def run(
    spec: Path = typer.Argument(..., help="Campaign spec (YAML)."),
    out: Path = typer.Option(..., "--out", help="Campaign folder: created, or (same spec) gone on with."),
    workers: Optional[int] = typer.Option(None, "--workers", min=1, max=1024,
                                          help="Worker processes of the local Dask cluster (default: the CPU count)."),
    scheduler: Optional[str] = typer.Option(None, "--scheduler", help="tcp://HOST:PORT of a running `dask scheduler` "
                                            "to fly on instead of a local cluster."),
    batch_rows: int = typer.Option(50, "--batch-rows", min=1, max=100000,
                                   help="Write a part file every this many finished flights ..."),
    batch_s: float = typer.Option(10.0, "--batch-s", min=0.0, max=3600.0, help="... or every this many seconds."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar."),
    json_out: bool = typer.Option(False, "--json", help="End with the campaign's status as one JSON line."),
) -> None:
    """Fly the flights of SPEC not yet in --out, on Dask; Ctrl-C (or kill) and run again to go on.

    Exit status: 0 every flight flown, 2 bad input, 3 cluster unreachable, 130 stopped.
    """
    from ftground.campaign import engine
    from ftground.campaign.store import Store, StoreError

    if workers is not None and scheduler is not None:
        fail("give --workers or --scheduler, not both")
    if scheduler is not None:
        try:
            engine.check_scheduler_address(scheduler)
        except ValueError as exc:
            fail(str(exc))
    s = _spec(spec)
    from onboard import __version__
    from onboard.files import read_input_text

    store = Store(out)
    try:
        store.lock()
        store.create_or_check(s, read_input_text(spec, 1024 * 1024, "campaign spec"), __version__)
    except (StoreError, OSError, ValueError) as exc:
        fail(str(exc))
    err = Console(stderr=True)
    show = not quiet and err.is_terminal
    signal.signal(signal.SIGTERM, _interrupt)
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

    with Progress(TextColumn(f"[bold]{s.name}[/]"), BarColumn(), MofNCompleteColumn(),
                  TextColumn("unsafe {task.fields[unsafe]} · crashed {task.fields[crashed]} · errors {task.fields[errors]}"),
                  TimeElapsedColumn(), TextColumn("left"), TimeRemainingColumn(), console=err, disable=not show) as bar:
        task = bar.add_task("flights", total=s.n_flights, unsafe=0, crashed=0, errors=0)

        def start(prog, client) -> None:
            bar.update(task, completed=prog.done_before)
            if not show:
                err.print(f"campaign '{s.name}': {prog.total - prog.done_before} of {prog.total} flights to fly "
                          f"on {len(client.nthreads())} workers ({client.scheduler.address})")

        def row(r, prog) -> None:
            bar.update(task, completed=prog.done_before + prog.done, unsafe=prog.unsafe, crashed=prog.crashed,
                       errors=prog.errors)

        try:
            engine.run(s, store, workers=workers or (None if scheduler else os.cpu_count()), scheduler=scheduler,
                       batch_rows=batch_rows, batch_s=batch_s, on_start=start, on_row=row)
        except engine.ClusterError as exc:
            fail(str(exc), 3)
        except KeyboardInterrupt:
            st = store.status()
            err.print(f"stopped: {st['done']} of {st['flights']} flights written to {out}; run the same command to "
                      "go on")
            raise typer.Exit(130)
        finally:
            store.unlock()
    st = store.status()
    if json_out:
        print_json(st)
    else:
        Console().print(_status_line(st, out))


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _status_line(st: dict, out: Path) -> str:
    outcomes = ", ".join(f"{k} {v}" for k, v in sorted(st["outcomes"].items())) or "none yet"
    state = "complete" if st["complete"] else f"{st['left']} left"
    return (f"{out}: campaign '{st['name']}': {st['done']}/{st['flights']} flights ({state}); {outcomes}; "
            f"on the pad {st['safe']}; {st['parts']} part files; {st['flight_wall_s']:g} s of flight wall time")


@app.command("status")
def status(out: Path = typer.Argument(..., help="Campaign folder (the --out of `campaign run`)."),
           json_out: bool = typer.Option(False, "--json", help="One JSON object instead of text.")) -> None:
    """How far the campaign in OUT is: flights done and left, outcomes."""
    from ftground.campaign.store import Store, StoreError

    try:
        st = Store(out).status()
    except StoreError as exc:
        fail(str(exc))
    if json_out:
        print_json(st)
    else:
        typer.echo(_status_line(st, out))


@app.command("report")
def report(out: Path = typer.Argument(..., help="Campaign folder (the --out of `campaign run`)."),
           to: Optional[Path] = typer.Option(None, "--to", help="Folder for report.md and the PNG plots "
                                             "(default: OUT/report)."),
           worst: int = typer.Option(10, "--worst", min=0, max=1000, help="How many of the worst flights to list."),
           json_out: bool = typer.Option(False, "--json", help="End with the summary as one JSON line.")) -> None:
    """Write OUT/report/report.md and its PNG plots: P(crash) and P(off the pad) against failure height (m) per
    rotor and wind (m/s) with intervals, the lowest safe failure height, landing-error CDFs (m), FDI latency (s),
    time to land (s), and the worst flights with their replay commands."""
    from ftground.campaign.report import write_report
    from ftground.campaign.store import Store, StoreError

    try:
        summary = write_report(Store(out), to or out / "report", worst=worst)
    except StoreError as exc:
        fail(str(exc))
    if json_out:
        print_json(summary)
    else:
        typer.echo(f"report written to {summary['report']}")
