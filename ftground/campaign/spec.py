"""A campaign spec: a YAML file naming a scenario and the grids and random draws of its parameters.

::

    name: fault-landing-heights      # names the campaign (letters, digits, - and _)
    scenario: fault-landing          # see `ftground sim list`
    camera_mode: model               # rendered (default: every frame rendered and detected) or model
    seed: 1000                       # flight i flies seed + i
    repeats: 2                       # flights per grid point (each its own seed)
    fixed:                           # every flight
      camera_degradation: mild
    grid:                            # every combination, in this order (the last axis fastest)
      fault_rotor: [1, 2, 3, 4, 5, 6]
      fault_below_m: [0.5, 1, 2, 4, 8]
      wind_m_s: [0, 3, 6]
    random:                          # drawn for each flight from its own seed
      gust_intensity: {uniform: [0.0, 0.5]}
      pad_offset_n_m: {normal: [0.0, 0.1]}
      camera_degradation: {choice: [clean, mild]}
    report:                          # how `ftground campaign report` judges a flight
      confidence: 0.95               # of the intervals and of the lowest safe failure height
      risk: 0.1                      # a failure height is safe when P(unsafe) is below this at that confidence

Flight ``i`` (0-based) is repeat ``i // G`` of grid point ``i % G`` (``G`` grid points), so a campaign
stopped early has covered the grid evenly. Its seed is ``seed + i``; its random draws come from
``numpy.random.default_rng([seed, i])``, so the spec alone gives every flight again, and the replay
command of each flight (``ftground sim run ...``) gives it alone.

The parameters (``PARAMETERS``) are those of ``ftground sim run``, under the same names without the
dashes; each value is checked by the same rule the simulator uses (the sim parameter file's ranges,
``onboard.commands.check_rotor``/``check_fault``, the fault plan's trigger rule, the camera's
degradations). Bad specs raise :class:`SpecError` with one line naming the place and the value.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from onboard.files import InputFileError, load_yaml, read_input_text
from onboard.sim.camera_model import CAMERA_MODES, check_camera_mode

#: a spec is a few KiB of YAML
MAX_SPEC_BYTES = 1024 * 1024
#: a campaign larger than this is a typo, not a plan
MAX_FLIGHTS = 10_000_000
DISTRIBUTIONS = ("uniform", "normal", "choice", "integers")


class SpecError(ValueError):
    """A campaign spec that cannot be flown; the message is one line naming what is wrong."""


@dataclass(frozen=True)
class Param:
    kind: str  # float, int, str, bool, path
    flag: str  # the `ftground sim run` option that replays it ("" : the scenario argument)
    unit: str
    description: str


#: every parameter a spec may set (fixed, grid or random), with its `ftground sim run` option
PARAMETERS: dict[str, Param] = {
    "scenario": Param("str", "", "", "scenario name (`ftground sim list`)"),
    "duration_s": Param("float", "--duration-s", "s", "time limit in simulated seconds (default: the scenario's)"),
    "wind_m_s": Param("float", "--wind-m-s", "m/s", "mean wind speed"),
    "gust_intensity": Param("float", "--gust-intensity", "1", "gust standard deviation as a fraction of the mean wind"),
    "fault_rotor": Param("int", "--fault-rotor", "", "the rotor that fails, 1..6 (null: the scenario's own fault)"),
    "fault_kind": Param("str", "--fault-kind", "", "loss (total) or loe (loss of effectiveness)"),
    "fault_factor": Param("float", "--fault-factor", "1", "for loe: the fraction of its thrust the rotor keeps"),
    "fault_at_s": Param("float", "--fault-at-s", "s", "sim time of the fault"),
    "fault_below_m": Param("float", "--fault-below-m", "m", "fail when descending through this height"),
    "camera_degradation": Param("str", "--camera-degradation", "", "clean, mild or random"),
    "blind_below_m": Param("float", "--blind-below-m", "m", "blind the camera below this height during the landing"),
    "blind_s": Param("float", "--blind-s", "s", "for this long"),
    "pad_offset_n_m": Param("float", "--pad-offset-m", "m", "the pad lies this far north of where it is expected"),
    "pad_offset_e_m": Param("float", "--pad-offset-m", "m", "... and this far east"),
    "airframe": Param("path", "--airframe", "", "airframe parameter file (relative to the spec's folder)"),
    "fdi": Param("bool", "--no-fdi", "", "fly with fault detection (false: --no-fdi)"),
}
TOP_KEYS = ("name", "description", "scenario", "seed", "repeats", "camera_mode", "fixed", "grid", "random", "report")


@dataclass(frozen=True)
class Spec:
    name: str
    description: str
    seed: int
    repeats: int
    camera_mode: str
    fixed: dict[str, Any]
    grid: dict[str, list[Any]]
    random: dict[str, dict[str, Any]]
    confidence: float = 0.95
    risk: float = 0.1
    base_dir: str = "."
    source: dict = field(default_factory=dict)  # the spec as read (stored beside the results)

    @property
    def grid_points(self) -> int:
        return math.prod(len(v) for v in self.grid.values()) if self.grid else 1

    @property
    def n_flights(self) -> int:
        return self.grid_points * self.repeats

    def digest(self) -> str:
        """What identifies the campaign's flights: a resumed campaign must have the same."""
        keep = {k: v for k, v in self.source.items() if k not in ("report", "description")}
        return hashlib.sha256(json.dumps(keep, sort_keys=True, default=str).encode()).hexdigest()[:16]

    def flight(self, i: int) -> dict[str, Any]:
        """The inputs of flight ``i``: every parameter resolved (the scenario's defaults made explicit)."""
        if not 0 <= i < self.n_flights:
            raise IndexError(i)
        g = i % self.grid_points
        values: dict[str, Any] = dict(self.fixed)
        axes = list(self.grid.items())
        for name, choices in reversed(axes):  # the last axis varies fastest
            values[name] = choices[g % len(choices)]
            g //= len(choices)
        rng = np.random.default_rng([self.seed, i])
        for name, dist in self.random.items():  # in file order: the same draws every time
            values[name] = _draw(rng, name, dist)
        values["flight_id"] = i
        values["seed"] = self.seed + i
        values["camera_mode"] = self.camera_mode
        return resolve(values, self.base_dir)

    def flights(self):
        for i in range(self.n_flights):
            yield self.flight(i)


