"""Parameter files: every value with a unit, an allowed range and a sentence.

A parameter file is YAML with one mapping per parameter::

    params:
      mass_kg: {value: 2.8, unit: kg, min: 0.1, max: 50.0, description: "Take-off mass ..."}

The files shipped in this package are the *definitions*: they fix each key's type
(taken from its value), unit, range and description. Any other file of the same
kind (an operator's own airframe, say) is checked against them: every key must be
present, have the same type and unit, and lie in the defined range. A file may
leave out ``min``/``max``/``description``; if it gives them they must match the
definition, so that a file never tells a reader a range the loader does not apply.

Errors are :class:`ParamError` with the file, the key and the allowed range in the
message; the CLI prints that one line instead of a traceback.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping

from onboard.files import InputFileError, load_yaml, read_input_text

PARAMS_DIR = Path(__file__).resolve().parent

#: the kinds of parameter file and their shipped definition files
DEFINITIONS = {
    "airframe": PARAMS_DIR / "f550_hex.yaml",
    "controller": PARAMS_DIR / "controller.yaml",
    "sim": PARAMS_DIR / "sim.yaml",
    "fdi": PARAMS_DIR / "fdi.yaml",
    "landing": PARAMS_DIR / "landing.yaml",
}


class ParamError(ValueError):
    """A parameter file is missing, malformed, or holds a value outside its definition."""


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """Definition of one parameter: its kind of value, unit, range and meaning."""

    key: str
    kind: str  # "float", "int", "bool", "str", "floats", "ints"
    length: int | None  # for list kinds, the required length
    unit: str
    min: float | None
    max: float | None
    description: str
    choices: tuple[str, ...] | None = None  # for "str" parameters: the allowed words
    at_most: str | None = None  # another parameter of the same file this one may not exceed

    def range_text(self) -> str:
        if self.choices is not None:
            return f"one of {', '.join(self.choices)}"
        if self.kind == "bool":
            return "true or false"
        if self.min is None and self.max is None:
            return "any value"
        unit = "" if self.unit == "1" else f" {self.unit}"  # "1": a plain number
        return f"[{self.min}, {self.max}]{unit}"


@dataclass(frozen=True)
class ParamSet:
    """Validated values of one file, keyed by parameter name, plus the file's extra sections."""

    kind: str
    path: Path
    values: Mapping[str, Any]
    specs: Mapping[str, ParamSpec]
    sections: Mapping[str, Any]

    def __getitem__(self, key: str) -> Any:
        try:
            return self.values[key]
        except KeyError:
            raise ParamError(f"{self.path}: no parameter '{key}' in this {self.kind} file") from None

    def __contains__(self, key: str) -> bool:
        return key in self.values

    def with_values(self, **overrides: Any) -> "ParamSet":
        """A copy with some values replaced, each checked against its definition."""
        values = dict(self.values)
        for key, value in overrides.items():
            if key not in self.specs:
                raise ParamError(f"{self.path}: unknown parameter '{key}' for {_article(self.kind)} {self.kind} file")
            values[key] = _check_value(self.path, self.specs[key], value)
        _check_relations(self.path, values, self.specs)
        return ParamSet(self.kind, self.path, values, self.specs, self.sections)


def _article(word: str) -> str:
    return "an" if word[:1] in "aeiou" else "a"


#: a parameter file is a few KiB; anything this large is not one
MAX_PARAM_FILE_BYTES = 1024 * 1024


def _read_text(path: Path) -> str:
    try:
        return read_input_text(path, MAX_PARAM_FILE_BYTES, "parameter file")
    except InputFileError as exc:
        raise ParamError(str(exc)) from None


def _read_yaml(path: Path, text: str | None = None) -> dict:
    try:
        data = load_yaml(_read_text(path) if text is None else text, path, "parameter file")
    except InputFileError as exc:
        raise ParamError(str(exc)) from None
    if not isinstance(data, dict) or not isinstance(data.get("params"), dict):
        raise ParamError(f"{path}: expected a mapping with a 'params' section")
    return data


