"""Rigid-body hexarotor physics: motors, tilt servos, drag, ground contact (NED / FRD, SI).

State of the rigid body, one array ``rb`` of 13 values: position NED (m), velocity
NED (m/s), attitude ``q_ned_frd`` (w, x, y, z), body rates FRD (rad/s); the slices
``POS``, ``VEL``, ``Q``, ``OMEGA`` name them. The rigid body is integrated with the
classic fourth-order Runge-Kutta method at the physics rate with the rotor thrusts
and tilts held over the step: before each step the motors (first-order lag,
discretised exactly) and servos (rate limited) are advanced to the step's end and
that value is held, a lead of half a step (1 ms at 500 Hz) on the continuous lag.

Each rotor pushes along its *current* axis, so a tilted rotor also pushes sideways;
the rotors sit ``rotor_height_m`` above the centre of mass, which the allocation's
matrix A ignores (a realistic model mismatch the controller must absorb).
"""

from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from onboard.flight.jit import kernel, nan_scratch
from onboard.flight.geometry import (rotor_axes_cached, rotor_axes_frd, rotor_wrench6,  # noqa: F401 (re-exported)
                                     rotor_wrench_frd)
from onboard.flight.rotations import quat_to_dcm9
from onboard.constants import GRAVITY_M_S2
from onboard.params import ParamSet


POS = slice(0, 3)
VEL = slice(3, 6)
Q = slice(6, 10)
OMEGA = slice(10, 13)
RB_SIZE = 13

# fields of the contact record (``WorldState.contact``)
C_AIRBORNE_SEEN = 0  # 1 once the gear has left the ground
C_TOUCHDOWNS = 1  # number of ground contacts after being airborne
C_TD_VZ = 2  # downward speed at the first touchdown, m/s
C_TD_VH = 3  # horizontal speed at the first touchdown, m/s
C_TD_TILT = 4  # tilt at the first touchdown, rad
C_TD_X = 5  # north position of the first touchdown, m
C_TD_Y = 6  # east position of the first touchdown, m
C_TD_T = 7  # time of the first touchdown, s
C_IN_CONTACT = 8  # 1 while the gear touches the ground
C_ROTOR_STRIKE = 9  # 1 once a rotor has touched the ground
C_STRIKE_T = 10  # time of the rotor strike, s
CONTACT_SIZE = 11

SimConstants = namedtuple(
    "SimConstants",
    "mass_kg gravity_m_s2 inertia_kg_m2 rotor_pos_frd_m azimuth_rad spin yaw_moment_coeff_m "
    "max_thrust_n motor_alpha servo_step_rad servo_max_rad drag_h drag_v gear_height_m "
    "gear_radius_m ground_k ground_c ground_friction dt_s",
)
SimConstants.__doc__ = """Physics constants in SI units, flattened for the compiled kernels."""

WorldState = namedtuple("WorldState", "rb thrust_n tilt_rad thrust_factor contact")
WorldState.__doc__ = """Mutable arrays of the simulated vehicle (truth): rigid body, rotors, servos, faults, ground contact."""


def sim_constants(airframe: ParamSet, sim: ParamSet) -> SimConstants:
    """Physics constants from validated airframe and simulation parameters."""
    dt = 1.0 / sim["physics_rate_hz"]
    az = np.radians(np.array(airframe["rotor_azimuth_deg"]))
    d = airframe["arm_length_m"]
    pos = np.stack([d * np.cos(az), d * np.sin(az), np.full(6, -airframe["rotor_height_m"])], axis=1)
    return SimConstants(
        mass_kg=airframe["mass_kg"],
        gravity_m_s2=GRAVITY_M_S2,
        inertia_kg_m2=np.array(airframe["inertia_kg_m2"], dtype=float),
        rotor_pos_frd_m=np.ascontiguousarray(pos),
        azimuth_rad=az,
        spin=np.array(airframe["rotor_spin"], dtype=float),
        yaw_moment_coeff_m=airframe["yaw_moment_coeff_m"],
        max_thrust_n=airframe["max_thrust_n"],
        motor_alpha=1.0 - math.exp(-dt / airframe["motor_time_constant_s"]),
        servo_step_rad=math.radians(airframe["tilt_servo_rate_deg_s"]) * dt,
        servo_max_rad=math.radians(airframe["tilt_servo_max_deg"]),
        drag_h=airframe["drag_coeff_h_n_s2_m2"],
        drag_v=airframe["drag_coeff_v_n_s2_m2"],
        gear_height_m=airframe["gear_height_m"],
        gear_radius_m=airframe["gear_radius_m"],
        ground_k=sim["ground_stiffness_n_per_m"],
        ground_c=sim["ground_damping_n_s_per_m"],
        ground_friction=sim["ground_friction_n_s_per_m"],
        dt_s=dt,
    )


