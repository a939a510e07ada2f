"""The pad's pose from planar points: the one pose step of the detector and of the measured camera model.

:func:`planar_pose` takes the pad-frame points of the markers seen (planar: the pad's z = 0) and their image
points (px) and returns the pad's rotation and translation in the camera frame and the RMS reprojection error:

1. **two candidates** by IPPE (:func:`ippe_kernel`, compiled, no allocation: a planar target always has two
   poses that explain a homography about equally well from afar): the image points undistorted as
   ``cv2.undistortPoints`` does it (:func:`undistort_kernel`, the same numbers to the bit), the plane's frame
   from the points, the normalised DLT homography, the two rotations in closed form from its Jacobian, each
   one's translation by least squares, in OpenCV's order with OpenCV's pixel errors: the candidates of
   ``cv2.solvePnPGeneric(SOLVEPNP_IPPE)`` to about 1e-13, except that OpenCV's rotation vector loses
   digits near a half turn (about eps / (pi - angle)^2: the pad seen square on is a half turn) where this
   rotation does not, and that OpenCV's half-turn plane frame is a reflection (points off z = 0 with their
   normal along -z) where this one is a rotation. Where it declines (points on no plane, the first three on a
   line, all image points at one place, a non-finite step) OpenCV's IPPE is asked instead;
2. **the candidate facing the expected normal** (:func:`choose`): the one whose pad +z axis points most along
   the pad normal expected from the vehicle's attitude (camera frame), or, with no normal, the lower error;
3. **polish** (more than 4 points, as before): Gauss-Newton with Levenberg-Marquardt damping in pixel space on
   every point, compiled (:func:`onboard.flight.jit.kernel`: no allocation inside), with the analytic Jacobian
   of the projection through OpenCV's distortion model (``k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4]]]``, the
   same formula as ``cv2.projectPoints``). The rotation is updated on the left, ``R <- exp([d]x) R``, the
   translation added. It stops when a step changes the pose by less than 1e-10 (relative) or the cost by less
   than 1e-14 (relative), or after :data:`MAX_ITERATIONS`: OpenCV's ``solvePnPRefineLM`` always runs its 20
   iterations and stops a few micrometres short of the minimum this one reaches;
4. the **RMS reprojection error** (px) from the same projection as the polish.

Robust: non-finite points, fewer than 4 points, or IPPE failing (here and in OpenCV) give None (no pose); a start with a point behind
the camera (or on its plane), a singular normal matrix at every damping, or a polish that does not lower the
cost keep the IPPE pose (status :data:`KEPT`); the result never holds a NaN. A pose behind the camera
(``t_z <= 0``) is still returned: the callers refuse it. The tilted 14-coefficient model (``tauX``, ``tauY``
not zero) is polished by ``cv2.solvePnPRefineLM`` instead (status :data:`OPENCV`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from onboard.flight.jit import kernel

#: the polish's cap on iterations (from the IPPE start it takes 3 to 35 on a flight's calls, median 8: far away
#: the pad's tilt is weakly seen and Gauss-Newton converges linearly there)
MAX_ITERATIONS = 50
#: status of a pose: polished to convergence; not polished (4 points, as the callers always did); the IPPE pose
#: kept (the polish could not run or lower the cost); polished but stopped by the cap; polished by OpenCV's LM;
#: no pose
CONVERGED, UNPOLISHED, KEPT, CAPPED, OPENCV, NONE = 0, 1, 2, 3, 4, -1
_STEP_RTOL = 1e-10
_COST_RTOL = 1e-14
_MIN_Z = 1e-9  # m: a point this close to the camera's plane has no projection
_WORK = 108  # the kernels' scratch: 6x6 normal matrix, its factor, gradient, step, trial pose, 3 of info
_NO_NORMAL = np.zeros(3)
_NO_PROJECTION = 1e300  # the kernel's RMS error where a point has no projection


@dataclass(frozen=True, slots=True)
class PlanarPose:
    """The pad's pose in the camera frame: ``R`` (3x3, pad to camera), ``t`` (m), the RMS reprojection error
    (px) over the points, how the pose was finished (``status``) and the polish's iterations."""

    R: np.ndarray
    t: np.ndarray
    rms_px: float
    status: int
    iterations: int


@kernel
def _rotvec_to_dcm(rx, ry, rz, R):
    """Rodrigues' formula into ``R`` (3x3) for the rotation vector (rx, ry, rz) (rad)."""
    th2 = rx * rx + ry * ry + rz * rz
    th = math.sqrt(th2)
    if th < 1e-6:  # series of sin(th)/th and (1 - cos th)/th^2, exact to rounding here
        a = 1.0 - th2 / 6.0
        b = 0.5 - th2 / 24.0
    else:
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / th2
    R[0, 0] = 1.0 - b * (ry * ry + rz * rz)
    R[0, 1] = -a * rz + b * rx * ry
    R[0, 2] = a * ry + b * rx * rz
    R[1, 0] = a * rz + b * rx * ry
    R[1, 1] = 1.0 - b * (rx * rx + rz * rz)
    R[1, 2] = -a * rx + b * ry * rz
    R[2, 0] = -a * ry + b * rx * rz
    R[2, 1] = a * rx + b * ry * rz
    R[2, 2] = 1.0 - b * (rx * rx + ry * ry)


