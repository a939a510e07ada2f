"""Fault detection and identification: a bank of observers (after Vey & Lunze 2016, the paper's Fig. 2).

Hypothesis 0 is the nominal vehicle, hypothesis ``k`` (1..n) the vehicle with rotor
``k`` producing no thrust; n is the airframe file's number of rotors (6 on the hexarotor; any layout
of :func:`onboard.flight.airframe.load_multirotor` when the bank replays a flight log). Every observer is fed the same motor and servo commands
and the same gyro samples. Each predicts the body's angular acceleration from a
model of the rotors (first-order motor lag, rate-limited servos, the geometry of
the airframe file) and of the rigid body, integrates it, and is pulled toward the
gyro with a fixed gain. Its innovation ``gyro - predicted rate`` is small when its
hypothesis explains the vehicle; the residual is the low-pass-filtered norm of the
innovation (rad/s).

Decision (``FdiBank.step``):

- *detection*: the nominal residual stays above its threshold for
  ``detect_persistence_s``. The threshold is ``detect_threshold_rad_s`` plus an
  adaptive part: what a relative model error of ``model_uncertainty`` would put into
  the innovation at the angular acceleration the nominal model predicts. Hard
  manoeuvres raise it; a failure at hover, where the commands ask for little, does not;
- *identification*: after detection, the failure hypothesis whose residual is below
  ``identify_ratio`` times every other failure hypothesis's, and below the nominal
  one, for ``identify_persistence_s``. A partial loss of thrust that the nominal
  model explains better than a total loss stays "detected, not identified" rather
  than being blamed on a rotor;
- while the nominal residual is below ``onset_fraction`` of its threshold, the
  failure observers are re-anchored on the nominal one, so that when a rotor fails
  the right hypothesis starts from the right state and its modelled thrust decays
  from that moment, as the real motor's does.

Rotor model: from the airframe's geometry (arm, azimuths, spins, ``yaw_moment_coeff_m``, inertia),
or, when the file has a ``fitted`` section (``ftground airframe fit``), each rotor's fitted effect
on the angular acceleration plus a constant bias; the gyroscopic term uses the file's inertia either way.

The bank runs only while airborne above ``min_altitude_m`` (ground contact is not
in the model). Rotor numbers are 1-based at the interface (CONVENTIONS.md).
The numeric core is compiled with numba; the decisions are plain Python.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numba
import numpy as np
from numba import njit

from onboard.flight.airframe import fitted_model
from onboard.flight.geometry import N_ROTORS, rotor_axes_cached, rotor_wrench6
from onboard.flight.jit import kernel
from onboard.msgs import FdiStatus
from onboard.params import ParamError, ParamSet

#: hypotheses of the hexarotor's bank (nominal and one per rotor); other layouts have n + 1
N_HYP = N_ROTORS + 1

FdiConstants = namedtuple(
    "FdiConstants",
    "dt_s gain motor_alpha servo_step_rad servo_max_rad max_thrust_n inertia_kg_m2 rotor_pos_frd_m "
    "azimuth_rad spin yaw_moment_coeff_m resid_alpha backdate_steps model_uncertainty "
    "use_effect effect_rad_s2_n effect_offset_rad_s2",
)
FdiConstants.__doc__ = """Model and filter constants of the observer bank, SI units.

With ``use_effect`` the rotors act through the fitted ``effect_rad_s2_n`` (n, 3: rad/s^2 per N of
thrust) plus ``effect_offset_rad_s2`` (3,) instead of the geometry (``ftground airframe fit``).
"""

FdiState = namedtuple(
    "FdiState",
    "omega_hat thrust_hat tilt_hat last_thrust_cmd last_tilt_cmd residual "
    "hist_omega hist_thrust hist_tilt hist_gyro hist_cmd hist_resid hist_count model_doubt work",
)
FdiState.__doc__ = """Mutable arrays of the bank: per hypothesis (rows 0..6) the rate and thrust estimates.