def new_world_state(C: SimConstants, pos_ned_m=(0.0, 0.0, None), yaw_rad: float = 0.0) -> WorldState:
    """Vehicle at rest; by default standing on its gear at the origin."""
    rb = np.zeros(RB_SIZE)
    z = -C.gear_height_m if pos_ned_m[2] is None else pos_ned_m[2]
    rb[POS] = (pos_ned_m[0], pos_ned_m[1], z)
    rb[Q] = (math.cos(0.5 * yaw_rad), 0.0, 0.0, math.sin(0.5 * yaw_rad))
    contact = np.zeros(CONTACT_SIZE)
    if z < -C.gear_height_m - 0.05:
        contact[C_AIRBORNE_SEEN] = 1.0
    return WorldState(rb, np.zeros(6), np.zeros(6), np.ones(6), contact)


#: the physics kernels' scratch array (:func:`new_physics_work`): the four Runge-Kutta stages (4 x 13), the stage
#: state (13), then for n rotors the cached rotor axes (5n, :func:`onboard.flight.geometry.rotor_axes_cached`)
_W_STAGES = 0
_W_Y = 4 * RB_SIZE
_W_AXES = 5 * RB_SIZE


@njit(cache=True)
def physics_work_size(n_rotors: int) -> int:
    """Length of the scratch array of :func:`physics_step_work` for ``n_rotors`` rotors."""
    return _W_AXES + 5 * n_rotors


@njit(cache=True)
def new_physics_work(n_rotors: int) -> np.ndarray:
    """A scratch array for :func:`physics_step_work`, its cached rotor axes marked stale (NaN keys)."""
    return nan_scratch(physics_work_size(n_rotors))


@kernel
def _external_force(rb: np.ndarray, r20: float, r21: float, wind: np.ndarray, C) -> tuple:
    """:func:`external_force_ned` with the two entries of ``R`` it needs (``R[2, 0]``, ``R[2, 1]``)."""
    ax = rb[3] - wind[0]
    ay = rb[4] - wind[1]
    az = rb[5] - wind[2]
    vh = math.sqrt(ax * ax + ay * ay)
    fx = -C.drag_h * ax * vh
    fy = -C.drag_h * ay * vh
    fz = -C.drag_v * az * abs(az)
    tx = 0.0
    ty = 0.0
    tz = 0.0
    pen = rb[2] + C.gear_height_m
    if pen > 0.0:
        normal = C.ground_k * pen + C.ground_c * rb[5]
        if normal > 0.0:
            fz -= normal
            fx -= C.ground_friction * rb[3]
            fy -= C.ground_friction * rb[4]
            # the gear levels the vehicle: restoring torque toward body z = NED z, and damping
            k_level = normal * C.gear_radius_m
            gx, gy = r20, r21  # NED down in body axes (x, y)
            tx -= k_level * gy
            ty += k_level * gx
            tx -= 0.15 * k_level * rb[10]
            ty -= 0.15 * k_level * rb[11]
            tz -= 0.15 * k_level * rb[12]
    return fx, fy, fz, tx, ty, tz


@kernel
def external_force_ned(rb: np.ndarray, R: np.ndarray, wind: np.ndarray, C) -> tuple:
    """Drag and ground reaction in NED (N), and the ground's torque on the body (FRD, N m):
    ``(fx, fy, fz, tx, ty, tz)`` as floats (the inner loop allocates nothing for them)."""
    return _external_force(rb, R[2, 0], R[2, 1], wind, C)


