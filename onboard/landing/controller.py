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

The flight computer's velocity error, in calm and in wind: the flight computer flies its own velocity estimate,
whose error (2-3 cm/s, correlated over about 0.26 s in the simulator) moves the vehicle over the pad faster than the
vision loop can follow (its gain is held near ``gain_h_1_s`` by the flight computer's lag: twice as much oscillates).
The vision estimate is propagated with that same velocity between observations and corrected at each one, so the
reported velocity minus the estimate's rate is the error; low-passed (``vel_error_bandwidth_rad_s``) it is added to
the setpoint below ``vel_error_height_m`` (``vel_error_gain``), which leaves the loop's characteristic as it was
(in a linear model) and takes out the error's slow part. In calm it was the largest part of the landing error.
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


def _level(mean) -> float | None:
    """The steady disturbance's magnitude (m/s^2) as numpy's hypot gives it; None without an estimate."""
    return None if mean is None else float(np.hypot(float(mean[0]), float(mean[1])))


def _floats(a) -> tuple | None:
    if a is None:
        return None
    return tuple(a.tolist()) if type(a) is np.ndarray else tuple(float(c) for c in a)


class _In:
    """A :class:`LandingInput` as the controller's step uses it: plain floats, tuples for the vectors, and the
    steady disturbance's magnitude computed once (the landing loop builds it directly at every tick)."""

    __slots__ = ("t", "rel", "age", "vel", "inner", "detected", "handled", "_rate", "gust", "level", "omega")

    def __init__(self, t, rel, age, vel, inner, detected, handled, rate, gust, level, omega=None):
        self.t, self.rel, self.age, self.vel, self.inner = t, rel, age, vel, inner
        self.detected, self.handled, self._rate, self.gust, self.level = detected, handled, rate, gust, level
        self.omega = omega

    @property
    def rate(self) -> float:
        """The body-rate magnitude, rad/s: given, or ``float(np.linalg.norm(omega))`` as numpy computes it (the same
        dot, the same square root), only where a step needs it (a recovery after an abort)."""
        if self._rate is None:
            w = np.array(self.omega, dtype=float)
            self._rate = math.sqrt(w.dot(w))
        return self._rate

    @classmethod
    def of(cls, x: LandingInput) -> "_In":
        return cls(x.t_s, _floats(x.rel_pos_ned_m), x.observation_age_s, _floats(x.vel_ned_m_s), x.inner_seen,
                   x.failure_detected, x.failure_handled, x.rate_norm_rad_s, _floats(x.gust_m_s2),
                   _level(x.mean_disturbance_m_s2))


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
        self.p = params  # (the property below keeps ``_v``, its values, with it)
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
        self._int = (0.0, 0.0)  # the integral of the horizontal error (N, E; m/s), low down
        self._rotor_failed = False  # a rotor failure in (or before) this landing: no integral (:meth:`_integrating_f`)
        self._vel_err = (0.0, 0.0)  # the flight computer's velocity error, low-passed (N, E; m/s): _learn_vel_error
        self._vel_ref: tuple | None = None  # the last step with time advancing: (rel N, E, vel N, E, learning)
        self._last_dt = 0.0
        self._t_prev: float | None = None

    @property
    def _int_h(self) -> np.ndarray:
        """The integral of the horizontal error (N, E; m/s) as an array (the state is the float pair ``_int``)."""
        return np.array(self._int, dtype=float)

    @property
    def p(self) -> ParamSet:
        """The landing parameters; replacing them takes effect from the next step."""
        return self._p

    @p.setter
    def p(self, params: ParamSet) -> None:
        self._p = params
        self._v = params.values  # read at every step: the plain mapping, without ParamSet's lookup

    # ------------------------------------------------------------------ helpers
    def _enter(self, phase: LandingPhase, t: float) -> None:
        if phase != self.phase or not self.record.phases:
            self.record.phases.append((phase.value, t))
        self.phase = phase
        self._t_phase = t

    def align_radius_m(self, height_m: float) -> float:
        p = self._v
        return p["align_radius_m"] + p["align_radius_per_height"] * max(height_m, 0.0)

    def _horizontal(self, rel: np.ndarray) -> np.ndarray:
        """Velocity toward the pad (N, E), proportional and bounded."""
        return np.array(self._horizontal_f(float(rel[0]), float(rel[1])))

    def _horizontal_f(self, r0: float, r1: float) -> tuple[float, float]:
        """:meth:`_horizontal` on floats (numpy's elementwise operations, in the same order)."""
        g = -self._v["gain_h_1_s"]
        v0, v1 = g * r0, g * r1
        n = float(np.hypot(v0, v1))  # libm's hypot, as numpy's: math.hypot rounds differently
        vmax = self._v["max_speed_h_m_s"]
        if n > vmax:
            k = vmax / n
            return v0 * k, v1 * k
        return v0, v1

    def wind_weight(self, x: LandingInput) -> float:
        """How much of the wind compensation applies (0..1): the steady disturbance over ``wind_full_accel_m_s2``."""
        return self._wind_weight_f(_level(x.mean_disturbance_m_s2))

    def _wind_weight_f(self, level: float | None) -> float:
        """:meth:`wind_weight` of the steady disturbance's magnitude ``level`` (m/s^2, None: no estimate)."""
        if level is None:
            return 0.0
        full = self._v["wind_full_accel_m_s2"]
        return 1.0 if full <= 0.0 else min(1.0, level / full)

    def _compensated(self, v_h: np.ndarray, x: LandingInput) -> np.ndarray:
        """The horizontal setpoint ``v_h`` (N, E) with the wind compensation: the velocity error the flight
        computer has not corrected yet, fed back, and the estimated gust acceleration, cancelled ahead of it."""
        return np.array(self._compensated_f(float(v_h[0]), float(v_h[1]), _In.of(x)))

    def _compensated_f(self, h0: float, h1: float, x: "_In") -> tuple[float, float]:
        """:meth:`_compensated` on floats (the same operations in the same order)."""
        k = self._wind_weight_f(x.level)
        if k <= 0.0:
            return h0, h1
        p = self._v
        c = k * p["wind_vel_feedback"]
        o0, o1 = h0 + c * (h0 - x.vel[0]), h1 + c * (h1 - x.vel[1])
        if x.gust is not None:
            g = k * p["wind_ff_gain"] / p["fc_vel_gain_1_s"]
            o0, o1 = o0 - g * x.gust[0], o1 - g * x.gust[1]
        n = float(np.hypot(o0, o1))
        vmax = p["max_speed_h_m_s"]
        if n > vmax:
            f = vmax / n
            return o0 * f, o1 * f
        return o0, o1

    def _integrated_f(self, h0: float, h1: float, r0: float, r1: float, height: float, dt: float, learn: bool,
                      x: "_In") -> tuple[float, float]:
        """The horizontal setpoint (``h0``, ``h1``: N, E; the error ``r0``, ``r1``) plus the integral of the
        horizontal error below ``integral_height_m``: the velocity by which the flight computer keeps missing its
        setpoint while a gust pushes (its own velocity integrator is slower). Weighed by the steady disturbance
        as the rest of the wind compensation (:meth:`wind_weight`) and grown only where :meth:`_integrating_f`
        allows (not in calm). ``learn``: the error was measured (else the integral is held: the dead-reckoned end).
        The integral starts from zero at each alignment (:meth:`step`)."""
        p = self._v
        if learn and self._integrating_f(x.level) and height <= p["integral_height_m"]:
            lim = p["integral_limit_m_s"]
            ki = p["integral_gain_h_1_s2"] * self._wind_weight_f(x.level)
            c = ki * dt
            i0, i1 = self._int
            self._int = (_clip(i0 - c * r0, -lim, lim), _clip(i1 - c * r1, -lim, lim))
        i0, i1 = self._int
        return (h0 + i0, h1 + i1) if (i0 or i1) else (h0, h1)

    def _integrating_f(self, level: float | None) -> bool:
        """Whether the integral of the horizontal error may grow: only in a wind, i.e. where the steady
        disturbance (``level``, m/s^2) reaches ``integral_min_accel_m_s2`` (a calm landing sees far less: its
        integral stays exactly zero), and not after a rotor failure in this landing (the failure biases the
        disturbance estimate by about as much as a 3 m/s wind, calm or not)."""
        p = self._v
        if self._rotor_failed or p["integral_gain_h_1_s2"] <= 0.0 or level is None:
            return False
        return level >= p["integral_min_accel_m_s2"]

    def _learn_vel_error(self, rel, vel, dt: float, learn: bool) -> None:
        """The flight computer's velocity error: the velocity the estimator propagates the vision estimate ``rel``
        with over the step (the mean of the flight computer's velocity ``vel`` at its two ends, as
        ``KalmanEstimator.predict`` integrates it) minus the estimate's rate (corrected at each observation),
        low-passed at ``vel_error_bandwidth_rad_s``, bounded by ``vel_error_limit_m_s``. Learned only while ``learn``
        (an observation within ``lost_timeout_s``) held at the step before too, so that the correction of the first
        observation after a loss (the drift of the dead-reckoned end) is not taken for a velocity; held otherwise.
        Steps at the same time (``dt`` 0) keep the earlier estimate as the reference, so that an observation
        applied at such a step is not lost."""
        prev = self._vel_ref
        if rel is None:
            self._vel_ref = None
            return
        if prev is not None and dt <= 0.0:
            return
        self._vel_ref = (rel[0], rel[1], vel[0], vel[1], learn)
        if prev is None or not learn or not prev[4]:
            return
        p = self._v
        bw, lim = p["vel_error_bandwidth_rad_s"], p["vel_error_limit_m_s"]
        a = dt * bw / (1.0 + dt * bw)
        n0, n1 = self._vel_err
        e0 = 0.5 * (vel[0] + prev[2]) - (rel[0] - prev[0]) / dt
        e1 = 0.5 * (vel[1] + prev[3]) - (rel[1] - prev[1]) / dt
        self._vel_err = (_clip(n0 + a * (e0 - n0), -lim, lim), _clip(n1 + a * (e1 - n1), -lim, lim))

    def _vel_error_f(self, h0: float, h1: float, height: float | None) -> tuple[float, float]:
        """The horizontal setpoint (``h0``, ``h1``: N, E) plus ``vel_error_gain`` times the flight computer's velocity
        error (:meth:`_learn_vel_error`) below ``vel_error_height_m``: the flight computer then flies the vehicle's
        velocity over the pad, not its own estimate's, at the setpoint."""
        p = self._v
        g = p["vel_error_gain"]
        if g <= 0.0 or height is None or height > p["vel_error_height_m"]:
            return h0, h1
        n0, n1 = self._vel_err
        return h0 + g * n0, h1 + g * n1

    def _tracking_f(self, r0: float, r1: float, height: float, dt: float, learn: bool, x: "_In") -> tuple[float, float]:
        """The horizontal setpoint (N, E; m/s) that closes on the pad at ``(r0, r1)`` while descending or in the final
        phase: the proportional term, its integral (grown while ``learn``), the wind compensation and the flight
        computer's velocity error, in that order."""
        h0, h1 = self._integrated_f(*self._horizontal_f(r0, r1), r0, r1, height, dt, learn, x)
        return self._vel_error_f(*self._compensated_f(h0, h1, x), height)

    def _hold_z(self, height: float, target: float) -> float:
        """Down velocity that holds ``target`` height."""
        p = self._v
        return float(_clip(-p["gain_z_1_s"] * (target - height), -p["reacquire_speed_m_s"], p["max_descent_m_s"]))

    # ------------------------------------------------------------------ the machine
    def step(self, x: LandingInput) -> LandingOutput:
        return self._step(_In.of(x))

    def _step(self, x: "_In") -> LandingOutput:
        """:meth:`step` on the input as floats (:class:`_In`); the horizontal parts as (north, east) float pairs."""
        p = self._v
        t = x.t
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

        rel = x.rel
        have = rel is not None and x.age <= p["lost_timeout_s"]
        height = None if rel is None else -rel[2]
        self._learn_vel_error(rel, x.vel, dt, have)

        # a rotor failure during the landing
        if x.detected and not self._failure_seen:
            self._failure_seen = True
            self._rotor_failed, self._int = True, (0.0, 0.0)  # no integral after a failure (:meth:`_integrating_f`)
            self.record.aborts += 1
            if height is not None and height < p["min_restart_height_m"]:
                self._straight_down = True  # no time to recover: keep going down, slowly
            else:
                self._climb_to_m = (height or 0.0) + p["abort_climb_m"]
                self._steady_s = 0.0
                self._enter(LandingPhase.ABORT, t)
        if self._straight_down:
            h0 = h1 = 0.0
            if have:
                h0, h1 = self._tracking_f(rel[0], rel[1], height, dt, True, x)
            phase = LandingPhase.FINAL
            if height is not None and self._touched_down(height, x.vel, dt):
                return self._touchdown(t)
            if self.phase != phase:
                self._enter(phase, t)
            return LandingOutput(phase, np.array((h0, h1, p["final_speed_m_s"]), dtype=float))
        if self.phase == LandingPhase.ABORT:
            h0 = h1 = vz = 0.0
            if height is not None:
                vz = self._hold_z(height, self._climb_to_m)
                if have:
                    h0, h1 = self._horizontal_f(rel[0], rel[1])
                    h0, h1 = h0 * 0.5, h1 * 0.5
            steady = x.handled and x.rate < 0.3
            self._steady_s = self._steady_s + dt if steady else 0.0
            if self._steady_s >= p["recover_time_s"]:
                self.record.restarts += 1
                self._aligned_s = 0.0
                self._enter(LandingPhase.ALIGN, t)
            return LandingOutput(LandingPhase.ABORT, np.array((h0, h1, vz), dtype=float))

        # near the pad the inner marker leaves the frame before touchdown: that is not a lost
        # target; finish on the estimate (dead-reckoned with the flight computer's velocity)
        if not have and height is not None and height < p["final_height_m"] and self.phase in (
                LandingPhase.FINAL, LandingPhase.DESCEND, LandingPhase.HANDOVER):
            h0, h1 = self._tracking_f(rel[0], rel[1], height, dt, False, x)
            if self.phase != LandingPhase.FINAL:
                self._enter(LandingPhase.FINAL, t)
            if self._touched_down(height, x.vel, dt):
                return self._touchdown(t)
            return LandingOutput(LandingPhase.FINAL, np.array((h0, h1, p["final_speed_m_s"]), dtype=float))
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
            vz = 0.0
            if self.phase == LandingPhase.REACQUIRE:
                climbed_enough = height is not None and height >= (self._climb_to_m or 0.0) - 0.05
                vz = 0.0 if climbed_enough else -p["reacquire_speed_m_s"]
                if t - self._t_phase > p["reacquire_climb_m"] / p["reacquire_speed_m_s"] + 3.0:
                    self._hold_height_m = height
                    self._enter(LandingPhase.HOLD, t)  # nothing from up there either: count another retry
            return LandingOutput(self.phase, np.array((0.0, 0.0, vz), dtype=float))
        if self.phase in (LandingPhase.HOLD, LandingPhase.REACQUIRE):
            self._aligned_s = 0.0
            self._enter(LandingPhase.ALIGN, t)
        if t - self._t_start > p["max_landing_s"]:
            return self._fallback(t)

        r0, r1 = rel[0], rel[1]
        err = float(np.hypot(r0, r1))
        radius = self.align_radius_m(height)
        if self.phase == LandingPhase.ALIGN:
            self._int = (0.0, 0.0)  # the integral starts over at each alignment
            h0, h1 = self._compensated_f(*self._horizontal_f(r0, r1), x)
            if self._hold_height_m is None:
                self._hold_height_m = height
            vz = self._hold_z(height, self._hold_height_m)
            self._aligned_s = self._aligned_s + dt if err < radius else 0.0
            if self._aligned_s >= p["align_time_s"]:
                self._enter(LandingPhase.DESCEND, t)
            return LandingOutput(LandingPhase.ALIGN, np.array((h0, h1, vz), dtype=float))

        # descending: the speed shrinks with the height and with the alignment error
        h0, h1 = self._tracking_f(r0, r1, height, dt, True, x)
        final_h = p["final_height_m"]
        if height > final_h:
            speed = float(_clip(p["descent_rate_1_s"] * height, p["min_descent_m_s"], p["max_descent_m_s"]))
        else:
            speed = p["final_speed_m_s"]
        if height <= final_h and self._final_gate(height):
            radius = p["final_align_radius_m"]  # time the touchdown: go down the last metres while aligned
        stop = p["stop_error_factor"] * radius
        vz = float(speed * max(0.0, 1.0 - max(0.0, err - radius) / max(stop - radius, 1e-6)))
        if vz < speed and height <= final_h:
            self._gated_s += dt
        if height <= final_h:
            phase = LandingPhase.FINAL
        elif height <= p["handover_height_m"] and not x.inner:
            phase = LandingPhase.HANDOVER
        else:
            phase = LandingPhase.DESCEND
        if phase != self.phase:
            self._enter(phase, t)
        if self._touched_down(height, x.vel, dt):
            return self._touchdown(t)
        self._hold_height_m = height
        return LandingOutput(phase, np.array((h0, h1, vz), dtype=float))

    def _final_gate(self, height: float) -> bool:
        """Whether the final phase waits for the tight alignment ``final_align_radius_m`` at ``height``: above
        ``final_commit_height_m`` (and the touchdown height), for at most ``final_gate_max_s`` in all."""
        p = self._v
        return (p["final_align_radius_m"] > 0.0 and height > max(p["final_commit_height_m"], p["touchdown_height_m"])
                and self._gated_s < p["final_gate_max_s"])

    def _touched_down(self, height: float, vel_ned_m_s, dt: float) -> bool:
        """Near the pad and the descent (``vel_ned_m_s``: the flight computer's velocity) has stalled for
        ``touchdown_time_s``."""
        if height < self._v["touchdown_height_m"] and abs(vel_ned_m_s[2]) < 0.1:
            self._stalled_s += dt
        else:
            self._stalled_s = 0.0
        return self._stalled_s >= self._v["touchdown_time_s"]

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


def bounded_f(v0: float, v1: float, v2: float, max_h: float, max_up: float, max_down: float) -> tuple:
    """:func:`bounded` on floats (the same operations): the bounded (north, east, down) setpoint, m/s."""
    n = math.hypot(v0, v1)
    if n > max_h:
        k = max_h / n
        v0, v1 = v0 * k, v1 * k
    return v0, v1, float(_clip(v2, -max_up, max_down))


def bounded(v: np.ndarray, max_h: float, max_up: float, max_down: float) -> np.ndarray:
    """A velocity setpoint within the limits a flight computer accepts (NED, m/s)."""
    out = np.array(v, dtype=float)
    n = math.hypot(out[0], out[1])
    if n > max_h:
        out[:2] *= max_h / n
    out[2] = float(_clip(float(out[2]), -max_up, max_down))
    return out
