"""The `onboard` command: what runs on the vehicle's companion computer.

For now it checks parameter files; the real-time runner (`onboard run`) and the
MAVLink SITL endpoint (`onboard sitl`) come in later releases.
"""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from onboard import params

app = typer.Typer(name="onboard", help="Onboard software of the fault-tolerant hexarotor.",
                  no_args_is_help=True, add_completion=False, pretty_exceptions_enable=False)
params_app = typer.Typer(help="Parameter files (airframe, controller, sim): units, ranges, values.",
                         no_args_is_help=True)
app.add_typer(params_app, name="params")


@params_app.command("check")
def check(
    file: Path = typer.Argument(..., help="Parameter file (YAML) to validate."),
    kind: str = typer.Option("airframe", "--kind", help=f"Kind of file: {', '.join(params.DEFINITIONS)}."),
) -> None:
    """Validate FILE against the definitions of its kind and print every value with its unit and range."""
    try:
        ps = params.load(kind, file)
    except params.ParamError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2)
    table = Table("parameter", "value", "unit", "allowed", title=f"{file} ({kind}): valid")
    for key, value in ps.values.items():
        spec = ps.specs[key]
        table.add_row(key, str(list(value) if isinstance(value, tuple) else value), spec.unit, spec.range_text())
    Console().print(table)


if __name__ == "__main__":
    app()
