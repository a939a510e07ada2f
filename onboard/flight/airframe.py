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
    path = airframe.path
    geometry = RotorGeometry.from_airframe(airframe)
    az = [float(a) for a in airframe["rotor_azimuth_deg"]]
    for i, j in itertools.combinations(range(len(az)), 2):
        gap = abs((az[i] - az[j] + 180.0) % 360.0 - 180.0)
        if gap < MIN_AZIMUTH_GAP_DEG:
            raise ParamError(f"{path}: rotors {rotor_number(i)} and {rotor_number(j)} are {gap:g} deg apart in "
                             f"'rotor_azimuth_deg' ({az[i]:g} and {az[j]:g} deg): the same place twice "
                             f"(at least {MIN_AZIMUTH_GAP_DEG:g} deg apart)")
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
    if need_table:
        stored_table(airframe)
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
