"""`ftground fdi`: the observer bank on recorded flights (PX4 ULog or the project's MCAP logs), any multirotor."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import typer

from ftground.cli.common import check_log_path, fail, print_json, user_errors

app = typer.Typer(help="Fault detection and identification on recorded flights: PX4 logs (ULog) and the project's "
                       "MCAP logs, any multirotor layout.", no_args_is_help=True)


@app.command("replay")
def replay(log: Path = typer.Argument(..., help="Flight log: a PX4 ULog (.ulg) or an MCAP log of this project."),
           airframe: Path = typer.Option(..., "--airframe", help="Airframe file of the logged vehicle, any layout: "
                                         "onboard/params/airframes/*.yaml, or one written by `ftground airframe fit`."),
           fdi: Optional[Path] = typer.Option(None, "--fdi", help="FDI parameter file (default: the shipped "
                                              "onboard/params/fdi.yaml; thresholds in rad/s, times in s)."),
           rate_hz: Optional[float] = typer.Option(None, "--rate-hz", help="Run the bank at this rate (Hz); default: "
                                                   "the slower of the gyro's and the motor outputs' logged rates."),
           fault_time: Optional[float] = typer.Option(None, "--fault-time", help="Time of a known failure (s, on "
                                                      "the log's clock: PX4's seconds since boot); with "
                                                      "--fault-rotor. Default: the log's failure injection."),
           fault_rotor: Optional[int] = typer.Option(None, "--fault-rotor", help="The known failed rotor (1..n, "
                                                     "numbered as in the airframe file)."),
           json_out: bool = typer.Option(False, "--json", help="Print one JSON object (times s, residuals rad/s)."),
           plot: Optional[Path] = typer.Option(None, "--plot", help="Write the residuals (rad/s) around the "
                                               "failure to this PNG, like `ftground log plot residuals`.")) -> None:
    """Run the observer bank on a recorded flight: each detection and identification with its time (s), the
    residuals (rad/s), and the latencies (s) where the failure is known. Detects and identifies only."""
    from ftground.fdireplay import KnownFailure, plot_replay, read_flight
    from ftground.fdireplay import replay as run_replay
    from onboard import params
    from onboard.flight.airframe import load_multirotor
    from onboard.flight.geometry import rotor_index

    check_log_path(log)
    with user_errors():
        af = load_multirotor(airframe)
        fdi_params = params.load("fdi", fdi)
        n = len(af["rotor_azimuth_deg"])
        known = None
        if (fault_time is None) != (fault_rotor is None):
            fail("--fault-time and --fault-rotor go together (the failure's time in s and its rotor 1..n)")
        if fault_time is not None:
            if not math.isfinite(fault_time):
                fail(f"--fault-time must be a finite number of seconds, got {fault_time}")
            rotor_index(fault_rotor, n)
            known = KnownFailure(fault_time, fault_rotor, f"given: rotor {fault_rotor} at {fault_time:g} s")
        if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
            fail(f"--rate-hz must be a positive number of Hz, got {rate_hz}")
        data = read_flight(log, af)
        result = run_replay(data, af, fdi_params, rate_hz=rate_hz, failure=known)
        s = result.summary()
        if plot is not None:
            s["plot"] = str(plot_replay(result, plot))
    s["log"] = str(log)
    s["airframe"] = str(airframe)
    if json_out:
        print_json(s)
        return
    typer.echo(f"{log}: the bank at {s['rate_hz']:g} Hz on {s['rotors']} rotors, {s['airborne_s']:.1f} s airborne")
    for note in s["notes"]:
        typer.echo(f"  note: {note}")
    for d in s["detections"]:
        typer.echo(f"  t = {d['t_s']:.3f} s  detected (nominal residual {d['residual_rad_s']:.3f} rad/s)"
                   + ("  FALSE ALARM" if d["false_alarm"] else ""))
    for d in s["identifications"]:
        motor = f" (PX4 motor {d['px4_motor']})" if d["px4_motor"] else ""
        typer.echo(f"  t = {d['t_s']:.3f} s  rotor {d['rotor']}{motor} identified as failed"
                   + ("  FALSE ALARM" if d["false_alarm"] else ""))
    if not s["detections"]:
        typer.echo("  no detection")
    f = s["failure"]
    if f is not None:
        lat = [f"detection {s['detection_latency_s'] * 1e3:.0f} ms" if s["detection_latency_s"] is not None
               else "not detected",
               f"identification {s['identification_latency_s'] * 1e3:.0f} ms" if s["identification_latency_s"]
               is not None else "not identified"]
        right = "right rotor" if s["identified_correctly"] else "WRONG rotor" if s["identified_rotor"] else ""
        typer.echo(f"  failure: {f['source']} at t = {f['t_s']:.3f} s (rotor {f['rotor']}): {', '.join(lat)}"
                   + (f", {right}" if right else ""))
    if s.get("plot"):
        typer.echo(f"  plot: {s['plot']}")
