"""`ftground airframe`: airframe files fitted from flight logs (any multirotor layout)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer

from ftground.cli.common import check_log_path, fail, print_json, user_errors

app = typer.Typer(help="Airframe files for FDI on flight logs: fit what the observer bank needs from a log.",
                  no_args_is_help=True)

_DEFAULT_TEMPLATE = Path(__file__).resolve().parents[2] / "onboard" / "params" / "airframes" / "hexa_x.yaml"


@app.command("fit")
def fit(log: Path = typer.Argument(..., help="Flight log: a PX4 ULog (.ulg) or an MCAP log of this project."),
        out: Path = typer.Option(..., "--out", help="Airframe file to write (YAML), for `ftground fdi replay`."),
        airframe: Optional[Path] = typer.Option(None, "--airframe", help="Template airframe file: the layout (rotor "
                                                "places, spins, PX4 motor numbers) and the values not fitted; "
                                                "default onboard/params/airframes/hexa_x.yaml."),
        t_from: Optional[float] = typer.Option(None, "--from", help="Start of the stretch to fit (s, on the log's "
                                               "clock); default: the first airborne sample."),
        t_to: Optional[float] = typer.Option(None, "--to", help="End of the stretch (s); default: 0.5 s before a "
                                             "known failure, else the end of the flight."),
        rate_hz: Optional[float] = typer.Option(None, "--rate-hz", help="Fit at this rate (Hz); default: the "
                                                "slower of the gyro's and the outputs' logged rates."),
        force: bool = typer.Option(False, "--force", help="Replace --out if it exists."),
        json_out: bool = typer.Option(False, "--json", help="Print one JSON object (rad/s^2, s, us).")) -> None:
    """Fit each motor's effect on the angular acceleration (rad/s^2 at full thrust), the hover output (0..1 and
    us), the output's time constant (s) and the residuals from a nominal stretch; warn when it is too short or
    too calm."""
    from ftground.airframefit import fit_airframe, write_fitted
    from ftground.fdireplay import read_flight
    from onboard import params
    from onboard.flight.airframe import load_multirotor, px4_outputs

    check_log_path(log)
    for name, v in (("--from", t_from), ("--to", t_to), ("--rate-hz", rate_hz)):
        if v is not None and not math.isfinite(v):
            fail(f"{name} must be a finite number, got {v}")
    if out.exists() and not force:
        fail(f"{out}: exists; not overwritten (use --force to replace it)")
    with user_errors():
        template = load_multirotor(airframe or _DEFAULT_TEMPLATE)
        fdi = params.load("fdi")
        data = read_flight(log, template)
        result = fit_airframe(data, template, rate_hz=rate_hz, t0_s=t_from, t1_s=t_to,
                              min_altitude_m=fdi["min_altitude_m"])
        sec = px4_outputs(template)
        rng = (sec.pwm_min_us or 1000.0, sec.pwm_max_us or 2000.0)
        for note in data.notes:  # the PWM range the log itself gave
            if note.startswith("motor outputs from actuator_outputs: PWM "):
                lo, hi = note.split("PWM ")[1].split(" us")[0].split("..")
                rng = (float(lo), float(hi))
        write_fitted(template, result, out, log_name=log.name, pwm_range_us=rng)
    s = result.summary()
    s["out"] = str(out)
    if json_out:
        print_json(s)
        return
    typer.echo(f"{log}: fitted {s['samples']} periods at {s['rate_hz']:g} Hz, t = {s['stretch_s'][0]:.2f}.."
               f"{s['stretch_s'][1]:.2f} s")
    typer.echo(f"  output time constant {s['output_time_constant_s'] * 1e3:.1f} ms "
               f"({s['output_time_constant_interval_s'][0] * 1e3:.1f}..{s['output_time_constant_interval_s'][1] * 1e3:.1f})")
    hover = f"{s['hover_output']:.3f}" if s["hover_output"] is not None else "-"
    if s["hover_output_us"] is not None:
        hover += f" ({s['hover_output_us']:.0f} us)"
    typer.echo(f"  hover output {hover}, hover thrust {s['hover_thrust']:.3f} of full")
    typer.echo("  rotor  roll    pitch   yaw   (rad/s^2 at full thrust, +- standard error)")
    for i, (e, se) in enumerate(zip(s["rate_effect_rad_s2"], s["rate_effect_se_rad_s2"])):
        typer.echo(f"  {i + 1:>5}  " + "  ".join(f"{v:7.2f}+-{u:.2f}" for v, u in zip(e, se)))
    typer.echo(f"  bias at hover {s['rate_bias_rad_s2']} rad/s^2; residual rms {s['residual_rms_rad_s2']} rad/s^2")
    for w in s["warnings"]:
        typer.echo(f"  warning: {w}")
    typer.echo(f"  written: {out}")
