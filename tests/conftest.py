"""Test-session set-up: compile the simulator's numba kernels once, before the workers start.

The kernels are cached next to the sources (``cache=True``); on a fresh checkout the first
process to run them compiles them (about 15 s here). Without this, both xdist workers and
every SITL, runner and CLI process they start in the first minute compile them at the same
time, and processes that wait on a simulated vehicle (a SITL's first heartbeat) time out.
"""

from __future__ import annotations

import subprocess
import sys

WARM_UP = "from onboard.sim.scenarios import run_scenario; run_scenario('hover', duration_s=2.0)"


def pytest_configure(config) -> None:
    if hasattr(config, "workerinput"):  # an xdist worker: the controller has done it
        return
    proc = subprocess.run([sys.executable, "-c", WARM_UP], capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:  # say so, and let the tests show what is wrong
        sys.stderr.write(f"warning: the numba warm-up failed:\n{proc.stderr[-2000:]}\n")