@kernel
def _cost(obj, img, K, d, R, t, guard):
    """Sum of squared pixel residuals of the pose (R, t); with ``guard``, infinity when a point is not in front
    of the camera, without it every point projected as ``cv2.projectPoints`` projects it (Z = 0 as Z = 1)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    c = 0.0
    for i in range(obj.shape[0]):
        px, py, pz = obj[i, 0], obj[i, 1], obj[i, 2]
        X = R[0, 0] * px + R[0, 1] * py + R[0, 2] * pz + t[0]
        Y = R[1, 0] * px + R[1, 1] * py + R[1, 2] * pz + t[1]
        Z = R[2, 0] * px + R[2, 1] * py + R[2, 2] * pz + t[2]
        if guard:
            if not Z > _MIN_Z:
                return np.inf
            x = X / Z
            y = Y / Z
        else:
            iz = 1.0 / Z if Z != 0.0 else 1.0
            x = X * iz
            y = Y * iz
        r2 = x * x + y * y
        rad = (1.0 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]))) / (1.0 + r2 * (d[5] + r2 * (d[6] + r2 * d[7])))
        xd = x * rad + 2.0 * d[2] * x * y + d[3] * (r2 + 2.0 * x * x) + r2 * (d[8] + r2 * d[9])
        yd = y * rad + d[2] * (r2 + 2.0 * y * y) + 2.0 * d[3] * x * y + r2 * (d[10] + r2 * d[11])
        du = fx * xd + cx - img[i, 0]
        dv = fy * yd + cy - img[i, 1]
        c += du * du + dv * dv
    return c


@kernel
def _normal_equations(obj, img, K, d, R, t, A, g, J):
    """J^T J into ``A`` (6x6) and J^T r into ``g`` (6) of the pixel residuals r, parameters (rotation on the
    left, translation), ``J`` (2x6) scratch for one point's two rows; returns the cost (sum of r^2), infinity
    when a point is not in front of the camera."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    for a in range(6):
        g[a] = 0.0
        for b in range(6):
            A[a, b] = 0.0
    c = 0.0
    for i in range(obj.shape[0]):
        px, py, pz = obj[i, 0], obj[i, 1], obj[i, 2]
        qx = R[0, 0] * px + R[0, 1] * py + R[0, 2] * pz
        qy = R[1, 0] * px + R[1, 1] * py + R[1, 2] * pz
        qz = R[2, 0] * px + R[2, 1] * py + R[2, 2] * pz
        X, Y, Z = qx + t[0], qy + t[1], qz + t[2]
        if not Z > _MIN_Z:
            return np.inf
        iz = 1.0 / Z
        x = X * iz
        y = Y * iz
        r2 = x * x + y * y
        num = 1.0 + r2 * (d[0] + r2 * (d[1] + r2 * d[4]))
        den = 1.0 + r2 * (d[5] + r2 * (d[6] + r2 * d[7]))
        rad = num / den
        drad = ((d[0] + r2 * (2.0 * d[1] + 3.0 * r2 * d[4])) * den
                - num * (d[5] + r2 * (2.0 * d[6] + 3.0 * r2 * d[7]))) / (den * den)
        sx = d[8] + 2.0 * d[9] * r2  # d(s1 r2 + s2 r2^2)/d r2
        sy = d[10] + 2.0 * d[11] * r2
        xd = x * rad + 2.0 * d[2] * x * y + d[3] * (r2 + 2.0 * x * x) + r2 * (d[8] + r2 * d[9])
        yd = y * rad + d[2] * (r2 + 2.0 * y * y) + 2.0 * d[3] * x * y + r2 * (d[10] + r2 * d[11])
        ru = fx * xd + cx - img[i, 0]
        rv = fy * yd + cy - img[i, 1]
        c += ru * ru + rv * rv
        # distorted wrt normalised coordinates
        dxx = rad + 2.0 * x * x * drad + 2.0 * d[2] * y + 6.0 * d[3] * x + 2.0 * x * sx
        dxy = 2.0 * x * y * drad + 2.0 * d[2] * x + 2.0 * d[3] * y + 2.0 * y * sx
        dyx = 2.0 * x * y * drad + 2.0 * d[2] * x + 2.0 * d[3] * y + 2.0 * x * sy
        dyy = rad + 2.0 * y * y * drad + 6.0 * d[2] * y + 2.0 * d[3] * x + 2.0 * y * sy
        # pixels wrt the camera-frame point: (fx, fy) * D(xd, yd)/D(x, y) * D(x, y)/D(X, Y, Z)
        ux = fx * dxx * iz
        uy = fx * dxy * iz
        uz = -(ux * x + uy * y)
        vx = fy * dyx * iz
        vy = fy * dyy * iz
        vz = -(vx * x + vy * y)
        # D(X, Y, Z)/D(rotation) = -[q]x, D/D(translation) = I
        ju0, ju1, ju2 = uz * qy - uy * qz, ux * qz - uz * qx, uy * qx - ux * qy
        jv0, jv1, jv2 = vz * qy - vy * qz, vx * qz - vz * qx, vy * qx - vx * qy
        J[0, 0], J[0, 1], J[0, 2], J[0, 3], J[0, 4], J[0, 5] = ju0, ju1, ju2, ux, uy, uz
        J[1, 0], J[1, 1], J[1, 2], J[1, 3], J[1, 4], J[1, 5] = jv0, jv1, jv2, vx, vy, vz
        for a in range(6):
            ja, jb = J[0, a], J[1, a]
            g[a] += ja * ru + jb * rv
            for b in range(a, 6):
                A[a, b] += ja * J[0, b] + jb * J[1, b]
    for a in range(6):
        for b in range(a):
            A[a, b] = A[b, a]
    return c


@kernel
def _damped_step(A, g, lam, L, step):
    """Solve (A + lam diag(A)) step = -g by Cholesky (``L`` scratch, 6x6); False where it is not positive
    definite."""
    dmax = 0.0
    for a in range(6):
        dmax = max(dmax, A[a, a])
    if not dmax > 0.0 or not math.isfinite(dmax):
        return False
    for a in range(6):
        for b in range(a + 1):
            s = A[a, b]
            if a == b:
                s += lam * max(A[a, a], 1e-12 * dmax)
            for k in range(b):
                s -= L[a, k] * L[b, k]
            if a == b:
                if not s > 1e-300:
                    return False
                L[a, a] = math.sqrt(s)
            else:
                L[a, b] = s / L[b, b]
    for a in range(6):  # forward: L y = -g
        s = -g[a]
        for k in range(a):
            s -= L[a, k] * step[k]
        step[a] = s / L[a, a]
    for a in range(5, -1, -1):  # back: L^T x = y
        s = step[a]
        for k in range(a + 1, 6):
            s -= L[k, a] * step[k]
        step[a] = s / L[a, a]
    for a in range(6):
        if not math.isfinite(step[a]):
            return False
    return True


