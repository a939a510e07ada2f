"""Parameter files (onboard/params): the shipped definitions, the checks on other files,
``ParamSet.with_values``, and the one-line errors of the command lines that take a file."""

from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any, Callable

import pytest
import yaml

from onboard import params
from onboard.params import ParamError

BIN = Path(sys.executable).parent
AIRFRAME = params.DEFINITIONS["airframe"]
SIM = params.DEFINITIONS["sim"]

#: the range texts the messages must carry (units as in the definition files)
MASS_RANGE = "[0.2, 50.0] kg"
INERTIA_RANGE = "[0.0001, 20.0] kg m^2"
PHYSICS_RATE_RANGE = "[500, 10000] Hz"


# --------------------------------------------------------------------------- helpers

def _data(path: Path) -> dict:
    return yaml.safe_load(path.read_text())


def _write(tmp_path: Path, data: Any, name: str = "airframe.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _error(kind: str, path: Path) -> str:
    with pytest.raises(ParamError) as info:
        params.load(kind, path)
    msg = str(info.value)
    assert "\n" not in msg, f"a ParamError is one line for the CLI: {msg!r}"
    return msg


# --------------------------------------------------------------------------- the shipped files

@pytest.mark.parametrize("kind", sorted(params.DEFINITIONS))
def test_shipped_file_loads(kind: str) -> None:
    ps = params.load(kind)
    assert ps.kind == kind
    assert ps.path == params.DEFINITIONS[kind]
    assert set(ps.values) == set(ps.specs) == set(params.definitions(kind))
    assert ps.values  # not an empty file
    # loading the definition file by name gives the same values
    assert dict(params.load(kind, params.DEFINITIONS[kind]).values) == dict(ps.values)


@pytest.mark.parametrize("kind", sorted(params.DEFINITIONS))
def test_every_parameter_has_unit_range_and_description(kind: str) -> None:
    raw = _data(params.DEFINITIONS[kind])["params"]
    for key, spec in params.definitions(kind).items():
        entry = raw[key]
        # stated in the file itself, not filled in by the loader
        bounds = {"str": ("choices",), "bool": ()}.get(spec.kind, ("min", "max"))
        for field in ("value", "unit", *bounds, "description"):
            assert field in entry, f"{kind}: '{key}' lacks {field}"
        assert isinstance(spec.unit, str) and spec.unit.strip(), f"{kind}: '{key}' has no unit"
        assert spec.description.strip(), f"{kind}: '{key}' has an empty description"
        if spec.kind == "str":
            assert spec.choices and spec.range_text() == f"one of {', '.join(spec.choices)}"
            continue
        if spec.kind == "bool":
            assert spec.range_text() == "true or false" and spec.min is None and spec.max is None
            continue
        assert spec.min is not None and spec.max is not None, f"{kind}: '{key}' has no range"
        assert spec.min <= spec.max, f"{kind}: '{key}' has min > max"
        assert spec.description.strip(), f"{kind}: '{key}' has an empty description"
        unit = "" if spec.unit == "1" else f" {spec.unit}"  # plain numbers carry no unit text
        assert spec.range_text() == f"[{spec.min}, {spec.max}]{unit}"


@pytest.mark.parametrize("kind", sorted(params.DEFINITIONS))
def test_shipped_values_have_their_kind_and_lie_in_range(kind: str) -> None:
    ps = params.load(kind)
    for key, spec in ps.specs.items():
        value = ps[key]
        items = value if spec.kind in ("floats", "ints") else (value,)
        if spec.kind in ("floats", "ints"):
            assert isinstance(value, tuple) and len(value) == spec.length, key
        for v in items:
            if spec.kind in ("int", "ints"):
                assert type(v) is int, key
            elif spec.kind in ("float", "floats"):
                assert type(v) is float and math.isfinite(v), key
            if spec.kind == "str":
                assert v in spec.choices, key
                continue
            if spec.kind == "bool":
                assert type(v) is bool, key
                continue
            assert spec.min <= v <= spec.max, key


#: unit implied by the end of a key (CONVENTIONS.md "Units": names carry the unit)
SUFFIX_UNITS = {
    "_kg": {"kg"}, "_m": {"m"}, "_s": {"s"}, "_n": {"N"}, "_hz": {"Hz"}, "_rad": {"rad"},
    "_deg": {"deg"}, "_m_s": {"m/s"}, "_m_s2": {"m/s^2"}, "_rad_s": {"rad/s"},
    "_rad_s2": {"rad/s^2"}, "_deg_s": {"deg/s"}, "_1_s": {"1/s"}, "_1_s2": {"1/s^2"},
    "_kg_m2": {"kg m^2"}, "_n_s2_m2": {"N s^2/m^2"}, "_n_per_m": {"N/m"}, "_n_s_per_m": {"N s/m"},
    "_n_m": {"N m"},
}


@pytest.mark.parametrize("kind", sorted(params.DEFINITIONS))
def test_key_names_agree_with_units(kind: str) -> None:
    for key, spec in params.definitions(kind).items():
        matches = [s for s in SUFFIX_UNITS if key.endswith(s)]
        expected = SUFFIX_UNITS[max(matches, key=len)] if matches else {"1"}
        assert spec.unit in expected, f"{kind}: '{key}' has unit {spec.unit!r}, its name says {expected}"


def test_shipped_rates_divide_the_physics_rate() -> None:
    physics = params.load("sim")["physics_rate_hz"]
    rates = {"control_rate_hz": params.load("controller")["control_rate_hz"],
             "runner_rate_hz": params.load("sim")["runner_rate_hz"],
             "gnss_rate_hz": params.load("sim")["gnss_rate_hz"]}
    for name, rate in rates.items():
        assert physics % rate == 0, f"{name} = {rate} Hz does not divide {physics} Hz"


def test_shipped_airframe_keeps_its_reconfiguration_section() -> None:
    ps = params.load("airframe")
    assert "reconfiguration" in ps.sections
    assert "params" not in ps.sections


# --------------------------------------------------------------------------- files that load

def test_copy_of_the_airframe_loads(tmp_path: Path) -> None:
    path = _write(tmp_path, _data(AIRFRAME))
    ps = params.load("airframe", path)
    assert ps.path == path
    assert dict(ps.values) == dict(params.load("airframe").values)
    assert ps.sections["reconfiguration"] == _data(AIRFRAME)["reconfiguration"]


def test_file_may_leave_out_range_and_description(tmp_path: Path) -> None:
    data = _data(AIRFRAME)
    for entry in data["params"].values():
        for field in ("min", "max", "description"):
            entry.pop(field)
    assert dict(params.load("airframe", _write(tmp_path, data)).values) == dict(params.load("airframe").values)


def test_integer_for_a_float_is_accepted_as_float(tmp_path: Path) -> None:
    data = _data(AIRFRAME)
    data["params"]["mass_kg"]["value"] = 3
    data["params"]["inertia_kg_m2"]["value"] = [1, 1, 2]
    ps = params.load("airframe", _write(tmp_path, data))
    assert ps["mass_kg"] == 3.0 and type(ps["mass_kg"]) is float
    assert ps["inertia_kg_m2"] == (1.0, 1.0, 2.0)
    assert all(type(v) is float for v in ps["inertia_kg_m2"])


def test_range_ends_are_allowed(tmp_path: Path) -> None:
    data = _data(AIRFRAME)
    data["params"]["mass_kg"]["value"] = 50.0
    data["params"]["tilt_servo_max_deg"]["value"] = 0.0
    ps = params.load("airframe", _write(tmp_path, data))
    assert ps["mass_kg"] == 50.0 and ps["tilt_servo_max_deg"] == 0.0


def test_scientific_notation_without_a_dot_is_a_number(tmp_path: Path) -> None:
    text = AIRFRAME.read_text().replace("motor_time_constant_s: {value: 0.04,",
                                        "motor_time_constant_s: {value: 4e-2,")
    assert "4e-2" in text
    path = tmp_path / "airframe.yaml"
    path.write_text(text)
    assert params.load("airframe", path)["motor_time_constant_s"] == pytest.approx(0.04)


# --------------------------------------------------------------------------- files that do not load

def _set(key: str, field: str, value: Any) -> Callable[[dict], None]:
    def edit(data: dict) -> None:
        data["params"][key][field] = value
    return edit


def _drop(key: str, field: str | None = None) -> Callable[[dict], None]:
    def edit(data: dict) -> None:
        if field is None:
            del data["params"][key]
        else:
            del data["params"][key][field]
    return edit


def _add_unknown(data: dict) -> None:
    data["params"]["payload_kg"] = {"value": 0.5, "unit": "kg", "min": 0.0, "max": 5.0,
                                    "description": "Not a parameter of this kind of file."}


def _replace_entry(data: dict) -> None:
    data["params"]["mass_kg"] = 2.8


#: (id, edit of the airframe data, fragments the message must hold besides the path)
AIRFRAME_ERRORS = [
    ("missing key", _drop("mass_kg"),
     ["missing parameter 'mass_kg'", "Take-off mass", "Unit kg", f"allowed {MASS_RANGE}"]),
    ("string for a number", _set("mass_kg", "value", "heavy"),
     ["'mass_kg' must be a number", f"allowed {MASS_RANGE}", "got 'heavy'"]),
    ("bool for a number", _set("mass_kg", "value", True),
     ["'mass_kg' must be a number", f"allowed {MASS_RANGE}", "got True"]),
    ("nan for a number", _set("mass_kg", "value", float("nan")),
     ["'mass_kg' must be a number", f"allowed {MASS_RANGE}", "got nan"]),
    ("list too short", _set("inertia_kg_m2", "value", [0.045, 0.045]),
     ["'inertia_kg_m2' must be a list of 3 numbers", f"allowed {INERTIA_RANGE}", "got [0.045, 0.045]"]),
    ("list too long", _set("inertia_kg_m2", "value", [0.045, 0.045, 0.085, 0.01]),
     ["'inertia_kg_m2' must be a list of 3 numbers", f"allowed {INERTIA_RANGE}"]),
    ("number for a list", _set("inertia_kg_m2", "value", 0.045),
     ["'inertia_kg_m2' must be a list of 3 numbers", f"allowed {INERTIA_RANGE}", "got 0.045"]),
    ("string in a list", _set("inertia_kg_m2", "value", [0.045, "x", 0.085]),
     ["'inertia_kg_m2' must be a list of 3 numbers", f"allowed {INERTIA_RANGE}"]),
    ("float in an int list", _set("rotor_spin", "value", [1, -1, 1, -1, 1, -1.0]),
     ["'rotor_spin' must be a list of 6 integers", "allowed [-1, 1]"]),
    ("out of range high", _set("mass_kg", "value", 80.0),
     ["'mass_kg' = 80.0 is out of range", f"allowed {MASS_RANGE}"]),
    ("out of range low", _set("mass_kg", "value", 0.1),
     ["'mass_kg' = 0.1 is out of range", f"allowed {MASS_RANGE}"]),
    ("list element out of range", _set("inertia_kg_m2", "value", [0.045, 0.045, 30.0]),
     ["'inertia_kg_m2' = 30.0 is out of range", f"allowed {INERTIA_RANGE}"]),
    ("wrong unit", _set("mass_kg", "unit", "g"),
     ["'mass_kg' has unit 'g', expected 'kg'"]),
    ("missing unit", _drop("mass_kg", "unit"),
     ["'mass_kg' has unit None, expected 'kg'"]),
    ("entry not a mapping", _replace_entry,
     ["'mass_kg' must be a mapping with at least 'value' and 'unit'"]),
    ("missing value", _drop("mass_kg", "value"),
     ["'mass_kg' must be a mapping with at least 'value' and 'unit'"]),
    ("unknown key", _add_unknown,
     ["unknown parameter 'payload_kg'", "airframe file", "known: ", "mass_kg", "inertia_kg_m2"]),
    ("other min", _set("mass_kg", "min", 0.1),
     ["'mass_kg' states min 0.1", f"allows {MASS_RANGE}", "fixed by the definition"]),
    ("other max", _set("mass_kg", "max", 100.0),
     ["'mass_kg' states max 100.0", f"allows {MASS_RANGE}", "fixed by the definition"]),
]


@pytest.mark.parametrize("edit, fragments", [pytest.param(e, f, id=i) for i, e, f in AIRFRAME_ERRORS])
def test_bad_airframe_file(tmp_path: Path, edit: Callable[[dict], None], fragments: list[str]) -> None:
    data = copy.deepcopy(_data(AIRFRAME))
    edit(data)
    path = _write(tmp_path, data)
    msg = _error("airframe", path)
    assert msg.startswith(f"{path}: "), msg
    for fragment in fragments:
        assert fragment in msg, f"{fragment!r} not in {msg!r}"


def test_float_for_an_int(tmp_path: Path) -> None:
    data = _data(SIM)
    data["params"]["physics_rate_hz"]["value"] = 500.0
    path = _write(tmp_path, data, "sim.yaml")
    msg = _error("sim", path)
    assert msg.startswith(f"{path}: "), msg
    assert "'physics_rate_hz' must be an integer" in msg
    assert f"allowed {PHYSICS_RATE_RANGE}" in msg and "got 500.0" in msg


def test_int_out_of_range(tmp_path: Path) -> None:
    data = _data(SIM)
    data["params"]["physics_rate_hz"]["value"] = 250
    path = _write(tmp_path, data, "sim.yaml")
    msg = _error("sim", path)
    assert msg == f"{path}: 'physics_rate_hz' = 250 is out of range: allowed {PHYSICS_RATE_RANGE}"


def test_first_problem_is_reported_in_file_order(tmp_path: Path) -> None:
    # two problems: the message names one of them, completely
    data = _data(AIRFRAME)
    data["params"]["mass_kg"]["value"] = 80.0
    data["params"]["arm_length_m"]["unit"] = "cm"
    msg = _error("airframe", _write(tmp_path, data))
    assert "'mass_kg' = 80.0 is out of range" in msg and "arm_length_m" not in msg


def test_invalid_yaml_names_file_line_and_column(tmp_path: Path) -> None:
    lines = AIRFRAME.read_text().splitlines(keepends=True)
    i = next(n for n, line in enumerate(lines) if line.startswith("  mass_kg:"))
    broken = "  mass_kg: {value: 2.8, unit: kg}}"
    lines[i] = broken + "\n"
    path = tmp_path / "airframe.yaml"
    path.write_text("".join(lines))
    msg = _error("airframe", path)
    assert msg == f"{path}: not valid YAML at line {i + 1}, column {len(broken)}"


@pytest.mark.parametrize("text", [
    pytest.param("airframe: f550_hex\nreconfiguration: {}\n", id="no params"),
    pytest.param("", id="empty file"),
    pytest.param("- mass_kg\n- arm_length_m\n", id="a list"),
    pytest.param("params:\n  - mass_kg\n", id="params a list"),
    pytest.param("params: 3\n", id="params a number"),
])
def test_file_without_params_section(tmp_path: Path, text: str) -> None:
    path = tmp_path / "airframe.yaml"
    path.write_text(text)
    assert _error("airframe", path) == f"{path}: expected a mapping with a 'params' section"


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "nope" / "airframe.yaml"
    assert _error("airframe", path) == f"{path}: parameter file not found"


def test_directory_instead_of_file(tmp_path: Path) -> None:
    assert _error("airframe", tmp_path) == f"{tmp_path}: is a directory, not a parameter file"


def test_file_of_another_kind(tmp_path: Path) -> None:
    # the sim file given as an airframe: its first key is unknown to the airframe definition
    msg = _error("airframe", SIM)
    assert msg.startswith(f"{SIM}: unknown parameter '"), msg
    assert "for an airframe file" in msg


def test_unknown_kind() -> None:
    with pytest.raises(ParamError, match=r"unknown kind of parameter file 'rotor' \(known: airframe, "
                                         r"controller, sim, fdi, landing\)"):
        params.load("rotor")


def test_getitem_of_unknown_key() -> None:
    ps = params.load("sim")
    with pytest.raises(ParamError) as info:
        ps["mass_kg"]
    assert str(info.value) == f"{SIM}: no parameter 'mass_kg' in this sim file"
    assert "mass_kg" not in ps and "physics_rate_hz" in ps


# --------------------------------------------------------------------------- ParamSet.with_values

def test_with_values_replaces_and_checks() -> None:
    sim = params.load("sim")
    windy = sim.with_values(wind_speed_m_s=12, runner_rate_hz=100)
    assert windy["wind_speed_m_s"] == 12.0 and type(windy["wind_speed_m_s"]) is float
    assert windy["runner_rate_hz"] == 100
    assert sim["wind_speed_m_s"] == 0.0, "with_values must not change the original"
    assert windy.path == sim.path and windy.kind == "sim"
    assert {k: v for k, v in windy.values.items() if k not in ("wind_speed_m_s", "runner_rate_hz")} == \
        {k: v for k, v in sim.values.items() if k not in ("wind_speed_m_s", "runner_rate_hz")}


def test_with_values_rejects_unknown_key() -> None:
    sim = params.load("sim")
    with pytest.raises(ParamError) as info:
        sim.with_values(wind_m_s=3.0)
    assert str(info.value) == f"{SIM}: unknown parameter 'wind_m_s' for a sim file"


@pytest.mark.parametrize("kind, overrides, fragments", [
    pytest.param("sim", {"wind_speed_m_s": 31.0},
                 ["'wind_speed_m_s' = 31.0 is out of range", "allowed [0.0, 30.0] m/s"], id="float high"),
    pytest.param("sim", {"wind_speed_m_s": -1.0},
                 ["'wind_speed_m_s' = -1.0 is out of range", "allowed [0.0, 30.0] m/s"], id="float low"),
    pytest.param("sim", {"physics_rate_hz": 20000},
                 ["'physics_rate_hz' = 20000 is out of range", f"allowed {PHYSICS_RATE_RANGE}"], id="int"),
    pytest.param("sim", {"physics_rate_hz": 500.0},
                 ["'physics_rate_hz' must be an integer", f"allowed {PHYSICS_RATE_RANGE}"], id="float for int"),
    pytest.param("sim", {"wind_speed_m_s": math.inf},
                 ["'wind_speed_m_s' must be a number", "allowed [0.0, 30.0] m/s", "got inf"], id="inf"),
    pytest.param("airframe", {"mass_kg": "3"},
                 ["'mass_kg' must be a number", f"allowed {MASS_RANGE}", "got '3'"], id="string"),
    pytest.param("airframe", {"mass_kg": 80.0},
                 ["'mass_kg' = 80.0 is out of range", f"allowed {MASS_RANGE}"], id="mass"),
    pytest.param("airframe", {"inertia_kg_m2": [0.05, 0.05]},
                 ["'inertia_kg_m2' must be a list of 3 numbers", f"allowed {INERTIA_RANGE}"], id="list length"),
])
def test_with_values_rejects_bad_values(kind: str, overrides: dict, fragments: list[str]) -> None:
    ps = params.load(kind)
    with pytest.raises(ParamError) as info:
        ps.with_values(**overrides)
    msg = str(info.value)
    assert msg.startswith(f"{params.DEFINITIONS[kind]}: "), msg
    for fragment in fragments:
        assert fragment in msg, f"{fragment!r} not in {msg!r}"


def test_with_values_accepts_a_list_for_a_list_parameter() -> None:
    af = params.load("airframe").with_values(inertia_kg_m2=[0.05, 0.05, 0.09])
    assert af["inertia_kg_m2"] == (0.05, 0.05, 0.09)


def test_with_values_accepts_the_values_it_holds() -> None:
    af = params.load("airframe")
    again = af.with_values(inertia_kg_m2=af["inertia_kg_m2"], rotor_azimuth_deg=af["rotor_azimuth_deg"])
    assert dict(again.values) == dict(af.values)


# --------------------------------------------------------------------------- the command lines

def _bad_mass(tmp_path: Path) -> tuple[Path, list[str]]:
    data = _data(AIRFRAME)
    data["params"]["mass_kg"]["value"] = 80.0
    return _write(tmp_path, data), ["'mass_kg'", MASS_RANGE]


def _bad_inertia(tmp_path: Path) -> tuple[Path, list[str]]:
    data = _data(AIRFRAME)
    data["params"]["inertia_kg_m2"]["value"] = [0.045, 0.045]
    return _write(tmp_path, data), ["'inertia_kg_m2'", INERTIA_RANGE]


def _bad_unit(tmp_path: Path) -> tuple[Path, list[str]]:
    data = _data(AIRFRAME)
    data["params"]["mass_kg"]["unit"] = "g"
    return _write(tmp_path, data), ["'mass_kg'", "'g'", "'kg'"]


def _missing_file(tmp_path: Path) -> tuple[Path, list[str]]:
    return tmp_path / "no_such_airframe.yaml", ["file not found"]


def _spin_zero(tmp_path: Path) -> tuple[Path, list[str]]:
    data = _data(AIRFRAME)
    data["params"]["rotor_spin"]["value"] = [1, -1, 0, -1, 1, -1]
    return _write(tmp_path, data), ["'rotor_spin'", "+1 or -1"]


def _spins_alike(tmp_path: Path) -> tuple[Path, list[str]]:
    data = _data(AIRFRAME)
    data["params"]["rotor_spin"]["value"] = [1] * 6
    return _write(tmp_path, data), ["cannot steer", "yaw"]


def _same_azimuth(tmp_path: Path) -> tuple[Path, list[str]]:
    data = _data(AIRFRAME)
    data["params"]["rotor_azimuth_deg"]["value"] = [30.0, 30.0, -90.0, -150.0, 150.0, 90.0]
    return _write(tmp_path, data), ["rotors 1 and 2", "same place"]


def _below_hover(tmp_path: Path) -> tuple[Path, list[str]]:
    data = _data(AIRFRAME)
    data["params"]["max_thrust_n"]["value"] = 0.1
    return _write(tmp_path, data), ["cannot lift", "27.46 N", "0.60 N"]


def _duplicate_key(tmp_path: Path) -> tuple[Path, list[str]]:
    path = tmp_path / "airframe.yaml"
    path.write_text(AIRFRAME.read_text().replace("  arm_length_m:", "  mass_kg: {value: 30.0, unit: kg}\n  arm_length_m:", 1))
    return path, ["'mass_kg' is given twice"]


def _fifo(tmp_path: Path) -> tuple[Path, list[str]]:
    path = tmp_path / "airframe.yaml"
    os.mkfifo(path)  # nobody writes: a loader that opened it for reading would wait for ever
    return path, ["FIFO", "refused before reading"]


COMMANDS = {
    "ftground sim run": lambda f: [str(BIN / "ftground"), "sim", "run", "hover", "--airframe", str(f)],
    "onboard params check": lambda f: [str(BIN / "onboard"), "params", "check", str(f), "--kind", "airframe"],
    "ftground analyze allocation": lambda f: [str(BIN / "ftground"), "analyze", "allocation",
                                              "--airframe", str(f)],
}


def _run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, COLUMNS="200", NO_COLOR="1", TERM="dumb")
    return subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("bad", [_bad_mass, _bad_inertia, _bad_unit, _missing_file, _spin_zero, _spins_alike,
                                 _same_azimuth, _below_hover, _duplicate_key, _fifo],
                         ids=["out of range", "list length", "unit", "missing file", "spin 0", "spins alike",
                              "same azimuth", "below hover", "duplicate key", "fifo"])
