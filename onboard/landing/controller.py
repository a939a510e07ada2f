"""Precision-landing controller: a state machine sending bounded velocity setpoints (pure, no I/O).

It runs on the companion computer at the runner rate and sees only what a companion
computer sees: the vision estimate of the vehicle relative to the pad (NED, m), how old
the last accepted observation is, the flight computer's own velocity, and the FDI
status. It never sees the simulator's truth.

Phases (``onboard.msgs.LandingPhase``):

- ALIGN: hold the height, move over the pad; aligned for ``align_time_s`` -> DESCEND;
- DESCEND: descend at a speed proportional to the height (bounded), slower the worse the
  alignment, stopped while the error exceeds ``stop_error_factor`` alignment radii;
- HANDOVER: below ``handover_height_m`` until the inner marker is in the observations;
- FINAL: below ``final_height_m``, slowly at ``final_speed_m_s``; with ``final_align_radius_m`` > 0 (off by default)
  the descent, above ``final_commit_height_m``, waits (for ``final_gate_max_s`` at most) while the error
  exceeds the tight ``final_align_radius_m``, so that the last centimetres start over the pad and are flown straight down (little time for the gusts);
- TOUCHDOWN: the descent stalled near the pad for ``touchdown_time_s``; then DISARM;
- HOLD / REACQUIRE: target lost (no observation for ``lost_timeout_s``): hold, then climb up
  to ``reacquire_climb_m`` until it is seen again; after ``max_retries`` the fallback
  (a plain landing where it is, or hold);
- ABORT: FDI reports a failure during the landing: stop the descent, climb
  ``abort_climb_m``, wait until the failure is handled and the vehicle has flown
  steadily for ``recover_time_s``, then restart at ALIGN. Below
  ``min_restart_height_m`` there is no time for that: continue straight down slowly.

Heights are of the centre of mass above the pad (-p_down of the estimate).

Wind: every horizontal setpoint of the descent (align, descend, final, and the dead-reckoned end
below the lowest height the inner marker is seen at) is compensated by :meth:`LandingController._compensated`:
the velocity error the flight computer has not corrected yet is fed back ``wind_vel_feedback``
times over (a gust shows in it before the vision sees the vehicle move), and the estimated gust
acceleration (:mod:`onboard.landing.wind`) can be cancelled ahead of the flight computer's velocity
loop (``wind_ff_gain``). Below ``integral_height_m`` the horizontal error is also integrated into the setpoint
(``integral_gain_h_1_s2``, bounded by ``integral_limit_m_s``, restarted at each alignment, held while the end is
dead-reckoned): a gust's push that the flight computer's own, slower velocity integrator leaves for seconds would
otherwise hold the vehicle off the pad by push / (outer gain x velocity gain). All three are weighed by the steady
disturbance the wind estimate sees (full from ``wind_full_accel_m_s2``), so that a calm landing is flown on vision alone;
the integral grows only from ``integral_min_accel_m_s2`` of it and never after a rotor failure, so that a calm landing
(and a landing with a failed rotor, whose disturbance estimate the failure biases) flies exactly as without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from onboard.msgs import LandingPhase
from onboard.params import ParamSet


def _clip(x: float, lo: float, hi: float) -> float:
    """``np.clip`` of one float, exactly as numpy makes it (``x`` kept where it equals a bound, the signs of zeros
    included; NaN anywhere gives NaN), without a ufunc call at every controller step."""
    m = lo if x < lo else x
    m = hi if m > hi else m
    return m if (lo == lo and hi == hi) else math.nan


@dataclass(frozen=True)
class LandingInput:
    """What the controller sees at one step (SI units, NED)."""

    t_s: float
    rel_pos_ned_m: np.ndarray | None  # vehicle minus pad, from the vision estimator; None before any
    observation_age_s: float  # since the last accepted observation (inf if none)
    vel_ned_m_s: np.ndarray  # the flight computer's estimate
    inner_seen: bool  # the last observation included an inner marker
    failure_detected: bool  # FDI: inconsistent with the nominal vehicle
    failure_handled: bool  # FDI: the allocation switched to the failure state
    rate_norm_rad_s: float  # body-rate magnitude (a steadiness check after a failure)
    gust_m_s2: np.ndarray | None = None  # horizontal disturbance not yet trimmed by the FC (N, E), onboard.landing.wind
    mean_disturbance_m_s2: np.ndarray | None = None  # the steady part of it (the wind's drag per unit mass)


@dataclass(frozen=True)
class LandingOutput:
    """What to send: a velocity setpoint (NED, m/s), or a request for a plain landing, or disarm."""

    phase: LandingPhase
    vel_ned_m_s: np.ndarray | None  # None: send nothing new
    plain_land: bool = False
    disarm: bool = False


@dataclass
class LandingRecord:
    """What happened, for the flight report."""

    phases: list[tuple[str, float]] = field(default_factory=list)  # (phase, start time)
    aborts: int = 0
    restarts: int = 0
    retries: int = 0
    fallback: str | None = None
    touchdown_t_s: float | None = None


class LandingController:
    """The landing state machine; call :meth:`step` at a fixed rate."""

    def __init__(self, params: ParamSet):
        self.p = params
        self.phase = LandingPhase.ALIGN
        self.record = LandingRecord()
        self._t_phase = 0.0
        self._t_start: float | None = None
        self._aligned_s = 0.0
        self._stalled_s = 0.0
        self._steady_s = 0.0
        self._hold_height_m: float | None = None
        self._climb_to_m: float | None = None
        self._failure_seen = False
        self._straight_down = False
        self._gated_s = 0.0  # time the final phase has waited for the tight alignment
        self._int_h = np.zeros(2)  # the integral of the horizontal error (N, E; m/s), low down
        self._rotor_failed = False  # a rotor failure in (or before) this landing: no integral (:meth:`_integrating`)
        self._last_dt = 0.0
        self._t_prev: float | None = None

    # ------------------------------------------------------------------ helpers
    def _enter(self, phase: LandingPhase, t: float) -> None:
        if phase != self.phase or not self.record.phases:
            self.record.phases.append((phase.value, t))
        self.phase = phase
        self._t_phase = t

    def align_radius_m(self, height_m: float) -> float:
        return self.p["align_radius_m"] + self.p["align_radius_per_height"] * max(height_m, 0.0)

    def _horizontal(self, rel: np.ndarray) -> np.ndarray:
        """Velocity toward the pad (N, E), proportional and bounded."""
        v = -self.p["gain_h_1_s"] * rel[:2]
        n = float(np.hypot(v[0], v[1]))
        vmax = self.p["max_speed_h_m_s"]
        return v * (vmax / n) if n > vmax else v

    def wind_weight(self, x: LandingInput) -> float:
        """How much of the wind compensation applies (0..1): the steady disturbance over ``wind_full_accel_m_s2``."""
        if x.mean_disturbance_m_s2 is None:
            return 0.0
        full = self.p["wind_full_accel_m_s2"]
        level = float(np.hypot(*x.mean_disturbance_m_s2))
        return 1.0 if full <= 0.0 else min(1.0, level / full)

    def _compensated(self, v_h: np.ndarray, x: LandingInput) -> np.ndarray:
        """The horizontal setpoint ``v_h`` (N, E) with the wind compensation: the velocity error the flight
        computer has not corrected yet, fed back, and the estimated gust acceleration, cancelled ahead of it."""
        k = self.wind_weight(x)
        if k <= 0.0:
            return v_h
        p = self.p
        out = v_h + (k * p["wind_vel_feedback"]) * (v_h - x.vel_ned_m_s[:2])
        if x.gust_m_s2 is not None:
            out = out - (k * p["wind_ff_gain"] / p["fc_vel_gain_1_s"]) * x.gust_m_s2
        n = float(np.hypot(out[0], out[1]))
        vmax = p["max_speed_h_m_s"]
        return out * (vmax / n) if n > vmax else out

    def _integrated(self, v_h: np.ndarray, rel: np.ndarray, height: float, dt: float, learn: bool,
                    x: LandingInput) -> np.ndarray:
        """``v_h`` (N, E) plus the integral of the horizontal error below ``integral_height_m``: the velocity by
        which the flight computer keeps missing its setpoint while a gust pushes (its own velocity integrator is
        slower). Weighed by the steady disturbance as the rest of the wind compensation (:meth:`wind_weight`) and
        grown only where :meth:`_integrating` allows (not in calm). ``learn``: the error was measured (else the
        integral is held: the dead-reckoned end). The integral starts from zero at each alignment (:meth:`step`)."""
        p = self.p
        if learn and self._integrating(x) and height <= p["integral_height_m"]:
            lim = p["integral_limit_m_s"]
            ki = p["integral_gain_h_1_s2"] * self.wind_weight(x)
            self._int_h = np.clip(self._int_h - (ki * dt) * rel[:2], -lim, lim)
        return v_h + self._int_h if self._int_h.any() else v_h

    def _integrating(self, x: LandingInput) -> bool:
        """Whether the integral of the horizontal error may grow: only in a wind, i.e. where the steady disturbance
        reaches ``integral_min_accel_m_s2`` (a calm landing sees far less: its integral stays exactly zero), and
        not after a rotor failure in this landing (the failure biases the disturbance estimate by about as much as
        a 3 m/s wind, calm or not)."""
        p = self.p
        if self._rotor_failed or p["integral_gain_h_1_s2"] <= 0.0 or x.mean_disturbance_m_s2 is None:
            return False
        return float(np.hypot(*x.mean_disturbance_m_s2)) >= p["integral_min_accel_m_s2"]

    def _hold_z(self, height: float, target: float) -> float:
        """Down velocity that holds ``target`` height."""
        return float(_clip(-self.p["gain_z_1_s"] * (target - height), -self.p["reacquire_speed_m_s"],
                           self.p["max_descent_m_s"]))

    # ------------------------------------------------------------------ the machine
    def step(self, x: LandingInput) -> LandingOutput:
        p = self.p
        t = x.t_s
        dt = 0.0 if self._t_prev is None else t - self._t_prev
        self._t_prev = t
        if self._t_start is None:
            self._t_start = t
            self._enter(LandingPhase.ALIGN, t)
        if self.phase in (LandingPhase.TOUCHDOWN, LandingPhase.DISARM):
            self._enter(LandingPhase.DISARM, t)
            return LandingOutput(LandingPhase.DISARM, None, disarm=True)
        if self.record.fallback is not None:
            return LandingOutput(self.phase, None if p["fallback"] == "land" else np.zeros(3))

        have = x.rel_pos_ned_m is not None and x.observation_age_s <= p["lost_timeout_s"]
        height = None if x.rel_pos_ned_m is None else -float(x.rel_pos_ned_m[2])

        # a rotor failure during the landing
        if x.failure_detected and not self._failure_seen:
            self._failure_seen = True
            self._rotor_failed, self._int_h = True, np.zeros(2)  # no integral after a failure (:meth:`_integrating`)
            self.record.aborts += 1
            if height is not None and height < p["min_restart_height_m"]:
                self._straight_down = True  # no time to recover: keep going down, slowly
            else:
                self._climb_to_m = (height or 0.0) + p["abort_climb_m"]
                self._steady_s = 0.0
                self._enter(LandingPhase.ABORT, t)
        if self._straight_down:
            v = np.zeros(3)
            if have:
                v[:2] = self._compensated(self._integrated(self._horizontal(x.rel_pos_ned_m), x.rel_pos_ned_m,
                                                           height, dt, True, x), x)
            v[2] = p["final_speed_m_s"]
            phase = LandingPhase.FINAL
            if height is not None and self._touched_down(height, x, dt):
                return self._touchdown(t)
            if self.phase != phase:
                self._enter(phase, t)
            return LandingOutput(phase, v)
        if self.phase == LandingPhase.ABORT:
            v = np.zeros(3)
            if height is not None:
                v[2] = self._hold_z(height, self._climb_to_m)
                if have:
                    v[:2] = self._horizontal(x.rel_pos_ned_m) * 0.5
            steady = x.failure_handled and x.rate_norm_rad_s < 0.3
            self._steady_s = self._steady_s + dt if steady else 0.0
            if self._steady_s >= p["recover_time_s"]:
                self.record.restarts += 1
                self._aligned_s = 0.0
                self._enter(LandingPhase.ALIGN, t)
            return LandingOutput(LandingPhase.ABORT, v)

        # near the pad the inner marker leaves the frame before touchdown: that is not a lost
        # target; finish on the estimate (dead-reckoned with the flight computer's velocity)
        if not have and height is not None and height < p["final_height_m"] and self.phase in (
                LandingPhase.FINAL, LandingPhase.DESCEND, LandingPhase.HANDOVER):
            v = np.zeros(3)
            v[:2] = self._compensated(self._integrated(self._horizontal(x.rel_pos_ned_m), x.rel_pos_ned_m, height,
                                                       dt, False, x), x)
            v[2] = p["final_speed_m_s"]
            if self.phase != LandingPhase.FINAL:
                self._enter(LandingPhase.FINAL, t)
            if self._touched_down(height, x, dt):
                return self._touchdown(t)
            return LandingOutput(LandingPhase.FINAL, v)
        # lost target: hold, then climb to re-acquire, then the fallback
        if not have:
            if self.phase not in (LandingPhase.HOLD, LandingPhase.REACQUIRE):
                self._hold_height_m = height
                self._enter(LandingPhase.HOLD, t)
            if self.phase == LandingPhase.HOLD and t - self._t_phase >= p["hold_before_climb_s"]:
                if self.record.retries >= p["max_retries"]:
                    return self._fallback(t)
                self.record.retries += 1
                self._climb_to_m = (self._hold_height_m or 0.0) + p["reacquire_climb_m"]
                self._enter(LandingPhase.REACQUIRE, t)
            v = np.zeros(3)
            if self.phase == LandingPhase.REACQUIRE:
                climbed_enough = height is not None and height >= (self._climb_to_m or 0.0) - 0.05
                v[2] = 0.0 if climbed_enough else -p["reacquire_speed_m_s"]
                if t - self._t_phase > p["reacquire_climb_m"] / p["reacquire_speed_m_s"] + 3.0:
                    self._hold_height_m = height
                    self._enter(LandingPhase.HOLD, t)  # nothing from up there either: count another retry
            return LandingOutput(self.phase, v)
        if self.phase in (LandingPhase.HOLD, LandingPhase.REACQUIRE):
            self._aligned_s = 0.0
            self._enter(LandingPhase.ALIGN, t)
        if t - self._t_start > p["max_landing_s"]:
            return self._fallback(t)

        rel = x.rel_pos_ned_m
        err = float(np.hypot(rel[0], rel[1]))
        radius = self.align_radius_m(height)
        v = np.zeros(3)
        if self.phase == LandingPhase.ALIGN:
            self._int_h = np.zeros(2)  # the integral starts over at each alignment
            v[:2] = self._compensated(self._horizontal(rel), x)
            if self._hold_height_m is None:
                self._hold_height_m = height
            v[2] = self._hold_z(height, self._hold_height_m)
            self._aligned_s = self._aligned_s + dt if err < radius else 0.0
            if self._aligned_s >= p["align_time_s"]:
                self._enter(LandingPhase.DESCEND, t)
            return LandingOutput(LandingPhase.ALIGN, v)

        # descending: the speed shrinks with the height and with the alignment error
        v[:2] = self._compensated(self._integrated(self._horizontal(rel), rel, height, dt, True, x), x)
        if height > p["final_height_m"]:
            speed = float(_clip(p["descent_rate_1_s"] * height, p["min_descent_m_s"], p["max_descent_m_s"]))
        else:
            speed = p["final_speed_m_s"]
        if height <= p["final_height_m"] and self._final_gate(height):
            radius = p["final_align_radius_m"]  # time the touchdown: go down the last metres while aligned
        stop = p["stop_error_factor"] * radius
        v[2] = speed * max(0.0, 1.0 - max(0.0, err - radius) / max(stop - radius, 1e-6))
        if v[2] < speed and height <= p["final_height_m"]:
            self._gated_s += dt
        if height <= p["final_height_m"]:
            phase = LandingPhase.FINAL
        elif height <= p["handover_height_m"] and not x.inner_seen:
            phase = LandingPhase.HANDOVER
        else:
            phase = LandingPhase.DESCEND
        if phase != self.phase:
            self._enter(phase, t)
        if self._touched_down(height, x, dt):
            return self._touchdown(t)
        self._hold_height_m = height
        return LandingOutput(phase, v)

    def _final_gate(self, height: float) -> bool:
        """Whether the final phase waits for the tight alignment ``final_align_radius_m`` at ``height``: above
        ``final_commit_height_m`` (and the touchdown height), for at most ``final_gate_max_s`` in all."""
        p = self.p
        return (p["final_align_radius_m"] > 0.0 and height > max(p["final_commit_height_m"], p["touchdown_height_m"])
                and self._gated_s < p["final_gate_max_s"])

    def _touched_down(self, height: float, x: LandingInput, dt: float) -> bool:
        """Near the pad and the descent has stalled for ``touchdown_time_s``."""
        if height < self.p["touchdown_height_m"] and abs(x.vel_ned_m_s[2]) < 0.1:
            self._stalled_s += dt
        else:
            self._stalled_s = 0.0
        return self._stalled_s >= self.p["touchdown_time_s"]

    def _touchdown(self, t: float) -> LandingOutput:
        self.record.touchdown_t_s = t
        self._enter(LandingPhase.TOUCHDOWN, t)
        return LandingOutput(LandingPhase.TOUCHDOWN, np.zeros(3), disarm=True)

    def _fallback(self, t: float) -> LandingOutput:
        self.record.fallback = self.p["fallback"]
        self._enter(LandingPhase.HOLD if self.p["fallback"] == "hold" else LandingPhase.FINAL, t)
        if self.p["fallback"] == "land":
            return LandingOutput(self.phase, None, plain_land=True)
        return LandingOutput(self.phase, np.zeros(3))

    def reset_failure_watch(self) -> None:
        """Let a later failure (after recovery) abort the landing again."""
        self._failure_seen = False

    def failure_handled_before_start(self) -> None:
        """The failure FDI reports was handled before this landing began: no abort for it."""
        self._failure_seen = self._rotor_failed = True


def bounded(v: np.ndarray, max_h: float, max_up: float, max_down: float) -> np.ndarray:
    """A velocity setpoint within the limits a flight computer accepts (NED, m/s)."""
    out = np.array(v, dtype=float)
    n = math.hypot(out[0], out[1])
    if n > max_h:
        out[:2] *= max_h / n
    out[2] = float(_clip(float(out[2]), -max_up, max_down))
    return out
