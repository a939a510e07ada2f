"""The simulated vehicle: world physics, sensors and the flight-computer model in one lockstep kernel.

The flight computer's algorithms (``onboard.flight.control``) run at
``control_rate_hz`` inside the same compiled loop as the physics, fed by the
simulated sensors (gyro and accelerometer with noise and a per-flight bias, an
aiding attitude, GNSS-like fixes), exactly as they would be fed on the vehicle.
:class:`SimVehicle` adds the flight computer's mode logic (take-off, position
hold, velocity setpoints, plain landing with a land detector) in Python at the
runner rate, and exposes truth and estimate as ``onboard.msgs`` messages.
"""

from __future__ import annotations

import math

from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from onboard.fdi.bank import FEED_LOUD, FEED_QUIET, FEED_STOPPED, compiled_entry, fdi_feed_one
from onboard.flight import control as fc
from onboard.flight.jit import kernel, nan_scratch
from onboard.flight.geometry import FailureState, RotorGeometry, rotor_index
from onboard.flight.rotations import quat_from_rotvec4, quat_mul4, tilt_angle_rad
from onboard.msgs import (AllocationStatus, FlightMode, ImuSample, MotorCommands, MotorThrusts,
                          VehicleState)
from onboard.params import ParamError, ParamSet
from onboard.sim import dynamics as dyn

SensorConstants = namedtuple("SensorConstants", "gyro_noise accel_noise att_noise gnss_noise gyro_bias accel_bias")
SensorConstants.__doc__ = "Noise standard deviations (per sample) and this flight's sensor biases, SI units."

_NOISE_COLS = 12  # gyro 3, accel 3, aiding attitude 3, GNSS 3
_NOISE_BLOCK = 1000  # rows of sensor noise drawn at a time (4 s of control ticks at 250 Hz)


@njit(cache=True)
def advance_kernel(ws, C, fs, sp, alloc, K, S, wind, noise, n_steps, ctrl_div, gnss_div, step0, imu_out):
    """Run ``n_steps`` physics steps from global step ``step0``; the FC runs every ``ctrl_div`` steps.

    ``noise`` holds one row of standard normals per control tick of the block.
    ``imu_out`` receives the last gyro (0:3) and accelerometer (3:6) samples.
    """
    advance_kernel_work(ws, C, fs, sp, alloc, K, S, wind, noise, n_steps, ctrl_div, gnss_div, step0, imu_out,
                        new_work(ws.tilt_rad.shape[0]), 0, np.empty((0, 1)), -np.inf)


@njit(cache=True)
def work_size(n_rotors: int) -> int:
    """Length of the scratch array of :func:`advance_kernel_work` for ``n_rotors`` rotors: the physics' part,
    then the flight computer's."""
    return dyn.physics_work_size(n_rotors) + fc.control_work_size(n_rotors)


@njit(cache=True)
def new_work(n_rotors: int) -> np.ndarray:
    """A fresh scratch array for :func:`advance_kernel_work` (its caches empty)."""
    return nan_scratch(work_size(n_rotors))


def record_width(n_rotors: int) -> int:
    """Columns of a row of :func:`advance_kernel_work`'s record (see :data:`REC_COLUMNS`) for ``n_rotors`` rotors."""
    return 5 + 2 * n_rotors + 13


#: a record row, in order: the newest gyro sample (3, rad/s FRD), the FC's thrust (n, N) and tilt (n, rad)
#: commands, its estimated down position (m), the truth's rigid-body state (13: position, velocity, quaternion,
#: body rates) and the ground contacts after take-off so far (the count ``contact[C_TOUCHDOWNS]``)
REC_COLUMNS = "gyro(3) thrust_cmd(n) tilt_cmd(n) pos_est_down rb(13) touchdowns"


