"""The `ftground` command: one Typer sub-app per command group (CONVENTIONS.md for units)."""

from __future__ import annotations

import typer

from ftground.cli import analyze, log, sim
from ftground.cli import pad

app = typer.Typer(
    name="ftground",
    help="Ground tools for the fault-tolerant hexarotor: simulate flights, analyse the airframe, "
    "and (in later releases) plan missions, print the pad, calibrate the camera and watch a vehicle.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(sim.app, name="sim")
app.add_typer(analyze.app, name="analyze")
app.add_typer(log.app, name="log")
app.add_typer(pad.app, name="pad")

if __name__ == "__main__":
    app()
