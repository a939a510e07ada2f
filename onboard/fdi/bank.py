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


@kernel
def fdi_reset(st, gyro: np.ndarray, thrust_cmd: np.ndarray, tilt_cmd: np.ndarray, K) -> None:
    """Start every observer at the measured rates and the commanded thrusts and tilts (allocates nothing: a
    kernel, ``onboard.flight.jit``, that a world's compiled call may make too, ``FdiBank.feed_inputs``)."""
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
    hypotheses are copied from the nominal one after the update (so only the nominal one is
    propagated: what the others would have become is overwritten). When anchoring stops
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
    # anchored, every failure hypothesis is overwritten by the nominal one below (nothing reads it before): only
    # the nominal observer is propagated then, the same numbers for a seventh of the work
    for h in range(1 if anchor else n_hyp):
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
    """Consecutive FDI samples (oldest first): what ``k`` :class:`onboard.links.FdiSample` hold, with the gyro
    (rad/s), the thrust (N) and the tilt (rad) commands of each in a row of ``rows`` (columns 0:3, 3:3+n and
    3+n:3+2n of a C-contiguous float array; more columns may follow: the lockstep vehicle's record rows,
    ``onboard.sim.vehicle.REC_COLUMNS``), the times (s) and altitudes (m) as lists of floats, ``airborne`` one flag
    for them all (``onboard.core.FlightCore.fdi_block``, ``FlightCore.fdi_fed``)."""

    __slots__ = ("t_s", "rows", "n", "airborne", "altitude_m")

    def __init__(self, t_s: list, rows: np.ndarray, n: int, airborne: bool, altitude_m: list):
        rows = np.ascontiguousarray(rows, dtype=float)  # no copy for a record's leading rows
        if rows.ndim != 2 or rows.shape[0] != len(t_s) or rows.shape[1] < 3 + 2 * n:
            raise ValueError(f"an FDI sample block needs {len(t_s)} rows of at least {3 + 2 * n} columns, "
                             f"got shape {rows.shape}")
        self.t_s, self.rows, self.n, self.airborne, self.altitude_m = t_s, rows, n, airborne, altitude_m

    def __len__(self) -> int:
        return len(self.t_s)

    @property
    def gyro_frd_rad_s(self) -> np.ndarray:
        return self.rows[:, 0:3]

    @property
    def thrust_cmd_n(self) -> np.ndarray:
        return self.rows[:, 3:3 + self.n]

    @property
    def tilt_cmd_rad(self) -> np.ndarray:
        return self.rows[:, 3 + self.n:3 + 2 * self.n]


#: what :func:`fdi_feed_one` did with a sample: the bank stopped (or stayed stopped), started on it, or stepped on
#: it and left the nominal residual below onset (quiet) or at or above it (loud)
FEED_STOPPED, FEED_STARTED, FEED_QUIET, FEED_LOUD = 0, 1, 2, 3


@kernel
def fdi_runs(airborne: bool, altitude_m: float, min_altitude_m: float) -> bool:
    """Whether the bank runs on a sample: ``airborne`` and at or above its height ``min_altitude_m`` (m; ground
    contact is not in the model). Compiled into :func:`fdi_feed_one`; ``FdiBank`` asks the same function's Python
    (``fdi_runs.py_func``, the same comparison of the same floats) before it touches a sample's arrays."""
    return airborne and altitude_m >= min_altitude_m


#: :func:`fdi_runs` as Python (the bank's per-sample checks before any compiled call)
_runs = fdi_runs.py_func


