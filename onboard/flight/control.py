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

from onboard.flight.allocation import alloc_work_size, allocate_kernel_work, new_alloc_work, row_weights
from onboard.flight.jit import kernel
from onboard.flight.geometry import FailureState, RotorGeometry, failure_matrix
from onboard.flight.rotations import dcm_to_quat4, quat_from_rotvec4, quat_mul4, quat_to_dcm9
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
    estimator_predict4(fs, gyro[0], gyro[1], gyro[2], accel[0], accel[1], accel[2], q_aid[0], q_aid[1], q_aid[2],
                       q_aid[3], K)


@kernel
def estimator_predict4(fs, g0: float, g1: float, g2: float, a0: float, a1: float, a2: float, qa0: float,
                       qa1: float, qa2: float, qa3: float, K) -> None:
    """:func:`estimator_predict` with the gyro, accelerometer and aiding attitude as components (no arrays)."""
    q = fs.q_est
    e0, e1, e2, e3 = quat_mul4(q[0], -q[1], -q[2], -q[3], qa0, qa1, qa2, qa3)
    sgn = 1.0 if e0 >= 0.0 else -1.0
    dt = K.dt_s
    w0 = (g0 + K.ahrs_gain * 2.0 * sgn * e1) * dt
    w1 = (g1 + K.ahrs_gain * 2.0 * sgn * e2) * dt
    w2 = (g2 + K.ahrs_gain * 2.0 * sgn * e3) * dt
    r0, r1, r2, r3 = quat_from_rotvec4(w0, w1, w2)
    n0, n1, n2, n3 = quat_mul4(q[0], q[1], q[2], q[3], r0, r1, r2, r3)
    n = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2 + n3 * n3)
    q[0] = n0 / n
    q[1] = n1 / n
    q[2] = n2 / n
    q[3] = n3 / n
    R = quat_to_dcm9(q[0], q[1], q[2], q[3])
    for i in range(3):
        a = R[3 * i] * a0 + R[3 * i + 1] * a1 + R[3 * i + 2] * a2
        if i == 2:
            a += K.gravity_m_s2
        a -= fs.acc_bias_est[i]
        fs.acc_est[i] = a
        fs.pos_est[i] += fs.vel_est[i] * dt + 0.5 * a * dt * dt
        fs.vel_est[i] += a * dt
    alpha = K.gyro_lpf_alpha
    for i, g in enumerate((g0, g1, g2)):
        step = alpha * (g - fs.gyro_filt[i])
        fs.gyro_filt[i] += step
        fs.gyro_deriv[i] = step / dt


@njit(cache=True)
def estimator_gnss(fs, pos_meas: np.ndarray, K) -> None:
    """Correct position, velocity and the accelerometer bias (NED) with a GNSS fix."""
    estimator_gnss3(fs, pos_meas[0], pos_meas[1], pos_meas[2], K)


@kernel
def estimator_gnss3(fs, p0: float, p1: float, p2: float, K) -> None:
    """:func:`estimator_gnss` with the fix (NED, m) as components."""
    for i, p in enumerate((p0, p1, p2)):
        e = p - fs.pos_est[i]
        fs.pos_est[i] += K.gnss_k_pos * e
        fs.vel_est[i] += K.gnss_k_vel * e
        fs.acc_bias_est[i] -= K.gnss_k_bias * e