@kernel
def polish_kernel(obj, img, K, d, R, t, max_iter, work, info):
    """Levenberg-Marquardt on the pose (R, t) in place (see the module's docstring). ``d``: 12 distortion
    coefficients (zeros where the camera has fewer); ``work``: scratch of :data:`_WORK` floats. ``info`` (3)
    gets the final cost, the start's cost and the iterations. Returns the status (:data:`CONVERGED`,
    :data:`CAPPED`, :data:`KEPT`: R, t unchanged)."""
    A = work[0:36].reshape((6, 6))
    L = work[36:72].reshape((6, 6))
    g = work[72:78]
    step = work[78:84]
    Rs = work[84:93].reshape((3, 3))
    Rn = work[93:102].reshape((3, 3))
    tn = work[102:105]
    J = work[36:48].reshape((2, 6))  # L's rows, free while the normal equations are built
    c0 = _normal_equations(obj, img, K, d, R, t, A, g, J)
    info[1] = c0
    info[0] = c0
    info[2] = 0.0
    if not math.isfinite(c0):
        return KEPT
    c = c0
    lam = 1e-6
    tnorm = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
    status = CAPPED
    it = 0
    moved = False
    while it < max_iter:
        it += 1
        accepted = False
        done = False
        while lam < 1e16:
            if _damped_step(A, g, lam, L, step):
                _rotvec_to_dcm(step[0], step[1], step[2], Rs)
                for a in range(3):
                    for b in range(3):
                        Rn[a, b] = Rs[a, 0] * R[0, b] + Rs[a, 1] * R[1, b] + Rs[a, 2] * R[2, b]
                    tn[a] = t[a] + step[3 + a]
                cn = _cost(obj, img, K, d, Rn, tn, True)
                if cn <= c:
                    accepted = True
                    small = (math.sqrt(step[0] ** 2 + step[1] ** 2 + step[2] ** 2) <= _STEP_RTOL
                             and math.sqrt(step[3] ** 2 + step[4] ** 2 + step[5] ** 2) <= _STEP_RTOL * tnorm)
                    done = small or c - cn <= _COST_RTOL * c
                    for a in range(3):
                        for b in range(3):
                            R[a, b] = Rn[a, b]
                        t[a] = tn[a]
                    tnorm = math.sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2])
                    c = cn
                    moved = True
                    lam = max(lam * 0.1, 1e-12)
                    break
            lam *= 10.0
        if not accepted:  # no damping lowers the cost: at the minimum to rounding
            status = CONVERGED if moved else KEPT
            break
        if done:
            status = CONVERGED
            break
        _normal_equations(obj, img, K, d, R, t, A, g, J)
    info[0] = c
    info[2] = it
    return status


@kernel
def _finite(a):
    for i in range(a.shape[0]):
        for j in range(a.shape[1]):
            if not math.isfinite(a[i, j]):
                return False
    return True


# ------------------------------------------------------------------------------------------------ IPPE
# The two candidate poses of a planar target (Collins and Bartoli, "Infinitesimal Plane-Based Pose Estimation",
# IJCV 2014), as OpenCV's SOLVEPNP_IPPE makes them, from image points already in normalised coordinates
# (cv2.undistortPoints: the same call OpenCV makes inside solvePnPGeneric):
#   1. the plane's frame: the points centred on their mean and, where they are not on z = 0 (within
#      _PLANE_TOL), turned so that the normal of their first three points is +z;
#   2. the homography from that frame to the normalised image by the normalised DLT with the linear part
#      eliminated (Harker and O'Leary): both point sets centred and scaled to RMS radius sqrt(2), the
#      perspective row (h7 h8 h9) the eigenvector of least eigenvalue of a 3x3 matrix, the rest from it;
#   3. the two rotations in closed form from the homography's Jacobian at the frame's origin;
#   4. each rotation's translation by linear least squares on every point;
#   5. the candidates ordered by the RMS error in normalised coordinates as OpenCV orders them (single
#      precision, the first candidate first on a tie) and their RMS pixel errors through the full projection.
_PLANE_TOL = 1e-3  # OpenCV's IPPE_SMALL: off-plane tolerance of the object points (their units)
_FLT_EPS = 1.1920928955078125e-07
_IPPE_WORK = 27  # the plane's rotation, the 3x3 matrix and its eigenvectors
_UNDISTORT_ITERATIONS = 5  # cv2.undistortPoints' default (TermCriteria COUNT 5), which solvePnPGeneric uses
_MIN_SPREAD = 1e-20  # a point set's squared RMS radius below this (relative to its squared mean + 1): one place


@kernel
def _rotation_to_z(ax, ay, az, R):
    """The rotation taking the unit vector (ax, ay, az) to +z about the axis perpendicular to both, into R."""
    c = az
    if abs(1.0 + c) < _FLT_EPS:  # a is -z: a half turn about x
        for i in range(3):
            for j in range(3):
                R[i, j] = 0.0
        R[0, 0] = 1.0
        R[1, 1] = -1.0
        R[2, 2] = -1.0
        return
    f = 1.0 / (1.0 + c)
    R[0, 0] = 1.0 - ax * ax * f
    R[0, 1] = -ax * ay * f
    R[0, 2] = -ax
    R[1, 0] = -ax * ay * f
    R[1, 1] = 1.0 - ay * ay * f
    R[1, 2] = -ay
    R[2, 0] = ax
    R[2, 1] = ay
    R[2, 2] = 1.0 - (ax * ax + ay * ay) * f


@kernel
def _least_eigenvector(S, V):
    """Cyclic Jacobi on the symmetric 3x3 ``S`` (destroyed: its diagonal ends as the eigenvalues); ``V`` gets
    the eigenvectors as columns. Returns the column of the least eigenvalue, -1 where S is not finite."""
    for i in range(3):
        for j in range(3):
            if not math.isfinite(S[i, j]):
                return -1
            V[i, j] = 1.0 if i == j else 0.0
    for _sweep in range(30):
        off = abs(S[0, 1]) + abs(S[0, 2]) + abs(S[1, 2])
        if off == 0.0:
            break
        for p, q in ((0, 1), (0, 2), (1, 2)):
            spq = S[p, q]
            if spq == 0.0:
                continue
            if abs(spq) <= 1e-18 * min(abs(S[p, p]), abs(S[q, q])):
                S[p, q] = 0.0
                S[q, p] = 0.0
                continue
            theta = (S[q, q] - S[p, p]) / (2.0 * spq)
            tt = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
            if theta < 0.0:
                tt = -tt
            c = 1.0 / math.sqrt(tt * tt + 1.0)
            s = tt * c
            for k in range(3):  # S J
                skp, skq = S[k, p], S[k, q]
                S[k, p] = c * skp - s * skq
                S[k, q] = s * skp + c * skq
            for k in range(3):  # J^T (S J)
                spk, sqk = S[p, k], S[q, k]
                S[p, k] = c * spk - s * sqk
                S[q, k] = s * spk + c * sqk
            S[p, q] = 0.0
            S[q, p] = 0.0
            for k in range(3):
                vkp, vkq = V[k, p], V[k, q]
                V[k, p] = c * vkp - s * vkq
                V[k, q] = s * vkp + c * vkq
    best = 0
    for k in range(1, 3):
        if S[k, k] < S[best, best]:
            best = k
    return best


