"""The flight computer's algorithms: state estimate and the paper's nested PID loops.

position -> velocity -> attitude -> body rates -> wrench -> allocation, all at
``control_rate_hz``; the same laws keep running after a rotor failure, only the
allocation's matrix changes (the paper, section II). Pure functions on arrays,
compiled with numba because the simulator runs them in its inner loop; the arrays
are grouped in named tuples so that no code indexes a state vector by magic slices.

Frames and units: CONVENTIONS.md (NED world, FRD body, ``q_ned_frd`` scalar first).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from onboard.flight.allocation import allocate_kernel, row_weights
from onboard.flight.geometry import FailureState, RotorGeometry, failure_matrix
from onboard.flight.rotations import (dcm_to_quat, quat_conj, quat_from_rotvec, quat_mul,
                                      quat_to_dcm)
from onboard.constants import GRAVITY_M_S2
from onboard.params import ParamSet

_GYRO_D_CUTOFF_HZ = 30.0

FcConstants = namedtuple(
    "FcConstants",
    "dt_s mass_kg gravity_m_s2 inertia_kg_m2 pos_p_xy pos_p_z vel_p_xy vel_i_xy vel_d_xy vel_p_z vel_i_z "
    "vel_int_limit max_acc_xy max_tilt_rad att_p_rp att_p_yaw rate_p_rp rate_i_rp rate_d_rp rate_p_yaw "
    "rate_i_yaw rate_int_limit max_rate_rp max_rate_yaw gyro_lpf_alpha ahrs_gain gnss_k_pos gnss_k_vel gnss_k_bias",
)
FcConstants.__doc__ = "Controller and estimator constants in SI units (angles in radians)."

FcState = namedtuple(
    "FcState",
    "q_est pos_est vel_est acc_est acc_bias_est vel_int rate_int gyro_filt gyro_deriv thrust_cmd tilt_cmd wrench_cmd "
    "unallocated collective_n",
)
FcState.__doc__ = """Mutable arrays of the flight computer: its estimate, integrators and last outputs.

``collective_n`` is a 1-array: the commanded thrust along body -z (N).
"""

FcSetpoint = namedtuple("FcSetpoint", "pos_ned_m vel_ff_ned_m_s yaw_rad yaw_rate_rad_s flags limits")
FcSetpoint.__doc__ = """What the mode logic asks of the cascade (mutable arrays).