def _draw(rng: np.random.Generator, name: str, dist: dict[str, Any]) -> Any:
    (kind, arg), = dist.items()
    if kind == "uniform":
        return float(rng.uniform(arg[0], arg[1]))
    if kind == "normal":
        return float(rng.normal(arg[0], arg[1]))
    if kind == "integers":
        return int(rng.integers(int(arg[0]), int(arg[1]) + 1))
    return arg[int(rng.integers(len(arg)))]


# ---------------------------------------------------------------------------------------------- resolving a flight

def _scenarios():
    from onboard.sim.scenarios import SCENARIOS

    return SCENARIOS


@functools.lru_cache(maxsize=1)
def sim_params():
    """The shipped sim parameter file (read once per process)."""
    from onboard import params as params_mod

    return params_mod.load("sim")


def resolve(values: dict[str, Any], base_dir: str = ".") -> dict[str, Any]:
    """A flight's inputs with every parameter present and checked; :class:`SpecError` (one line) otherwise.

    The scenario's own fault is made explicit (rotor, kind, trigger) as ``ftground sim run`` would fly it."""
    from onboard.commands import check_fault, check_rotor
    from onboard.sim.lockstep_camera import DEGRADATIONS

    v = dict(values)
    scenarios = _scenarios()
    name = v.get("scenario")
    if name not in scenarios:
        raise SpecError(f"scenario {name!r} is not one of {', '.join(scenarios)}")
    scn = scenarios[name]
    out: dict[str, Any] = {"flight_id": int(v.get("flight_id", 0)), "seed": int(v.get("seed", 0)),
                           "camera_mode": v.get("camera_mode", "rendered"), "scenario": name}
    out["duration_s"] = _num(v, "duration_s", None, lo=0.1, hi=1e5)
    out["wind_m_s"] = _num(v, "wind_m_s", None)
    out["gust_intensity"] = _num(v, "gust_intensity", None)
    for key, param in (("wind_m_s", "wind_speed_m_s"), ("gust_intensity", "gust_intensity")):
        if out[key] is not None:  # the sim parameter file's range, as `ftground sim run` applies it
            try:
                sim_params().with_values(**{param: out[key]})
            except ValueError as exc:
                raise SpecError(f"{key}: {str(exc).split(': ', 1)[-1]}") from None
    # the fault: the scenario's own unless told otherwise, every part explicit
    default = scn.faults[0] if scn.faults else None
    rotor = v.get("fault_rotor")
    kind = v.get("fault_kind")
    at_s, below_m = _num(v, "fault_at_s", None, lo=0.0), _num(v, "fault_below_m", None, lo=0.01)
    if rotor is None and default is not None:
        rotor = default.rotor
    if rotor is None:
        if kind is not None or at_s is not None or below_m is not None or v.get("fault_factor") is not None:
            raise SpecError(f"scenario '{name}' has no fault of its own: give fault_rotor with the other fault values")
        out.update(fault_rotor=None, fault_kind=None, fault_factor=None, fault_at_s=None, fault_below_m=None)
    else:
        try:
            out["fault_rotor"] = check_rotor(rotor, "fault_rotor")
            k, factor = check_fault(kind or "loss", _num(v, "fault_factor", None, lo=0.0, hi=1.0)
                                    if (kind or "loss") == "loe" else None)
        except ValueError as exc:
            raise SpecError(str(exc)) from None
        if at_s is not None and below_m is not None:
            raise SpecError("give fault_at_s or fault_below_m, not both")
        if at_s is None and below_m is None:
            if default is not None and default.below_alt_m is not None:
                below_m = default.below_alt_m
            else:
                at_s = default.at_t_s if default is not None and default.at_t_s is not None else 15.0
        out.update(fault_kind=k.value, fault_factor=float(factor) if k.value == "loe" else None,
                   fault_at_s=at_s, fault_below_m=below_m)
    cam = v.get("camera_degradation", "mild")
    if cam not in DEGRADATIONS:
        raise SpecError(f"camera_degradation must be one of {', '.join(DEGRADATIONS)}, got {cam!r}")
    out["camera_degradation"] = cam
    out["blind_below_m"] = _num(v, "blind_below_m", None, lo=0.1, hi=1e4)
    out["blind_s"] = _num(v, "blind_s", None, lo=0.0, hi=1e4)
    if out["blind_s"] is not None and out["blind_below_m"] is None:
        raise SpecError("blind_s needs blind_below_m (the height at which the camera goes blind)")
    if out["blind_below_m"] is not None and out["blind_s"] is None:
        out["blind_s"] = 2.0  # `ftground sim run`'s default
    out["pad_offset_n_m"] = _num(v, "pad_offset_n_m", 0.0, lo=-1e4, hi=1e4)
    out["pad_offset_e_m"] = _num(v, "pad_offset_e_m", 0.0, lo=-1e4, hi=1e4)
    af = v.get("airframe")
    if af is not None:
        if not isinstance(af, str) or not af:
            raise SpecError(f"airframe must be a file name, got {af!r}")
        path = Path(af) if Path(af).is_absolute() else Path(base_dir) / af
        out["airframe"] = str(path.resolve())
    else:
        out["airframe"] = None
    fdi = v.get("fdi", True)
    if not isinstance(fdi, bool):
        raise SpecError(f"fdi must be true or false, got {fdi!r}")
    out["fdi"] = fdi
    return out