@kernel
def undistort_kernel(img, K, d, iterations, nrm):
    """Normalised image coordinates of the pixels ``img`` (n, 2) into ``nrm``: the pinhole's inverse, then the
    distortion inverted by ``iterations`` fixed-point steps x <- (x_d - tangential(x)) / radial(x) from x = x_d, as
    ``cv2.undistortPoints`` inverts it (5 steps by default, with its rule of stopping at the first guess where
    the radial factor turns negative). ``K`` without skew."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    ifx, ify = 1.0 / fx, 1.0 / fy
    for i in range(img.shape[0]):
        x0 = (img[i, 0] - cx) * ifx
        y0 = (img[i, 1] - cy) * ify
        x, y = x0, y0
        for _ in range(iterations):
            r2 = x * x + y * y
            inv_rad = (1.0 + ((d[7] * r2 + d[6]) * r2 + d[5]) * r2) / (1.0 + ((d[4] * r2 + d[1]) * r2 + d[0]) * r2)
            if inv_rad < 0.0:
                x, y = x0, y0
                break
            tx = 2.0 * d[2] * x * y + d[3] * (r2 + 2.0 * x * x) + d[8] * r2 + d[9] * r2 * r2
            ty = d[2] * (r2 + 2.0 * y * y) + 2.0 * d[3] * x * y + d[10] * r2 + d[11] * r2 * r2
            x = (x0 - tx) * inv_rad
            y = (y0 - ty) * inv_rad
        nrm[i, 0] = x
        nrm[i, 1] = y


@kernel
def project_kernel(pts, R, t, K, d, cam, px):
    """Points ``pts`` (n, 3) moved by (R, t) into the camera frame (``cam``, m) and projected to pixels (``px``)
    through (``K``, 12 coefficients ``d``) by ``cv2.projectPoints``' formula (a point on the camera's plane
    projected as if at Z = 1; the pixels equal OpenCV's to rounding, not always to the bit)."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    for i in range(pts.shape[0]):
        px_, py_, pz_ = pts[i, 0], pts[i, 1], pts[i, 2]
        X = R[0, 0] * px_ + R[0, 1] * py_ + R[0, 2] * pz_ + t[0]
        Y = R[1, 0] * px_ + R[1, 1] * py_ + R[1, 2] * pz_ + t[1]
        Z = R[2, 0] * px_ + R[2, 1] * py_ + R[2, 2] * pz_ + t[2]
        cam[i, 0], cam[i, 1], cam[i, 2] = X, Y, Z
        iz = 1.0 / Z if Z != 0.0 else 1.0
        x = X * iz
        y = Y * iz
        r2 = x * x + y * y
        r4 = r2 * r2
        r6 = r4 * r2
        rad = (1.0 + d[0] * r2 + d[1] * r4 + d[4] * r6) * (1.0 / (1.0 + d[5] * r2 + d[6] * r4 + d[7] * r6))
        xd = x * rad + d[2] * 2.0 * x * y + d[3] * (r2 + 2.0 * x * x) + d[8] * r2 + d[9] * r4
        yd = y * rad + d[2] * (r2 + 2.0 * y * y) + d[3] * 2.0 * x * y + d[10] * r2 + d[11] * r4
        px[i, 0] = xd * fx + cx
        px[i, 1] = yd * fy + cy


@kernel
def _plane_point(obj, i, P, mx, my, mz):
    """Object point ``i`` in the plane's frame: centred on (mx, my, mz), turned by ``P`` (its x and y)."""
    x, y, z = obj[i, 0] - mx, obj[i, 1] - my, obj[i, 2] - mz
    return P[0, 0] * x + P[0, 1] * y + P[0, 2] * z, P[1, 0] * x + P[1, 1] * y + P[1, 2] * z


@kernel
def _f32(x):
    return np.float32(x)