``flags``: [armed, position control north/east, position control down, integrate];
``limits``: [max horizontal speed, max climb rate, max descent rate] in m/s.
``yaw_rad`` and ``yaw_rate_rad_s`` are 1-arrays.
"""
F_ARMED, F_POS_XY, F_POS_Z, F_INTEGRATE = 0, 1, 2, 3
L_SPEED_XY, L_CLIMB, L_DESCENT = 0, 1, 2

FcAllocation = namedtuple("FcAllocation", "A weights f_max tilt_cmd_rad")
FcAllocation.__doc__ = """The failure state the allocation uses (mutable arrays, switched as a whole)."""


def fc_constants(airframe: ParamSet, ctrl: ParamSet, gnss_rate_hz: float) -> FcConstants:
    """Constants of the flight-controller model from validated parameters."""
    dt = 1.0 / ctrl["control_rate_hz"]
    rc = 1.0 / (2.0 * math.pi * _GYRO_D_CUTOFF_HZ)
    w = ctrl["est_pos_bandwidth_rad_s"]
    dt_g = 1.0 / gnss_rate_hz
    return FcConstants(
        dt_s=dt, mass_kg=airframe["mass_kg"], gravity_m_s2=GRAVITY_M_S2,
        inertia_kg_m2=np.array(airframe["inertia_kg_m2"], dtype=float),
        pos_p_xy=ctrl["pos_p_xy_1_s"], pos_p_z=ctrl["pos_p_z_1_s"],
        vel_p_xy=ctrl["vel_p_xy_1_s"], vel_i_xy=ctrl["vel_i_xy_1_s2"], vel_d_xy=ctrl["vel_d_xy"],
        vel_p_z=ctrl["vel_p_z_1_s"], vel_i_z=ctrl["vel_i_z_1_s2"], vel_int_limit=ctrl["vel_int_limit_m_s2"],
        max_acc_xy=ctrl["max_acc_xy_m_s2"], max_tilt_rad=math.radians(ctrl["max_tilt_deg"]),
        att_p_rp=ctrl["att_p_rp_1_s"], att_p_yaw=ctrl["att_p_yaw_1_s"],
        rate_p_rp=ctrl["rate_p_rp_1_s"], rate_i_rp=ctrl["rate_i_rp_1_s2"], rate_d_rp=ctrl["rate_d_rp"],
        rate_p_yaw=ctrl["rate_p_yaw_1_s"], rate_i_yaw=ctrl["rate_i_yaw_1_s2"],
        rate_int_limit=ctrl["rate_int_limit_rad_s2"],
        max_rate_rp=math.radians(ctrl["max_rate_rp_deg_s"]), max_rate_yaw=math.radians(ctrl["max_rate_yaw_deg_s"]),
        gyro_lpf_alpha=dt / (dt + rc), ahrs_gain=ctrl["ahrs_gain_1_s"],
        # a third-order observer (position, velocity, accelerometer bias) with a triple pole at -w
        gnss_k_pos=min(1.0, 3.0 * w * dt_g), gnss_k_vel=3.0 * w * w * dt_g, gnss_k_bias=w ** 3 * dt_g,
    )


def new_fc_state(pos_ned_m: np.ndarray, q_ned_frd: np.ndarray) -> FcState:
    """Estimate initialised at a known pose (the vehicle at rest before take-off)."""
    return FcState(np.array(q_ned_frd, dtype=float), np.array(pos_ned_m, dtype=float), np.zeros(3),
                   np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(6), np.zeros(6),
                   np.zeros(4), np.zeros(4), np.zeros(1))


def new_setpoint() -> FcSetpoint:
    return FcSetpoint(np.zeros(3), np.zeros(3), np.zeros(1), np.zeros(1), np.zeros(4), np.zeros(3))


def fc_allocation(geometry: RotorGeometry, state: FailureState) -> FcAllocation:
    """Pre-computed allocation data of one failure state."""
    A = np.ascontiguousarray(failure_matrix(geometry, state))
    f_max = np.where(state.alive(geometry.n), geometry.max_thrust_n, 0.0)
    return FcAllocation(A, row_weights(A), f_max, state.tilts_rad(geometry.n))


def switch_allocation(target: FcAllocation, source: FcAllocation) -> None:
    """Make the running allocation use another failure state (copies in place, as the FC switches)."""
    for dst, src in zip(target, source):
        dst[...] = src


@njit(cache=True)
def estimator_predict(fs, gyro: np.ndarray, accel: np.ndarray, q_aid: np.ndarray, K) -> None:
    """Propagate attitude with the gyro (pulled toward the aiding attitude) and position with the accelerometer."""
    q = fs.q_est
    qe = quat_mul(quat_conj(q), q_aid)
    sgn = 1.0 if qe[0] >= 0.0 else -1.0
    w = np.empty(3)
    for i in range(3):
        w[i] = (gyro[i] + K.ahrs_gain * 2.0 * sgn * qe[1 + i]) * K.dt_s
    qn = quat_mul(q, quat_from_rotvec(w))
    n = math.sqrt(qn[0] * qn[0] + qn[1] * qn[1] + qn[2] * qn[2] + qn[3] * qn[3])
    for i in range(4):
        q[i] = qn[i] / n
    R = quat_to_dcm(q)
    dt = K.dt_s
    for i in range(3):
        a = R[i, 0] * accel[0] + R[i, 1] * accel[1] + R[i, 2] * accel[2]
        if i == 2:
            a += K.gravity_m_s2
        a -= fs.acc_bias_est[i]
        fs.acc_est[i] = a
        fs.pos_est[i] += fs.vel_est[i] * dt + 0.5 * a * dt * dt
        fs.vel_est[i] += a * dt
    a = K.gyro_lpf_alpha
    for i in range(3):
        step = a * (gyro[i] - fs.gyro_filt[i])
        fs.gyro_filt[i] += step
        fs.gyro_deriv[i] = step / dt


@njit(cache=True)
def estimator_gnss(fs, pos_meas: np.ndarray, K) -> None:
    """Correct position, velocity and the accelerometer bias (NED) with a GNSS fix."""
    for i in range(3):
        e = pos_meas[i] - fs.pos_est[i]
        fs.pos_est[i] += K.gnss_k_pos * e
        fs.vel_est[i] += K.gnss_k_vel * e
        fs.acc_bias_est[i] -= K.gnss_k_bias * e


@njit(cache=True)
def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


@njit(cache=True)
def control_step(fs, sp, alloc, gyro: np.ndarray, K) -> None:
    """One pass of the cascade; writes ``fs.thrust_cmd``, ``fs.tilt_cmd``, ``fs.wrench_cmd``, ``fs.unallocated``."""
    flags = sp.flags
    if flags[F_ARMED] == 0.0:
        for i in range(fs.thrust_cmd.shape[0]):
            fs.thrust_cmd[i] = 0.0
            fs.tilt_cmd[i] = alloc.tilt_cmd_rad[i]
        for i in range(3):
            fs.vel_int[i] = 0.0
            fs.rate_int[i] = 0.0
        fs.collective_n[0] = 0.0
        return
    dt = K.dt_s
    integrate = flags[F_INTEGRATE] != 0.0
    p, v = fs.pos_est, fs.vel_est
    # position -> velocity setpoint
    vsp = sp.vel_ff_ned_m_s.copy()
    if flags[F_POS_XY] != 0.0:
        vsp[0] += K.pos_p_xy * (sp.pos_ned_m[0] - p[0])
        vsp[1] += K.pos_p_xy * (sp.pos_ned_m[1] - p[1])
    if flags[F_POS_Z] != 0.0:
        vsp[2] += K.pos_p_z * (sp.pos_ned_m[2] - p[2])
    vh = math.sqrt(vsp[0] * vsp[0] + vsp[1] * vsp[1])
    vmax = sp.limits[L_SPEED_XY]
    if vh > vmax:
        vsp[0] *= vmax / vh
        vsp[1] *= vmax / vh
    vsp[2] = _clamp(vsp[2], -sp.limits[L_CLIMB], sp.limits[L_DESCENT])
    # velocity -> acceleration setpoint
    acc = np.empty(3)
    lim = K.vel_int_limit
    for i in range(3):
        e = vsp[i] - v[i]
        kp = K.vel_p_z if i == 2 else K.vel_p_xy
        ki = K.vel_i_z if i == 2 else K.vel_i_xy
        if integrate:
            fs.vel_int[i] = _clamp(fs.vel_int[i] + ki * e * dt, -lim, lim)
        acc[i] = kp * e + fs.vel_int[i]
        if i < 2:
            acc[i] -= K.vel_d_xy * fs.acc_est[i]
    ah = math.sqrt(acc[0] * acc[0] + acc[1] * acc[1])
    if ah > K.max_acc_xy:
        acc[0] *= K.max_acc_xy / ah
        acc[1] *= K.max_acc_xy / ah
    # acceleration -> thrust vector (the non-gravitational force the rotors must give), tilt-limited
    m, g = K.mass_kg, K.gravity_m_s2
    F = np.empty(3)
    F[0] = m * acc[0]
    F[1] = m * acc[1]
    F[2] = min(m * (acc[2] - g), -0.1 * m * g)
    fh = math.sqrt(F[0] * F[0] + F[1] * F[1])
    fh_max = -F[2] * math.tan(K.max_tilt_rad)
    if fh > fh_max:
        F[0] *= fh_max / fh
        F[1] *= fh_max / fh
    fn = math.sqrt(F[0] * F[0] + F[1] * F[1] + F[2] * F[2])
    # desired attitude: body z along -F, nose toward the yaw setpoint
    bz = -F / fn
    yaw = sp.yaw_rad[0]
    xc0, xc1 = math.cos(yaw), math.sin(yaw)
    by = np.array([-bz[2] * xc1, bz[2] * xc0, bz[0] * xc1 - bz[1] * xc0])
    by /= math.sqrt(by[0] * by[0] + by[1] * by[1] + by[2] * by[2])
    bx = np.array([by[1] * bz[2] - by[2] * bz[1], by[2] * bz[0] - by[0] * bz[2], by[0] * bz[1] - by[1] * bz[0]])
    Rd = np.empty((3, 3))
    for i in range(3):
        Rd[i, 0] = bx[i]
        Rd[i, 1] = by[i]
        Rd[i, 2] = bz[i]
    q_des = dcm_to_quat(Rd)
    R = quat_to_dcm(fs.q_est)
    # collective along the current body -z axis (projection keeps altitude while re-orienting)
    collective = -(F[0] * R[0, 2] + F[1] * R[1, 2] + F[2] * R[2, 2])
    if collective < 0.05 * m * g:
        collective = 0.05 * m * g
    fs.collective_n[0] = collective
    # attitude -> body-rate setpoint
    qe = quat_mul(quat_conj(fs.q_est), q_des)
    sgn = 2.0 if qe[0] >= 0.0 else -2.0
    rate_sp = np.empty(3)
    rate_sp[0] = _clamp(sgn * K.att_p_rp * qe[1], -K.max_rate_rp, K.max_rate_rp)
    rate_sp[1] = _clamp(sgn * K.att_p_rp * qe[2], -K.max_rate_rp, K.max_rate_rp)
    rate_sp[2] = _clamp(sgn * K.att_p_yaw * qe[3] + sp.yaw_rate_rad_s[0], -K.max_rate_yaw, K.max_rate_yaw)
    # body rates -> angular acceleration -> torque
    J = K.inertia_kg_m2
    alpha = np.empty(3)
    rlim = K.rate_int_limit
    for i in range(3):
        e = rate_sp[i] - gyro[i]
        kp = K.rate_p_yaw if i == 2 else K.rate_p_rp
        ki = K.rate_i_yaw if i == 2 else K.rate_i_rp
        if integrate:
            fs.rate_int[i] = _clamp(fs.rate_int[i] + ki * e * dt, -rlim, rlim)
        alpha[i] = kp * e + fs.rate_int[i]
        if i < 2:
            alpha[i] -= K.rate_d_rp * fs.gyro_deriv[i]
    wx, wy, wz = gyro[0], gyro[1], gyro[2]
    w = fs.wrench_cmd
    w[0] = J[0] * alpha[0] + (wy * J[2] * wz - wz * J[1] * wy)
    w[1] = J[1] * alpha[1] + (wz * J[0] * wx - wx * J[2] * wz)
    w[2] = J[2] * alpha[2] + (wx * J[1] * wy - wy * J[0] * wx)
    w[3] = -collective
    allocate_kernel(alloc.A, w, alloc.weights, alloc.f_max, fs.thrust_cmd)
    for r in range(4):
        s = w[r]
        for i in range(fs.thrust_cmd.shape[0]):
            s -= alloc.A[r, i] * fs.thrust_cmd[i]
        fs.unallocated[r] = s
    for i in range(fs.tilt_cmd.shape[0]):
        fs.tilt_cmd[i] = alloc.tilt_cmd_rad[i]