@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_cli_bad_airframe_is_one_line(tmp_path: Path, command: str, bad) -> None:
    path, fragments = bad(tmp_path)
    proc = _run(COMMANDS[command](path), tmp_path)
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    line = lines[0]
    assert line.startswith("error: "), line
    assert str(path) in line, line
    for fragment in fragments:
        assert fragment in line, f"{fragment!r} not in {line!r}"
    if command == "ftground sim run":
        assert proc.stdout.strip() == "", "no flight starts with a bad airframe"


@pytest.mark.parametrize("kind", sorted(params.DEFINITIONS))
def test_cli_params_check_shipped_files(tmp_path: Path, kind: str) -> None:
    proc = _run([str(BIN / "onboard"), "params", "check", str(params.DEFINITIONS[kind]), "--kind", kind],
                tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert "valid" in proc.stdout
    spec = next(iter(params.definitions(kind).values()))
    assert spec.key in proc.stdout and spec.range_text() in proc.stdout


def test_cli_params_check_wrong_kind(tmp_path: Path) -> None:
    proc = _run([str(BIN / "onboard"), "params", "check", str(AIRFRAME), "--kind", "rotor"], tmp_path)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines == ["error: unknown kind of parameter file 'rotor' (known: airframe, controller, sim, fdi, landing)"]


# --------------------------------------------------------------------------- rules between parameters

def test_a_value_above_the_one_it_may_not_exceed_is_refused_in_a_file(tmp_path: Path) -> None:
    data = _data(params.DEFINITIONS["landing"])
    data["params"]["min_descent_m_s"]["value"] = 0.9  # in its own range, above max_descent_m_s (0.8)
    msg = _error("landing", _write(tmp_path, data, "landing.yaml"))
    assert "'min_descent_m_s' = 0.9 m/s is above 'max_descent_m_s' = 0.8 m/s" in msg


def test_a_change_that_breaks_an_order_is_refused_and_the_old_values_stay() -> None:
    landing = params.load("landing")
    with pytest.raises(ParamError, match="'min_descent_m_s' = 0.9 m/s is above 'max_descent_m_s'"):
        landing.with_values(min_descent_m_s=0.9)
    with pytest.raises(ParamError, match="'min_descent_m_s' = 0.5 m/s is above 'max_descent_m_s' = 0.4"):
        landing.with_values(max_descent_m_s=0.4, min_descent_m_s=0.5)
    both = landing.with_values(max_descent_m_s=1.2, min_descent_m_s=0.9)  # together, in order: fine
    assert (both["min_descent_m_s"], both["max_descent_m_s"]) == (0.9, 1.2)
    assert landing["min_descent_m_s"] == 0.15


def test_a_file_may_not_restate_a_relation_differently(tmp_path: Path) -> None:
    data = _data(params.DEFINITIONS["landing"])
    data["params"]["min_descent_m_s"]["at_most"] = "final_speed_m_s"
    assert "relations between parameters are fixed by the definition" in _error(
        "landing", _write(tmp_path, data, "landing.yaml"))


# --------------------------------------------------------------------------- what is not a parameter file

@pytest.mark.parametrize("make, fragment", [
    (lambda d: Path("/dev/zero"), "is a device"),
    (lambda d: d, "is a directory"),
    (lambda d: (d / "big.yaml", (d / "big.yaml").write_bytes(b"#" * (2 << 20)))[0], "more than the limit"),
    (lambda d: (d / "latin1.yaml", (d / "latin1.yaml").write_bytes(b"params: {}\n# caf\xe9\n"))[0], "not a UTF-8"),
    (lambda d: (d / "deep.yaml", (d / "deep.yaml").write_text("params: " + "[" * 20000))[0], "nested too deeply"),
], ids=["device", "directory", "oversize", "not utf-8", "deep nesting"])
def test_what_is_not_a_parameter_file_is_refused_in_one_line(tmp_path: Path, make, fragment: str) -> None:
    assert fragment in _error("airframe", make(tmp_path))


def test_a_byte_order_mark_and_crlf_are_read_as_windows_tools_write_them(tmp_path: Path) -> None:
    path = tmp_path / "airframe.yaml"
    path.write_bytes(b"\xef\xbb\xbf" + AIRFRAME.read_bytes().replace(b"\n", b"\r\n"))
    assert dict(params.load("airframe", path).values) == dict(params.load("airframe").values)