def _num(v: dict, key: str, default, lo: float = -math.inf, hi: float = math.inf):
    x = v.get(key, default)
    if x is None:
        return None
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise SpecError(f"{key} must be a number, got {x!r}")
    if not lo <= x <= hi:
        raise SpecError(f"{key} must be in [{lo:g}, {hi:g}] {PARAMETERS[key].unit}, got {x!r}")
    return float(x)


# ---------------------------------------------------------------------------------------------- reading a spec

def load_spec(path: str | Path) -> Spec:
    """Read and check a spec file, flight by flight; :class:`SpecError` (one line) for anything wrong."""
    p = Path(path)
    try:
        data = load_yaml(read_input_text(p, MAX_SPEC_BYTES, "campaign spec"), p, "campaign spec")
    except InputFileError as exc:
        raise SpecError(str(exc)) from None
    try:
        spec = parse_spec(data, str(p.resolve().parent))
    except SpecError as exc:
        raise SpecError(f"{p}: {exc}") from None
    check_airframes(spec, p)
    return spec


def parse_spec(data: Any, base_dir: str = ".") -> Spec:
    if not isinstance(data, dict):
        raise SpecError("a campaign spec is a mapping (name, scenario, seed, grid, ...)")
    unknown = [k for k in data if k not in TOP_KEYS]
    if unknown:
        raise SpecError(f"unknown key '{unknown[0]}' (known: {', '.join(TOP_KEYS)})")
    name = data.get("name")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,79}", name):
        raise SpecError(f"name must be 1-80 letters, digits, '.', '-' or '_', got {name!r}")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2 ** 62:
        raise SpecError(f"seed must be a whole number >= 0, got {seed!r}")
    repeats = data.get("repeats", 1)
    if isinstance(repeats, bool) or not isinstance(repeats, int) or repeats < 1:
        raise SpecError(f"repeats must be a whole number >= 1, got {repeats!r}")
    mode = data.get("camera_mode", "rendered")
    try:
        check_camera_mode(mode)
    except ValueError as exc:
        raise SpecError(str(exc).replace("camera mode", "camera_mode", 1)) from None
    fixed = _section(data, "fixed")
    grid = _section(data, "grid")
    rand = _section(data, "random")
    if "scenario" in data:
        if "scenario" in fixed:
            raise SpecError("scenario is given twice (top level and fixed)")
        fixed["scenario"] = data["scenario"]
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise SpecError(f"grid.{key} must be a non-empty list of values, got {values!r}")
        if len(values) != len({json.dumps(x, sort_keys=True, default=str) for x in values}):
            raise SpecError(f"grid.{key} lists a value twice")
    for key, dist in rand.items():
        _check_distribution(key, dist)
    seen: dict[str, str] = {}
    for where, section in (("fixed", fixed), ("grid", grid), ("random", rand)):
        for key in section:
            if key not in PARAMETERS:
                raise SpecError(f"{where}.{key}: unknown parameter (known: {', '.join(PARAMETERS)})")
            if key in seen:
                raise SpecError(f"{key} is given in both {seen[key]} and {where}")
            seen[key] = where
    if "scenario" not in seen:
        raise SpecError("no scenario: give `scenario: NAME` (see `ftground sim list`)")
    rep = data.get("report") or {}
    if not isinstance(rep, dict) or any(k not in ("confidence", "risk") for k in rep):
        raise SpecError("report takes confidence and risk, e.g. {confidence: 0.95, risk: 0.1}")
    conf, risk = rep.get("confidence", 0.95), rep.get("risk", 0.1)
    for key, x in (("confidence", conf), ("risk", risk)):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not 0.0 < x < 1.0:
            raise SpecError(f"report.{key} must be a number strictly between 0 and 1, got {x!r}")
    spec = Spec(name, str(data.get("description", "")), seed, repeats, mode, fixed, grid, rand,
                float(conf), float(risk), base_dir, source=data)
    if spec.n_flights > MAX_FLIGHTS:
        raise SpecError(f"{spec.n_flights} flights is more than {MAX_FLIGHTS}; split the campaign")
    _check_flights(spec)
    return spec