def _kind_of(value: Any) -> tuple[str, int | None]:
    if isinstance(value, bool):
        return "bool", None
    if isinstance(value, int):
        return "int", None
    if isinstance(value, float):
        return "float", None
    if isinstance(value, str):
        return "str", None
    if isinstance(value, list) and value:
        if all(isinstance(v, int) and not isinstance(v, bool) for v in value):
            return "ints", len(value)
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            return "floats", len(value)
    raise TypeError(f"unsupported parameter value {value!r}")


def _specs_from_definition(path: Path, data: dict) -> dict[str, ParamSpec]:
    specs = {}
    for key, entry in data["params"].items():
        if not isinstance(entry, dict) or "value" not in entry:
            raise ParamError(f"{path}: definition of '{key}' needs value, unit, min, max, description")
        missing = [f for f in ("unit", "description") if f not in entry]
        if missing:
            raise ParamError(f"{path}: definition of '{key}' lacks {', '.join(missing)}")
        kind, length = _kind_of(entry["value"])
        # a float parameter may be written as an integer in its definition
        if kind == "int" and isinstance(entry.get("min"), float):
            kind = "float"
        if kind == "ints" and any(isinstance(entry.get(b), float) for b in ("min", "max")):
            kind = "floats"
        choices = entry.get("choices")
        if kind == "str" and (not isinstance(choices, list) or not choices
                              or not all(isinstance(c, str) for c in choices)):
            raise ParamError(f"{path}: definition of the word parameter '{key}' needs 'choices', "
                             "a list of the allowed words")
        if kind != "str" and choices is not None:
            raise ParamError(f"{path}: only word parameters take 'choices', '{key}' is a {kind}")
        at_most = entry.get("at_most")
        if at_most is not None and (kind not in ("float", "int") or at_most not in data["params"]):
            raise ParamError(f"{path}: '{key}' at_most must name another number parameter of the file, "
                             f"got {at_most!r}")
        specs[key] = ParamSpec(key, kind, length, str(entry["unit"]), entry.get("min"),
                               entry.get("max"), str(entry["description"]),
                               tuple(choices) if choices else None, at_most)
    return specs


def _check_relations(path: Path, values: Mapping[str, Any], specs: Mapping[str, ParamSpec]) -> None:
    """The rules between parameters of one file (``at_most`` in the definition), after every value is in range."""
    for key, spec in specs.items():
        if spec.at_most is not None and values[key] > values[spec.at_most]:
            raise ParamError(f"{path}: '{key}' = {values[key]!r} {spec.unit} is above '{spec.at_most}' = "
                             f"{values[spec.at_most]!r} {specs[spec.at_most].unit}; it must be at most that")


def _check_value(path: Path, spec: ParamSpec, value: Any) -> Any:
    where = f"{path}: '{spec.key}'"
    expected = {"float": "a number", "int": "an integer", "bool": "true or false", "str": "a string",
                "floats": f"a list of {spec.length or 'one or more'} numbers",
                "ints": f"a list of {spec.length or 'one or more'} integers"}
    wrong_type = ParamError(f"{where} must be {expected[spec.kind]} ({spec.unit}, allowed "
                            f"{spec.range_text()}), got {value!r}")

    def number(v: Any, integer: bool) -> float | int:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
            raise wrong_type
        if isinstance(v, float) and not math.isfinite(v):
            raise wrong_type
        if (spec.min is not None and v < spec.min) or (spec.max is not None and v > spec.max):
            raise ParamError(f"{where} = {v!r} is out of range: allowed {spec.range_text()}")
        return int(v) if integer else float(v)

    if spec.kind in ("float", "int"):
        return number(value, spec.kind == "int")
    if spec.kind == "bool":
        if not isinstance(value, bool):
            raise wrong_type
        return value
    if spec.kind == "str":
        if not isinstance(value, str) or (spec.choices is not None and value not in spec.choices):
            raise ParamError(f"{where} must be {spec.range_text()}, got {value!r}")
        return value
    if not isinstance(value, (list, tuple)) or not value or (spec.length is not None and len(value) != spec.length):
        raise wrong_type
    return tuple(number(v, spec.kind == "ints") for v in value)