@kernel
def ippe_kernel(obj, nrm, img, K, d, work, Rc, tc, errs):
    """The two IPPE candidates (see the block's comment) of the object points ``obj`` (n, 3) seen at normalised
    image points ``nrm`` (n, 2) and at pixels ``img`` (n, 2) through (``K``, 12 coefficients ``d``): rotations
    into ``Rc`` (2, 3, 3), translations into ``tc`` (2, 3), RMS pixel errors (OpenCV's: the root of the mean
    squared coordinate residual) into ``errs`` (2), in OpenCV's order. ``work``: :data:`_IPPE_WORK` floats.
    Returns 2, or 0 where it declines (a non-finite value, too few points, points not on one plane, a
    degenerate configuration): the caller then asks OpenCV."""
    n = obj.shape[0]
    if n < 4 or nrm.shape[0] != n or img.shape[0] != n:
        return 0
    P = work[0:9].reshape((3, 3))
    S = work[9:18].reshape((3, 3))
    V = work[18:27].reshape((3, 3))
    # 1. the plane's frame
    mx = my = mz = 0.0
    flat = True
    for i in range(n):
        mx += obj[i, 0]
        my += obj[i, 1]
        mz += obj[i, 2]
        if abs(obj[i, 2]) > _PLANE_TOL:
            flat = False
    mx /= n
    my /= n
    mz /= n
    for i in range(3):
        for j in range(3):
            P[i, j] = 1.0 if i == j else 0.0
    if not flat:
        e1x, e1y, e1z = obj[0, 0] - obj[1, 0], obj[0, 1] - obj[1, 1], obj[0, 2] - obj[1, 2]
        e2x, e2y, e2z = obj[0, 0] - obj[2, 0], obj[0, 1] - obj[2, 1], obj[0, 2] - obj[2, 2]
        nx, ny, nz = e1y * e2z - e2y * e1z, e2x * e1z - e1x * e2z, e1x * e2y - e2x * e1y
        nn = math.sqrt(nx * nx + ny * ny + nz * nz)
        if not nn > _PLANE_TOL:  # the first three points on a line: OpenCV's SVD path
            return 0
        _rotation_to_z(nx / nn, ny / nn, nz / nn, P)
        for i in range(n):
            x, y, z = obj[i, 0] - mx, obj[i, 1] - my, obj[i, 2] - mz
            if abs(P[2, 0] * x + P[2, 1] * y + P[2, 2] * z) > _PLANE_TOL:
                return 0  # not one plane
    # 2. the homography: both sets' means and RMS radii
    ax0 = ay0 = bx0 = by0 = 0.0
    for i in range(n):
        px, py = _plane_point(obj, i, P, mx, my, mz)
        ax0 += px
        ay0 += py
        bx0 += nrm[i, 0]
        by0 += nrm[i, 1]
    ax0 /= n
    ay0 /= n
    bx0 /= n
    by0 /= n
    ka = kb = 0.0
    for i in range(n):
        px, py = _plane_point(obj, i, P, mx, my, mz)
        ka += (px - ax0) ** 2 + (py - ay0) ** 2
        kb += (nrm[i, 0] - bx0) ** 2 + (nrm[i, 1] - by0) ** 2
    if not (ka > _MIN_SPREAD * n * (1.0 + ax0 * ax0 + ay0 * ay0)
            and kb > _MIN_SPREAD * n * (1.0 + bx0 * bx0 + by0 * by0)):
        return 0  # every point at one place
    sa = math.sqrt(2.0 * n / ka)
    sb = math.sqrt(2.0 * n / kb)
    if not (math.isfinite(sa) and math.isfinite(sb) and math.isfinite(ax0 + ay0 + bx0 + by0)):
        return 0
    # the means of the products (the constant column eliminated) and the normalised source's moments
    m1 = m2 = m3 = m4 = 0.0
    aa = ab = bb = 0.0
    for i in range(n):
        px, py = _plane_point(obj, i, P, mx, my, mz)
        ux, uy = sa * (px - ax0), sa * (py - ay0)
        vx, vy = sb * (nrm[i, 0] - bx0), sb * (nrm[i, 1] - by0)
        m1 -= vx * ux
        m2 -= vx * uy
        m3 -= vy * ux
        m4 -= vy * uy
        aa += ux * ux
        ab += ux * uy
        bb += uy * uy
    m1 /= n
    m2 /= n
    m3 /= n
    m4 /= n
    det = aa * bb - ab * ab
    if not (det > 0.0 and math.isfinite(det)):
        return 0
    w00, w01, w11 = bb / det, -ab / det, aa / det
    # G = sum of u m^T (x rows and y rows), then the linear part's least squares B = W G
    gx00 = gx01 = gx02 = gx10 = gx11 = gx12 = 0.0
    gy00 = gy01 = gy02 = gy10 = gy11 = gy12 = 0.0
    for i in range(n):
        px, py = _plane_point(obj, i, P, mx, my, mz)
        ux, uy = sa * (px - ax0), sa * (py - ay0)
        vx, vy = sb * (nrm[i, 0] - bx0), sb * (nrm[i, 1] - by0)
        r0, r1, r2 = -vx * ux - m1, -vx * uy - m2, -vx
        s0, s1, s2 = -vy * ux - m3, -vy * uy - m4, -vy
        gx00 += ux * r0
        gx01 += ux * r1
        gx02 += ux * r2
        gx10 += uy * r0
        gx11 += uy * r1
        gx12 += uy * r2
        gy00 += ux * s0
        gy01 += ux * s1
        gy02 += ux * s2
        gy10 += uy * s0
        gy11 += uy * s1
        gy12 += uy * s2
    bx00, bx01, bx02 = w00 * gx00 + w01 * gx10, w00 * gx01 + w01 * gx11, w00 * gx02 + w01 * gx12
    bx10, bx11, bx12 = w01 * gx00 + w11 * gx10, w01 * gx01 + w11 * gx11, w01 * gx02 + w11 * gx12
    by00, by01, by02 = w00 * gy00 + w01 * gy10, w00 * gy01 + w01 * gy11, w00 * gy02 + w01 * gy12
    by10, by11, by12 = w01 * gy00 + w11 * gy10, w01 * gy01 + w11 * gy11, w01 * gy02 + w11 * gy12
    # the residual's normal matrix in (h7, h8, h9)
    for a in range(3):
        for b in range(3):
            S[a, b] = 0.0
    for i in range(n):
        px, py = _plane_point(obj, i, P, mx, my, mz)
        ux, uy = sa * (px - ax0), sa * (py - ay0)
        vx, vy = sb * (nrm[i, 0] - bx0), sb * (nrm[i, 1] - by0)
        r0 = -vx * ux - m1 - (ux * bx00 + uy * bx10)
        r1 = -vx * uy - m2 - (ux * bx01 + uy * bx11)
        r2 = -vx - (ux * bx02 + uy * bx12)
        s0 = -vy * ux - m3 - (ux * by00 + uy * by10)
        s1 = -vy * uy - m4 - (ux * by01 + uy * by11)
        s2 = -vy - (ux * by02 + uy * by12)
        S[0, 0] += r0 * r0 + s0 * s0
        S[0, 1] += r0 * r1 + s0 * s1
        S[0, 2] += r0 * r2 + s0 * s2
        S[1, 1] += r1 * r1 + s1 * s1
        S[1, 2] += r1 * r2 + s1 * s2
        S[2, 2] += r2 * r2 + s2 * s2
    S[1, 0], S[2, 0], S[2, 1] = S[0, 1], S[0, 2], S[1, 2]
    k = _least_eigenvector(S, V)
    if k < 0:
        return 0
    h7, h8, h9 = V[0, k], V[1, k], V[2, k]
    h1 = -(bx00 * h7 + bx01 * h8 + bx02 * h9)
    h2 = -(bx10 * h7 + bx11 * h8 + bx12 * h9)
    h3 = -(m1 * h7 + m2 * h8)
    h4 = -(by00 * h7 + by01 * h8 + by02 * h9)
    h5 = -(by10 * h7 + by11 * h8 + by12 * h9)
    h6 = -(m3 * h7 + m4 * h8)
    # undo the normalisations: H = T_b^-1 Hn T_a, scaled to H22 = 1
    ib = 1.0 / sb
    r0c0, r0c1, r0c2 = ib * h1 + bx0 * h7, ib * h2 + bx0 * h8, ib * h3 + bx0 * h9
    r1c0, r1c1, r1c2 = ib * h4 + by0 * h7, ib * h5 + by0 * h8, ib * h6 + by0 * h9
    H00, H01, H02 = sa * r0c0, sa * r0c1, r0c2 - sa * (ax0 * r0c0 + ay0 * r0c1)
    H10, H11, H12 = sa * r1c0, sa * r1c1, r1c2 - sa * (ax0 * r1c0 + ay0 * r1c1)
    H20, H21, H22 = sa * h7, sa * h8, h9 - sa * (ax0 * h7 + ay0 * h8)
    if not (H22 != 0.0 and math.isfinite(H22)):
        return 0
    ih = 1.0 / H22
    H00, H01, H02, H10, H11, H12, H20, H21 = (H00 * ih, H01 * ih, H02 * ih, H10 * ih, H11 * ih, H12 * ih,
                                              H20 * ih, H21 * ih)
    # 3. the rotations: the Jacobian of the homography at the origin, in the frame whose z is the line of sight
    j00, j01 = H00 - H20 * H02, H01 - H21 * H02
    j10, j11 = H10 - H20 * H12, H11 - H21 * H12
    pp, qq = H02, H12
    vn = math.sqrt(pp * pp + qq * qq + 1.0)
    _rotation_to_z(pp / vn, qq / vn, 1.0 / vn, S)  # S: the rotation taking the line of sight to +z ...
    for a in range(3):  # ... V: its transpose, taking +z to the line of sight
        for b in range(3):
            V[a, b] = S[b, a]
    c00, c01 = V[0, 0] - pp * V[2, 0], V[0, 1] - pp * V[2, 1]
    c10, c11 = V[1, 0] - qq * V[2, 0], V[1, 1] - qq * V[2, 1]
    dc = c00 * c11 - c01 * c10
    if not (dc != 0.0 and math.isfinite(dc)):
        return 0
    i00, i01, i10, i11 = c11 / dc, -c01 / dc, -c10 / dc, c00 / dc
    a00, a01 = i00 * j00 + i01 * j10, i00 * j01 + i01 * j11
    a10, a11 = i10 * j00 + i11 * j10, i10 * j01 + i11 * j11
    q00 = a00 * a00 + a01 * a01
    q01 = a00 * a10 + a01 * a11
    q11 = a10 * a10 + a11 * a11
    g2 = 0.5 * (q00 + q11 + math.sqrt((q00 - q11) ** 2 + 4.0 * q01 * q01))  # largest singular value, squared
    g = math.sqrt(g2)
    if not (g >= _FLT_EPS and math.isfinite(g)):
        return 0
    r00, r01, r10, r11 = a00 / g, a01 / g, a10 / g, a11 / g
    b0 = math.sqrt(max(0.0, 1.0 - r00 * r00 - r10 * r10))
    b1 = math.sqrt(max(0.0, 1.0 - r01 * r01 - r11 * r11))
    if r00 * r01 + r10 * r11 > 0.0:  # the columns orthogonal
        b1 = -b1
    for m in range(2):
        sg = 1.0 if m == 0 else -1.0
        x0, x1, x2 = r00, r10, sg * b0  # first column, in the line-of-sight frame
        y0, y1, y2 = r01, r11, sg * b1  # second column
        z0, z1, z2 = x1 * y2 - x2 * y1, x2 * y0 - x0 * y2, x0 * y1 - x1 * y0
        for a in range(3):
            # the candidate in the plane's frame, then turned back to the object's: R = V C P
            e0 = V[a, 0] * x0 + V[a, 1] * x1 + V[a, 2] * x2
            e1 = V[a, 0] * y0 + V[a, 1] * y1 + V[a, 2] * y2
            e2 = V[a, 0] * z0 + V[a, 1] * z1 + V[a, 2] * z2
            for b in range(3):
                Rc[m, a, b] = e0 * P[0, b] + e1 * P[1, b] + e2 * P[2, b]
        # 4. the translation: least squares of (X - u Z, Y - v Z) = 0 on every point, centred sums
        su = sv = 0.0
        for i in range(n):
            su += nrm[i, 0]
            sv += nrm[i, 1]
        su /= n
        sv /= n
        fx = fy = fz = duu = 0.0  # sums of the point's offsets, and of the image spread
        for i in range(n):
            px, py, pz = obj[i, 0], obj[i, 1], obj[i, 2]
            rx = Rc[m, 0, 0] * px + Rc[m, 0, 1] * py + Rc[m, 0, 2] * pz
            ry = Rc[m, 1, 0] * px + Rc[m, 1, 1] * py + Rc[m, 1, 2] * pz
            rz = Rc[m, 2, 0] * px + Rc[m, 2, 1] * py + Rc[m, 2, 2] * pz
            u, v = nrm[i, 0], nrm[i, 1]
            ex, ey = u * rz - rx, v * rz - ry  # tx - u tz = ex, ty - v tz = ey
            fx += ex
            fy += ey
            fz += (u - su) * ex + (v - sv) * ey
            duu += (u - su) ** 2 + (v - sv) ** 2
        if not (duu > 0.0 and math.isfinite(duu)):
            return 0
        tz = -fz / duu
        tc[m, 2] = tz
        tc[m, 0] = fx / n + su * tz
        tc[m, 1] = fy / n + sv * tz
    # 5. OpenCV's order (single precision RMS in normalised coordinates) and the pixel errors
    e32a = e32b = 0.0
    for m in range(2):
        acc = _f32(0.0)
        for i in range(n):
            px, py, pz = obj[i, 0], obj[i, 1], obj[i, 2]
            X = Rc[m, 0, 0] * px + Rc[m, 0, 1] * py + Rc[m, 0, 2] * pz + tc[m, 0]
            Y = Rc[m, 1, 0] * px + Rc[m, 1, 1] * py + Rc[m, 1, 2] * pz + tc[m, 1]
            Z = Rc[m, 2, 0] * px + Rc[m, 2, 1] * py + Rc[m, 2, 2] * pz + tc[m, 2]
            iz = 1.0 / Z if Z != 0.0 else 1.0
            dx = np.float64(_f32(X * iz - nrm[i, 0]))
            dy = np.float64(_f32(Y * iz - nrm[i, 1]))
            acc = _f32(np.float64(acc) + np.float64(_f32(np.float64(_f32(dx * dx)) + np.float64(_f32(dy * dy)))))
        e = np.float64(_f32(math.sqrt(np.float64(_f32(np.float64(acc) / (2.0 * n))))))
        if m == 0:
            e32a = e
        else:
            e32b = e
        errs[m] = math.sqrt(_cost(obj, img, K, d, Rc[m], tc[m], False) / (2.0 * n))
    for m in range(2):
        for a in range(3):
            if not math.isfinite(tc[m, a]):
                return 0
            for b in range(3):
                if not math.isfinite(Rc[m, a, b]):
                    return 0
    if e32b < e32a:  # the second first (OpenCV keeps the first on a tie)
        for a in range(3):
            for b in range(3):
                Rc[0, a, b], Rc[1, a, b] = Rc[1, a, b], Rc[0, a, b]
            tc[0, a], tc[1, a] = tc[1, a], tc[0, a]
        errs[0], errs[1] = errs[1], errs[0]
    return 2


