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

from onboard.flight.geometry import rotor_axes_frd, rotor_wrench_frd
from onboard.flight.rotations import quat_to_dcm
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


@njit(cache=True)
def external_force_ned(rb: np.ndarray, R: np.ndarray, wind: np.ndarray, C) -> tuple:
    """Drag and ground reaction in NED (N), and the ground's torque on the body (FRD, N m):
    ``(fx, fy, fz, tx, ty, tz)`` as floats (the inner loop allocates nothing for them)."""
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
            gx, gy = R[2, 0], R[2, 1]  # NED down in body axes (x, y)
            tx -= k_level * gy
            ty += k_level * gx
            tx -= 0.15 * k_level * rb[10]
            ty -= 0.15 * k_level * rb[11]
            tz -= 0.15 * k_level * rb[12]
    return fx, fy, fz, tx, ty, tz


@njit(cache=True)
def _derivative(rb: np.ndarray, fb: np.ndarray, tb: np.ndarray, wind: np.ndarray, C, d: np.ndarray) -> None:
    """Time derivative of ``rb`` into ``d`` under the rotors' body force ``fb`` and torque ``tb`` (FRD), gravity,
    drag and ground contact."""
    q = rb[6:10]
    R = quat_to_dcm(q)
    fe0, fe1, fe2, te0, te1, te2 = external_force_ned(rb, R, wind, C)
    m = C.mass_kg
    d[0] = rb[3]
    d[1] = rb[4]
    d[2] = rb[5]
    d[3] = (R[0, 0] * fb[0] + R[0, 1] * fb[1] + R[0, 2] * fb[2] + fe0) / m
    d[4] = (R[1, 0] * fb[0] + R[1, 1] * fb[1] + R[1, 2] * fb[2] + fe1) / m
    d[5] = (R[2, 0] * fb[0] + R[2, 1] * fb[1] + R[2, 2] * fb[2] + fe2) / m
    d[5] += C.gravity_m_s2
    wx, wy, wz = rb[10], rb[11], rb[12]
    d[6] = 0.5 * (-q[1] * wx - q[2] * wy - q[3] * wz)
    d[7] = 0.5 * (q[0] * wx + q[2] * wz - q[3] * wy)
    d[8] = 0.5 * (q[0] * wy - q[1] * wz + q[3] * wx)
    d[9] = 0.5 * (q[0] * wz + q[1] * wy - q[2] * wx)
    J = C.inertia_kg_m2
    tx = tb[0] + te0 - (wy * J[2] * wz - wz * J[1] * wy)
    ty = tb[1] + te1 - (wz * J[0] * wx - wx * J[2] * wz)
    tz = tb[2] + te2 - (wx * J[1] * wy - wy * J[0] * wx)
    d[10] = tx / J[0]
    d[11] = ty / J[1]
    d[12] = tz / J[2]


@njit(cache=True)
def rigid_body_derivative(rb: np.ndarray, thrust: np.ndarray, axes: np.ndarray, wind: np.ndarray, C) -> np.ndarray:
    """Time derivative of ``rb`` under rotor thrusts (along ``axes``), gravity, drag and ground contact."""
    fb, tb = rotor_wrench_frd(thrust, axes, C.rotor_pos_frd_m, C.spin, C.yaw_moment_coeff_m)
    d = np.empty(RB_SIZE)
    _derivative(rb, fb, tb, wind, C, d)
    return d


@njit(cache=True)
def specific_force_frd(rb: np.ndarray, thrust: np.ndarray, tilt: np.ndarray, wind: np.ndarray, C) -> np.ndarray:
    """What an ideal accelerometer at the centre of mass reads: non-gravitational force / mass, FRD."""
    R = quat_to_dcm(rb[6:10])
    fb, _ = rotor_wrench_frd(thrust, rotor_axes_frd(C.azimuth_rad, tilt), C.rotor_pos_frd_m, C.spin,
                             C.yaw_moment_coeff_m)
    fe0, fe1, fe2, _, _, _ = external_force_ned(rb, R, wind, C)
    out = np.empty(3)
    for i in range(3):
        out[i] = (fb[i] + R[0, i] * fe0 + R[1, i] * fe1 + R[2, i] * fe2) / C.mass_kg
    return out


