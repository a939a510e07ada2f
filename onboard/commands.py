"""Operator commands, typed and validated once.

Every entry point that lets a person (or a ground station) act on the vehicle builds one of
these: the CLI (``ftground fault inject``), the onboard API, the dashboard (through the API),
the flight links (a MAVLink MAV_CMD_INJECT_FAILURE that arrives at the simulated autopilot, a
UART INJECT_FAULT). Each value has one rule, here: :func:`check_rotor` for a rotor number,
:func:`check_fault` for a fault's kind and thrust factor. A bad value raises
:class:`CommandError` with one sentence naming it; ``status`` is the HTTP status the API
answers with (400 for a malformed command, 403/404/409 for one that cannot be carried out now).

The flight core (:mod:`onboard.core`) carries the commands out; the real-time runner queues
them for its control thread.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional, Union

from onboard.constants import N_ROTORS
from onboard.msgs import FaultKind


class CommandError(ValueError):
    """An operator command that is malformed, or cannot be carried out now; ``status`` says which (HTTP)."""

    def __init__(self, message: str, status: int = 409):
        super().__init__(message)
        self.status = status


def check_rotor(value: Any, what: str = "rotor") -> int:
    """The rotor number 1..6 (CONVENTIONS.md) that ``value`` is; CommandError (400) otherwise.

    Booleans and fractional numbers are refused (``True`` is not rotor 1); an integral float or
    a digit string is accepted, as a form or a command line would give it.
    """
    n: int | None = None
    if isinstance(value, bool):
        n = None
    elif isinstance(value, int):
        n = value
    elif isinstance(value, float) and math.isfinite(value) and value == int(value):
        n = int(value)
    elif isinstance(value, str) and value.strip().isascii() and value.strip().isdigit():  # not "³" or "٣"
        n = int(value.strip())
    if n is None or not 1 <= n <= N_ROTORS:
        raise CommandError(f"{what} {value} is not a rotor number 1..{N_ROTORS} (CONVENTIONS.md)", 400)
    return n


def check_fault(kind: Any, factor: Any) -> tuple[FaultKind, float]:
    """A fault's kind and thrust factor left: ``(LOSS, 0.0)``, or ``(LOE, f)`` with 0 < f < 1.

    A total loss takes no factor (None, or 0); a loss of effectiveness needs one strictly between 0
    and 1: 0 would be a total loss, 1 no fault at all. CommandError (400) names what is wrong.
    """
    try:
        k = FaultKind(kind)
    except ValueError:
        raise CommandError(f"fault kind {kind!r} is not one of {', '.join(k.value for k in FaultKind)} "
                           "(loss: total loss; loe: loss of effectiveness)", 400) from None
    if factor is not None and (isinstance(factor, bool) or not isinstance(factor, (int, float))):
        raise CommandError(f"thrust factor {factor!r} is not a number", 400)
    if k == FaultKind.LOSS:
        if factor not in (None, 0, 0.0):
            raise CommandError("a total loss (kind loss) takes no thrust factor (it leaves none)", 400)
        return k, 0.0
    if factor is None:
        raise CommandError("a loss of effectiveness (kind loe) needs a thrust factor: the fraction of its "
                           "thrust the rotor keeps, strictly between 0 and 1", 400)
    f = float(factor)
    if not (math.isfinite(f) and 0.0 < f < 1.0):
        raise CommandError(f"a loss of effectiveness needs a thrust factor strictly between 0 and 1 "
                           f"(0 is a total loss, 1 no fault), got {factor!r}", 400)
    return k, f


@dataclass(frozen=True)
class InjectFault:
    """Fail ``rotor`` now: a total loss, or a loss of effectiveness keeping ``factor`` of its thrust."""

    rotor: int
    kind: FaultKind = FaultKind.LOSS
    factor: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotor", check_rotor(self.rotor))
        kind, factor = check_fault(self.kind, self.factor)
        object.__setattr__(self, "kind", kind)
        object.__setattr__(self, "factor", factor)

    @classmethod
    def of(cls, rotor: Any, kind: Any = "loss", factor: Any = None) -> "InjectFault":
        """From loosely typed input (a request body, command-line flags): the factor may be None for a loss."""
        k, f = check_fault(kind, factor)
        return cls(rotor, k, f)


@dataclass(frozen=True)
class ClearFault:
    """Repair ``rotor`` (None: every rotor)."""

    rotor: Optional[int] = None

    def __post_init__(self) -> None:
        if self.rotor is not None:
            object.__setattr__(self, "rotor", check_rotor(self.rotor))


@dataclass(frozen=True)
class Land:
    """Land now: by vision on the pad when a camera is there, else a plain landing where the vehicle is."""


@dataclass(frozen=True)
class Abort:
    """Stop the landing or mission: climb the landing parameters' ``abort_climb_m`` and hold."""


@dataclass(frozen=True)
class Hold:
    """Stop where the vehicle is and hold."""


@dataclass(frozen=True)
class StartMission:
    """Fly the uploaded mission from take-off."""


@dataclass(frozen=True)
class UploadMission:
    """Load ``mission`` (an :class:`onboard.mission.Mission`, already validated) for :class:`StartMission`."""

    mission: Any


@dataclass(frozen=True)
class SetLandingParams:
    """Change landing parameters by name (checked against their specs when carried out)."""

    values: dict = field(default_factory=dict)


Command = Union[InjectFault, ClearFault, Land, Abort, Hold, StartMission, UploadMission, SetLandingParams]

#: the commands that change the fault state of the vehicle (refused on a real one without --allow-faults)
FAULT_COMMANDS = (InjectFault, ClearFault)