@kernel
def _derivative(rb: np.ndarray, fb0: float, fb1: float, fb2: float, tb0: float, tb1: float, tb2: float,
                wind: np.ndarray, C, d: np.ndarray) -> None:
    """Time derivative of ``rb`` into ``d`` under the rotors' body force ``fb`` and torque ``tb`` (FRD), gravity,
    drag and ground contact."""
    q0, q1, q2, q3 = rb[6], rb[7], rb[8], rb[9]
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_to_dcm9(q0, q1, q2, q3)
    fe0, fe1, fe2, te0, te1, te2 = _external_force(rb, r20, r21, wind, C)
    m = C.mass_kg
    d[0] = rb[3]
    d[1] = rb[4]
    d[2] = rb[5]
    d[3] = (r00 * fb0 + r01 * fb1 + r02 * fb2 + fe0) / m
    d[4] = (r10 * fb0 + r11 * fb1 + r12 * fb2 + fe1) / m
    d[5] = (r20 * fb0 + r21 * fb1 + r22 * fb2 + fe2) / m
    d[5] += C.gravity_m_s2
    wx, wy, wz = rb[10], rb[11], rb[12]
    d[6] = 0.5 * (-q1 * wx - q2 * wy - q3 * wz)
    d[7] = 0.5 * (q0 * wx + q2 * wz - q3 * wy)
    d[8] = 0.5 * (q0 * wy - q1 * wz + q3 * wx)
    d[9] = 0.5 * (q0 * wz + q1 * wy - q2 * wx)
    J = C.inertia_kg_m2
    tx = tb0 + te0 - (wy * J[2] * wz - wz * J[1] * wy)
    ty = tb1 + te1 - (wz * J[0] * wx - wx * J[2] * wz)
    tz = tb2 + te2 - (wx * J[1] * wy - wy * J[0] * wx)
    d[10] = tx / J[0]
    d[11] = ty / J[1]
    d[12] = tz / J[2]


@njit(cache=True)
def rigid_body_derivative(rb: np.ndarray, thrust: np.ndarray, axes: np.ndarray, wind: np.ndarray, C) -> np.ndarray:
    """Time derivative of ``rb`` under rotor thrusts (along ``axes``), gravity, drag and ground contact."""
    fb0, fb1, fb2, tb0, tb1, tb2 = rotor_wrench6(thrust, np.ascontiguousarray(axes).reshape(-1), 0, C.rotor_pos_frd_m,
                                                 C.spin, C.yaw_moment_coeff_m)
    d = np.empty(RB_SIZE)
    _derivative(rb, fb0, fb1, fb2, tb0, tb1, tb2, wind, C, d)
    return d