def _validate(path: Path, kind: str, data: dict, specs: Mapping[str, ParamSpec]) -> ParamSet:
    entries = data["params"]
    unknown = sorted(set(entries) - set(specs))
    if unknown:
        raise ParamError(f"{path}: unknown parameter '{unknown[0]}' for {_article(kind)} {kind} file "
                         f"(known: {', '.join(sorted(specs))})")
    values = {}
    for key, spec in specs.items():
        if key not in entries:
            raise ParamError(f"{path}: missing parameter '{key}' ({spec.description} "
                             f"Unit {spec.unit}, allowed {spec.range_text()})")
        entry = entries[key]
        if not isinstance(entry, dict) or "value" not in entry:
            raise ParamError(f"{path}: '{key}' must be a mapping with at least 'value' and 'unit'")
        unit = entry.get("unit")
        if unit is None or str(unit) != spec.unit:
            raise ParamError(f"{path}: '{key}' has unit {unit!r}, expected '{spec.unit}'")
        if "choices" in entry and tuple(entry["choices"] or ()) != spec.choices:
            raise ParamError(f"{path}: '{key}' states choices {entry['choices']!r} but its definition "
                             f"allows {spec.range_text()}; choices are fixed by the definition")
        for bound in ("min", "max"):
            if bound in entry and entry[bound] != getattr(spec, bound):
                raise ParamError(f"{path}: '{key}' states {bound} {entry[bound]!r} but its definition "
                                 f"allows {spec.range_text()}; ranges are fixed by the definition")
        values[key] = _check_value(path, spec, entry["value"])
        if "at_most" in entry and entry["at_most"] != spec.at_most:
            raise ParamError(f"{path}: '{key}' states at_most {entry['at_most']!r}; the relations between "
                             "parameters are fixed by the definition")
    _check_relations(path, values, specs)
    sections = {k: v for k, v in data.items() if k != "params"}
    return ParamSet(kind, path, values, specs, sections)


_definition_cache: dict[str, dict[str, ParamSpec]] = {}


def definitions(kind: str) -> dict[str, ParamSpec]:
    """The parameter definitions of one kind of file (``airframe``, ``controller``, ``sim``)."""
    if kind not in DEFINITIONS:
        raise ParamError(f"unknown kind of parameter file '{kind}' (known: {', '.join(DEFINITIONS)})")
    if kind not in _definition_cache:
        path = DEFINITIONS[kind]
        _definition_cache[kind] = _specs_from_definition(path, _read_yaml(path))
    return _definition_cache[kind]


def load(kind: str, path: str | Path | None = None, *, any_length: tuple[str, ...] = ()) -> ParamSet:
    """Load and validate a parameter file of ``kind``; ``None`` loads the shipped default.

    ``any_length`` names list parameters whose length the caller checks itself (an airframe of any
    number of rotors, ``onboard.flight.airframe.load_multirotor``); their values and ranges are checked here.
    """
    specs = definitions(kind)
    if any_length:
        specs = {k: (replace(s, length=None) if k in any_length else s) for k, s in specs.items()}
    file = Path(path) if path is not None else DEFINITIONS[kind]
    text = _read_text(file)
    key = (kind, any_length, text)
    checked = _loaded.get(key)
    if checked is None:
        checked = _validate(file, kind, _read_yaml(file, text), specs)
        if len(_loaded) >= _LOADED_MAX:
            _loaded.clear()
        _loaded[key] = checked
    # a copy of its own for every caller: one flight's edits never reach the next one's values
    return ParamSet(kind, file, copy.deepcopy(dict(checked.values)), checked.specs, copy.deepcopy(dict(checked.sections)))


#: files already parsed and validated, by their kind and text (a campaign worker loads the same five files for every
#: flight; the YAML parse was about 5 % of a flight): the file is still read on every load, so an edited file is
#: never served stale, whatever its modification time says
_loaded: dict[tuple, ParamSet] = {}
_LOADED_MAX = 64