@kernel
def _choose_rotation(Rc, m, errs, normal, has_normal):
    """Index of the candidate rotation (``Rc[k]``, k < m) whose third column lies most along ``normal``, or with
    no normal (or one candidate) the lowest error; the first on a tie."""
    best = 0
    if m < 2:
        return 0
    if not has_normal:
        for k in range(1, m):
            if errs[k] < errs[best]:
                best = k
        return best
    score = -np.inf
    for k in range(m):
        s = Rc[k, 0, 2] * normal[0] + Rc[k, 1, 2] * normal[1] + Rc[k, 2, 2] * normal[2]
        if s > score:
            score = s
            best = k
    return best


@kernel
def pose_kernel(obj, img, K, d, Rc, tc, errs, m, normal, has_normal, max_iter, work, out):
    """The whole step after the candidates (``m`` rotations ``Rc``, translations ``tc``, pixel errors ``errs``):
    the candidate facing ``normal``, polished (``max_iter`` iterations at most; 0: not polished), its RMS error.
    ``out`` (16): R (row-major 9), t (3), RMS (px), status, iterations, the candidate taken. Returns the status,
    :data:`NONE` where a point or the candidate taken is not finite."""
    n = obj.shape[0]
    out[13] = NONE
    if m < 1 or n < 4 or img.shape[0] != n or not (_finite(obj) and _finite(img)):
        return NONE
    R = out[0:9].reshape((3, 3))
    t = out[9:12]
    info = work[_WORK - 3:_WORK]
    k = _choose_rotation(Rc, m, errs, normal, has_normal)
    for a in range(3):
        t[a] = tc[k, a]
        if not math.isfinite(t[a]):
            return NONE
        for b in range(3):
            R[a, b] = Rc[k, a, b]
            if not math.isfinite(R[a, b]):
                return NONE
    status = polish_kernel(obj, img, K, d, R, t, max_iter, work, info)
    if max_iter == 0:
        status = UNPOLISHED
    cost = info[0]
    if math.isfinite(cost):
        out[12] = math.sqrt(cost / n)
    else:  # a point not in front of the camera: the candidate as it is, its error as OpenCV projects it
        status = KEPT
        c = _cost(obj, img, K, d, R, t, False)
        out[12] = math.sqrt(c / n) if math.isfinite(c) else _NO_PROJECTION
    out[13] = status
    out[14] = info[2]
    out[15] = k
    return status


