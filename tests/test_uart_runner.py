"""`onboard run --link uart://` against `onboard fc-sim --pty`: the paper's architecture end to end.

The simulated flight computer speaks the UART protocol (PROTOCOL.md) on one end of a software null-modem
cable and serves its camera as a frame stream; the runner on the other end flies the mission, runs the FDI
bank on the FC's 250 Hz IMU and motor-command stream, sends RECONFIGURE when it identifies the failed rotor,
and lands by vision. The FC's truth report says where the vehicle touched down and which failure state it
flew in.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
from cliproc import one_error_line  # noqa: E402
from runnerproc import ONBOARD, PAD_NE, FlightComputerProcess, check_landing, fly_mission  # noqa: E402

from onboard.flight.reconfig import table_from_airframe  # noqa: E402
from onboard import params  # noqa: E402


# about 40 s alone and over 140 s beside the rest of the default run on 2 cores (the paced flight computer and the
# runner's 250 Hz wakes compete for the CPU): slow; the MAVLink fault landing by the frame stream stays in the default run
@pytest.mark.slow
def test_fault_landing_over_the_uart_link_with_the_companions_fdi(tmp_path):
    fc = FlightComputerProcess("fc-sim", "--pty", "--camera-port", "0", "--pad-ne-m", PAD_NE, "--json",
                               ready="fc-sim: UART flight computer")
    try:
        device = fc.word_after("fc-sim: UART flight computer", -1)
        stream = fc.word_after("fc-sim: camera frame stream on ", 5)
        report, seen, ground = fly_mission(f"uart://{device}", stream, tmp_path, fault_alt_m=3.0)
    finally:
        rc = fc.stop()
    assert rc == 0, "\n".join(fc.lines)
    truth = fc.report()
    assert ground["link"] == "uart" and truth["error"] is None and truth["failsafes"] == [], truth
    check_landing(report, seen, ground, truth, fault=True)
    # the runner's own bank found it, within the in-process figures (bench_fdi: 32 ms median, 44 ms max)
    fdi = report["fdi"]
    assert fdi["identified_rotor"] == 3 and fdi["handled_rotor"] == 3 and report["false_alarms"] == 0, fdi
    assert 0.0 < fdi["detection_latency_s"] < 0.1, fdi
    # ... taking each 250 Hz sample as it came: a sample is sent at the end of its 4 ms control period, so 4 ms
    # (FC clock) is the floor of its lag; samples left for the 50 Hz POSITION_NED tick would wait 12 ms on the median
    rt = fdi["realtime"]
    print(f"UART FDI (vehicle clock): detection {rt['detection_latency_s']} s, identification "
          f"{rt['identification_latency_s']} s after the fault; sample lag {rt['sample_lag_ms']} ms")
    # (the lag is on the FC's clock, which a separate process keeps while a loaded machine starves the runner: it
    # is printed, not bounded); samples that waited for the telemetry would all be taken at its ticks
    assert rt["samples"] > 1000 and rt["samples_between_ticks"] > 0.1 * rt["samples"], rt
    assert fdi["identification_latency_s"] <= rt["identification_latency_s"] < 0.5, (fdi, rt)
    # ... and the RECONFIGURE it sent is the state the FC flew in: the airframe's table, tilt within the wire's scale
    want = table_from_airframe(params.load("airframe"))[3]
    got = truth["failure_state"]
    assert (got["failed_rotor"], got["tilted_rotor"]) == (want.failed_rotor, want.tilted_rotor), got
    assert got["tilt_rad"] == pytest.approx(want.tilt_rad, abs=1e-3), got


@pytest.mark.parametrize("args, problem", [
    (["run", "--link", "uart://", "--camera", "none"], "expected uart://DEVICE[:BAUD]"),
    (["run", "--link", "uart:///dev/ttyS0:0", "--camera", "none"], "expected uart://DEVICE[:BAUD]"),
    (["run", "--link", "uart:///dev/no-such-tty", "--camera", "none"], "could not open port /dev/no-such-tty"),
    (["run", "--link", "serial:/dev/ttyS0", "--camera", "none"], "uart://DEVICE[:BAUD]"),
    (["fc-sim"], "give the flight computer's serial DEVICE, or --pty"),
    (["fc-sim", "/dev/ttyS0", "--pty"], "give the flight computer's serial DEVICE, or --pty"),
    (["fc-sim", "/dev/no-such-tty", "--no-camera"], "/dev/no-such-tty"),
])
def test_bad_uart_options_get_one_line(args, problem):
    proc = subprocess.run([ONBOARD, *args], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and problem in one_error_line(proc), proc.stderr