def _section(data: dict, key: str) -> dict:
    s = data.get(key)
    if s is None:
        return {}
    if not isinstance(s, dict):
        raise SpecError(f"{key} must be a mapping of parameter: value, got {type(s).__name__}")
    return dict(s)


def _check_distribution(key: str, dist: Any) -> None:
    if not isinstance(dist, dict) or len(dist) != 1 or next(iter(dist)) not in DISTRIBUTIONS:
        raise SpecError(f"random.{key} must be one of {{uniform: [LOW, HIGH]}}, {{normal: [MEAN, SD]}}, "
                        f"{{integers: [LOW, HIGH]}} or {{choice: [A, B, ...]}}, got {dist!r}")
    (kind, arg), = dist.items()
    if kind == "choice":
        if not isinstance(arg, list) or not arg:
            raise SpecError(f"random.{key}.choice must be a non-empty list")
        return
    if (not isinstance(arg, list) or len(arg) != 2
            or any(isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in arg)):
        raise SpecError(f"random.{key}.{kind} must be a list of two numbers, got {arg!r}")
    if kind in ("uniform", "integers") and not arg[0] <= arg[1]:
        raise SpecError(f"random.{key}.{kind}: the low end {arg[0]} is above the high end {arg[1]}")
    if kind == "integers" and not all(float(x).is_integer() for x in arg):
        raise SpecError(f"random.{key}.integers takes whole numbers, got {arg!r}")
    if kind == "normal" and not arg[1] >= 0:
        raise SpecError(f"random.{key}.normal: the standard deviation must be >= 0, got {arg[1]}")