@kernel
def specific_force3(rb: np.ndarray, thrust: np.ndarray, tilt: np.ndarray, wind: np.ndarray, C,
                    work: np.ndarray) -> tuple:
    """:func:`specific_force_frd` as a 3-tuple, the rotor axes kept in ``work`` (:func:`new_physics_work`)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_to_dcm9(rb[6], rb[7], rb[8], rb[9])
    n = tilt.shape[0]
    rotor_axes_cached(C.azimuth_rad, tilt, work, _W_AXES)
    fb0, fb1, fb2, _, _, _ = rotor_wrench6(thrust, work, _W_AXES + 2 * n, C.rotor_pos_frd_m, C.spin,
                                           C.yaw_moment_coeff_m)
    fe0, fe1, fe2, _, _, _ = _external_force(rb, r20, r21, wind, C)
    m = C.mass_kg
    return ((fb0 + r00 * fe0 + r10 * fe1 + r20 * fe2) / m,
            (fb1 + r01 * fe0 + r11 * fe1 + r21 * fe2) / m,
            (fb2 + r02 * fe0 + r12 * fe1 + r22 * fe2) / m)


@njit(cache=True)
def specific_force_frd(rb: np.ndarray, thrust: np.ndarray, tilt: np.ndarray, wind: np.ndarray, C) -> np.ndarray:
    """What an ideal accelerometer at the centre of mass reads: non-gravitational force / mass, FRD."""
    out = np.empty(3)
    out[0], out[1], out[2] = specific_force3(rb, thrust, tilt, wind, C, new_physics_work(tilt.shape[0]))
    return out


@njit(cache=True)
def physics_step(ws, thrust_cmd: np.ndarray, tilt_cmd: np.ndarray, wind: np.ndarray, t_s: float, C) -> None:
    """Advance the world by one physics step ``C.dt_s``; ``t_s`` is the time at the step's end.

    The rotors' wrench is computed once: thrusts and axes are held over the step, so the four
    Runge-Kutta stages share it (the same numbers as computing it in each stage).
    """
    physics_step_work(ws, thrust_cmd, tilt_cmd, wind, t_s, C, new_physics_work(ws.tilt_rad.shape[0]))


@kernel
def physics_step_work(ws, thrust_cmd: np.ndarray, tilt_cmd: np.ndarray, wind: np.ndarray, t_s: float, C,
                      work: np.ndarray) -> None:
    """:func:`physics_step` with its scratch and cached rotor axes in ``work`` (:func:`new_physics_work`, kept
    from step to step): nothing is allocated, the numbers are the same."""
    thrust, tilt = ws.thrust_n, ws.tilt_rad
    for i in range(thrust.shape[0]):
        target = min(max(thrust_cmd[i], 0.0), C.max_thrust_n) * ws.thrust_factor[i]
        thrust[i] += (target - thrust[i]) * C.motor_alpha
        goal = min(max(tilt_cmd[i], -C.servo_max_rad), C.servo_max_rad)
        step = goal - tilt[i]
        if step > C.servo_step_rad:
            step = C.servo_step_rad
        elif step < -C.servo_step_rad:
            step = -C.servo_step_rad
        tilt[i] += step
    rb = ws.rb
    # a touchdown is judged by the speed at which the gear meets the ground
    vx0, vy0, vz0 = rb[3], rb[4], rb[5]
    h = C.dt_s
    hh = 0.5 * h
    n_rot = tilt.shape[0]
    rotor_axes_cached(C.azimuth_rad, tilt, work, _W_AXES)
    f0, f1, f2, t0, t1, t2 = rotor_wrench6(thrust, work, _W_AXES + 2 * n_rot, C.rotor_pos_frd_m, C.spin,
                                           C.yaw_moment_coeff_m)
    k1 = work[_W_STAGES:_W_STAGES + RB_SIZE]
    k2 = work[_W_STAGES + RB_SIZE:_W_STAGES + 2 * RB_SIZE]
    k3 = work[_W_STAGES + 2 * RB_SIZE:_W_STAGES + 3 * RB_SIZE]
    k4 = work[_W_STAGES + 3 * RB_SIZE:_W_STAGES + 4 * RB_SIZE]
    y = work[_W_Y:_W_Y + RB_SIZE]
    _derivative(rb, f0, f1, f2, t0, t1, t2, wind, C, k1)
    for i in range(RB_SIZE):
        y[i] = rb[i] + hh * k1[i]
    _derivative(y, f0, f1, f2, t0, t1, t2, wind, C, k2)
    for i in range(RB_SIZE):
        y[i] = rb[i] + hh * k2[i]
    _derivative(y, f0, f1, f2, t0, t1, t2, wind, C, k3)
    for i in range(RB_SIZE):
        y[i] = rb[i] + h * k3[i]
    _derivative(y, f0, f1, f2, t0, t1, t2, wind, C, k4)
    for i in range(RB_SIZE):
        rb[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    n = math.sqrt(rb[6] * rb[6] + rb[7] * rb[7] + rb[8] * rb[8] + rb[9] * rb[9])
    for i in range(6, 10):
        rb[i] /= n
    _contact_bookkeeping(ws, vx0, vy0, vz0, t_s, C)


@kernel
def _contact_bookkeeping(ws, vx0: float, vy0: float, vz0: float, t_s: float, C) -> None:
    """Ground contact after a step: ``vx0, vy0, vz0`` the velocity (NED, m/s) at the step's start."""
    rb, c = ws.rb, ws.contact
    pen = rb[2] + C.gear_height_m
    if pen < -0.05:
        c[C_AIRBORNE_SEEN] = 1.0
    if pen > 0.0:
        if c[C_IN_CONTACT] == 0.0 and c[C_AIRBORNE_SEEN] == 1.0:
            if c[C_TOUCHDOWNS] == 0.0:
                r22 = quat_to_dcm9(rb[6], rb[7], rb[8], rb[9])[8]
                c[C_TD_VZ] = vz0
                c[C_TD_VH] = math.sqrt(vx0 * vx0 + vy0 * vy0)
                c[C_TD_TILT] = math.acos(min(1.0, max(-1.0, r22)))
                c[C_TD_X] = rb[0]
                c[C_TD_Y] = rb[1]
                c[C_TD_T] = t_s
            c[C_TOUCHDOWNS] += 1.0
        c[C_IN_CONTACT] = 1.0
    elif pen < -0.01:
        c[C_IN_CONTACT] = 0.0
    # a rotor can only reach the ground when the vehicle is within an arm's length of it
    if c[C_ROTOR_STRIKE] == 0.0 and rb[2] > -(C.gear_height_m + 2.0 * C.rotor_pos_frd_m[0, 0] + 0.5):
        _, _, _, _, _, _, r20, r21, r22 = quat_to_dcm9(rb[6], rb[7], rb[8], rb[9])
        r = C.rotor_pos_frd_m
        for i in range(r.shape[0]):
            z = rb[2] + r20 * r[i, 0] + r21 * r[i, 1] + r22 * r[i, 2]
            if z > 0.0:
                c[C_ROTOR_STRIKE] = 1.0
                c[C_STRIKE_T] = t_s
                break
