"""`ftground log`: look into flight logs (MCAP) — a summary and plots."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from ftground.cli.common import fail, print_json

app = typer.Typer(help="Flight logs (MCAP files written by `sim run --log`): summaries and plots.",
                  no_args_is_help=True)
plot_app = typer.Typer(help="Draw a flight log to a PNG file.", no_args_is_help=True)
app.add_typer(plot_app, name="plot")


def _open(log: Path):
    from onboard.log import LogError

    if not log.is_file():
        fail(f"{log}: no such log file")
    return LogError


@app.command("info")
def info(log: Path = typer.Argument(..., help="MCAP flight log."),
         json_out: bool = typer.Option(False, "--json", help="Print one JSON object instead of a table.")) -> None:
    """Topics, message counts and time span (seconds of sim/vehicle time) of a log."""
    from onboard.log import log_summary

    LogError = _open(log)
    try:
        s = log_summary(log)
    except LogError as exc:
        fail(str(exc))
    if json_out:
        print_json(s)
        return
    table = Table("topic", "type", "messages", "from (s)", "to (s)",
                  title=f"{log}: {s['message_count']} messages" + ("" if s["complete"] else " (incomplete file)"))
    for topic, t in s["topics"].items():
        table.add_row(topic, t["type"], str(t["count"]), f"{t['first_t_s']:.3f}", f"{t['last_t_s']:.3f}")
    Console().print(table)


def _plot(kind: str, log: Path, out: Path, before_s: float = 0.0, after_s: float = 0.0) -> None:
    from ftground.plots import PlotError, plot_attitude, plot_landing, plot_residuals

    LogError = _open(log)
    if out.suffix.lower() != ".png":
        fail(f"{out}: the output must be a .png file")
    if not out.parent.exists():
        fail(f"{out.parent}: no such folder")
    try:
        if kind == "landing":
            result = plot_landing(log, out)
        else:
            fn = plot_residuals if kind == "residuals" else plot_attitude
            result = fn(log, out, before_s=before_s, after_s=after_s)
    except (LogError, PlotError) as exc:
        fail(str(exc))
    typer.echo(f"wrote {result['out']}")


@plot_app.command("residuals")
def residuals(log: Path = typer.Argument(..., help="MCAP flight log with the 'fdi/status' topic."),
              out: Path = typer.Option(..., "--out", help="PNG file to write."),
              before_s: float = typer.Option(0.3, "--before-s", min=0.0, help="Seconds shown before the fault."),
              after_s: float = typer.Option(1.0, "--after-s", min=0.01, help="Seconds shown after the fault.")) -> None:
    """Detection and identification residuals (rad/s) around the first fault, like the paper's Fig. 3."""
    _plot("residuals", log, out, before_s, after_s)


@plot_app.command("attitude")
def attitude(log: Path = typer.Argument(..., help="MCAP flight log with 'truth/vehicle_state'."),
             out: Path = typer.Option(..., "--out", help="PNG file to write."),
             before_s: float = typer.Option(2.0, "--before-s", min=0.0, help="Seconds shown before the fault."),
             after_s: float = typer.Option(8.0, "--after-s", min=0.01, help="Seconds shown after the fault.")) -> None:
    """Attitude (deg), body rates (deg/s), height (m), rotor thrusts (N) and tilt through failure and recovery."""
    _plot("attitude", log, out, before_s, after_s)


@plot_app.command("landing")
def landing(log: Path = typer.Argument(..., help="MCAP log of a precision landing (sim run mission-land --log)."),
            out: Path = typer.Option(..., "--out", help="PNG file to write.")) -> None:
    """The descent: top view with the pad outline (m), height (m) against time with the phases, and the vision
    estimate against the truth (cm)."""
    _plot("landing", log, out)


@app.command("summary")
def summary(log: Path = typer.Argument(..., help="MCAP flight log written by `sim run --log`."),
            json_out: bool = typer.Option(False, "--json", help="Print the flight report as one JSON line.")) -> None:
    """The flight report of a logged flight (the last 'report' message), as `sim run` printed it."""
    from onboard.log import read_log
    from onboard.msgs import to_dict

    LogError = _open(log)
    try:
        reports = [m for _, m in read_log(log, topics=["report"])]
    except LogError as exc:
        fail(str(exc))
    if not reports:
        fail(f"{log}: no flight report in this log (the flight was cut short, or it is not a sim log)")
    d = to_dict(reports[-1])
    if json_out:
        print_json(d)
        return
    from ftground.cli.sim import _fmt, _rows

    table = Table("field", "value", title=f"flight report from {log}")
    for key, value in d.items():
        if isinstance(value, dict):
            table.add_row(key, "")
            _rows(table, value, "  ")
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            table.add_row(key, "; ".join(", ".join(f"{k}={_fmt(v)}" for k, v in item.items()) for item in value))
        else:
            table.add_row(key, _fmt(value))
    Console().print(table)
