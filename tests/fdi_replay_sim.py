"""Simulated flights of any multirotor written as PX4 ULogs, for the FDI replay and fit tests and benchmark.

The flight is the project's own simulator kernel (``onboard.sim.vehicle.advance_kernel``: rigid body,
motor lag, sensors with noise and bias, the flight computer's estimator, cascade and allocation), which is
written for any number of rotors; only its hexarotor-sized set-up is done here for the airframe's n rotors.
The controller runs at 500 Hz (every physics step), so a log can be taken at any rate that divides 500 Hz.

The log holds what PX4 logs, with PX4's names and units: ``sensor_combined`` (gyro_rad, rad/s),
``vehicle_angular_velocity``, ``actuator_outputs`` (PWM us through THR_MDL_FAC, in PX4's motor order of the
airframe's ``px4.motor_of_rotor``), ``vehicle_local_position``, ``vehicle_land_detected``, ``vehicle_status``,
the parameters PWM_MAIN_MIN/MAX, THR_MDL_FAC, CA_ROTOR_COUNT, CA_ROTORn_PX/PY, and for a failure the
``vehicle_command`` VEHICLE_CMD_INJECT_FAILURE that PX4's ``failure motor off -i N`` sends (the motor's
thrust goes to zero in the simulated world; its commanded output goes on, as with a lost propeller).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from ftground.fdireplay_ulog import UlogTopic, write_ulog
from onboard import params as params_mod
from onboard.constants import GRAVITY_M_S2
from onboard.flight import control as fc
from onboard.flight.airframe import px4_outputs
from onboard.flight.geometry import FailureState, RotorGeometry
from onboard.params import ParamSet
from onboard.sim import dynamics as dyn
from onboard.sim.vehicle import SensorConstants, advance_kernel

PHYSICS_HZ = 500
VEHICLE_CMD_INJECT_FAILURE = 420
FAILURE_UNIT_SYSTEM_MOTOR = 101
FAILURE_TYPE_OFF = 1
THR_MDL_FAC = 0.3
PWM_MIN_US, PWM_MAX_US = 1000.0, 2000.0


@dataclass
class SimRecord:
    """Every physics step of a flight (500 Hz): times s, gyro rad/s, thrust commands N, position NED m."""

    t_s: np.ndarray
    gyro: np.ndarray
    thrust_cmd_n: np.ndarray
    pos_ned_m: np.ndarray
    on_ground: np.ndarray
    fault_t_s: float | None
    fault_rotor: int | None


def _constants(af: ParamSet, sim: ParamSet) -> dyn.SimConstants:
    dt = 1.0 / PHYSICS_HZ
    az = np.radians(np.array(af["rotor_azimuth_deg"]))
    d = af["arm_length_m"]
    pos = np.stack([d * np.cos(az), d * np.sin(az), np.full(len(az), -af["rotor_height_m"])], axis=1)
    return dyn.SimConstants(
        mass_kg=af["mass_kg"], gravity_m_s2=GRAVITY_M_S2, inertia_kg_m2=np.array(af["inertia_kg_m2"], float),
        rotor_pos_frd_m=np.ascontiguousarray(pos), azimuth_rad=az, spin=np.array(af["rotor_spin"], float),
        yaw_moment_coeff_m=af["yaw_moment_coeff_m"], max_thrust_n=af["max_thrust_n"],
        motor_alpha=1.0 - math.exp(-dt / af["motor_time_constant_s"]),
        servo_step_rad=math.radians(af["tilt_servo_rate_deg_s"]) * dt,
        servo_max_rad=math.radians(af["tilt_servo_max_deg"]), drag_h=af["drag_coeff_h_n_s2_m2"],
        drag_v=af["drag_coeff_v_n_s2_m2"], gear_height_m=af["gear_height_m"], gear_radius_m=af["gear_radius_m"],
        ground_k=sim["ground_stiffness_n_per_m"], ground_c=sim["ground_damping_n_s_per_m"],
        ground_friction=sim["ground_friction_n_s_per_m"], dt_s=dt)


@njit(cache=True)
def _fly(ws, C, fs, sp, alloc, K, S, wind, noise, k0, m, gnss_div, imu, out_g, out_f, out_p, out_c,
         fault_step, fault_idx):
    """Physics steps ``k0 .. k0 + m`` (the flight computer in each), recording every one."""
    for k in range(k0, k0 + m):
        if k == fault_step:
            ws.thrust_factor[fault_idx] = 0.0
        advance_kernel(ws, C, fs, sp, alloc, K, S, wind, noise[k:k + 1], 1, 1, gnss_div, k, imu)
        for i in range(3):
            out_g[k, i] = imu[i]
            out_p[k, i] = ws.rb[i]
        for i in range(ws.thrust_n.shape[0]):
            out_f[k, i] = fs.thrust_cmd[i]
        out_c[k] = ws.contact[dyn.C_IN_CONTACT]


def simulate(af: ParamSet, *, seed: int, duration_s: float = 20.0, fault_t_s: float | None = None,
             fault_rotor: int | None = None, after_fault_s: float = 1.5, calm: bool = False,
             compiled: bool = True, block: int = 1) -> SimRecord:
    """Take off to 5 m, then fly position and yaw steps every 2 s (``calm``: hover only); a rotor
    (1..n of the file) loses all thrust at ``fault_t_s`` and the log ends ``after_fault_s`` later.

    ``compiled``: every physics step in one compiled loop (fast once compiled, which costs seconds of CPU
    the first time); else the kernel is called from Python every ``block`` steps, recorded at 500 / block Hz.
    """
    block = 1 if compiled else block
    rng = np.random.default_rng(seed)
    sim = params_mod.load("sim")
    ctrl = params_mod.load("controller").with_values(control_rate_hz=PHYSICS_HZ)
    n = len(af["rotor_azimuth_deg"])
    C = _constants(af, sim)
    K = fc.fc_constants(af, ctrl, sim["gnss_rate_hz"])
    S = SensorConstants(gyro_noise=sim["gyro_noise_rad_s"], accel_noise=sim["accel_noise_m_s2"],
                        att_noise=sim["attitude_aid_noise_rad"],
                        gnss_noise=np.array([sim["gnss_noise_h_m"], sim["gnss_noise_h_m"], sim["gnss_noise_v_m"]]),
                        gyro_bias=rng.normal(0.0, sim["gyro_bias_rad_s"], 3),
                        accel_bias=rng.normal(0.0, sim["accel_bias_m_s2"], 3))
    rb = np.zeros(dyn.RB_SIZE)
    rb[2] = -C.gear_height_m
    rb[6] = 1.0
    ws = dyn.WorldState(rb, np.zeros(n), np.zeros(n), np.ones(n), np.zeros(dyn.CONTACT_SIZE))
    fs = fc.FcState(rb[6:10].copy(), rb[0:3].copy(), *(np.zeros(3) for _ in range(7)), np.zeros(n), np.zeros(n),
                    np.zeros(4), np.zeros(4), np.zeros(1))
    sp = fc.new_setpoint()
    sp.pos_ned_m[:] = (0.0, 0.0, -5.0)
    sp.limits[:] = (2.0, ctrl["takeoff_speed_m_s"] * 2, ctrl["max_descent_m_s"])  # m/s: moderate manoeuvres
    sp.flags[:] = (1.0, 1.0, 1.0, 1.0)
    alloc = fc.fc_allocation(RotorGeometry.from_airframe(af), FailureState())
    gnss_div = PHYSICS_HZ // sim["gnss_rate_hz"]
    wind = np.zeros(3)
    imu = np.zeros(6)
    end_s = duration_s if fault_t_s is None else min(duration_s, fault_t_s + after_fault_s)
    steps = int(round(end_s * PHYSICS_HZ))
    noise = rng.standard_normal((steps, 12))
    out_g, out_f, out_p, out_c = np.empty((steps, 3)), np.empty((steps, n)), np.empty((steps, 3)), np.zeros(steps)
    fault_step = -1 if fault_t_s is None else int(round(fault_t_s * PHYSICS_HZ))
    fault_idx = -1 if fault_rotor is None else fault_rotor - 1
    seg = PHYSICS_HZ // 10  # 0.1 s between the checks and set-point changes made here
    next_step_s = 6.0
    climbed = False
    k = 0
    while k < steps:
        t = k / PHYSICS_HZ
        if not calm and t >= next_step_s - 1e-9:
            next_step_s += 2.0
            sp.pos_ned_m[:] = (rng.uniform(-1, 1), rng.uniform(-1, 1), -5.0 + rng.uniform(-0.5, 0.5))
            sp.yaw_rad[0] = rng.uniform(-0.5, 0.5)
        m = min(seg, steps - k)
        if compiled:
            _fly(ws, C, fs, sp, alloc, K, S, wind, noise, k, m, gnss_div, imu, out_g, out_f, out_p, out_c,
                 fault_step, fault_idx)
        else:  # no compilation of its own (a few seconds of CPU): the kernel per block, recorded at its end
            for j in range(k, k + m, block):
                if fault_step >= 0 and j <= fault_step < j + block:
                    ws.thrust_factor[fault_idx] = 0.0
                advance_kernel(ws, C, fs, sp, alloc, K, S, wind, noise[j:j + block], block, 1, gnss_div, j, imu)
                e = j + block - 1
                out_g[e], out_f[e], out_p[e] = imu[0:3], fs.thrust_cmd, ws.rb[0:3]
                out_c[e] = ws.contact[dyn.C_IN_CONTACT]
        k += m
        climbed = climbed or ws.rb[2] < -2.0
        if climbed and ws.rb[2] > -0.5:
            break  # down (a quadrotor without a rotor falls): the log ends here
    keep = np.arange(block - 1, k, block)
    return SimRecord((keep + 1) / PHYSICS_HZ, out_g[keep], out_f[keep], out_p[keep], out_c[keep].astype(bool),
                     fault_t_s, fault_rotor)


def thrust_to_pwm(rel_thrust: np.ndarray, fac: float = THR_MDL_FAC) -> np.ndarray:
    """PX4's output of a relative thrust: invert thrust = fac u^2 + (1 - fac) u, then PWM (us)."""
    t = np.clip(rel_thrust, 0.0, 1.0)
    u = t if fac == 0 else (-(1 - fac) + np.sqrt((1 - fac) ** 2 + 4 * fac * t)) / (2 * fac)
    return np.round(PWM_MIN_US + (PWM_MAX_US - PWM_MIN_US) * u)


