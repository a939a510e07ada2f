"""The one validator of an airframe file: in range (``onboard.params``) *and* physically able to fly.

:func:`load_airframe` is what every entry point uses (``onboard params check``, ``onboard run``,
``ftground sim run``, ``analyze``, the dashboard, the simulated far ends): a file is valid
everywhere or nowhere. On top of the units and ranges that :mod:`onboard.params` checks, an
airframe must be a vehicle the allocation can fly (:func:`check_airframe`):

- every spin is +1 or -1 (0 lies inside the file's numeric range, but a rotor without a spin
  direction does not exist);
- no two rotors share a place: azimuths at least ``MIN_AZIMUTH_GAP_DEG`` apart;
- the rotors can command roll, pitch, yaw and thrust independently (the allocation matrix A has
  rank 4): with every spin alike, say, the yaw reaction of the rotors cannot be balanced;
- at hover (``mass_kg`` times g of thrust) the nominal vehicle keeps a positive torque margin,
  so it can hover and still steer; thrust below hover is refused with the numbers;
- the ``reconfiguration`` section is complete and consistent (``onboard.flight.reconfig.stored_table``),
  unless the caller is about to compute it (``ftground analyze allocation``).

Each refusal is a :class:`onboard.params.ParamError` naming the file and the reason.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from onboard.flight.geometry import FailureState, RotorGeometry, effectiveness, rotor_number
from onboard.flight.reconfig import stored_table, torque_margin
from onboard.params import ParamError, ParamSet, load

G_M_S2 = 9.80665
#: two rotors closer than this in azimuth are the same rotor listed twice
MIN_AZIMUTH_GAP_DEG = 5.0

_AXES = ("roll", "pitch", "yaw", "thrust")


def check_airframe(airframe: ParamSet, *, need_table: bool = True) -> RotorGeometry:
    """Raise :class:`ParamError` unless ``airframe`` describes a vehicle that can hover and be steered.

    Returns its :class:`RotorGeometry`. ``need_table=False`` skips the ``reconfiguration`` section
    (for the command that computes it).
    """
    geometry = _check_layout(airframe, coaxial=False)
    if need_table:
        stored_table(airframe)
    return geometry


def _check_layout(airframe: ParamSet, *, coaxial: bool) -> RotorGeometry:
    """Places, spins, steering and hover of any number of rotors; ``coaxial`` lets two rotors of
    opposite spin share a place (one above the other)."""
    path = airframe.path
    geometry = RotorGeometry.from_airframe(airframe)
    n = geometry.n
    az = [float(a) for a in airframe["rotor_azimuth_deg"]]
    spin = [int(s) for s in airframe["rotor_spin"]]
    shared: dict[int, int] = {}
    for i, j in itertools.combinations(range(len(az)), 2):
        gap = abs((az[i] - az[j] + 180.0) % 360.0 - 180.0)
        if gap < MIN_AZIMUTH_GAP_DEG:
            if coaxial and gap == 0.0 and spin[i] != spin[j] and i not in shared and j not in shared:
                shared[i], shared[j] = j, i  # a coaxial pair: same place, opposite spins
                continue
            pair = "" if not coaxial else " (a coaxial pair shares exactly one azimuth with opposite spins)"
            raise ParamError(f"{path}: rotors {rotor_number(i, n)} and {rotor_number(j, n)} are {gap:g} deg apart "
                             f"in 'rotor_azimuth_deg' ({az[i]:g} and {az[j]:g} deg): the same place twice "
                             f"(at least {MIN_AZIMUTH_GAP_DEG:g} deg apart){pair}")
    a = effectiveness(geometry)
    scale = np.abs(a).max(axis=1, keepdims=True)
    scale[scale == 0.0] = 1.0
    normalised = a / scale
    if np.linalg.matrix_rank(normalised, tol=1e-9) < 4:
        missing = _dependent_axis(normalised)
        spins = list(airframe["rotor_spin"])
        why = (f"the yaw reaction cannot be balanced with these spins {spins} (half the rotors must turn "
               "each way, in a pattern that cancels)" if missing == "yaw" else
               f"the rotor layout cannot produce {missing} torque independently of the other axes")
        raise ParamError(f"{path}: the rotors cannot steer: {why}")
    hover_n = float(airframe["mass_kg"]) * G_M_S2
    most_n = geometry.n * float(airframe["max_thrust_n"])
    margin = torque_margin(geometry, FailureState(), hover_n)
    if not math.isfinite(margin):
        raise ParamError(f"{path}: the rotors cannot lift the vehicle: hover needs {hover_n:.2f} N "
                         f"({airframe['mass_kg']:g} kg), {geometry.n} rotors give {most_n:.2f} N at most "
                         f"('max_thrust_n' = {airframe['max_thrust_n']:g} N)")
    if margin <= 0.0:
        raise ParamError(f"{path}: at hover ({hover_n:.2f} N of {most_n:.2f} N) the rotors have no torque left "
                         f"to steer (margin {margin:.3f} N m): more thrust per rotor or less mass")
    return geometry


def _dependent_axis(normalised: np.ndarray) -> str:
    """The first axis (roll, pitch, yaw, thrust) whose row lies in the span of the others."""
    for k in (2, 0, 1, 3):
        others = np.delete(normalised, k, axis=0)
        if np.linalg.matrix_rank(normalised, tol=1e-9) == np.linalg.matrix_rank(others, tol=1e-9):
            return _AXES[k]
    return "some"


def load_airframe(path: str | Path | None = None, *, need_table: bool = True) -> ParamSet:
    """Load an airframe file (``None``: the shipped F550) and check it with :func:`check_airframe`."""
    airframe = load("airframe", path)
    check_airframe(airframe, need_table=need_table)
    return airframe


# ---------------------------------------------------------------------------- any multirotor (FDI on logs)

#: the parameters of an airframe file with one entry per rotor
PER_ROTOR_KEYS = ("rotor_azimuth_deg", "rotor_spin")
MIN_ROTORS, MAX_ROTORS = 4, 12
#: largest angular acceleration (rad/s^2) one rotor can plausibly give at full thrust, and of a bias
_MAX_EFFECT_RAD_S2 = 1.0e4


@dataclass(frozen=True)
class Px4Outputs:
    """How PX4's motor outputs reach the rotors of an airframe file (its ``px4`` section).

    ``motor_of_rotor[k]`` is PX4's motor number (1..n: the order of ``actuator_outputs`` /
    ``actuator_motors``) that drives rotor ``k + 1`` of the file. ``pwm_min_us``/``pwm_max_us`` (us) and
    ``thrust_model_factor`` (PX4's THR_MDL_FAC: relative thrust = f u^2 + (1 - f) u of the relative output
    u) are None where the file leaves them to the log's parameters.
    """

    motor_of_rotor: tuple[int, ...] | None = None
    pwm_min_us: float | None = None
    pwm_max_us: float | None = None
    thrust_model_factor: float | None = None


@dataclass(frozen=True)
class FittedModel:
    """What ``ftground airframe fit`` estimated from a log (the file's ``fitted`` section), SI units.

    ``rate_effect_rad_s2`` (n, 3): each rotor's angular acceleration (roll, pitch, yaw; body FRD) at full
    relative thrust; ``rate_bias_rad_s2`` (3,): the angular acceleration with every rotor at the hover thrust
    ``hover_thrust`` (relative, 0..1), which a centre of mass off the middle or unequal motors leave.
    """

    rate_effect_rad_s2: np.ndarray
    rate_bias_rad_s2: np.ndarray
    hover_thrust: float


def load_multirotor(path: str | Path) -> ParamSet:
    """An airframe file of any multirotor layout (quad X/+, hexa, octo, coaxial), for FDI on flight logs.

    The parameters are those of the airframe definition (units and ranges checked by
    :mod:`onboard.params`) with one ``rotor_azimuth_deg``/``rotor_spin`` entry per rotor; it must be able
    to hover and steer (:func:`check_airframe`'s rules; two rotors of opposite spin may share a place, as a
    coaxial pair). The optional ``px4`` (:func:`px4_outputs`) and ``fitted`` (:func:`fitted_model`) sections
    are checked here too; a ``reconfiguration`` table is not needed (flight stays the hexarotor's).
    """
    airframe = load("airframe", path, any_length=PER_ROTOR_KEYS)
    lengths = {k: len(airframe[k]) for k in PER_ROTOR_KEYS}
    n = lengths[PER_ROTOR_KEYS[0]]
    if len(set(lengths.values())) != 1:
        raise ParamError(f"{airframe.path}: one entry per rotor in each of "
                         + ", ".join(f"'{k}' ({v})" for k, v in lengths.items()) + ": the counts differ")
    if not MIN_ROTORS <= n <= MAX_ROTORS:
        raise ParamError(f"{airframe.path}: {n} rotors; a layout has {MIN_ROTORS}..{MAX_ROTORS}")
    _check_layout(airframe, coaxial=True)
    px4_outputs(airframe)
    fitted_model(airframe)
    return airframe


def _number(path, where: str, value, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) \
            or not lo <= value <= hi:
        raise ParamError(f"{path}: {where} must be a number in [{lo:g}, {hi:g}], got {value!r}")
    return float(value)


def px4_outputs(airframe: ParamSet) -> Px4Outputs:
    """The file's ``px4`` section, checked (an absent section leaves everything to the log)."""
    path, n = airframe.path, len(airframe["rotor_azimuth_deg"])
    sec = airframe.sections.get("px4")
    if sec is None:
        return Px4Outputs()
    if not isinstance(sec, dict):
        raise ParamError(f"{path}: 'px4' must be a mapping (motor_of_rotor, pwm_min_us, pwm_max_us, "
                         "thrust_model_factor)")
    unknown = sorted(set(sec) - {"motor_of_rotor", "pwm_min_us", "pwm_max_us", "thrust_model_factor"})
    if unknown:
        raise ParamError(f"{path}: unknown key 'px4.{unknown[0]}' (known: motor_of_rotor, pwm_min_us, "
                         "pwm_max_us, thrust_model_factor)")
    motors = sec.get("motor_of_rotor")
    if motors is not None:
        if (not isinstance(motors, list) or len(motors) != n
                or any(isinstance(m, bool) or not isinstance(m, int) for m in motors)
                or sorted(motors) != list(range(1, n + 1))):
            raise ParamError(f"{path}: 'px4.motor_of_rotor' must list PX4's motor number of each of the {n} "
                             f"rotors, each of 1..{n} once, got {motors!r}")
        motors = tuple(motors)
    lo = sec.get("pwm_min_us")
    hi = sec.get("pwm_max_us")
    lo = None if lo is None else _number(path, "'px4.pwm_min_us' (us)", lo, 0.0, 3000.0)
    hi = None if hi is None else _number(path, "'px4.pwm_max_us' (us)", hi, 0.0, 3000.0)
    if lo is not None and hi is not None and hi <= lo:
        raise ParamError(f"{path}: 'px4.pwm_max_us' ({hi:g} us) must be above 'px4.pwm_min_us' ({lo:g} us)")
    fac = sec.get("thrust_model_factor")
    fac = None if fac is None else _number(path, "'px4.thrust_model_factor' (THR_MDL_FAC)", fac, 0.0, 1.0)
    return Px4Outputs(motors, lo, hi, fac)


def fitted_model(airframe: ParamSet) -> FittedModel | None:
    """The file's ``fitted`` section (written by ``ftground airframe fit``), checked; None without one."""
    path, n = airframe.path, len(airframe["rotor_azimuth_deg"])
    sec = airframe.sections.get("fitted")
    if sec is None:
        return None
    if not isinstance(sec, dict):
        raise ParamError(f"{path}: 'fitted' must be a mapping (rate_effect_rad_s2, rate_bias_rad_s2, hover_thrust)")
    eff = sec.get("rate_effect_rad_s2")
    if not isinstance(eff, list) or len(eff) != n or not all(isinstance(r, list) and len(r) == 3 for r in eff):
        raise ParamError(f"{path}: 'fitted.rate_effect_rad_s2' must hold {n} rows (one per rotor) of 3 numbers "
                         "(roll, pitch, yaw angular acceleration at full thrust, rad/s^2)")
    m = _MAX_EFFECT_RAD_S2
    effect = np.array([[_number(path, f"'fitted.rate_effect_rad_s2' of rotor {i + 1} (rad/s^2)", v, -m, m)
                        for v in row] for i, row in enumerate(eff)])
    bias = sec.get("rate_bias_rad_s2")
    if not isinstance(bias, list) or len(bias) != 3:
        raise ParamError(f"{path}: 'fitted.rate_bias_rad_s2' must be 3 numbers (rad/s^2), got {bias!r}")
    bias_v = np.array([_number(path, "'fitted.rate_bias_rad_s2' (rad/s^2)", v, -m, m) for v in bias])
    hover = _number(path, "'fitted.hover_thrust' (relative thrust)", sec.get("hover_thrust"), 1e-3, 1.0)
    return FittedModel(effect, bias_v, hover)
