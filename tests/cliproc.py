"""Helpers of tests that run real processes: `ftground` as a process and what it printed, free ports, waiting."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

FTGROUND = str(Path(sys.executable).parent / "ftground")


def ftground(*args: str, cwd: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    """Run `ftground ARGS` in ``cwd`` with a wide, colourless terminal; never raises on a non-zero exit."""
    env = dict(os.environ, COLUMNS="200", NO_COLOR="1", TERM="dumb")
    return subprocess.run([FTGROUND, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout,
                          check=False)


def one_error_line(proc: subprocess.CompletedProcess) -> str:
    """The single non-empty stderr line of a refused command, checked to start with `error: `."""
    assert "Traceback" not in proc.stderr, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: "), lines[0]
    return lines[0]


def last_json(proc: subprocess.CompletedProcess) -> dict:
    """The JSON object on the last line of stdout."""
    assert "Traceback" not in proc.stderr, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_for(pred, timeout_s: float, what: str, step_s: float = 0.2):
    """``pred()``'s first true value, asked every ``step_s`` s; AssertionError naming ``what`` after ``timeout_s`` s."""
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        value = pred()
        if value:
            return value
        time.sleep(step_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def interrupt(proc: subprocess.Popen, timeout_s: float = 30.0) -> int:
    """Ctrl-C ``proc`` if it still runs, wait ``timeout_s`` s for it (then kill it); its exit status."""
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGINT)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
    return proc.returncode
