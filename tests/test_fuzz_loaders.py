"""Every loader of an operator's file, fuzzed: a valid result or one clear line of the loader's own error.

Seeds are real files: the project's shipped files and, where ``../shared/data/openworld`` is beside the
checkout, files other people's tools wrote (QGroundControl and ArduPilot missions, OpenCV and ROS camera
files). Each example mutates one seed as damaged files are damaged: truncated, a slice deleted or
repeated, bytes overwritten, a byte that is not UTF-8, a number of 5,000 digits, nesting thousands deep.
The property: the loader returns, or raises its own error class with a one-line message that names the
file; never another exception, never a traceback. The number of examples is fixed and derandomised, so a
run is the same run every time; how long each input takes is measured by ``scripts/bench_reliability.py``,
not asserted here.

Not regular files (a FIFO nobody writes, a device, a folder) and oversize files are refused before a byte
is read, by every loader, through :mod:`onboard.files`.
"""

from __future__ import annotations

import os
import random
from pathlib import Path
from typing import Callable

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ftground.calibration import charuco_spec
from ftground.calibration.boards import BoardSpec
from ftground.calibration.errors import CalibrationError
from onboard import params
from onboard.mission import MissionError, load_mission
from onboard.params import ParamError
from onboard.vision.camera_files import CameraFileError, default_camera_path, load_camera
from onboard.vision.pad import PadError, PadLayout

ROOT = Path(__file__).resolve().parents[1]
OPENWORLD = ROOT.parent / "shared" / "data" / "openworld"


def _seeds(folder: str, pattern: str, shipped: list[Path]) -> list[Path]:
    found = sorted((OPENWORLD / folder).glob(pattern)) if (OPENWORLD / folder).is_dir() else []
    return shipped + found


BOARD_TEXT = charuco_spec("7x5", 30.0, 22.0, "DICT_5X5_100", False).to_text()
PAD_TEXT = PadLayout().to_text()
MISSION_YAML = """\
frame: local
items:
  - {kind: takeoff, alt_m: 10}
  - {kind: waypoint, position: {north_m: 5, east_m: 0}, alt_m: 10}
  - {kind: land, position: {north_m: 0, east_m: 0}}
"""

#: loader name -> (load(path), its error class, seed texts)
LOADERS: dict[str, tuple[Callable[[Path], object], type[Exception], list[bytes]]] = {
    "airframe": (lambda p: params.load("airframe", p), ParamError,
                 [params.DEFINITIONS["airframe"].read_bytes()]),
    "landing params": (lambda p: params.load("landing", p), ParamError,
                       [params.DEFINITIONS["landing"].read_bytes()]),
    "pad": (PadLayout.load, PadError, [PAD_TEXT.encode()]),
    "board": (BoardSpec.load, CalibrationError, [BOARD_TEXT.encode()]),
    "mission (.plan)": (load_mission, MissionError,
                        [p.read_bytes() for p in _seeds("plan", "*.plan", [])[:6]]),
    "mission (WPL)": (load_mission, MissionError,
                      [p.read_bytes() for p in _seeds("wpl", "*.txt", [])[:6]]),
    "mission (YAML)": (load_mission, MissionError, [MISSION_YAML.encode()]),
    "camera (YAML)": (load_camera, CameraFileError,
                      [p.read_bytes() for p in _seeds("cam", "*.y*ml", [default_camera_path()])[:8]]),
    "camera (XML)": (load_camera, CameraFileError,
                     [p.read_bytes() for p in _seeds("cam", "*.xml", [])]),
}
SUFFIX = {"mission (.plan)": ".plan", "mission (WPL)": ".txt", "mission (YAML)": ".yaml", "camera (XML)": ".xml"}


def mutate(data: bytes, rng: random.Random) -> bytes:
    """One damaged copy of ``data``, as files are damaged (the module docstring); the same draws for a seed."""
    n = len(data)
    how = rng.choice(["truncate", "delete", "repeat", "overwrite", "not utf-8", "huge number", "deep", "insert"])
    i = rng.randint(0, max(n - 1, 0))
    j = rng.randint(i, min(n, i + 200))
    if how == "truncate":
        return data[:i]
    if how == "delete":
        return data[:i] + data[j:]
    if how == "repeat":
        return data[:j] + data[i:j] * rng.randint(2, 50) + data[j:]
    if how == "overwrite":
        return data[:i] + rng.randbytes(rng.randint(1, 16)) + data[i + 16:]
    if how == "not utf-8":
        return data[:i] + b"\xff\xfe\xe9" + data[i:]
    if how == "huge number":
        return data[:i] + b"1" * 5000 + b"e999" + data[i:]
    if how == "deep":
        return data[:i] + rng.choice([b"[", b"{a: ", b"- ", b"<a>"]) * 3000 + data[i:]
    return data[:i] + rng.choice([b"\r\n", b"\x00", b"nan", b".inf", b"-1e308", b"\xef\xbb\xbf", b": : :",
                                  b"!!python/object:os.system", b"&a [*a, *a]"]) + data[i:]


@st.composite
def damaged(draw, seeds: list[bytes]) -> bytes:
    return mutate(draw(st.sampled_from(seeds)), draw(st.randoms(use_true_random=False)))


def check_input(name: str, data: bytes, folder: Path) -> str | None:
    """Load ``data`` as a file of loader ``name``: None when it loads or is refused in one line by the loader's
    own error; otherwise what went wrong (another exception, a message of several lines)."""
    load, error, _ = LOADERS[name]
    path = folder / f"input{SUFFIX.get(name, '.yaml')}"
    path.write_bytes(data)
    try:
        load(path)
    except error as exc:
        msg = str(exc)
        if not msg or "\n" in msg.strip() or "Traceback" in msg:
            return f"{name}: the error is not one line: {msg!r}"
    except Exception as exc:  # noqa: BLE001 - what the property forbids
        return f"{name}: {type(exc).__name__}: {exc}"
    return None


@pytest.mark.parametrize("name", [n for n, (_, _, seeds) in LOADERS.items() if seeds])
def test_a_damaged_file_is_loaded_or_refused_in_one_line(name: str, tmp_path_factory) -> None:
    seeds = LOADERS[name][2]
    tmp = tmp_path_factory.mktemp("fuzz")

    @settings(max_examples=40, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(data=damaged(seeds))
    def run(data: bytes) -> None:
        problem = check_input(name, data, tmp)
        assert problem is None, problem

    run()


@pytest.mark.parametrize("name", list(LOADERS))
@pytest.mark.parametrize("kind", ["fifo", "device", "folder", "oversize"])
def test_what_is_not_a_regular_file_is_refused_before_reading(name: str, kind: str, tmp_path: Path) -> None:
    load, error, _ = LOADERS[name]
    if kind == "fifo":
        path = tmp_path / f"input{SUFFIX.get(name, '.yaml')}"
        os.mkfifo(path)  # nobody writes to it: a loader that opened it for reading would wait for ever
        words = ("FIFO",)
    elif kind == "device":
        path, words = Path("/dev/zero"), ("device",)
    elif kind == "folder":
        path = tmp_path / f"folder{SUFFIX.get(name, '.yaml')}"
        path.mkdir()
        words = ("directory",)
    else:
        path = tmp_path / f"big{SUFFIX.get(name, '.yaml')}"
        with open(path, "wb") as f:
            f.truncate(200 * 1024 * 1024)  # sparse: 200 MiB that take no disk
        words = ("limit",)
    with pytest.raises(error) as info:
        load(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg, msg
    for w in words:
        assert w in msg, (w, msg)
