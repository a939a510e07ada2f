"""What the companion computer (or the flight computer) does with each FDI sample: step the bank,
report detection, withdrawal and identification, and switch the allocation on identification.

One function for every place the bank runs: the flight core (lockstep and real time) and the
simulated MAVLink autopilot's own FDI.
"""

from __future__ import annotations

import math
from typing import Callable

from onboard.fdi.bank import FdiBank
from onboard.flight.geometry import FailureState


def fdi_update(bank: FdiBank, link, s, event: Callable[[str, str], None],
               table: dict[int, FailureState], stepped: bool = False) -> bool:
    """Feed one FDI sample to ``bank``; on identification reconfigure ``link`` (lockstep, runner and SITL).

    ``event(kind, text)`` hears of detection, withdrawal, identification and reconfiguration.
    ``table`` (rotor -> failure state) is the reconfiguration table: the airframe's
    (:func:`onboard.flight.reconfig.table_from_airframe`); a rotor missing from it is switched off without a tilt.
    Returns True when this sample brought the detection. With ``stepped`` the bank has already stepped its
    observers on ``s`` (a world fed it, ``FdiBank.fed`` reported it loud): only its decision is made here.
    """
    d0 = bank.decision
    before = (d0.detected_t_s, d0.identified_rotor, d0.withdrawn)
    d = bank.decide_stepped() if stepped else bank.step(s.t_s, s.gyro_frd_rad_s, s.thrust_cmd_n, s.tilt_cmd_rad,
                                                        s.airborne, s.altitude_m)
    detected = d.detected_t_s is not None and before[0] is None
    if detected:
        event("fdi", f"failure detected (nominal residual {bank.residuals[0]:.3f} rad/s)")
    if d.withdrawn != before[2]:
        event("fdi", "detection withdrawn: no hypothesis explained it and the residual settled")
    if d.identified_rotor is not None and before[1] is None:
        event("fdi", f"rotor {d.identified_rotor} identified as failed")
        state = table.get(d.identified_rotor, FailureState(failed_rotor=d.identified_rotor))
        link.reconfigure(state)
        bank.mark_handled(d.identified_rotor, s.t_s)
        tilt = (f", rotor {state.tilted_rotor} tilts {math.degrees(state.tilt_rad):+.1f} deg"
                if state.tilted_rotor else "")
        event("reconfigure", f"allocation switched to rotor {d.identified_rotor} failed{tilt}")
    return detected