@njit(cache=True)
def physics_step(ws, thrust_cmd: np.ndarray, tilt_cmd: np.ndarray, wind: np.ndarray, t_s: float, C) -> None:
    """Advance the world by one physics step ``C.dt_s``; ``t_s`` is the time at the step's end.

    The rotors' wrench is computed once: thrusts and axes are held over the step, so the four
    Runge-Kutta stages share it (the same numbers as computing it in each stage).
    """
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
    fb, tb = rotor_wrench_frd(thrust, rotor_axes_frd(C.azimuth_rad, tilt), C.rotor_pos_frd_m, C.spin,
                              C.yaw_moment_coeff_m)
    k = np.empty((4, RB_SIZE))
    y = np.empty(RB_SIZE)
    k1, k2, k3, k4 = k[0], k[1], k[2], k[3]
    _derivative(rb, fb, tb, wind, C, k1)
    for i in range(RB_SIZE):
        y[i] = rb[i] + hh * k1[i]
    _derivative(y, fb, tb, wind, C, k2)
    for i in range(RB_SIZE):
        y[i] = rb[i] + hh * k2[i]
    _derivative(y, fb, tb, wind, C, k3)
    for i in range(RB_SIZE):
        y[i] = rb[i] + h * k3[i]
    _derivative(y, fb, tb, wind, C, k4)
    for i in range(RB_SIZE):
        rb[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    n = math.sqrt(rb[6] * rb[6] + rb[7] * rb[7] + rb[8] * rb[8] + rb[9] * rb[9])
    for i in range(6, 10):
        rb[i] /= n
    _contact_bookkeeping(ws, vx0, vy0, vz0, t_s, C)


@njit(cache=True)
def _contact_bookkeeping(ws, vx0: float, vy0: float, vz0: float, t_s: float, C) -> None:
    """Ground contact after a step: ``vx0, vy0, vz0`` the velocity (NED, m/s) at the step's start."""
    rb, c = ws.rb, ws.contact
    pen = rb[2] + C.gear_height_m
    if pen < -0.05:
        c[C_AIRBORNE_SEEN] = 1.0
    if pen > 0.0:
        if c[C_IN_CONTACT] == 0.0 and c[C_AIRBORNE_SEEN] == 1.0:
            if c[C_TOUCHDOWNS] == 0.0:
                R = quat_to_dcm(rb[6:10])
                c[C_TD_VZ] = vz0
                c[C_TD_VH] = math.sqrt(vx0 * vx0 + vy0 * vy0)
                c[C_TD_TILT] = math.acos(min(1.0, max(-1.0, R[2, 2])))
                c[C_TD_X] = rb[0]
                c[C_TD_Y] = rb[1]
                c[C_TD_T] = t_s
            c[C_TOUCHDOWNS] += 1.0
        c[C_IN_CONTACT] = 1.0
    elif pen < -0.01:
        c[C_IN_CONTACT] = 0.0
    # a rotor can only reach the ground when the vehicle is within an arm's length of it
    if c[C_ROTOR_STRIKE] == 0.0 and rb[2] > -(C.gear_height_m + 2.0 * C.rotor_pos_frd_m[0, 0] + 0.5):
        R = quat_to_dcm(rb[6:10])
        r = C.rotor_pos_frd_m
        for i in range(r.shape[0]):
            z = rb[2] + R[2, 0] * r[i, 0] + R[2, 1] * r[i, 1] + R[2, 2] * r[i, 2]
            if z > 0.0:
                c[C_ROTOR_STRIKE] = 1.0
                c[C_STRIKE_T] = t_s
                break
