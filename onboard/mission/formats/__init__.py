"""Mission files: one module a format, and here the choice of format, parsing, writing, loading, saving.

- QGroundControl ``.plan`` (JSON, ``fileType`` "Plan", ``version`` 1,
  ``mission.version`` 2): read and written. See :func:`mission_to_plan` for the fields.
- ``QGC WPL 110`` (``.waypoints``, ``.txt``): read (with ArduPilot's conventions) and
  written. Line 0 is home when it is a WAYPOINT, in any frame; see :func:`mission_from_wpl`.
- YAML (``.yaml``, ``.yml``): the readable list of :func:`mission_to_yaml`.

Item numbers in messages are 1-based as QGroundControl shows them; where the file's
numbering differs (a ``DO_CHANGE_SPEED`` item of a .plan occupies a number, a WPL
file's home is line 0) the message gives the file's number too.
The MAVLink commands both read and write are in :mod:`onboard.mission.formats.mavitems`.

Only :func:`read_mission_text` (and :func:`load_mission`, which uses it) and :func:`save_mission` touch files.
"""

from __future__ import annotations

from pathlib import Path

from onboard.files import InputFileError, read_input_text, write_atomic
from onboard.mission.errors import MissionError
from onboard.mission.formats.plan import plan_from_text, plan_to_text
from onboard.mission.formats.wpl import mission_from_wpl, mission_to_wpl
from onboard.mission.formats.yamlfile import mission_from_yaml, mission_to_yaml
from onboard.mission.model import Mission

FORMATS = ("plan", "wpl", "yaml")
_EXTENSIONS = {".plan": "plan", ".waypoints": "wpl", ".txt": "wpl", ".yaml": "yaml", ".yml": "yaml"}


def format_for_path(path: str | Path) -> str | None:
    """"plan", "wpl" or "yaml" from a file name's extension; None for another extension."""
    return _EXTENSIONS.get(Path(path).suffix.lower())


def sniff_format(text: str) -> str:
    """The format a file's content looks like: "wpl" (first line QGC WPL), "plan" (a JSON object) or "yaml"."""
    head = text.lstrip("\ufeff \t\r\n")
    if head.startswith("QGC WPL"):
        return "wpl"
    if head.startswith("{"):
        return "plan"
    return "yaml"


def parse_mission(text: str, fmt: str, src: str = "mission") -> Mission:
    """A mission from the text of a file in ``fmt`` ("plan", "wpl", "yaml"); ``src`` names it in errors."""
    if fmt == "plan":
        return plan_from_text(text, src)
    if fmt == "wpl":
        return mission_from_wpl(text, src)
    if fmt == "yaml":
        return mission_from_yaml(text, src)
    raise MissionError(f"unknown mission format {fmt!r} (known: {', '.join(FORMATS)})")


def format_mission(mission: Mission, fmt: str) -> str:
    """The text of ``mission`` in ``fmt`` ("plan", "wpl", "yaml")."""
    if fmt == "plan":
        return plan_to_text(mission)
    if fmt == "wpl":
        return mission_to_wpl(mission)
    if fmt == "yaml":
        return mission_to_yaml(mission)
    raise MissionError(f"unknown mission format {fmt!r} (known: {', '.join(FORMATS)})")


def read_mission_text(path: str | Path) -> tuple[str, str]:
    """(text, format) of a mission file: a file that starts with 'QGC WPL' is WPL whatever its name; otherwise
    the extension decides, and the content where the extension is not one of .plan, .waypoints, .txt, .yaml, .yml."""
    path = Path(path)
    try:
        text = read_input_text(path, what="mission file").lstrip("\ufeff")
    except InputFileError as exc:
        raise MissionError(str(exc)) from None
    fmt = format_for_path(path)
    sniffed = sniff_format(text)
    if sniffed == "wpl" or fmt is None:
        fmt = sniffed
    return text, fmt


def load_mission(path: str | Path) -> Mission:
    """Read a .plan, .waypoints/.txt (QGC WPL 110) or .yaml/.yml mission file (see :func:`read_mission_text`)."""
    text, fmt = read_mission_text(path)
    return parse_mission(text, fmt, str(path))


def save_mission(mission: Mission, path: str | Path, overwrite: bool = True) -> str:
    """Write ``mission`` atomically in the format of ``path``'s extension; returns the format. .plan and WPL need
    a home. ``overwrite=False`` keeps an existing file (a :class:`MissionError` saying to use --force)."""
    fmt = format_for_path(path)
    if fmt is None:
        raise MissionError(f"{path}: unknown mission file extension {Path(path).suffix!r} "
                           "(use .plan, .waypoints, .txt, .yaml or .yml)")
    text = format_mission(mission, fmt)
    try:
        write_atomic(path, text, overwrite=overwrite)
    except InputFileError as exc:
        raise MissionError(str(exc)) from None
    return fmt
