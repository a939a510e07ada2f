"""The `ftground` command: one Typer sub-app per command group (CONVENTIONS.md for units)."""

from __future__ import annotations

import typer

from ftground.cli import analyze, log, pad, sim, vision
from ftground.cli import mission

app = typer.Typer(
    name="ftground",
    help="Ground tools for the fault-tolerant hexarotor: simulate flights with rotor failures, analyse the "
    "airframe, plot flight logs, print the landing pad and run the pad detector on images (in later releases: "
    "missions, camera calibration and watching a vehicle).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(sim.app, name="sim")
app.add_typer(analyze.app, name="analyze")
app.add_typer(log.app, name="log")
app.add_typer(pad.app, name="pad")
app.add_typer(vision.app, name="vision")
app.add_typer(mission.app, name="mission")

if __name__ == "__main__":
    app()
