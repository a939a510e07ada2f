"""The `ftground` command: one Typer sub-app per command group (CONVENTIONS.md for units)."""

from __future__ import annotations

import typer

from ftground.cli import analyze, calibrate, demo, log, mission, pad, sim, vehicle, vision
from ftground.cli import campaign
from ftground.cli import dashboard
from ftground.cli import airframe, fdi

app = typer.Typer(
    name="ftground",
    help="Ground tools for the fault-tolerant hexarotor: simulate flights with rotor failures and precision "
    "landings, analyse the airframe, plot flight logs, print the landing pad, run the pad detector on images, "
    "check and convert mission files, and calibrate the camera.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.add_typer(sim.app, name="sim")
app.add_typer(campaign.app, name="campaign")
app.add_typer(analyze.app, name="analyze")
app.add_typer(log.app, name="log")
app.add_typer(pad.app, name="pad")
app.add_typer(vision.app, name="vision")
app.add_typer(mission.app, name="mission")
app.add_typer(calibrate.app, name="calibrate")
app.add_typer(fdi.app, name="fdi")
app.add_typer(airframe.app, name="airframe")
app.command("status")(vehicle.status)
app.command("land")(vehicle.land)
app.command("abort")(vehicle.abort)
app.command("hold")(vehicle.hold)
app.add_typer(vehicle.fault_app, name="fault")
app.command("watch")(vehicle.watch)
app.command("demo")(demo.demo)
app.command("dashboard")(dashboard.dashboard)

if __name__ == "__main__":
    app()