@njit(cache=True)
def _clamp(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else (hi if x > hi else x)


@njit(cache=True)
def control_step(fs, sp, alloc, gyro: np.ndarray, K) -> None:
    """One pass of the cascade; writes ``fs.thrust_cmd``, ``fs.tilt_cmd``, ``fs.wrench_cmd``, ``fs.unallocated``."""
    control_step_work(fs, sp, alloc, gyro[0], gyro[1], gyro[2], K,
                      new_alloc_work(alloc.A.shape[0], alloc.A.shape[1]))


@njit(cache=True)
def control_work_size(n_rotors: int) -> int:
    """Length of the scratch array of :func:`control_step_work` (the allocation's, :func:`alloc_work_size`)."""
    return alloc_work_size(4, n_rotors)


@kernel
def _pi(e: float, kp: float, ki: float, integ: np.ndarray, i: int, dt: float, lim: float, integrate: bool) -> float:
    """Proportional-integral term of one axis; the integrator ``integ[i]`` is clamped to ``lim``."""
    if integrate:
        integ[i] = _clamp(integ[i] + ki * e * dt, -lim, lim)
    return kp * e + integ[i]


@kernel
def control_step_work(fs, sp, alloc, g0: float, g1: float, g2: float, K, work: np.ndarray) -> None:
    """:func:`control_step` with the gyro as components and the allocation's scratch in ``work``
    (:func:`new_alloc_work` of A's shape, kept from call to call): nothing allocated, the same numbers."""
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
    vsp0, vsp1, vsp2 = sp.vel_ff_ned_m_s[0], sp.vel_ff_ned_m_s[1], sp.vel_ff_ned_m_s[2]
    if flags[F_POS_XY] != 0.0:
        vsp0 += K.pos_p_xy * (sp.pos_ned_m[0] - p[0])
        vsp1 += K.pos_p_xy * (sp.pos_ned_m[1] - p[1])
    if flags[F_POS_Z] != 0.0:
        vsp2 += K.pos_p_z * (sp.pos_ned_m[2] - p[2])
    vh = math.sqrt(vsp0 * vsp0 + vsp1 * vsp1)
    vmax = sp.limits[L_SPEED_XY]
    if vh > vmax:
        vsp0 *= vmax / vh
        vsp1 *= vmax / vh
    vsp2 = _clamp(vsp2, -sp.limits[L_CLIMB], sp.limits[L_DESCENT])
    # velocity -> acceleration setpoint
    lim = K.vel_int_limit
    acc0 = _pi(vsp0 - v[0], K.vel_p_xy, K.vel_i_xy, fs.vel_int, 0, dt, lim, integrate)
    acc0 -= K.vel_d_xy * fs.acc_est[0]
    acc1 = _pi(vsp1 - v[1], K.vel_p_xy, K.vel_i_xy, fs.vel_int, 1, dt, lim, integrate)
    acc1 -= K.vel_d_xy * fs.acc_est[1]
    acc2 = _pi(vsp2 - v[2], K.vel_p_z, K.vel_i_z, fs.vel_int, 2, dt, lim, integrate)
    ah = math.sqrt(acc0 * acc0 + acc1 * acc1)
    if ah > K.max_acc_xy:
        acc0 *= K.max_acc_xy / ah
        acc1 *= K.max_acc_xy / ah
    # acceleration -> thrust vector (the non-gravitational force the rotors must give), tilt-limited
    m, g = K.mass_kg, K.gravity_m_s2
    F0 = m * acc0
    F1 = m * acc1
    F2 = min(m * (acc2 - g), -0.1 * m * g)
    fh = math.sqrt(F0 * F0 + F1 * F1)
    fh_max = -F2 * math.tan(K.max_tilt_rad)
    if fh > fh_max:
        F0 *= fh_max / fh
        F1 *= fh_max / fh
    fn = math.sqrt(F0 * F0 + F1 * F1 + F2 * F2)
    # desired attitude: body z along -F, nose toward the yaw setpoint
    bz0, bz1, bz2 = -F0 / fn, -F1 / fn, -F2 / fn
    yaw = sp.yaw_rad[0]
    xc0, xc1 = math.cos(yaw), math.sin(yaw)
    by0, by1, by2 = -bz2 * xc1, bz2 * xc0, bz0 * xc1 - bz1 * xc0
    nb = math.sqrt(by0 * by0 + by1 * by1 + by2 * by2)
    by0, by1, by2 = by0 / nb, by1 / nb, by2 / nb
    bx0, bx1, bx2 = by1 * bz2 - by2 * bz1, by2 * bz0 - by0 * bz2, by0 * bz1 - by1 * bz0
    qd0, qd1, qd2, qd3 = dcm_to_quat4(bx0, by0, bz0, bx1, by1, bz1, bx2, by2, bz2)
    q = fs.q_est
    _, _, r02, _, _, r12, _, _, r22 = quat_to_dcm9(q[0], q[1], q[2], q[3])
    # collective along the current body -z axis (projection keeps altitude while re-orienting)
    collective = -(F0 * r02 + F1 * r12 + F2 * r22)
    if collective < 0.05 * m * g:
        collective = 0.05 * m * g
    fs.collective_n[0] = collective
    # attitude -> body-rate setpoint
    qe0, qe1, qe2, qe3 = quat_mul4(q[0], -q[1], -q[2], -q[3], qd0, qd1, qd2, qd3)
    sgn = 2.0 if qe0 >= 0.0 else -2.0
    rsp0 = _clamp(sgn * K.att_p_rp * qe1, -K.max_rate_rp, K.max_rate_rp)
    rsp1 = _clamp(sgn * K.att_p_rp * qe2, -K.max_rate_rp, K.max_rate_rp)
    rsp2 = _clamp(sgn * K.att_p_yaw * qe3 + sp.yaw_rate_rad_s[0], -K.max_rate_yaw, K.max_rate_yaw)
    # body rates -> angular acceleration -> torque
    J = K.inertia_kg_m2
    rlim = K.rate_int_limit
    al0 = _pi(rsp0 - g0, K.rate_p_rp, K.rate_i_rp, fs.rate_int, 0, dt, rlim, integrate)
    al0 -= K.rate_d_rp * fs.gyro_deriv[0]
    al1 = _pi(rsp1 - g1, K.rate_p_rp, K.rate_i_rp, fs.rate_int, 1, dt, rlim, integrate)
    al1 -= K.rate_d_rp * fs.gyro_deriv[1]
    al2 = _pi(rsp2 - g2, K.rate_p_yaw, K.rate_i_yaw, fs.rate_int, 2, dt, rlim, integrate)
    wx, wy, wz = g0, g1, g2
    w = fs.wrench_cmd
    w[0] = J[0] * al0 + (wy * J[2] * wz - wz * J[1] * wy)
    w[1] = J[1] * al1 + (wz * J[0] * wx - wx * J[2] * wz)
    w[2] = J[2] * al2 + (wx * J[1] * wy - wy * J[0] * wx)
    w[3] = -collective
    allocate_kernel_work(alloc.A, w, alloc.weights, alloc.f_max, fs.thrust_cmd, work)
    for r in range(4):
        s = w[r]
        for i in range(fs.thrust_cmd.shape[0]):
            s -= alloc.A[r, i] * fs.thrust_cmd[i]
        fs.unallocated[r] = s
    for i in range(fs.tilt_cmd.shape[0]):
        fs.tilt_cmd[i] = alloc.tilt_cmd_rad[i]