``omega_hat`` (n + 1, 3) rad/s, ``thrust_hat`` (n + 1, n) N, ``tilt_hat`` (n,) rad (n rotors: 6 on the
hexarotor), the commands of the previous step, the residuals (n + 1,) rad/s, and a short history of the nominal
observer and its inputs (``hist_*``, ring buffers of ``backdate_steps + 1`` periods;
``hist_count`` is a 1-array counting periods) so that the failure hypotheses can be
restarted a little in the past when the nominal residual starts to rise; ``model_doubt``
(1-array, rad/s) is the part of the nominal residual that a relative model error of
``model_uncertainty`` would explain at the current manoeuvre, added to the threshold. ``work`` is the kernel's
scratch (6n): the rotor axes cached with the tilts they are for (5n, ``rotor_axes_cached``) and the mid-period
thrusts of one observer (n); it holds nothing that a fresh one would compute differently.
"""


def compiled_entry(kernel, args: tuple):
    """The compiled ``kernel`` for the numba types of ``args``, to be called with arguments of those same types.

    Calling a numba dispatcher types every argument on every call; for named tuples of many arrays (the bank's
    state and constants, the simulated vehicle's) that costs about as much as the kernel's own work for one
    4 ms period (about 1 us per field: the dispatcher's fingerprint of a named tuple spells out every field).
    A caller whose arguments keep their types for its whole life (the same named tuples of the same arrays,
    arrays of one dtype, layout and writability, Python ints and bools) resolves the compiled function once
    (``Dispatcher.get_overload``) and calls it directly: the same machine code, without the typing. Call it
    after ``kernel`` has run once with ``args`` (so that it is compiled for them).
    """
    try:
        return kernel.get_overload(tuple(numba.typeof(a) for a in args))
    except (AttributeError, KeyError):  # another numba that keys its overloads otherwise: the dispatcher still works
        return kernel


def fdi_constants(airframe: ParamSet, fdi: ParamSet, rate_hz: float | None = None) -> FdiConstants:
    """The bank's constants; ``rate_hz`` (Hz) replaces ``fdi_rate_hz`` (a flight log's own rate)."""
    dt = 1.0 / (rate_hz if rate_hz is not None else fdi["fdi_rate_hz"])
    az = np.radians(np.array(airframe["rotor_azimuth_deg"]))
    n = len(az)
    d = airframe["arm_length_m"]
    pos = np.stack([d * np.cos(az), d * np.sin(az), np.full(n, -airframe["rotor_height_m"])], axis=1)
    tau_r = fdi["residual_time_constant_s"]
    fit = fitted_model(airframe)
    if fit is None:
        effect, offset = np.zeros((n, 3)), np.zeros(3)
    else:  # per N of thrust; the bias holds at the hover thrust
        effect = np.ascontiguousarray(fit.rate_effect_rad_s2 / airframe["max_thrust_n"])
        offset = fit.rate_bias_rad_s2 - fit.hover_thrust * fit.rate_effect_rad_s2.sum(axis=0)
    return FdiConstants(
        dt_s=dt,
        gain=1.0 - math.exp(-fdi["observer_gain_1_s"] * dt),
        motor_alpha=1.0 - math.exp(-dt / airframe["motor_time_constant_s"]),
        servo_step_rad=math.radians(airframe["tilt_servo_rate_deg_s"]) * dt,
        servo_max_rad=math.radians(airframe["tilt_servo_max_deg"]),
        max_thrust_n=airframe["max_thrust_n"],
        inertia_kg_m2=np.array(airframe["inertia_kg_m2"], dtype=float),
        rotor_pos_frd_m=np.ascontiguousarray(pos),
        azimuth_rad=az,
        spin=np.array(airframe["rotor_spin"], dtype=float),
        yaw_moment_coeff_m=airframe["yaw_moment_coeff_m"],
        resid_alpha=1.0 if tau_r == 0.0 else dt / (dt + tau_r),
        backdate_steps=int(round(fdi["onset_backdate_s"] / dt)),
        model_uncertainty=fdi["model_uncertainty"],
        use_effect=fit is not None,
        effect_rad_s2_n=effect,
        effect_offset_rad_s2=np.ascontiguousarray(offset, dtype=float),
    )


def new_fdi_state(K: FdiConstants) -> FdiState:
    n = K.backdate_steps + 1
    r = len(K.azimuth_rad)
    h = r + 1
    return FdiState(np.zeros((h, 3)), np.zeros((h, r)), np.zeros(r), np.zeros(r),
                    np.zeros(r), np.zeros(h), np.zeros((n, 3)), np.zeros((n, r)),
                    np.zeros((n, r)), np.zeros((n, 3)), np.zeros((n, r)), np.zeros(n),
                    np.zeros(1, dtype=np.int64), np.zeros(1), np.full(6 * r, np.nan))


@njit(cache=True)
def fdi_reset(st, gyro: np.ndarray, thrust_cmd: np.ndarray, tilt_cmd: np.ndarray, K) -> None:
    """Start every observer at the measured rates and the commanded thrusts and tilts."""
    for h in range(st.omega_hat.shape[0]):
        for i in range(3):
            st.omega_hat[h, i] = gyro[i]
        for i in range(thrust_cmd.shape[0]):
            st.thrust_hat[h, i] = min(max(thrust_cmd[i], 0.0), K.max_thrust_n)
        st.residual[h] = 0.0
    st.model_doubt[0] = 0.0
    for i in range(tilt_cmd.shape[0]):
        st.tilt_hat[i] = min(max(tilt_cmd[i], -K.servo_max_rad), K.servo_max_rad)
        st.last_thrust_cmd[i] = thrust_cmd[i]
        st.last_tilt_cmd[i] = tilt_cmd[i]
    st.hist_count[0] = 0


@kernel
def _propagate(omega: np.ndarray, thrust: np.ndarray, failed: int, work: np.ndarray, g0: float, g1: float,
               g2: float, cmd: np.ndarray, K) -> tuple:
    """One period of one observer (``failed``: rotor index that gives nothing, -1 for none), the rotor axes
    read from ``work`` (``rotor_axes_cached`` at 0), the gyro sample ``g0, g1, g2``.

    Updates ``omega`` (3) and ``thrust`` (n) in place; returns the innovation norm (rad/s)
    and the norm of the predicted angular acceleration (rad/s^2).
    """
    J = K.inertia_kg_m2
    n = thrust.shape[0]
    f_mid = work[5 * n:6 * n]
    for i in range(n):
        target = 0.0 if i == failed else min(max(cmd[i], 0.0), K.max_thrust_n)
        before = thrust[i]
        thrust[i] += (target - before) * K.motor_alpha
        f_mid[i] = 0.5 * (before + thrust[i])
    wx, wy, wz = g0, g1, g2
    if K.use_effect:
        E = K.effect_rad_s2_n
        s0 = K.effect_offset_rad_s2[0]
        s1 = K.effect_offset_rad_s2[1]
        s2 = K.effect_offset_rad_s2[2]
        for i in range(n):
            s0 += E[i, 0] * f_mid[i]
        for i in range(n):
            s1 += E[i, 1] * f_mid[i]
        for i in range(n):
            s2 += E[i, 2] * f_mid[i]
        # as a torque, so that the gyroscopic term below is the same for both models
        t0, t1, t2 = s0 * J[0], s1 * J[1], s2 * J[2]
    else:
        _, _, _, t0, t1, t2 = rotor_wrench6(f_mid, work, 2 * n, K.rotor_pos_frd_m, K.spin, K.yaw_moment_coeff_m)
    t0 -= wy * J[2] * wz - wz * J[1] * wy
    t1 -= wz * J[0] * wx - wx * J[2] * wz
    t2 -= wx * J[1] * wy - wy * J[0] * wx
    norm2 = 0.0
    acc2 = 0.0
    for a, (ta, ga) in enumerate(((t0, g0), (t1, g1), (t2, g2))):
        acc = ta / J[a]
        predicted = omega[a] + K.dt_s * acc
        innovation = ga - predicted
        omega[a] = predicted + K.gain * innovation
        norm2 += innovation * innovation
        acc2 += acc * acc
    return math.sqrt(norm2), math.sqrt(acc2)


@kernel
def fdi_step(st, gyro: np.ndarray, thrust_cmd: np.ndarray, tilt_cmd: np.ndarray, anchor: bool, K) -> None:
    """Advance every observer one FDI period to the new gyro sample; update the residuals.

    The commands of the previous call acted over the period just ended; ``thrust_cmd``
    and ``tilt_cmd`` are stored for the next one. With ``anchor`` the failure
    hypotheses are copied from the nominal one after the update. When anchoring stops
    (the nominal residual has started to rise), the failure hypotheses are restarted
    from the nominal observer ``backdate_steps`` periods ago and replayed to now, so
    that each assumes its rotor stopped shortly before the rise was seen.
    Allocates nothing (``onboard.flight.jit.kernel``); the rotor axes are kept in ``st.work``.
    """
    n = st.tilt_hat.shape[0]
    for i in range(n):
        goal = min(max(st.last_tilt_cmd[i], -K.servo_max_rad), K.servo_max_rad)
        step = min(max(goal - st.tilt_hat[i], -K.servo_step_rad), K.servo_step_rad)
        st.tilt_hat[i] += step
    work = st.work
    rotor_axes_cached(K.azimuth_rad, st.tilt_hat, work, 0)
    n_hyp = st.omega_hat.shape[0]
    was_anchored = st.residual[1] == st.residual[0]
    g0, g1, g2 = gyro[0], gyro[1], gyro[2]
    for h in range(n_hyp):
        r, acc = _propagate(st.omega_hat[h], st.thrust_hat[h], h - 1, work, g0, g1, g2, st.last_thrust_cmd, K)
        st.residual[h] += K.resid_alpha * (r - st.residual[h])
        if h == 0:
            # what a relative model error would put into the innovation at this angular acceleration
            st.model_doubt[0] += K.resid_alpha * (K.model_uncertainty * acc * K.dt_s / K.gain - st.model_doubt[0])
    # history of the nominal observer and of the inputs of this period
    n_hist = st.hist_omega.shape[0]
    slot = st.hist_count[0] % n_hist
    for a in range(3):
        st.hist_omega[slot, a] = st.omega_hat[0, a]
        st.hist_gyro[slot, a] = gyro[a]
    for i in range(n):
        st.hist_thrust[slot, i] = st.thrust_hat[0, i]
        st.hist_tilt[slot, i] = st.tilt_hat[i]
        st.hist_cmd[slot, i] = st.last_thrust_cmd[i]
    st.hist_resid[slot] = st.residual[0]
    st.hist_count[0] += 1
    if anchor:
        for h in range(1, n_hyp):
            for a in range(3):
                st.omega_hat[h, a] = st.omega_hat[0, a]
            for i in range(n):
                st.thrust_hat[h, i] = st.thrust_hat[0, i]
            st.residual[h] = st.residual[0]
    elif was_anchored and st.hist_count[0] >= n_hist and n_hist > 1:
        start = st.hist_count[0] % n_hist  # the oldest period kept
        for h in range(1, n_hyp):
            for a in range(3):
                st.omega_hat[h, a] = st.hist_omega[start, a]
            for i in range(n):
                st.thrust_hat[h, i] = st.hist_thrust[start, i]
            res = st.hist_resid[start]
            for k in range(1, n_hist):
                j = (start + k) % n_hist
                rotor_axes_cached(K.azimuth_rad, st.hist_tilt[j], work, 0)
                gj = st.hist_gyro[j]
                r, _ = _propagate(st.omega_hat[h], st.thrust_hat[h], h - 1, work, gj[0], gj[1], gj[2],
                                  st.hist_cmd[j], K)
                res += K.resid_alpha * (r - res)
            st.residual[h] = res
    for i in range(thrust_cmd.shape[0]):
        st.last_thrust_cmd[i] = thrust_cmd[i]
        st.last_tilt_cmd[i] = tilt_cmd[i]


class FdiSampleBlock:
    """Consecutive FDI samples as columns (oldest first): what ``k`` :class:`onboard.links.FdiSample` hold, with
    the gyro (k, 3) rad/s and the thrust (k, n) N and tilt (k, n) rad commands as rows of arrays, the times (s) and
    altitudes (m) as lists of floats, ``airborne`` one flag for them all (``onboard.core.FlightCore.fdi_block``)."""

    __slots__ = ("t_s", "gyro_frd_rad_s", "thrust_cmd_n", "tilt_cmd_rad", "airborne", "altitude_m")

    def __init__(self, t_s: list, gyro_frd_rad_s: np.ndarray, thrust_cmd_n: np.ndarray, tilt_cmd_rad: np.ndarray,
                 airborne: bool, altitude_m: list):
        self.t_s, self.gyro_frd_rad_s, self.thrust_cmd_n = t_s, gyro_frd_rad_s, thrust_cmd_n
        self.tilt_cmd_rad, self.airborne, self.altitude_m = tilt_cmd_rad, airborne, altitude_m

    def __len__(self) -> int:
        return len(self.t_s)


@kernel
def fdi_steps_quiet(st, gyro: np.ndarray, thrust_cmd: np.ndarray, tilt_cmd: np.ndarray, m: int, onset: float,
                    K) -> int:
    """:func:`fdi_step` on the first ``m`` samples in the rows of ``gyro``, ``thrust_cmd`` and ``tilt_cmd`` while
    nothing is detected, each anchored as ``FdiBank.step`` anchors it (the nominal residual below ``onset``,
    rad/s); stops after the first that leaves the nominal residual at or above ``onset``. Returns the samples
    stepped."""
    for j in range(m):
        fdi_step(st, gyro[j], thrust_cmd[j], tilt_cmd[j], st.residual[0] < onset, K)
        if st.residual[0] >= onset:
            return j + 1
    return m


@dataclass
class FdiDecision:
    """What the bank has concluded so far (times in s on the vehicle clock, rotors 1..n)."""

    detected_t_s: float | None = None
    identified_rotor: int | None = None
    identified_t_s: float | None = None
    handled_rotor: int | None = None
    handled_t_s: float | None = None
    withdrawn: int = 0  # detections withdrawn because nothing was identified and the residual settled


class FdiBank:
    """The observer bank and its decision logic; feed it one telemetry sample per FDI period."""

    def __init__(self, airframe: ParamSet, fdi: ParamSet, rate_hz: float | None = None):
        """``rate_hz`` (Hz): run at this rate instead of ``fdi_rate_hz`` (a flight log's rate, ``ftground fdi replay``)."""
        self.params = fdi
        self.K = fdi_constants(airframe, fdi, rate_hz)
        self.st = new_fdi_state(self.K)
        self.n = len(self.K.azimuth_rad)
        self.rate_hz = rate_hz if rate_hz is not None else fdi["fdi_rate_hz"]
        self._threshold = fdi["detect_threshold_rad_s"]
        self._onset = fdi["onset_fraction"] * self._threshold
        # the decision's parameters, read once (the per-period path reads no ParamSet)
        self._min_altitude_m = fdi["min_altitude_m"]
        self._identify_ratio = fdi["identify_ratio"]
        self._detect_persistence_s = fdi["detect_persistence_s"]
        self._identify_persistence_s = fdi["identify_persistence_s"]
        self._release_s = fdi["release_s"]
        self._dt_s = self.K.dt_s
        self.active = False
        self.decision = FdiDecision()
        self._above_s = 0.0
        self._quiet_s = 0.0
        self._candidate: int | None = None
        self._candidate_s = 0.0
        self.t_s = 0.0
        # each period's inputs are copied into these (always the same arrays, so fdi_step is called through its
        # resolved overload, :func:`compiled_entry`, once the dispatcher has run it on them)
        self._in = (np.zeros(3), np.zeros(self.n), np.zeros(self.n))
        self._shape_n = (self.n,)
        self._fdi_step = None

    @classmethod
    def check_rates(cls, fdi: ParamSet, physics_hz: int, runner_hz: int, control_hz: int) -> None:
        """The bank runs on whole control periods: its rate divides the control rate, the runner's divides it."""
        rate = fdi["fdi_rate_hz"]
        if physics_hz % rate or control_hz % rate or rate % runner_hz:
            raise ParamError(f"{fdi.path}: fdi_rate_hz = {rate} Hz must divide control_rate_hz = {control_hz} Hz "
                             f"(and so physics_rate_hz = {physics_hz} Hz) and be a multiple of runner_rate_hz = "
                             f"{runner_hz} Hz")

    @property
    def residuals(self) -> np.ndarray:
        return self.st.residual

    @property
    def threshold_rad_s(self) -> float:
        """Detection threshold now: the fixed one plus what model error would explain (adaptive)."""
        return self._threshold + self.st.model_doubt.item(0)

    def step(self, t_s: float, gyro_frd_rad_s: np.ndarray, thrust_cmd_n: np.ndarray, tilt_cmd_rad: np.ndarray,
             airborne: bool, altitude_m: float) -> FdiDecision:
        """One FDI period: update the observers with the newest gyro sample and commands, then decide."""
        self.t_s = t_s
        run = airborne and altitude_m >= self._min_altitude_m
        if not run:
            self.active = False
            return self.decision
        g_in, f_in, a_in = self._in
        nd = np.ndarray
        if (type(gyro_frd_rad_s) is nd and type(thrust_cmd_n) is nd and type(tilt_cmd_rad) is nd
                and gyro_frd_rad_s.shape == (3,) and thrust_cmd_n.shape == tilt_cmd_rad.shape == self._shape_n):
            g_in[:] = gyro_frd_rad_s  # the same values as np.ascontiguousarray(..., dtype=float) gives
            f_in[:] = thrust_cmd_n
            a_in[:] = tilt_cmd_rad
            gyro, thrust, tilt, own = g_in, f_in, a_in, True
        else:  # lists, tuples, other shapes: as given, through the dispatcher
            gyro = np.ascontiguousarray(gyro_frd_rad_s, dtype=float)
            thrust = np.ascontiguousarray(thrust_cmd_n, dtype=float)
            tilt = np.ascontiguousarray(tilt_cmd_rad, dtype=float)
            own = False
        if not self.active:
            fdi_reset(self.st, gyro, thrust, tilt, self.K)
            self.active = True
            return self.decision
        d = self.decision
        st = self.st
        anchor = d.detected_t_s is None and st.residual.item(0) < self._onset
        if own and self._fdi_step is not None:
            self._fdi_step(st, gyro, thrust, tilt, anchor, self.K)
        else:
            args = (st, gyro, thrust, tilt, anchor, self.K)
            fdi_step(*args)
            if own:
                self._fdi_step = compiled_entry(fdi_step, args)
        return self._decide(t_s)

    def _decide(self, t_s: float) -> FdiDecision:
        """The decision of :meth:`step` on the residuals of the sample at ``t_s`` just stepped."""
        d = self.decision
        st = self.st
        if d.identified_rotor is not None:
            return d  # decided: the residuals keep coming for the plots, nothing else changes
        dt = self._dt_s
        r0 = st.residual.item(0)
        # which failure hypothesis explains the vehicle? Followed from the onset, so that a clear
        # answer is ready when the detection's persistence is over
        if r0 >= self._onset or d.detected_t_s is not None:
            r = st.residual
            fail = r[1:]
            order = np.argsort(fail)
            best, second = int(order[0]), float(fail[order[1]])
            if fail[best] < self._identify_ratio * second and fail[best] < r[0]:
                if self._candidate == best + 1:
                    self._candidate_s += dt
                else:
                    self._candidate, self._candidate_s = best + 1, 0.0
            else:
                self._candidate, self._candidate_s = None, 0.0
        else:
            self._candidate, self._candidate_s = None, 0.0
        if d.detected_t_s is None:
            self._above_s = self._above_s + dt if r0 > self.threshold_rad_s else 0.0
            if self._above_s >= self._detect_persistence_s - 1e-9:
                d.detected_t_s = t_s
                self._quiet_s = 0.0
        if d.detected_t_s is None:
            return d
        if self._candidate is not None and self._candidate_s >= self._identify_persistence_s - 1e-9:
            d.identified_rotor, d.identified_t_s = self._candidate, t_s
            return d
        self._quiet_s = self._quiet_s + dt if r0 < self._onset else 0.0
        if self._quiet_s >= self._release_s:
            d.detected_t_s = None
            d.withdrawn += 1
            self._above_s = 0.0
        return d

    def step_quiet(self, block: "FdiSampleBlock") -> tuple[int, bool]:
        """Feed the leading samples of ``block`` in one compiled call while they change nothing but the observers:
        the bank running, nothing detected, and the nominal residual below onset after each (what :meth:`step`
        would then decide is only "no candidate, nothing above the threshold", as the onset is below the
        threshold). Returns ``(taken, loud)``: how many samples were stepped, and whether the last of them left the
        residual at or above onset, its decision not yet made: the caller then makes it with
        :meth:`decide_stepped` and feeds the rest to :meth:`step`. The same numbers as :meth:`step` on each."""
        d = self.decision
        if not self.active or d.detected_t_s is not None or not block.airborne:
            return 0, False
        m = 0
        lowest = self._min_altitude_m
        for alt in block.altitude_m:
            if not alt >= lowest:
                break
            m += 1
        if m == 0:
            return 0, False
        args = (self.st, block.gyro_frd_rad_s, block.thrust_cmd_n, block.tilt_cmd_rad, m, self._onset, self.K)
        # through numba's dispatcher, every call: a block's columns are strided views of the vehicle's record, or
        # contiguous ones when it holds a single row, and an overload resolved for one layout misreads the other
        taken = fdi_steps_quiet(*args)
        loud = self.st.residual.item(0) >= self._onset
        if taken > 1 or not loud:  # what step decided on each quiet one
            self._candidate, self._candidate_s = None, 0.0
            self._above_s = 0.0
        self.t_s = block.t_s[taken - 1]
        return taken, loud

    def decide_stepped(self) -> FdiDecision:
        """The decision on the last sample :meth:`step_quiet` stepped when it reported it loud."""
        return self._decide(self.t_s)

    def samples_before_decision(self, limit: int) -> int:
        """How many samples (1 to ``limit``) the bank can be fed from now on with none but the last of them able to
        identify a rotor: a caller may make that many before it feeds any (the identification, which switches the
        allocation, can only act after them). Detection precedes identification and needs the nominal residual
        above its threshold for ``detect_persistence_s``, counted as :meth:`step` counts it; once detected, one."""
        d = self.decision
        if d.identified_rotor is not None:
            return limit
        if d.detected_t_s is not None:
            return 1
        above, dt, needed = self._above_s, self._dt_s, self._detect_persistence_s - 1e-9
        for j in range(1, limit):
            above = above + dt  # the most :meth:`step` can count after j more samples
            if above >= needed:
                return j
        return limit

    def mark_handled(self, rotor: int, t_s: float) -> None:
        """The allocation has switched to the failure state of ``rotor``."""
        self.decision.handled_rotor, self.decision.handled_t_s = rotor, t_s

    def status(self) -> FdiStatus:
        d = self.decision
        # identification is relative (identify_ratio), so the failure hypotheses carry no threshold: 0
        return FdiStatus(self.t_s, d.detected_t_s is not None, d.identified_rotor, d.handled_rotor,
                         tuple(self.st.residual.tolist()), (self.threshold_rad_s,) + (0.0,) * self.n)