#: the one buffer of a call: the result (16), the polish's scratch (a kernel calling the three kernels in turn
#: would save two calls of about 0.3 us each, and cost seconds of compilation)
_OUT, _PW = 0, 16
_BUF = _PW + _WORK


@kernel
def _rotvecs_to_dcms(rvecs, Rc):
    for k in range(rvecs.shape[0]):
        _rotvec_to_dcm(rvecs[k, 0], rvecs[k, 1], rvecs[k, 2], Rc[k])


def choose(rvecs, errs, normal: np.ndarray | None) -> int:
    """The one rule between a planar target's pose candidates (OpenCV's rotation vectors ``rvecs`` and their
    reprojection errors ``errs``): the candidate whose pad +z axis points most along ``normal`` (the pad normal
    expected in the camera frame), or the lowest error without one."""
    rv = np.asarray(rvecs, dtype=np.float64).reshape(-1, 3)
    er = np.asarray(errs, dtype=np.float64).reshape(-1)
    nv = _NO_NORMAL if normal is None else np.asarray(normal, dtype=np.float64).reshape(3)
    Rc = np.empty((max(len(rv), 1), 3, 3))
    for k in range(len(rv)):
        _rotvec_to_dcm(rv[k, 0], rv[k, 1], rv[k, 2], Rc[k])
    return int(_choose_rotation(Rc, len(rv), er, nv, normal is not None))


def distortion12(dist: np.ndarray) -> np.ndarray | None:
    """A camera's OpenCV coefficients as the kernels' 12, or None for a tilted sensor (14, tau not zero)."""
    d = np.zeros(12)
    dist = np.asarray(dist, dtype=np.float64).reshape(-1)
    if dist.size > 12:
        if np.any(dist[12:] != 0.0):
            return None
        dist = dist[:12]
    d[:dist.size] = dist
    return d


def polish(obj: np.ndarray, img: np.ndarray, K: np.ndarray, dist: np.ndarray, R: np.ndarray, t: np.ndarray,
           max_iter: int = MAX_ITERATIONS) -> tuple[np.ndarray, np.ndarray, float, int, int]:
    """The polish alone from the start (R, t): the pose, its RMS reprojection error (px; infinity where a point
    is not in front of the camera), the status and the iterations. Not for the tilted model."""
    obj = np.ascontiguousarray(obj, dtype=np.float64).reshape(-1, 3)
    img = np.ascontiguousarray(img, dtype=np.float64).reshape(-1, 2)
    d = distortion12(dist)
    if d is None:
        raise ValueError("the tilted-sensor distortion (14 coefficients) is polished by OpenCV")
    R = np.array(R, dtype=np.float64).reshape(3, 3)
    t = np.array(t, dtype=np.float64).reshape(3)
    info = np.empty(3)
    status = polish_kernel(obj, img, np.ascontiguousarray(K, dtype=np.float64), d, R, t, int(max_iter),
                           np.empty(_WORK), info)
    cost = info[0]
    rms = math.sqrt(cost / len(obj)) if math.isfinite(cost) else math.inf
    return R, t, rms, int(status), int(info[2])


