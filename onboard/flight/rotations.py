"""Quaternion and rotation helpers (scalar-first ``(w, x, y, z)``, see CONVENTIONS.md).

``q_ned_frd`` rotates body vectors into NED. The functions are compiled with
numba so the simulator and the flight-controller model can call them in their
inner loops; they work on plain numpy arrays from Python too.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def quat_mul4(p0: float, p1: float, p2: float, p3: float, q0: float, q1: float, q2: float,
              q3: float) -> tuple:
    """Hamilton product ``p * q`` of quaternions given by their components, as a 4-tuple (no array)."""
    return (p0 * q0 - p1 * q1 - p2 * q2 - p3 * q3,
            p0 * q1 + p1 * q0 + p2 * q3 - p3 * q2,
            p0 * q2 - p1 * q3 + p2 * q0 + p3 * q1,
            p0 * q3 + p1 * q2 - p2 * q1 + p3 * q0)


@njit(cache=True)
def quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product ``p * q``."""
    out = np.empty(4)
    out[0], out[1], out[2], out[3] = quat_mul4(p[0], p[1], p[2], p[3], q[0], q[1], q[2], q[3])
    return out


@njit(cache=True)
def quat_conj(q: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    out[0] = q[0]
    out[1] = -q[1]
    out[2] = -q[2]
    out[3] = -q[3]
    return out


@njit(cache=True)
def quat_to_dcm9(w: float, x: float, y: float, z: float) -> tuple:
    """:func:`quat_to_dcm` of a quaternion given by its components, as the 9-tuple ``R00, R01, ..., R22``."""
    n = w * w + x * x + y * y + z * z
    s = 2.0 / n
    return (1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y),
            s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x),
            s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y))


@njit(cache=True)
def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """Rotation matrix ``R`` with ``v_ned = R @ v_frd`` for ``q = q_ned_frd`` (need not be unit)."""
    R = np.empty((3, 3))
    (R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2],
     R[2, 0], R[2, 1], R[2, 2]) = quat_to_dcm9(q[0], q[1], q[2], q[3])
    return R


@njit(cache=True)
def dcm_to_quat4(r00: float, r01: float, r02: float, r10: float, r11: float, r12: float, r20: float,
                 r21: float, r22: float) -> tuple:
    """:func:`dcm_to_quat` of a matrix given by its entries (row by row), as a 4-tuple."""
    tr = r00 + r11 + r22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q0 = 0.25 * s
        q1 = (r21 - r12) / s
        q2 = (r02 - r20) / s
        q3 = (r10 - r01) / s
    elif r00 > r11 and r00 > r22:
        s = 2.0 * math.sqrt(1.0 + r00 - r11 - r22)
        q0 = (r21 - r12) / s
        q1 = 0.25 * s
        q2 = (r01 + r10) / s
        q3 = (r02 + r20) / s
    elif r11 > r22:
        s = 2.0 * math.sqrt(1.0 + r11 - r00 - r22)
        q0 = (r02 - r20) / s
        q1 = (r01 + r10) / s
        q2 = 0.25 * s
        q3 = (r12 + r21) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r22 - r00 - r11)
        q0 = (r10 - r01) / s
        q1 = (r02 + r20) / s
        q2 = (r12 + r21) / s
        q3 = 0.25 * s
    if q0 < 0.0:
        q0, q1, q2, q3 = -q0, -q1, -q2, -q3
    n = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2 + q3 * q3)
    return q0 / n, q1 / n, q2 / n, q3 / n


@njit(cache=True)
def dcm_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion of a rotation matrix, with ``w >= 0`` (Shepperd's method)."""
    q = np.empty(4)
    q[0], q[1], q[2], q[3] = dcm_to_quat4(R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2],
                                          R[2, 0], R[2, 1], R[2, 2])
    return q


@njit(cache=True)
def quat_from_rotvec4(v0: float, v1: float, v2: float) -> tuple:
    """:func:`quat_from_rotvec` of a rotation vector given by its components, as a 4-tuple."""
    angle = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    if angle < 1e-12:
        q1, q2, q3 = 0.5 * v0, 0.5 * v1, 0.5 * v2
        n = math.sqrt(1.0 * 1.0 + q1 * q1 + q2 * q2 + q3 * q3)
        return 1.0 / n, q1 / n, q2 / n, q3 / n
    s = math.sin(0.5 * angle) / angle
    return math.cos(0.5 * angle), v0 * s, v1 * s, v2 * s


@njit(cache=True)
def quat_from_rotvec(v: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation vector (axis times angle, radians)."""
    q = np.empty(4)
    q[0], q[1], q[2], q[3] = quat_from_rotvec4(v[0], v[1], v[2])
    return q


@njit(cache=True)
def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """``q_ned_frd`` from Z-Y-X Euler angles (radians)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    q = np.empty(4)
    q[0] = cr * cp * cy + sr * sp * sy
    q[1] = sr * cp * cy - cr * sp * sy
    q[2] = cr * sp * cy + sr * cp * sy
    q[3] = cr * cp * sy - sr * sp * cy
    return q


def _floats(q) -> list:
    """The components of ``q`` as Python floats (``tolist`` for a float64 array: the same values, faster)."""
    if type(q) is np.ndarray and q.dtype.char == "d":
        return q.tolist()
    return [float(c) for c in q]


def yaw4(w: float, x: float, y: float, z: float) -> float:
    """The Z-Y-X yaw (radians) of the quaternion ``(w, x, y, z)`` given as floats."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def tilt4(w: float, x: float, y: float, z: float) -> float:
    """:func:`tilt_angle_rad` of the quaternion ``(w, x, y, z)`` given as floats."""
    return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y))))


def quat_to_euler(q: np.ndarray) -> tuple[float, float, float]:
    """Z-Y-X Euler angles (roll, pitch, yaw in radians) of ``q_ned_frd``, for display and reports."""
    w, x, y, z = _floats(q)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return roll, pitch, yaw4(w, x, y, z)


def tilt_angle_rad(q: np.ndarray) -> float:
    """Angle between body z and NED z (0 when level), radians."""
    return tilt4(*_floats(q))