def _check_flights(spec: Spec) -> None:
    """Every grid point once, and for random parameters every flight (cheap: no flying)."""
    g = spec.grid_points
    if spec.random:
        # the draws differ per flight: check each (bounded: MAX_CHECKED flights, then every grid point)
        ids = range(spec.n_flights) if spec.n_flights <= MAX_CHECKED else range(g)
    else:
        ids = range(min(g, spec.n_flights))
    for i in ids:
        try:
            spec.flight(i)
        except SpecError as exc:
            raise SpecError(f"flight {i} ({_describe(spec, i)}): {exc}") from None


MAX_CHECKED = 20_000


def _describe(spec: Spec, i: int) -> str:
    g = i % spec.grid_points
    parts = []
    for name, choices in reversed(list(spec.grid.items())):
        parts.append(f"{name}={choices[g % len(choices)]!r}")
        g //= len(choices)
    return ", ".join(reversed(parts)) or "no grid"


def check_airframes(spec: Spec, where: Path | str) -> None:
    """Every airframe file a spec names loads and passes the airframe checks."""
    from onboard.flight.airframe import load_airframe

    names = set()
    if "airframe" in spec.fixed:
        names.add(spec.fixed["airframe"])
    names.update(spec.grid.get("airframe", []))
    if "airframe" in spec.random:
        names.update(spec.random["airframe"].get("choice", []))
    for n in names:
        if n is None:
            continue
        path = Path(n) if Path(n).is_absolute() else Path(spec.base_dir) / n
        try:
            load_airframe(path)
        except ValueError as exc:
            raise SpecError(f"{where}: airframe {n}: {exc}") from None


def replay_command(flight: dict[str, Any], log: str | None = None) -> str:
    """The `ftground sim run` command that flies ``flight`` alone (the same report, but for wall time)."""
    import shlex

    args = ["ftground", "sim", "run", flight["scenario"], "--seed", str(flight["seed"])]
    for key in ("duration_s", "wind_m_s", "gust_intensity"):
        if flight.get(key) is not None:
            args += [PARAMETERS[key].flag, repr(float(flight[key]))]
    if flight.get("fault_rotor") is not None:
        args += ["--fault-rotor", str(flight["fault_rotor"]), "--fault-kind", flight["fault_kind"]]
        if flight["fault_kind"] == "loe":
            args += ["--fault-factor", repr(float(flight["fault_factor"]))]
        if flight.get("fault_at_s") is not None:
            args += ["--fault-at-s", repr(float(flight["fault_at_s"]))]
        else:
            args += ["--fault-below-m", repr(float(flight["fault_below_m"]))]
    if flight.get("camera_degradation", "mild") != "mild":
        args += ["--camera-degradation", flight["camera_degradation"]]
    if flight.get("blind_below_m") is not None:
        args += ["--blind-below-m", repr(float(flight["blind_below_m"])), "--blind-s", repr(float(flight["blind_s"]))]
    if flight.get("pad_offset_n_m") or flight.get("pad_offset_e_m"):
        args += ["--pad-offset-m", f"{float(flight['pad_offset_n_m'])!r},{float(flight['pad_offset_e_m'])!r}"]
    if flight.get("airframe"):
        args += ["--airframe", flight["airframe"]]
    if not flight.get("fdi", True):
        args.append("--no-fdi")
    if flight.get("camera_mode", "rendered") != "rendered":
        args += ["--camera-mode", flight["camera_mode"]]
    args += ["--log", log or f"flight-{flight['flight_id']:06d}.mcap"]
    return shlex.join(args)