def _opencv_pose(obj, img, K, dist, rvec, tvec, refine: bool) -> PlanarPose | None:
    """The tilted sensor's path: OpenCV's LM and projection."""
    status = UNPOLISHED
    if refine:
        rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec.reshape(3, 1).copy(), tvec.reshape(3, 1).copy())
        status = OPENCV
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    sq = np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1)
    rms = math.sqrt(float(np.add.reduce(sq)) / len(sq))
    R = cv2.Rodrigues(rvec)[0]
    t = np.asarray(tvec, dtype=np.float64).reshape(3)
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t)) and math.isfinite(rms)):
        return None
    return PlanarPose(R, t, rms, status, 0)


def _normalised(img: np.ndarray, K: np.ndarray, dist: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, bool]:
    """Room for the image points in normalised coordinates and whether the kernel undistorts them (the same
    numbers as ``cv2.undistortPoints``, the call OpenCV's IPPE makes); a camera matrix with skew is undistorted
    by OpenCV here."""
    if K[0, 1] == 0.0:
        return np.empty((len(img), 2)), True
    return np.ascontiguousarray(cv2.undistortPoints(img.reshape(-1, 1, 2), K, dist).reshape(-1, 2)), False


_D12: tuple = (None, None)  # the last camera's coefficients (bytes) and their kernel form, swapped whole


def _distortion(dist) -> np.ndarray | None:
    """:func:`distortion12` of the last camera again without rebuilding it (every call passes the same)."""
    global _D12
    if not (isinstance(dist, np.ndarray) and dist.dtype == np.float64):
        return distortion12(dist)
    key = dist.tobytes()
    last = _D12
    if key == last[0]:
        return last[1]
    d = distortion12(dist)
    _D12 = (key, d)
    return d


def ippe(obj: np.ndarray, img: np.ndarray, K: np.ndarray, dist: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The two IPPE candidates of planar points ``obj`` (n, 3) seen at ``img`` (n, 2; px): rotations (2, 3, 3),
    translations (2, 3) and RMS pixel errors (2) in the order and the sense of ``cv2.solvePnPGeneric`` with
    ``SOLVEPNP_IPPE``; None where the kernel declines (see :func:`ippe_kernel`) or the sensor is tilted."""
    obj = np.ascontiguousarray(obj, dtype=np.float64).reshape(-1, 3)
    img = np.ascontiguousarray(img, dtype=np.float64).reshape(-1, 2)
    d = distortion12(dist)
    if d is None or len(obj) < 4 or len(img) != len(obj) or not (np.all(np.isfinite(obj))
                                                                 and np.all(np.isfinite(img))):
        return None
    K = np.ascontiguousarray(K, dtype=np.float64)
    nrm, undistort = _normalised(img, K, dist, d)
    if undistort:
        undistort_kernel(img, K, d, _UNDISTORT_ITERATIONS, nrm)
    Rc, tc, errs = np.empty((2, 3, 3)), np.empty((2, 3)), np.empty(2)
    if ippe_kernel(obj, nrm, img, K, d, np.empty(_IPPE_WORK), Rc, tc, errs) != 2:
        return None
    return Rc, tc, errs


def planar_pose(obj: np.ndarray, img: np.ndarray, K: np.ndarray, dist: np.ndarray,
                normal: np.ndarray | None) -> PlanarPose | None:
    """The pad's pose from its planar points ``obj`` (n, 3; m, pad frame) seen at ``img`` (n, 2; px) through the
    camera (``K``, OpenCV's ``dist``), the candidate facing ``normal`` (camera frame; None: the lower error).
    None where no pose follows: fewer than 4 points, a non-finite point, IPPE failing (see the module)."""
    obj = np.ascontiguousarray(obj, dtype=np.float64).reshape(-1, 3)
    img = np.ascontiguousarray(img, dtype=np.float64).reshape(-1, 2)
    n = len(obj)
    if n < 4 or len(img) != n:
        return None
    d = _distortion(dist)
    max_iter = MAX_ITERATIONS if n > 4 else 0
    nv = _NO_NORMAL if normal is None else np.asarray(normal, dtype=np.float64).reshape(3)
    K = np.ascontiguousarray(K, dtype=np.float64)
    buf = np.empty(_BUF)
    status = -2
    if d is not None:
        if not (_finite(obj) and _finite(img)):
            return None
        nrm, undistort = _normalised(img, K, dist, d)
        if undistort:
            undistort_kernel(img, K, d, _UNDISTORT_ITERATIONS, nrm)
        Rc, tc, errs = np.empty((2, 3, 3)), np.empty((2, 3)), np.empty(2)
        if ippe_kernel(obj, nrm, img, K, d, np.empty(_IPPE_WORK), Rc, tc, errs) == 2:
            status = pose_kernel(obj, img, K, d, Rc, tc, errs, 2, nv, normal is not None, max_iter,
                                 buf[_PW:_BUF], buf[_OUT:_PW])
            if status == NONE:
                return None
    if status == -2:  # IPPE declined here (or the tilted sensor): OpenCV's
        try:
            _, rvecs, tvecs, errs = cv2.solvePnPGeneric(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
        except cv2.error:
            return None
        m = len(rvecs)
        if not m:
            return None
        rv = np.ascontiguousarray(np.concatenate([np.ravel(r) for r in rvecs]).reshape(m, 3))
        tv = np.ascontiguousarray(np.concatenate([np.ravel(t) for t in tvecs]).reshape(m, 3))
        er = np.ascontiguousarray(np.asarray(errs, dtype=np.float64).reshape(-1))
        if d is None:
            k = choose(rv, er, normal)
            if not (np.all(np.isfinite(rv[k])) and np.all(np.isfinite(tv[k])) and np.all(np.isfinite(obj))
                    and np.all(np.isfinite(img))):
                return None
            return _opencv_pose(obj, img, K, dist, rv[k].copy(), tv[k].copy(), n > 4)
        Rc = np.empty((m, 3, 3))
        _rotvecs_to_dcms(rv, Rc)
        status = pose_kernel(obj, img, K, d, Rc, tv, er, m, nv, normal is not None, max_iter, buf[_PW:_BUF],
                             buf[_OUT:_PW])
        if status == NONE:
            return None
    return PlanarPose(buf[0:9].reshape(3, 3).copy(), buf[9:12].copy(), float(buf[12]), int(status), int(buf[14]))
