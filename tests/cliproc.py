"""Running `ftground` as a real process from tests, and reading what it printed."""

from __future__ import annotations

import json
import os
import subprocess
import sys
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