@kernel
def fdi_feed_one(st, gyro: np.ndarray, thrust_cmd: np.ndarray, tilt_cmd: np.ndarray, airborne: bool,
                 altitude_m: float, active: bool, detected: bool, onset: float, min_altitude_m: float, K) -> int:
    """The bank's numbers for one sample, the one rule for them (``FdiBank.step`` and the
    lockstep vehicle's compiled call, ``onboard.sim.vehicle.advance_fdi_kernel``): not ``airborne`` or below
    ``min_altitude_m`` (m) the bank stops; a stopped one (not ``active``) starts on the sample (:func:`fdi_reset`);
    a running one steps on it (:func:`fdi_step`), anchored while nothing is ``detected`` and the nominal residual is
    below ``onset`` (rad/s). Returns what it did (``FEED_STOPPED`` ... ``FEED_LOUD``: loud, the step left the nominal
    residual at or above onset). The decisions are the caller's (``FdiBank._decide``)."""
    if not fdi_runs(airborne, altitude_m, min_altitude_m):
        return FEED_STOPPED
    if not active:
        fdi_reset(st, gyro, thrust_cmd, tilt_cmd, K)
        return FEED_STARTED
    fdi_step(st, gyro, thrust_cmd, tilt_cmd, not detected and st.residual[0] < onset, K)
    return FEED_LOUD if st.residual[0] >= onset else FEED_QUIET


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
        # each period's inputs are copied into these (always the same arrays, so fdi_feed_one is called through its
        # resolved overload, :func:`compiled_entry`, once the dispatcher has run it on them)
        self._in = (np.zeros(3), np.zeros(self.n), np.zeros(self.n))
        self._shape_n = (self.n,)
        self._feed_one = None  # fdi_feed_one resolved for those arrays (step)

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
        if not _runs(airborne, altitude_m, self._min_altitude_m):  # fdi_feed_one's first answer, without the call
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
        d = self.decision
        # the numbers (start or step, anchored or not: fdi_feed_one's one rule; it runs, as asked above), then the
        # decision on a step
        feed = self._feed_one
        if own and feed is not None:
            did = feed(self.st, gyro, thrust, tilt, True, float(altitude_m), self.active, d.detected_t_s is not None,
                       self._onset, self._min_altitude_m, self.K)
        else:
            args = (self.st, gyro, thrust, tilt, True, float(altitude_m), self.active, d.detected_t_s is not None,
                    self._onset, self._min_altitude_m, self.K)
            did = fdi_feed_one(*args)
            if own:
                self._feed_one = compiled_entry(fdi_feed_one, args)
        self.active = did != FEED_STOPPED
        if did < FEED_QUIET:
            return d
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

    def _quiet_detects(self) -> bool:
        """Whether :meth:`step` would detect on a quiet sample too: with ``detect_persistence_s`` at 0 (or within
        rounding of it) a sample that resets the time above the threshold to 0 still meets the persistence, so
        every decided sample detects and none may be fed without its decision."""
        return 0.0 >= self._detect_persistence_s - 1e-9

    def feed_ready(self) -> bool:
        """Whether a world may feed this bank the samples it makes in its own compiled call, as it makes them
        (:meth:`feed_inputs`, then :meth:`fed`): nothing detected, so that every sample but a loud one changes
        nothing but the observers (and whether the bank runs), and the world stops after a loud one; and a quiet
        sample unable to detect (:meth:`_quiet_detects`)."""
        return self.decision.detected_t_s is None and not self._quiet_detects()

    def feed_inputs(self) -> tuple:
        """What a world's compiled call needs to do with each sample what :meth:`step` does while
        :meth:`feed_ready` holds (``onboard.sim.vehicle.advance_fdi_kernel``): ``(state, active, onset (rad/s),
        min_altitude_m (m), constants)``. Per sample, :func:`fdi_feed_one` as :meth:`step` calls it (nothing
        detected), and after a loud one the world stops. It hands :meth:`fed` the outcome."""
        return self.st, self.active, self._onset, self._min_altitude_m, self.K

    def fed(self, taken: int, active: bool, t_s: float) -> bool:
        """A world's compiled call has done with its samples what :meth:`step` does (:meth:`feed_inputs`), the last
        at ``t_s``, stepping the observers on ``taken`` of them, and left the bank running or not (``active``).
        Returns whether the last was loud, its decision not yet made (:meth:`decide_stepped`)."""
        self.active = active
        if not taken:
            self.t_s = t_s
            return False
        return self.quiet_stepped(taken, t_s)

    def quiet_stepped(self, taken: int, t_s: float) -> bool:
        """The bank's own part after ``taken`` (>= 1) samples were fed (:meth:`fed`), the last at ``t_s``: what
        :meth:`step` decided on each quiet one ("no candidate, nothing above the threshold"). Returns whether the
        last left the residual at or above onset (loud), its decision not yet made (:meth:`decide_stepped`)."""
        loud = self.st.residual.item(0) >= self._onset
        if taken > 1 or not loud:  # what step decided on each quiet one
            self._candidate, self._candidate_s = None, 0.0
            self._above_s = 0.0
        self.t_s = t_s
        return loud

    def decide_stepped(self) -> FdiDecision:
        """The decision on the last sample a world fed (:meth:`fed`) when it was loud."""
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
