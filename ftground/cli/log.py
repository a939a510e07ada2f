"""`ftground log`: look into flight logs (MCAP) — a summary and plots; repair a cut log; import PX4 logs (ULog); the
Foxglove layout."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer
from rich.console import Console
from rich.table import Table

from ftground.cli.common import check_log_path, fail, print_json

app = typer.Typer(help="Flight logs (MCAP files written by `sim run --log` and `onboard run`): summaries, plots, "
                       "cut logs repaired, PX4 logs (ULog) imported, the Foxglove layout.", no_args_is_help=True)
plot_app = typer.Typer(help="Draw a flight log to a PNG file.", no_args_is_help=True)
app.add_typer(plot_app, name="plot")


def _open(log: Path):
    from onboard.log import LogError

    check_log_path(log)
    return LogError


@app.command("info")
def info(log: Path = typer.Argument(..., help="MCAP flight log."),
         json_out: bool = typer.Option(False, "--json", help="Print one JSON object instead of a table.")) -> None:
    """Topics, message counts and time span (seconds of sim/vehicle time) of a log, and when it starts (UTC)."""
    from onboard.log import log_summary

    LogError = _open(log)
    try:
        s = log_summary(log)
    except LogError as exc:
        fail(str(exc))
    if json_out:
        print_json(s)
        return
    start = ""
    if s["epoch_ns"]:
        import datetime

        t0 = datetime.datetime.fromtimestamp(s["epoch_ns"] / 1e9, datetime.timezone.utc)
        start = f", t = 0 s at {t0:%Y-%m-%d %H:%M:%S} UTC"
    table = Table("topic", "type", "messages", "from (s)", "to (s)",
                  title=f"{log}: {s['message_count']} messages{start}" + ("" if s["complete"] else " (incomplete file)"))
    for topic, t in s["topics"].items():
        span = ("-", "-") if t["first_t_s"] is None else (f"{t['first_t_s']:.3f}", f"{t['last_t_s']:.3f}")
        table.add_row(topic, str(t["type"]), str(t["count"]), *span)
    Console().print(table)
    if not s["complete"]:
        typer.echo(f"note: {log}: {'; '.join(s['problems'])} (`ftground log repair` writes a complete copy)", err=True)


def _plot(kind: str, log: Path, out: Path, before_s: float = 0.0, after_s: float = 0.0) -> None:
    from ftground.plots import PlotError, plot_attitude, plot_landing, plot_residuals

    LogError = _open(log)
    if out.suffix.lower() != ".png":
        fail(f"{out}: the output must be a .png file")
    if not out.parent.exists():
        fail(f"{out.parent}: no such folder")
    import warnings

    from onboard.log import IncompleteLogWarning

    try:
        with warnings.catch_warnings(record=True) as caught:  # a cut log: plotted up to the cut, said in one line
            warnings.simplefilter("always", IncompleteLogWarning)
            if kind == "landing":
                result = plot_landing(log, out)
            else:
                fn = plot_residuals if kind == "residuals" else plot_attitude
                result = fn(log, out, before_s=before_s, after_s=after_s)
    except (LogError, PlotError) as exc:
        fail(str(exc))
    for note in dict.fromkeys(str(w.message) for w in caught if issubclass(w.category, IncompleteLogWarning)):
        typer.echo(f"note: {note}", err=True)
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
def summary(log: Path = typer.Argument(..., help="MCAP flight log (`sim run --log`, `onboard run`, `log import`)."),
            json_out: bool = typer.Option(False, "--json", help="Print the summary as one JSON line.")) -> None:
    """The flight report of a logged flight (the last 'report' message), as `sim run` printed it; for a log without
    one (`onboard run`, or a log cut short) what its topics say: duration (s), heights (m above the start), tilt
    (deg), speed (m/s), the final state, faults, FDI, landing (error in m) and events. A cut log is read up to the
    cut, and the summary says so."""
    import warnings

    from onboard.log import IncompleteLogWarning, read_log
    from onboard.msgs import to_dict

    LogError = _open(log)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", IncompleteLogWarning)
            reports = [m for _, m in read_log(log, topics=["report"])]
    except LogError as exc:
        fail(str(exc))
    if not reports:  # an `onboard run` log, or a cut one: what its topics say (and the cut)
        _derived_summary(log, json_out)
        return
    for w in caught:
        if issubclass(w.category, IncompleteLogWarning):
            typer.echo(f"note: {w.message}", err=True)
    d = to_dict(reports[-1])
    if json_out:
        from onboard.log import nonfinite_to_null

        print_json(nonfinite_to_null(d))  # NaN/inf (unknown, e.g. a PX4 log's path error) as null, as in the log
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


def _derived_summary(log: Path, json_out: bool) -> None:
    from onboard.log import LogError, flight_summary, nonfinite_to_null

    try:
        d = flight_summary(log)
    except LogError as exc:
        fail(str(exc))
    if json_out:
        print_json(nonfinite_to_null(d))
        return
    from ftground.cli.sim import _fmt, _rows

    title = f"{log}: from the log's topics (no flight report in it)" + ("" if d["cut"] is None else " - CUT")
    table = Table("field", "value", title=title)
    _rows(table, {k: v for k, v in d.items() if k not in ("source", "cut")}, "")
    Console().print(table)
    if d["cut"] is not None:
        typer.echo(f"note: {d['cut']}", err=True)


@app.command("repair")
def repair(log: Path = typer.Argument(..., help="MCAP flight log cut short (writer killed, disk full, copied "
                                      "mid-flight) or with a damaged tail or index."),
           out: Optional[Path] = typer.Option(None, "-o", "--out", help="Repaired log to write (default: LOG with "
                                              "the suffix .repaired.mcap)."),
           in_place: bool = typer.Option(False, "--in-place", help="Replace LOG by the repaired log, keeping the "
                                         "original as LOG.bak."),
           force: bool = typer.Option(False, "--force", help="Replace an existing output (or LOG.bak backup)."),
           json_out: bool = typer.Option(False, "--json", help="Print what was recovered as one JSON line.")) -> None:
    """Write a complete MCAP file (with its summary and index) of what a cut or damaged log holds, for every MCAP
    reader (the mcap library's indexed reader, Foxglove): everything up to the first cut-off record, damaged chunks
    left out. Times (s) are on the vehicle clock. The input is never changed, except with --in-place, which keeps
    it as LOG.bak."""
    import os
    import shutil

    from onboard.log import LogError, log_is_indexed, log_summary, repair_log

    _open(log)
    if in_place and out is not None:
        fail("--in-place and --out exclude each other: the repaired log goes to LOG, or to --out")
    target = log if in_place else (out if out is not None else log.with_name(log.stem + ".repaired.mcap"))
    if target.suffix.lower() != ".mcap":
        fail(f"{target}: the output must be a .mcap file")
    if not target.parent.is_dir():
        fail(f"{target.parent}: no such folder")
    if target.is_dir():
        fail(f"{target}: is a folder")
    if not in_place and target.exists():
        if os.path.samefile(target, log):
            fail(f"{target}: the output would overwrite the log it repairs (use --in-place, which keeps a backup)")
        if not force:
            fail(f"{target}: exists (give --force to replace it)")
    backup = log.with_name(log.name + ".bak")
    try:
        if log_is_indexed(log) and log_summary(log)["complete"]:
            typer.echo(f"{log}: complete (finalised, with its index, no damaged record): nothing to repair")
            return
        if in_place and backup.exists() and not force:
            fail(f"{backup}: the backup of the original exists (give --force to replace it)")
        dst = log.with_name(f".{log.name}.repaired.mcap") if in_place else target
        result = repair_log(log, dst)
        if in_place:  # the original stays under one name or the other at every moment
            tmp_backup = log.with_name(f".{backup.name}.tmp")
            try:
                try:
                    os.link(log, tmp_backup)
                except OSError:  # a file system without hard links: a copy
                    shutil.copy2(log, tmp_backup)
                os.replace(tmp_backup, backup)
                os.replace(dst, log)
            finally:
                for leftover in (tmp_backup, dst):
                    if leftover.exists():
                        leftover.unlink()
            result["dst"], result["backup"] = str(log), str(backup)
    except LogError as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"{exc.filename or target}: {exc.strerror or exc}")
    if json_out:
        print_json(result)
        return
    span = "" if result["last_t_s"] is None else f", t = {result['first_t_s']:.3f} to {result['last_t_s']:.3f} s"
    how = ("its data section ends properly" if result["clean"] else
           f"read {result['read_bytes']} of {result['source_size_bytes']} bytes: {result['reason']}")
    damaged = f"; {len(result['damaged'])} damaged record(s) left out" if result["damaged"] else ""
    typer.echo(f"wrote {result['dst']}: {result['messages']} messages{span} ({log}: {how}{damaged})"
               + (f"; the original is kept as {backup}" if in_place else ""))


@app.command("import")
def import_(ulog: Path = typer.Argument(..., help="PX4 flight log (ULog, .ulg)."),
            out: Optional[Path] = typer.Option(None, "-o", "--out", help="MCAP flight log to write (default: ULOG "
                                               "with the suffix .mcap)."),
            max_thrust_n: Optional[float] = typer.Option(None, "--max-thrust-n", help="Thrust of one rotor at full "
                                                         "command (N): PX4's normalised motor commands times this "
                                                         "are the thrust commands (default: the airframe file's).")) -> None:
    """Read a PX4 log (ULog) into the project's flight log topics (attitude and position as fc/vehicle_state, gyro
    and accelerometer as sensors/imu, motor outputs as fc/motor_commands, failure flags as fdi/status and events),
    at the rates logged and on PX4's clock (s since boot; the start in UTC from the log's GPS time), so that `log
    info`, `log summary`, `log plot attitude` and Foxglove read it."""
    from ftground.logimport import UlogImportError, import_ulog

    if not ulog.is_file():
        fail(f"{ulog}: no such ULog file")
    target = out if out is not None else ulog.with_suffix(".mcap")
    if target.suffix.lower() != ".mcap":
        fail(f"{target}: the output must be a .mcap file")
    if not target.parent.is_dir():
        fail(f"{target.parent}: no such folder")
    if target.resolve() == ulog.resolve():
        fail(f"{target}: the output would overwrite the ULog")
    if max_thrust_n is not None and not (math.isfinite(max_thrust_n) and max_thrust_n > 0):
        fail(f"--max-thrust-n must be a positive number of newtons, got {max_thrust_n}")
    try:
        result = import_ulog(ulog, target, max_thrust_n=max_thrust_n)
    except UlogImportError as exc:
        fail(str(exc))
    except OSError as exc:
        fail(f"{exc.filename or target}: {exc.strerror or exc}")
    for note in result.notes:
        typer.echo(f"note: {note}", err=True)
    counts = ", ".join(f"{topic} {n}" for topic, n in sorted(result.counts.items()))
    typer.echo(f"wrote {result.out}: {result.t1_s - result.t0_s:.1f} s of flight ({counts})")


@app.command("layout")
def layout(out: Optional[Path] = typer.Option(None, "-o", "--out", help="Write a copy of the layout (JSON) here "
                                              "instead of printing where the shipped one is.")) -> None:
    """The Foxglove layout for flight logs (3D, camera, map, events, plots): prints its path, or writes a copy.
    In Foxglove: Layouts > Import from file."""
    from ftground.foxglove_layout import LAYOUT_PATH

    if out is None:
        typer.echo(str(LAYOUT_PATH))
        return
    if out.is_dir():
        out = out / LAYOUT_PATH.name
    if not out.parent.is_dir():
        fail(f"{out.parent}: no such folder")
    import os
    import tempfile

    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(LAYOUT_PATH.read_text())
        os.replace(tmp, out)
    except OSError as exc:
        if os.path.exists(tmp):
            os.unlink(tmp)
        fail(f"{out}: {exc.strerror or exc}")
    typer.echo(f"wrote {out}")