def write_sim_ulog(path: str | Path, af: ParamSet, rec: SimRecord, rate_hz: int, *, boot_s: float = 12.0) -> Path:
    """The flight as a PX4 ULog with gyro and motor outputs at ``rate_hz`` (dividing 500 Hz); PX4's
    clock starts ``boot_s`` before take-off."""
    n = rec.thrust_cmd_n.shape[1]
    motors = px4_outputs(af).motor_of_rotor or tuple(range(1, n + 1))
    every = int(round(1.0 / ((rec.t_s[1] - rec.t_s[0]) * rate_hz)))  # records per log sample
    if every < 1 or abs(every * (rec.t_s[1] - rec.t_s[0]) * rate_hz - 1.0) > 1e-6:
        raise ValueError(f"log rate {rate_hz} Hz is not a whole fraction of the recorded rate")
    idx = np.arange(every - 1, len(rec.t_s), every)
    us = lambda t: np.round((np.asarray(t) + boot_s) * 1e6).astype(np.uint64)  # noqa: E731
    t_us = us(rec.t_s[idx])
    gyro = rec.gyro[idx].astype(np.float32)
    outputs = np.zeros((len(idx), 16), dtype=np.float32)
    pwm = thrust_to_pwm(rec.thrust_cmd_n[idx] / af["max_thrust_n"])
    for k in range(n):
        outputs[:, motors[k] - 1] = pwm[:, k]
    topics = [
        UlogTopic("sensor_combined", [("float", "gyro_rad", 3), ("uint32_t", "gyro_integral_dt", 0),
                                      ("int32_t", "accelerometer_timestamp_relative", 0),
                                      ("float", "accelerometer_m_s2", 3), ("uint32_t", "accelerometer_integral_dt", 0)],
                  {"timestamp": t_us, "gyro_rad": gyro, "gyro_integral_dt": np.full(len(idx), 10 ** 6 // rate_hz),
                   "accelerometer_timestamp_relative": np.zeros(len(idx)),
                   "accelerometer_m_s2": np.tile([0.0, 0.0, -GRAVITY_M_S2], (len(idx), 1)),
                   "accelerometer_integral_dt": np.full(len(idx), 10 ** 6 // rate_hz)}),
        UlogTopic("vehicle_angular_velocity", [("uint64_t", "timestamp_sample", 0), ("float", "xyz", 3)],
                  {"timestamp": t_us + 50, "timestamp_sample": t_us, "xyz": gyro}),
        UlogTopic("actuator_outputs", [("uint32_t", "noutputs", 0), ("float", "output", 16)],
                  {"timestamp": t_us + 100, "noutputs": np.full(len(idx), n), "output": outputs}),
    ]
    rec_hz = int(round(1.0 / (rec.t_s[1] - rec.t_s[0])))
    pidx = np.arange(rec_hz // 50 - 1, len(rec.t_s), rec_hz // 50)  # 50 Hz
    p = rec.pos_ned_m[pidx]
    z0 = rec.pos_ned_m[0, 2]
    topics.append(UlogTopic("vehicle_local_position", [("float", c, 0) for c in ("x", "y", "z")],
                            {"timestamp": us(rec.t_s[pidx]), "x": p[:, 0], "y": p[:, 1], "z": p[:, 2] - z0}))
    lidx = np.arange(rec_hz // 10 - 1, len(rec.t_s), rec_hz // 10)  # 10 Hz
    topics.append(UlogTopic("vehicle_land_detected", [("bool", "landed", 0)],
                            {"timestamp": us(rec.t_s[lidx]), "landed": rec.on_ground[lidx]}))
    topics.append(UlogTopic("vehicle_status", [("uint8_t", "arming_state", 0), ("uint8_t", "nav_state", 0)],
                            {"timestamp": us(rec.t_s[lidx[::5]]), "arming_state": np.full(len(lidx[::5]), 2),
                             "nav_state": np.full(len(lidx[::5]), 2)}))
    messages = []
    if rec.fault_t_s is not None:
        m = motors[rec.fault_rotor - 1]
        ts = us([rec.fault_t_s])
        fields = [("float", f"param{i}", 0) for i in (1, 2, 3, 4)] + [("double", "param5", 0), ("double", "param6", 0),
                                                                     ("float", "param7", 0), ("uint32_t", "command", 0),
                                                                     ("uint8_t", "target_system", 0)]
        data = {"timestamp": ts, "param1": [FAILURE_UNIT_SYSTEM_MOTOR], "param2": [FAILURE_TYPE_OFF],
                "param3": [m], "param4": [0.0], "param5": [0.0], "param6": [0.0], "param7": [0.0],
                "command": [VEHICLE_CMD_INJECT_FAILURE], "target_system": [1]}
        topics.append(UlogTopic("vehicle_command", fields, {k: np.asarray(v) for k, v in data.items()}))
        messages.append((int(ts[0]), 4, f"CMD_INJECT_FAILURE, motor {m} off"))
    params: dict[str, float | int] = {"PWM_MAIN_MIN": PWM_MIN_US, "PWM_MAIN_MAX": PWM_MAX_US,
                                      "THR_MDL_FAC": THR_MDL_FAC, "CA_ROTOR_COUNT": n}
    az = np.radians(np.array(af["rotor_azimuth_deg"]))
    for k in range(n):
        params[f"CA_ROTOR{motors[k] - 1}_PX"] = float(af["arm_length_m"] * math.cos(az[k]))
        params[f"CA_ROTOR{motors[k] - 1}_PY"] = float(af["arm_length_m"] * math.sin(az[k]))
    write_ulog(path, topics, params=params, info={"sys_name": "PX4", "ver_hw": "SIM_ftground",
                                                   "ver_sw": "simulated flight"}, messages=messages)
    return Path(path)


def true_effect_rad_s2(af: ParamSet) -> np.ndarray:
    """(n, 3): each rotor's angular acceleration at full thrust in the simulator (untilted rotors)."""
    az = np.radians(np.array(af["rotor_azimuth_deg"]))
    d, J, T = af["arm_length_m"], np.array(af["inertia_kg_m2"]), af["max_thrust_n"]
    spin = np.array(af["rotor_spin"], float)
    return np.stack([-d * np.sin(az) * T / J[0], d * np.cos(az) * T / J[1],
                     spin * af["yaw_moment_coeff_m"] * T / J[2]], axis=1)


def true_hover_output(af: ParamSet) -> float:
    """Relative output (0..1 of the PWM range) at which the rotors hold the vehicle."""
    t = af["mass_kg"] * GRAVITY_M_S2 / len(af["rotor_azimuth_deg"]) / af["max_thrust_n"]
    return float((thrust_to_pwm(np.array([t]))[0] - PWM_MIN_US) / (PWM_MAX_US - PWM_MIN_US))


_SHORT: dict = {}


def short_quad_flight(af: ParamSet, fault_t_s: float = 9.0, rotor: int = 3) -> SimRecord:
    """The default run's flight (11 s, rotor 3 of a quad X fails at 9 s), simulated once per process
    without a compilation of its own (recorded at 250 Hz)."""
    key = (str(af.path), fault_t_s, rotor)
    if key not in _SHORT:
        _SHORT[key] = simulate(af, seed=3, duration_s=fault_t_s + 2.0, fault_t_s=fault_t_s, fault_rotor=rotor,
                               compiled=False, block=2)
    return _SHORT[key]
