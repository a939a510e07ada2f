"""Helpers shared by the command groups: one-line errors, JSON output."""

from __future__ import annotations

import json
import sys
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

import typer

from onboard.params import ParamError


def fail(message: str, code: int = 2) -> None:
    """Print a one-line reason on stderr and exit non-zero."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def check_log_path(log: Path) -> None:
    """One line (exit 2) for a log path that is not a regular file: the check of every command that reads a log."""
    if log.is_dir():
        fail(f"{log}: is a folder, not a log file")
    if not log.exists():
        fail(f"{log}: no such log file")
    if not log.is_file():
        fail(f"{log}: not a regular file (a device, FIFO or socket), not a log file")


@contextmanager
def user_errors() -> Iterator[None]:
    """Turn the errors a user can cause (bad files, bad values) into one line, not a traceback."""
    try:
        yield
    except ParamError as exc:
        fail(str(exc))
    except ValueError as exc:
        fail(str(exc))
    except OSError as exc:  # a path that is a folder, not writable, ...
        where = f"{exc.filename}: " if exc.filename else ""
        fail(f"{where}{exc.strerror or exc}")


def print_json(obj: Any) -> None:
    """One JSON object on one line, the last line of the output."""
    sys.stdout.write(json.dumps(obj, allow_nan=False) + "\n")
    sys.stdout.flush()
