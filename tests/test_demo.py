"""`ftground demo`: the README's main job, a real-time flight of the simulated vehicle behind its runner and API."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cliproc import ftground, last_json


@pytest.mark.parametrize("value, why", [
    pytest.param("-1", "greater than or equal to 0", id="negative"),
    pytest.param("6", "less than or equal to 5", id="past the range"),
    pytest.param("nan", "--fault-after-s", id="nan"),
    pytest.param("soon", "valid number", id="not a number"),
])
def test_bad_fault_time_is_refused_before_anything_starts(tmp_path: Path, value: str, why: str) -> None:
    proc = ftground("demo", "--fault-after-s", value, "--state-dir", str(tmp_path / "state"), cwd=tmp_path)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    flat = " ".join(proc.stderr.replace("│", " ").split())
    assert "--fault-after-s" in flat and why in flat, flat
    assert proc.stdout == "" and not (tmp_path / "state").exists(), "nothing may start on a refused option"


@pytest.mark.slow
def test_demo_fails_the_rotor_in_cruise_and_lands_on_the_pad(tmp_path: Path) -> None:
    proc = ftground("demo", "--exit-after-landing", "--no-dashboard", "--api-port", "0", "--json",
                    "--fault-rotor", "2", "--fault-after-s", "1.5", "--state-dir", str(tmp_path), cwd=tmp_path,
                    timeout=300)
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-2000:])
    into = re.search(r"rotor 2 failed \(total loss\) at t = ([0-9.]+) s, ([0-9.]+) s into the last leg", proc.stdout)
    assert into, proc.stdout[-2000:]
    assert 1.5 <= float(into.group(2)) < 2.5, into.group(0)  # the demo polls the vehicle every 50 ms meanwhile
    report = last_json(proc)
    assert report["mission_state"] == "landed" and report["crash"] is None, report
    assert report["fault"]["rotor"] == 2 and report["fault"]["kind"] == "loss", report["fault"]
    assert report["fault"]["t_s"] >= float(into.group(1)), (report["fault"], into.group(0))
    fdi = report["fdi"]
    assert fdi["identified_rotor"] == 2 and fdi["handled_rotor"] == 2 and fdi["false_alarms"] == 0, fdi
    assert report["landing_error_m"] < 0.1, report["landing_error_m"]
