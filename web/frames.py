"""The one adapter from the vehicle's frames to the dashboard's display frame (CONVENTIONS.md "Frames").

viser draws in a z-up frame; the dashboard's ``zup`` frame is **east-north-up**:
x east, y north, z up, origin at the take-off point. Every position, velocity or
attitude the dashboard draws goes through these functions and nowhere else.
Bodies are drawn in their own FRD frame as children of a scene node whose pose
is :func:`wxyz_zup_frd`, so rotor positions and the camera mounting stay in the
units and frame of the airframe and camera files.
"""

from __future__ import annotations

import math

import numpy as np

from onboard.flight.rotations import dcm_to_quat, quat_to_dcm

#: ``v_zup = R_ZUP_NED @ v_ned``: east = NED y, north = NED x, up = -NED z (a proper rotation)
R_ZUP_NED = np.array([[0.0, 1.0, 0.0],
                      [1.0, 0.0, 0.0],
                      [0.0, 0.0, -1.0]])


def ned_to_zup(v_ned: np.ndarray | tuple | list) -> np.ndarray:
    """Points or vectors (..., 3) in NED (m) to the display frame (east, north, up)."""
    v = np.asarray(v_ned, dtype=float)
    if v.shape[-1:] != (3,):
        raise ValueError(f"NED vectors need 3 components, got shape {v.shape}")
    return v @ R_ZUP_NED.T


def wxyz_zup_frd(q_ned_frd: np.ndarray | tuple | list) -> np.ndarray:
    """viser ``wxyz`` of a body node: rotates FRD vectors into the display frame."""
    q = np.asarray(q_ned_frd, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)) or float(q @ q) < 1e-12:
        raise ValueError(f"q_ned_frd must be 4 finite numbers, not all zero, got {q.tolist()}")
    return dcm_to_quat(R_ZUP_NED @ quat_to_dcm(q))


def wxyz_of_matrix(R: np.ndarray) -> np.ndarray:
    """viser ``wxyz`` of a rotation matrix (scalar first, as ``q_ned_frd``)."""
    return dcm_to_quat(np.ascontiguousarray(R, dtype=float))


def wxyz_z_to(axis: np.ndarray) -> np.ndarray:
    """``wxyz`` of the shortest rotation taking a node's local +z onto unit ``axis`` (same parent frame)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    z = np.array([0.0, 0.0, 1.0])
    c = float(z @ a)
    if c < -1.0 + 1e-9:  # opposite: half a turn about x
        return np.array([0.0, 1.0, 0.0, 0.0])
    axis_sin = np.cross(z, a)  # |.| = sin(angle)
    w = math.sqrt((1.0 + c) / 2.0)
    return np.concatenate([[w], axis_sin / (2.0 * w)])


def wxyz_pad_zup(yaw_rad: float) -> np.ndarray:
    """``wxyz`` of a pad lying on the ground whose top (pad +y) points ``yaw_rad`` from north toward east.

    A pad laid top-north is east-north-up, which is the display frame itself; its
    heading turns it about the up axis by ``-yaw_rad``.
    """
    half = -0.5 * float(yaw_rad)
    return np.array([math.cos(half), 0.0, 0.0, math.sin(half)])