@kernel
def advance_kernel_work(ws, C, fs, sp, alloc, K, S, wind, noise, n_steps, ctrl_div, gnss_div, step0, imu_out, work,
                        rec_every, rec, stop_below_m):
    """:func:`advance_kernel` with its scratch in ``work`` (:func:`new_work`; kept from call to call by a vehicle,
    so that nothing is allocated per step and the caches in it carry over; the numbers are the same).

    With ``rec_every`` > 0, after every ``rec_every`` physics steps a row of ``rec`` (:data:`REC_COLUMNS`,
    :func:`record_width`) receives what a caller would have read after advancing that far alone; only stores,
    so the numbers are the same with or without a record. After a row that finds the vehicle descending
    (``rb[5] > 0``) at or below ``stop_below_m`` (m above the take-off point, ``-rb[2]``) it stops there (what a
    caller that checks a fault's trigger altitude between sub-steps would have seen). Returns the physics steps
    done."""
    n_phys = dyn.physics_work_size(ws.tilt_rad.shape[0])
    phys_work = work[:n_phys]
    ctrl_work = work[n_phys:]
    g0 = g1 = g2 = a0 = a1 = a2 = 0.0
    for k in range(n_steps):
        step = step0 + k
        if step % ctrl_div == 0:
            row = noise[k // ctrl_div]
            rb = ws.rb
            sf0, sf1, sf2 = dyn.specific_force3(rb, ws.thrust_n, ws.tilt_rad, wind, C, phys_work)
            g0 = rb[10] + S.gyro_bias[0] + S.gyro_noise * row[0]
            g1 = rb[11] + S.gyro_bias[1] + S.gyro_noise * row[1]
            g2 = rb[12] + S.gyro_bias[2] + S.gyro_noise * row[2]
            a0 = sf0 + S.accel_bias[0] + S.accel_noise * row[3]
            a1 = sf1 + S.accel_bias[1] + S.accel_noise * row[4]
            a2 = sf2 + S.accel_bias[2] + S.accel_noise * row[5]
            r0, r1, r2, r3 = quat_from_rotvec4(S.att_noise * row[6], S.att_noise * row[7], S.att_noise * row[8])
            qa0, qa1, qa2, qa3 = quat_mul4(rb[6], rb[7], rb[8], rb[9], r0, r1, r2, r3)
            fc.estimator_predict4(fs, g0, g1, g2, a0, a1, a2, qa0, qa1, qa2, qa3, K)
            if step % gnss_div == 0:
                fc.estimator_gnss3(fs, rb[0] + S.gnss_noise[0] * row[9], rb[1] + S.gnss_noise[1] * row[10],
                                   rb[2] + S.gnss_noise[2] * row[11], K)
            fc.control_step_work(fs, sp, alloc, g0, g1, g2, K, ctrl_work)
        dyn.physics_step_work(ws, fs.thrust_cmd, fs.tilt_cmd, wind, (step + 1) * C.dt_s, C, phys_work)
        if rec_every > 0 and (k + 1) % rec_every == 0:
            r = rec[(k + 1) // rec_every - 1]
            r[0] = g0
            r[1] = g1
            r[2] = g2
            n = fs.thrust_cmd.shape[0]
            for i in range(n):
                r[3 + i] = fs.thrust_cmd[i]
                r[3 + n + i] = fs.tilt_cmd[i]
            r[3 + 2 * n] = fs.pos_est[2]
            rb = ws.rb
            for i in range(13):
                r[4 + 2 * n + i] = rb[i]
            r[17 + 2 * n] = ws.contact[dyn.C_TOUCHDOWNS]
            if _stops(rb, stop_below_m):
                n_steps = k + 1
                break
    imu_out[0] = g0
    imu_out[1] = g1
    imu_out[2] = g2
    imu_out[3] = a0
    imu_out[4] = a1
    imu_out[5] = a2
    return n_steps


@kernel
def _stops(rb, stop_below_m: float) -> bool:
    """Whether a recorded advance stops after a row that finds the rigid-body state ``rb`` so: descending
    (``rb[5] > 0``) at or below ``stop_below_m`` (m above the take-off point, ``-rb[2]``)."""
    return -rb[2] <= stop_below_m and rb[5] > 0.0


@kernel
def advance_fdi_kernel(ws, C, fs, sp, alloc, K, S, wind, noise, n_steps, ctrl_div, gnss_div, step0, imu_out, work,
                       rec_every, rec, stop_below_m, airborne, fdi_st, active, onset, min_altitude_m, fdi_K):
    """:func:`advance_kernel_work` with a record row every ``rec_every`` physics steps, and each row's FDI sample
    (:class:`onboard.fdi.bank.FdiSampleBlock`'s columns, the height ``-pos_est_down``, ``airborne`` for them all)
    handed at once to the observer bank (state ``fdi_st``, constants ``fdi_K``, running if ``active``) as
    ``FdiBank.step`` takes it while nothing is detected (``FdiBank.feed_inputs``), by the bank's own rule for a
    sample (``onboard.fdi.bank.fdi_feed_one``: stop, start or step, ``onset`` rad/s, ``min_altitude_m`` m); after a
    loud one the call stops, so that the decision on it is the caller's before the vehicle moves on. It also stops
    where :func:`advance_kernel_work` does (``stop_below_m``). The same numbers as the recorded advance and the
    bank's step on each sample (only the split of the physics steps into calls differs, which changes nothing).
    Returns (physics steps done, samples the bank stepped on, whether it runs)."""
    n = fs.thrust_cmd.shape[0]
    per_row = rec_every // ctrl_div  # noise rows per record row
    done = 0
    taken = 0
    for j in range(n_steps // rec_every):
        advance_kernel_work(ws, C, fs, sp, alloc, K, S, wind, noise[j * per_row:(j + 1) * per_row], rec_every,
                            ctrl_div, gnss_div, step0 + done, imu_out, work, rec_every, rec[j:j + 1], -np.inf)
        done += rec_every
        r = rec[j]
        did = fdi_feed_one(fdi_st, r[0:3], r[3:3 + n], r[3 + n:3 + 2 * n], airborne, -r[3 + 2 * n], active, False,
                           onset, min_altitude_m, fdi_K)
        active = did != FEED_STOPPED
        if did >= FEED_QUIET:
            taken += 1
            if did == FEED_LOUD:
                break
        if _stops(ws.rb, stop_below_m):
            break
    return done, taken, active


def check_rates(where: str, physics_hz: int, **rates_hz: int) -> None:
    """Refuse rates that do not divide the physics rate (every task runs on whole physics steps)."""
    for name, rate in rates_hz.items():
        if rate <= 0 or physics_hz % rate:
            raise ParamError(f"{where}: {name} = {rate} Hz does not divide physics_rate_hz = {physics_hz} Hz")


@dataclass
class TouchdownInfo:
    """The first ground contact after take-off (truth)."""

    t_s: float
    pos_ne_m: tuple[float, float]
    vertical_speed_m_s: float
    horizontal_speed_m_s: float
    tilt_rad: float


class SimVehicle:
    """A simulated hexarotor with its flight computer. All randomness comes from ``rng``."""

    def __init__(self, airframe: ParamSet, controller: ParamSet, sim: ParamSet, rng: np.random.Generator,
                 reconfiguration: dict[int, FailureState] | None = None, start_ned_m=None):
        """``start_ned_m`` (NED, m): start airborne, hovering there (see :meth:`_start_hovering`); None: at rest
        on the gear at the origin."""
        physics_hz = sim["physics_rate_hz"]
        ctrl_hz = controller["control_rate_hz"]
        runner_hz = sim["runner_rate_hz"]
        gnss_hz = sim["gnss_rate_hz"]
        where = f"{sim.path} and {controller.path}"
        check_rates(where, physics_hz, control_rate_hz=ctrl_hz, runner_rate_hz=runner_hz, gnss_rate_hz=gnss_hz)
        if ctrl_hz % runner_hz or ctrl_hz % gnss_hz:
            raise ParamError(f"{where}: runner_rate_hz ({runner_hz}) and gnss_rate_hz ({gnss_hz}) must divide "
                             f"control_rate_hz ({ctrl_hz})")
        self.airframe, self.controller, self.sim = airframe, controller, sim
        self.rng = rng
        self.geometry = RotorGeometry.from_airframe(airframe)
        self.C = dyn.sim_constants(airframe, sim)
        self.K = fc.fc_constants(airframe, controller, gnss_hz)
        self.S = SensorConstants(
            gyro_noise=sim["gyro_noise_rad_s"], accel_noise=sim["accel_noise_m_s2"],
            att_noise=sim["attitude_aid_noise_rad"],
            gnss_noise=np.array([sim["gnss_noise_h_m"], sim["gnss_noise_h_m"], sim["gnss_noise_v_m"]]),
            gyro_bias=rng.normal(0.0, sim["gyro_bias_rad_s"], 3),
            accel_bias=rng.normal(0.0, sim["accel_bias_m_s2"], 3),
        )
        self.ctrl_div = physics_hz // ctrl_hz
        self.gnss_div = physics_hz // gnss_hz
        self.block_steps = physics_hz // runner_hz
        self.dt_s = 1.0 / physics_hz
        self.ws = dyn.new_world_state(self.C)
        self.fs = fc.new_fc_state(self.ws.rb[dyn.POS], self.ws.rb[dyn.Q])
        self.sp = fc.new_setpoint()
        self.sp.pos_ned_m[:] = self.ws.rb[dyn.POS]
        self.sp.limits[:] = (controller["max_speed_xy_m_s"], controller["max_climb_m_s"],
                             controller["max_descent_m_s"])
        self.reconfiguration = dict(reconfiguration or {})
        self._alloc_cache: dict[FailureState, fc.FcAllocation] = {}
        self.failure_state = FailureState()
        # the running allocation is a private copy that set_failure_state overwrites in place
        self.alloc = fc.FcAllocation(*(a.copy() for a in self._allocation_of(self.failure_state)))
        self.imu = np.zeros(6)
        self.step_count = 0
        # advance_kernel resolved for this vehicle's argument types on the first advance, and the objects it was for
        self._kernel = None
        self._kernel_state: tuple = ()
        # advance_fdi_kernel likewise, resolved for the same objects and the bank's (FdiBank.feed_inputs)
        self._fdi_kernel = None
        self._fdi_kernel_bank: tuple = ()
        # the kernel's scratch and caches (the same numbers as a fresh one each call would give, only faster)
        self._work = new_work(self.geometry.n)
        self._rec_width = record_width(self.geometry.n)
        self._no_record = np.empty((0, self._rec_width))  # what advance passes for "no record"
        self._noise = np.empty((0, _NOISE_COLS))  # sensor noise drawn ahead, one row per control tick
        self._noise_next = 0
        self.wind_ned_m_s = np.zeros(3)
        self.mode = FlightMode.DISARMED
        self._mode_t_s = 0.0
        self._takeoff_alt_m = 0.0
        self._land_quiet_s = 0.0
        self._airborne = False
        self.disarmed_after_landing = False
        if start_ned_m is not None:
            self._start_hovering(start_ned_m)

    def _start_hovering(self, pos_ned_m) -> None:
        """An airborne start: the vehicle at rest at ``pos_ned_m`` (NED, m, level, heading north), every rotor
        already giving its share of the weight, the flight computer armed and holding that point in position mode
        with its estimate at the truth. What it has not learned yet it learns in the air: the accelerometer
        bias estimate starts at zero (the GNSS correction's triple pole converges it in a few seconds) and the
        velocity integrators start empty. Nothing else differs from a vehicle that climbed there."""
        z = float(pos_ned_m[2])
        if not z < -(self.C.gear_height_m + 0.5):
            raise ValueError(f"an airborne start needs a height above 0.5 m over the gear, got {-z:g} m")
        self.ws = dyn.new_world_state(self.C, (float(pos_ned_m[0]), float(pos_ned_m[1]), z))
        self.ws.thrust_n[:] = self.C.mass_kg * self.C.gravity_m_s2 / self.geometry.n
        self.fs = fc.new_fc_state(self.ws.rb[dyn.POS], self.ws.rb[dyn.Q])
        self.fs.thrust_cmd[:] = self.ws.thrust_n
        self.fs.collective_n[0] = self.K.mass_kg * self.K.gravity_m_s2
        self.sp.pos_ned_m[:] = self.ws.rb[dyn.POS]
        self._set_flags(True, True, True)
        self.mode = FlightMode.POSITION
        self._airborne = True

    # ------------------------------------------------------------------ time and stepping
    @property
    def t_s(self) -> float:
        return self.step_count * self.dt_s

    def step(self) -> None:
        """Advance one runner tick (``1 / runner_rate_hz`` of sim time), then run the mode logic."""
        self.advance(self.block_steps)
        self.update_modes(self.block_steps * self.dt_s)

    def advance(self, n_steps: int) -> None:
        """Advance ``n_steps`` physics steps (a whole number of control periods) without the mode logic."""
        self._advance(n_steps, 0, self._no_record)

    def advance_recorded(self, n_steps: int, every: int, stop_below_m: float = -math.inf) -> np.ndarray:
        """:meth:`advance` by ``n_steps``, in one compiled call, and return a fresh record (rows: ``n_steps // every``;
        columns: :data:`REC_COLUMNS`) of what the vehicle showed after every ``every`` physics steps (a whole number
        of control periods dividing ``n_steps``): the same numbers as advancing ``every`` steps at a time and reading
        the vehicle in between, without the calls (the lockstep world's sub-steps,
        :meth:`onboard.sim.link.SimFlightLink.fdi_sample_block`). It stops early, after the first row that finds the
        vehicle descending at or below ``stop_below_m`` (m above the take-off point; a fault's trigger): the record
        then has fewer rows."""
        if every <= 0 or n_steps % every or every % self.ctrl_div:
            raise ValueError(f"a record every {every} physics steps must divide {n_steps} and be a whole number of "
                             f"control periods ({self.ctrl_div} physics steps)")
        rec = np.empty((n_steps // every, self._rec_width))
        done = self._advance(n_steps, every, rec, stop_below_m)
        return rec if done == n_steps else rec[:done // every]

    def advance_fdi(self, n_steps: int, every: int, stop_below_m: float, fdi: tuple) -> tuple[np.ndarray, int, bool]:
        """:meth:`advance_recorded`, each row's FDI sample handed to an observer bank at once, in the same compiled
        call (:func:`advance_fdi_kernel`; ``fdi``: ``FdiBank.feed_inputs()`` of a bank that ``feed_ready`` admits),
        up to and including the first loud sample: returns the record (rows: those advanced), how many of its
        samples the bank stepped on, and whether it runs after them (for ``FdiBank.fed``)."""
        if every <= 0 or n_steps % every or every % self.ctrl_div:
            raise ValueError(f"a record every {every} physics steps must divide {n_steps} and be a whole number of "
                             f"control periods ({self.ctrl_div} physics steps)")
        rec = np.empty((n_steps // every, self._rec_width))
        done, taken, active = self._advance(n_steps, every, rec, stop_below_m, (self._airborne, *fdi))
        return (rec if done == n_steps else rec[:done // every]), taken, active

    def _advance(self, n_steps: int, rec_every: int, rec: np.ndarray, stop_below_m: float = -math.inf,
                 fdi: tuple | None = None):
        """The compiled advance (:func:`advance_kernel_work`; with ``fdi``, ``(airborne, *FdiBank.feed_inputs())``,
        :func:`advance_fdi_kernel`): the physics steps done, and with ``fdi`` also what the bank did."""
        if n_steps % self.ctrl_div or self.step_count % self.ctrl_div:
            raise ValueError(f"advance in whole control periods ({self.ctrl_div} physics steps), got {n_steps}")
        # one call or several: the same stream of numbers, so splitting a tick changes nothing; the rows are
        # drawn a block at a time (the same stream as drawing each call's rows when it comes)
        rows = n_steps // self.ctrl_div
        i = self._noise_next
        if i + rows > self._noise.shape[0]:
            self._noise = np.concatenate((self._noise[i:], self.rng.standard_normal((max(rows, _NOISE_BLOCK),
                                                                                       _NOISE_COLS))))
            i = 0
        noise = self._noise[i:i + rows]
        self._noise_next = i + rows
        ks = self._kernel_state
        same = (self.ws is ks[0] and self.fs is ks[2] and self.sp is ks[3] and self.alloc is ks[4]
                and self.wind_ned_m_s is ks[7] and self.imu is ks[8] and self.C is ks[1] and self.K is ks[5]
                and self.S is ks[6]) if ks else False
        if fdi is None:
            if same and self._kernel is not None:
                done = self._kernel(self.ws, self.C, self.fs, self.sp, self.alloc, self.K, self.S, self.wind_ned_m_s,
                                    noise, n_steps, self.ctrl_div, self.gnss_div, self.step_count, self.imu,
                                    self._work, rec_every, rec, stop_below_m)
            else:  # through the dispatcher (first call, or an array replaced): it loads or compiles the kernel
                state = (self.ws, self.C, self.fs, self.sp, self.alloc, self.K, self.S, self.wind_ned_m_s, self.imu)
                args = (*state[:8], noise, n_steps, self.ctrl_div, self.gnss_div, self.step_count, self.imu,
                        self._work, rec_every, rec, stop_below_m)
                done = advance_kernel_work(*args)
                self._kernel, self._kernel_state = compiled_entry(advance_kernel_work, args), state
                if not same:
                    self._fdi_kernel = None
        else:
            if same and self._fdi_kernel is not None and fdi[1] is self._fdi_kernel_bank[1] \
                    and fdi[5] is self._fdi_kernel_bank[5]:
                done, taken, active = self._fdi_kernel(
                    self.ws, self.C, self.fs, self.sp, self.alloc, self.K, self.S, self.wind_ned_m_s, noise, n_steps,
                    self.ctrl_div, self.gnss_div, self.step_count, self.imu, self._work, rec_every, rec, stop_below_m,
                    *fdi)
            else:
                state = (self.ws, self.C, self.fs, self.sp, self.alloc, self.K, self.S, self.wind_ned_m_s, self.imu)
                args = (*state[:8], noise, n_steps, self.ctrl_div, self.gnss_div, self.step_count, self.imu,
                        self._work, rec_every, rec, stop_below_m, *fdi)
                done, taken, active = advance_fdi_kernel(*args)
                if not same:
                    self._kernel = None
                self._fdi_kernel, self._fdi_kernel_bank = compiled_entry(advance_fdi_kernel, args), fdi
                self._kernel_state = state
        if done != n_steps:  # stopped early (advance_recorded): the noise rows not used are the next call's
            self._noise_next = i + done // self.ctrl_div
        self.step_count += done
        return done if fdi is None else (done, taken, active)

    # ------------------------------------------------------------------ faults and reconfiguration
    def set_rotor_factor(self, rotor: int, factor: float) -> None:
        """World side of a fault: rotor ``rotor`` (1..6) now gives ``factor`` of its commanded thrust."""
        if not 0.0 <= factor <= 1.0:
            raise ValueError(f"thrust factor must be in [0, 1], got {factor}")
        self.ws.thrust_factor[rotor_index(rotor)] = factor

    def _allocation_of(self, state: FailureState) -> fc.FcAllocation:
        if state not in self._alloc_cache:
            self._alloc_cache[state] = fc.fc_allocation(self.geometry, state)
        return self._alloc_cache[state]

    def set_failure_state(self, state: FailureState) -> None:
        """The flight computer switches its allocation (and servo commands) to ``state``."""
        fc.switch_allocation(self.alloc, self._allocation_of(state))
        self.failure_state = state

    def reconfigure_for(self, failed_rotor: int | None) -> FailureState:
        """Switch to the pre-computed state for ``failed_rotor`` (None: nominal); returns the state used."""
        if failed_rotor is None:
            state = FailureState()
        elif failed_rotor in self.reconfiguration:
            state = self.reconfiguration[failed_rotor]
        else:
            state = FailureState(failed_rotor=failed_rotor)
        self.set_failure_state(state)
        return state

    # ------------------------------------------------------------------ flight-computer modes
    def _set_flags(self, armed: bool, pos_xy: bool, pos_z: bool) -> None:
        f = self.sp.flags
        f[fc.F_ARMED] = float(armed)
        f[fc.F_POS_XY] = float(pos_xy)
        f[fc.F_POS_Z] = float(pos_z)
        f[fc.F_INTEGRATE] = float(armed)

    def _enter(self, mode: FlightMode) -> None:
        self.mode = mode
        self._mode_t_s = self.t_s

    def takeoff(self, altitude_m: float) -> None:
        """Arm and climb at ``takeoff_speed_m_s`` to ``altitude_m`` above the take-off point, holding north/east."""
        if altitude_m <= 0.0:
            raise ValueError(f"take-off altitude must be positive, got {altitude_m} m")
        self._takeoff_alt_m = altitude_m
        self.sp.pos_ned_m[:2] = self.fs.pos_est[:2]
        self.sp.pos_ned_m[2] = -altitude_m
        self.sp.vel_ff_ned_m_s[:] = 0.0
        self.sp.yaw_rate_rad_s[0] = 0.0
        self.sp.limits[fc.L_CLIMB] = self.controller["takeoff_speed_m_s"]
        self.disarmed_after_landing = False
        self._set_flags(True, True, True)
        self._enter(FlightMode.TAKEOFF)

    def goto(self, pos_ned_m, speed_m_s: float | None = None, yaw_rad: float | None = None) -> None:
        """Fly to and hold a position (NED, m) at up to ``speed_m_s`` horizontally."""
        self.sp.pos_ned_m[:] = pos_ned_m
        self.sp.vel_ff_ned_m_s[:] = 0.0
        self.sp.yaw_rate_rad_s[0] = 0.0  # a yaw rate of velocity mode must not outlive it
        c = self.controller
        self.sp.limits[:] = (min(speed_m_s or c["max_speed_xy_m_s"], c["max_speed_xy_m_s"]),
                             c["max_climb_m_s"], c["max_descent_m_s"])
        if yaw_rad is not None:
            self.sp.yaw_rad[0] = yaw_rad
        self._set_flags(True, True, True)
        self._enter(FlightMode.POSITION)

    def hold(self) -> None:
        """Hold the current estimated position."""
        self.goto(self.fs.pos_est.copy())

    def set_velocity(self, vel_ned_m_s, yaw_rate_rad_s: float = 0.0) -> None:
        """Follow a velocity setpoint (what a companion computer sends); bounded by the FC's limits."""
        self.sp.vel_ff_ned_m_s[:] = vel_ned_m_s
        self.sp.yaw_rate_rad_s[0] = yaw_rate_rad_s
        self._set_flags(True, False, False)
        self._enter(FlightMode.VELOCITY)

    def land(self, target_ne_m=None) -> None:
        """Plain landing: hold ``target_ne_m`` (default: here), descend at the landing speed, disarm on the ground."""
        self.sp.pos_ned_m[:2] = self.fs.pos_est[:2] if target_ne_m is None else target_ne_m
        self.sp.vel_ff_ned_m_s[:] = 0.0
        self.sp.yaw_rate_rad_s[0] = 0.0
        self._land_quiet_s = 0.0
        self._set_flags(True, True, False)
        self._enter(FlightMode.LAND)

    def disarm(self, landed: bool = False) -> None:
        """Motors off; ``landed`` says the companion computer declared touchdown (a flight outcome)."""
        self._set_flags(False, False, False)
        self._enter(FlightMode.DISARMED)
        if landed:
            self.disarmed_after_landing = True
            self._airborne = False

    def update_modes(self, dt: float) -> None:
        """The flight computer's mode logic (take-off done, landing speed, land detector), every runner tick."""
        c = self.controller
        mode = self.mode
        if mode == FlightMode.VELOCITY:
            self.sp.yaw_rad[0] += self.sp.yaw_rate_rad_s[0] * dt
        alt = -self.fs.pos_est.item(2)
        if not self._airborne and mode != FlightMode.DISARMED and alt > 0.5:
            self._airborne = True
        if mode == FlightMode.TAKEOFF and abs(alt - self._takeoff_alt_m) < 0.3:
            self.sp.limits[fc.L_CLIMB] = c["max_climb_m_s"]
            self._enter(FlightMode.POSITION)
        elif mode == FlightMode.LAND:
            # height above the take-off point, from the estimate; slow down near the ground
            slow = alt < c["land_slow_alt_m"] + self.airframe["gear_height_m"]
            speed = c["land_slow_speed_m_s"] if slow else c["land_speed_m_s"]
            self.sp.vel_ff_ned_m_s[2] = speed
            self.sp.limits[fc.L_DESCENT] = speed
            # land detector: descent commanded, but no vertical motion and a low collective
            hover = self.K.mass_kg * self.K.gravity_m_s2
            quiet = (abs(self.fs.vel_est.item(2)) < 0.3 * c["land_slow_speed_m_s"]
                     and self.fs.collective_n.item(0) < 0.8 * hover and slow)
            self._land_quiet_s = self._land_quiet_s + dt if quiet else 0.0
            if self._land_quiet_s >= c["land_detect_time_s"]:
                self.disarm()
                self.disarmed_after_landing = True
                self._airborne = False

    # ------------------------------------------------------------------ what the world and the FC see
    def touchdown(self) -> TouchdownInfo | None:
        c = self.ws.contact
        if c.item(dyn.C_TOUCHDOWNS) == 0.0:
            return None
        return TouchdownInfo(float(c[dyn.C_TD_T]), (float(c[dyn.C_TD_X]), float(c[dyn.C_TD_Y])),
                             float(c[dyn.C_TD_VZ]), float(c[dyn.C_TD_VH]), float(c[dyn.C_TD_TILT]))

    def touchdown_report(self, pad_ne_m=None) -> dict:
        """The touchdown (truth) as a report's fields; with ``pad_ne_m`` (north, east, m) the landing error from it."""
        td = self.touchdown()
        if td is None:
            return {}
        out: dict = {"touchdown": {"t_s": td.t_s, "pos_ne_m": list(td.pos_ne_m),
                                   "vertical_speed_m_s": abs(td.vertical_speed_m_s)}}
        if pad_ne_m is not None:
            out["landing_error_m"] = math.hypot(td.pos_ne_m[0] - pad_ne_m[0], td.pos_ne_m[1] - pad_ne_m[1])
        return out

    @property
    def rotor_strike(self) -> bool:
        return self.ws.contact.item(dyn.C_ROTOR_STRIKE) != 0.0

    @property
    def airborne(self) -> bool:
        """What the flight computer believes: off the ground since take-off and not yet landed."""
        return self._airborne

    @property
    def on_ground(self) -> bool:
        return self.ws.contact.item(dyn.C_IN_CONTACT) != 0.0

    @property
    def tilt_rad(self) -> float:
        return tilt_angle_rad(self.ws.rb[dyn.Q])

    def truth(self) -> VehicleState:
        rb = self.ws.rb
        return VehicleState(self.t_s, tuple(rb[dyn.POS].tolist()), tuple(rb[dyn.VEL].tolist()),
                            tuple(rb[dyn.Q].tolist()), tuple(rb[dyn.OMEGA].tolist()),
                            self.mode != FlightMode.DISARMED, self.mode, self.on_ground)

    def estimate(self) -> VehicleState:
        fs = self.fs
        return VehicleState(self.t_s, tuple(fs.pos_est.tolist()), tuple(fs.vel_est.tolist()),
                            tuple(fs.q_est.tolist()), tuple(fs.gyro_filt.tolist()),
                            self.mode != FlightMode.DISARMED, self.mode, not self._airborne)

    @property
    def imu_t_s(self) -> float:
        """Time of the newest IMU sample: the last control tick, one control period before ``t_s``."""
        return (self.step_count - self.ctrl_div) * self.dt_s

    def imu_sample(self) -> ImuSample:
        return ImuSample(self.imu_t_s, tuple(self.imu[:3].tolist()), tuple(self.imu[3:].tolist()))

    def motor_commands(self) -> MotorCommands:
        return MotorCommands(self.t_s, tuple(self.fs.thrust_cmd.tolist()), tuple(self.fs.tilt_cmd.tolist()))

    def motor_thrusts(self) -> MotorThrusts:
        return MotorThrusts(self.t_s, tuple(self.ws.thrust_n.tolist()), tuple(self.ws.tilt_rad.tolist()))

    def allocation_status(self) -> AllocationStatus:
        st = self.failure_state
        f_max = self.alloc.f_max
        thrust = self.fs.thrust_cmd
        tol = 1e-6 * self.geometry.max_thrust_n
        sat = tuple(bool(f_max[i] > 0.0 and (thrust[i] <= tol or thrust[i] >= f_max[i] - tol)) for i in range(6))
        return AllocationStatus(self.t_s, st.failed_rotor, st.tilted_rotor, st.tilt_rad,
                                tuple(self.fs.wrench_cmd.tolist()), tuple(self.fs.unallocated.tolist()), sat)


