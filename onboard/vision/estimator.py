"""Vision position estimator: the vehicle's position relative to the landing pad.

Pure numpy: no threads, no I/O, no numba (so nothing is compiled or cached on import).
Frames and units as in CONVENTIONS.md: NED world, FRD body, OpenCV camera, SI units.

What is estimated
-----------------
``p = pos_vehicle_ned_m - pos_pad_ned_m`` (metres, NED), the vehicle's centre of mass
(the point whose velocity the flight computer reports) minus the pad's centre. It is
driven by

* ``predict(t_s, vel_ned_m_s, q_ned_frd)`` at the control/runner rate: the flight
  computer's velocity (NED, m/s) and attitude (``q_ned_frd``, scalar first);
* ``update(t_image_s, t_cam_pad_m, R_b_c, t_b_c_m)``: the pad's centre in the camera
  frame (m), as ``solvePnP`` returns it for an image taken at ``t_image_s`` (the image
  timestamp on the vehicle clock, older than "now" by the processing latency).

The measurement
---------------
The paper (section III, Eq. 3 and Algorithm 1 line 6) turns the tag position into a
vehicle position with ``y = -C^i_b C^b_c t_tag``, ``C^i_b`` = body to inertial
(ours: ``R(q_ned_frd)``), ``C^b_c`` = camera to body (ours: ``R_b_c``). ``-t_tag`` is
the *camera's* position relative to the pad, so ``y`` is the camera's position. The
vehicle's reference point sits at ``-t_b_c_m`` from the camera (``t_b_c_m``: camera
position in the body frame), hence here::

    y = -(R t_b_c_m + R R_b_c t_cam_pad_m)          (vehicle minus pad, NED, m)

Dropping the lever arm, as the paper does, biases ``y`` by ``-R t_b_c_m``: for the
SR305 5 cm below the centre of mass that is 5 cm in altitude plus ``0.05 sin(tilt)``
horizontally, a part that swings with the attitude. :class:`PaperEstimator` drops it
by default (to be exact to the paper); :class:`KalmanEstimator` always uses it.

The paper's gain K
------------------
The paper gives **no numerical value** for K. Eq. (2),
``p_{k+1|k+1} = p_{k+1|k} + K (y_k - p_{k+1|k})``, only states that "the optimal gain
K in [0, 1] can be obtained by defining the adequate weights", and Algorithm 1 lists K
among its inputs (the same letter is reused there for the camera matrix passed to
``estimatePoseSingleMarkers``). :class:`PaperEstimator` therefore takes it as the
constructor argument ``gain`` with default :data:`PAPER_GAIN_DEFAULT` = 0.2, our
choice, not the paper's: with 30 Hz detections it is the steady-state gain of the
Kalman filter below at about 5 m range (measured 0.15 at 7.5 m, 0.23 at 4.2 m), and
in the tests' sweep (``tests/test_estimator.py``, no latency, lever arm included)
K = 0.1-0.2 gives the paper's mode its lowest error. With latency and attitude motion a smaller K (0.05)
does better, because it averages the attitude-induced error; none comes close to the
Kalman filter there.

Two more remarks on the paper's text, both resolved in favour of the equations:

* Algorithm 1 line 7 prints ``p <- p - K (y - p)``. That contradicts Eq. (2) and
  diverges for any K > 0 (the error is multiplied by 1 + K at each detection); it is
  a sign typo and we implement Eq. (2), ``p <- p + K (y - p)``.
* Algorithm 1's inputs list ``C^b_i`` but line 6 uses ``C^i_b`` (body to inertial);
  we use body to inertial, ``R(q_ned_frd)``, which is what Eq. (3) defines.

Algorithm 1 takes the initial ``p`` as an input. Without one (``p0_ned_m=None``) the
paper's mode starts at its first detection with ``p = y``; this is the only step not
written in the paper.

The Kalman filter (default)
---------------------------
State ``p`` (3). Prediction with the velocity (trapezoidal between samples), process
noise from the velocity uncertainty (a first-order Gauss-Markov velocity error of
standard deviation ``vel_sigma_m_s`` and correlation time ``vel_corr_time_s``
integrates to a position random walk of diffusion ``2 sigma^2 tau``, m^2/s).
Measurement ``y`` above with isotropic noise ``sigma = sigma0 + k * range``,
``range = |t_cam_pad_m|``. Latency compensation from a short history of samples: the
attitude interpolated (slerp) at ``t_image_s`` builds ``y``, which is compared with the
state propagated back to ``t_image_s``, ``p(t_img) = p(now) - int_{t_img}^{now} v dt``;
the correction is then applied to the current state (the delayed-measurement form
with H = I). Approximation: the state at the image time is given the current
covariance, which is larger by at most ``q * latency`` (2e-4 m^2 at 80 ms with the
defaults), so a delayed measurement is weighted slightly more than exactly; small next
to the measurement variance (8e-4 m^2 at 3 m). A chi-square gate (3 degrees of
freedom) rejects outliers; after ``reset_after`` consecutive, mutually consistent
rejections the filter resets to the measurement (the pad moved, or the filter was
wrong) instead of diverging. A velocity-bias state is not included: with 30 Hz
detections a constant velocity bias of 2 cm/s costs the filter less than 0.1 mm RMS
and one of 0.1 m/s about 2 cm (measured on the tests' flight); add one if the velocity
source is that poor or the vision runs much slower.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: default gain of the paper's mode (the paper gives none; see the module docstring)
PAPER_GAIN_DEFAULT = 0.2
#: chi-square quantile, 3 degrees of freedom, 99.9 %: the default outlier gate
CHI2_3DOF_999 = 16.266

_EYE3 = np.eye(3)
_EYE3.flags.writeable = False  # shared by every filter: built once, not at every predict and update


# --------------------------------------------------------------------------- helpers

def vec_norm(a: np.ndarray) -> float:
    """``float(np.linalg.norm(a))`` of a float vector, computed as numpy does it (the same dot, the same square
    root) without the call's overhead: the per-tick and per-frame paths call it at every sample."""
    a = a.ravel(order="K")
    return math.sqrt(a.dot(a))


def quat_to_dcm(q: np.ndarray) -> np.ndarray:
    """``R_ned_frd`` of ``q_ned_frd`` (w, x, y, z; normalised here), numpy twin of ``onboard.flight.rotations``."""
    w, x, y, z = (float(c) for c in q)
    s = 2.0 / (w * w + x * x + y * y + z * z)
    return np.array([
        [1.0 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
        [s * (x * y + w * z), 1.0 - s * (x * x + z * z), s * (y * z - w * x)],
        [s * (x * z - w * y), s * (y * z + w * x), 1.0 - s * (x * x + y * y)],
    ])


def quat_slerp(q0: np.ndarray, q1: np.ndarray, f: float) -> np.ndarray:
    """Unit quaternion a fraction ``f`` (0..1) of the way from ``q0`` to ``q1`` along the shorter arc."""
    q0 = np.asarray(q0, dtype=float)
    q1 = np.asarray(q1, dtype=float)
    d = float(q0 @ q1)
    if d < 0.0:
        q1, d = -q1, -d
    if d > 0.9995:  # nearly the same rotation: normalised lerp is exact to 1e-7 rad
        q = q0 + f * (q1 - q0)
    else:
        th = math.acos(d)
        q = (math.sin((1.0 - f) * th) * q0 + math.sin(f * th) * q1) / math.sin(th)
    return q / vec_norm(q)


def vehicle_minus_pad_ned_m(t_cam_pad_m: np.ndarray, R_ned_frd: np.ndarray, R_b_c: np.ndarray,
                            t_b_c_m: np.ndarray | None = None) -> np.ndarray:
    """The measured vehicle-minus-pad position, NED m: ``-(R t_b_c_m + R R_b_c t_cam_pad_m)``.

    ``t_cam_pad_m``: pad centre in the camera frame (m); ``R_ned_frd``: body to NED;
    ``R_b_c``: camera to body; ``t_b_c_m``: camera position in the body frame (m), ``None``
    drops the lever arm (the paper's Eq. 3, which gives the camera's position).
    """
    v_frd = R_b_c @ t_cam_pad_m
    if t_b_c_m is not None:
        v_frd = v_frd + t_b_c_m
    return -(R_ned_frd @ v_frd)


@dataclass(frozen=True, eq=False)
class PadRelativeEstimate:
    """One estimate: time (s, vehicle clock), vehicle minus pad (NED, m), its covariance (m^2, or ``None``)."""

    t_s: float
    pos_ned_m: np.ndarray
    cov_ned_m2: np.ndarray | None


def _vec(x, n: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (n,):
        raise ValueError(f"{name} must have {n} elements, got shape {np.shape(x)}")
    return a


def _floats(x, n: int, name: str) -> tuple:
    """``tuple(_vec(x, n, name).tolist())``, without the array where ``x`` is a tuple of floats already."""
    if type(x) is tuple and len(x) == n == 3:
        a, b, c = x
        if type(a) is float and type(b) is float and type(c) is float:
            return x
    return tuple(_vec(x, n, name).tolist())


class _Base:
    """Bookkeeping shared by both modes: the latest sample, input checks, counters."""

    def __init__(self) -> None:
        self._p: np.ndarray | None = None
        self._t: float | None = None          # time of the latest accepted predict sample, s
        self._v: tuple | None = None          # its velocity, NED m/s (3 floats)
        self._q: np.ndarray | None = None     # its attitude q_ned_frd (unit)
        self._stats = {"accepted": 0, "rejected_outliers": 0, "rejected_stale": 0, "rejected_future": 0,
                       "rejected_invalid": 0, "resets": 0, "bad_predict": 0}
        self._mount_src = (None, None)  # the camera mounting last checked (:meth:`_check_mount`), and its result
        self._mount = None

    # inputs -------------------------------------------------------------------
    def _check_predict(self, t_s, vel_ned_m_s, q_ned_frd):
        """Return ``(t, v, unit q)``, or ``None`` (counted) for a non-finite or non-increasing sample.

        ``v`` is a tuple of 3 floats, ``q`` a float array of 4 (``q / |q|`` as numpy divides it)."""
        v = _floats(vel_ned_m_s, 3, "vel_ned_m_s")
        q = _vec(q_ned_frd, 4, "q_ned_frd")
        t = float(t_s)
        n = vec_norm(q)
        v0, v1, v2 = v
        if not (math.isfinite(t) and math.isfinite(v0) and math.isfinite(v1) and math.isfinite(v2)
                and math.isfinite(n) and n > 1e-9) or \
                (self._t is not None and t <= self._t):
            self._stats["bad_predict"] += 1
            return None
        return t, v, q / n

    def _check_mount(self, R_b_c, t_b_c_m):
        """``(R_b_c, t_b_c or None)`` as float arrays, or ``None`` when not finite. The camera's mounting is the same
        objects at every observation (a :class:`~onboard.vision.camera.CameraModel`'s, checked where it is made):
        the check runs once per pair of objects, not at every frame."""
        if self._mount_src[0] is R_b_c and self._mount_src[1] is t_b_c_m and R_b_c is not None:
            return self._mount
        R = np.asarray(R_b_c, dtype=float)
        if R.shape != (3, 3):
            raise ValueError(f"R_b_c must be 3 x 3, got shape {R.shape}")
        tb = None if t_b_c_m is None else _vec(t_b_c_m, 3, "t_b_c_m")
        mount = (R, tb) if (bool(np.isfinite(R).all()) and (tb is None or bool(np.isfinite(tb).all()))) else None
        if type(R_b_c) is np.ndarray and (t_b_c_m is None or type(t_b_c_m) is np.ndarray):
            # only arrays are kept (they are the objects the check saw); a list could be refilled in place
            self._mount_src, self._mount = (R_b_c, t_b_c_m), mount
        return mount

    def _check_obs(self, obs_t_image_s, t_cam_pad_m, R_b_c, t_b_c_m):
        """Return ``(t_img, t_cam, R_b_c, t_b_c or None)``, or ``None`` (counted as invalid)."""
        t_cam = _vec(t_cam_pad_m, 3, "t_cam_pad_m")
        mount = self._check_mount(R_b_c, t_b_c_m)
        t = float(obs_t_image_s)
        c0, c1, c2 = t_cam.tolist()
        ok = (math.isfinite(t) and math.isfinite(c0) and math.isfinite(c1) and math.isfinite(c2)
              and mount is not None and vec_norm(t_cam) > 0.0 and self._q is not None)
        if not ok:
            self._stats["rejected_invalid"] += 1
            return None
        return t, t_cam, mount[0], mount[1]

    # outputs ------------------------------------------------------------------
    @property
    def position_ned_m(self) -> np.ndarray | None:
        """Vehicle minus pad, NED m, at the latest ``predict`` time; ``None`` before the first accepted observation."""
        return None if self._p is None else np.array(self._p, dtype=float)

    @property
    def covariance(self) -> np.ndarray | None:
        return None

    @property
    def t_s(self) -> float | None:
        """Time of the latest ``predict`` sample (s, vehicle clock): the time ``position_ned_m`` refers to."""
        return self._t

    @property
    def estimate(self) -> PadRelativeEstimate | None:
        if self._p is None:
            return None
        cov = self.covariance
        return PadRelativeEstimate(float(self._t) if self._t is not None else float("nan"),
                                   np.array(self._p, dtype=float), cov)

    @property
    def stats(self) -> dict:
        """Counters: ``accepted``, ``rejected_outliers``, ``rejected_stale``, ``rejected_future``,
        ``rejected_invalid`` (non-finite, zero range, no attitude yet), ``resets``, ``bad_predict``
        (predict samples ignored: non-finite or time not increasing)."""
        return dict(self._stats)


# --------------------------------------------------------------------------- the paper

class PaperEstimator(_Base):
    """The paper's Algorithm 1 (section III), with Eq. (2)'s sign.

    Every ``predict``: ``p <- p + v dt`` with the velocity of that call (Algorithm 1
    line 1) and ``dt`` the time since the previous call, or the fixed ``dt_s`` if given
    (the algorithm's input Delta t). Every ``update``: ``y = -C^i_b C^b_c t_tag`` with
    ``C^i_b`` the attitude of the latest ``predict`` (the paper's "at each time-step"),
    then ``p <- p + K (y - p)``. The image timestamp is ignored and nothing is gated:
    every finite observation is used.

    Parameters
    ----------
    gain:
        K in [0, 1]; the paper gives no value, the default 0.2 is ours (module docstring).
    use_lever_arm:
        ``False`` (the paper): ``t_b_c_m`` is ignored and ``y`` is the camera's position.
    dt_s:
        fixed prediction period, s; ``None`` uses the differences of the ``t_s`` passed.
    p0_ned_m:
        initial ``p`` (Algorithm 1's input), NED m; ``None`` starts from the first ``y``.
    """

    def __init__(self, gain: float = PAPER_GAIN_DEFAULT, *, use_lever_arm: bool = False,
                 dt_s: float | None = None, p0_ned_m: np.ndarray | None = None) -> None:
        super().__init__()
        if not 0.0 <= gain <= 1.0:
            raise ValueError(f"the paper's gain K must be in [0, 1], got {gain}")
        if dt_s is not None and not dt_s > 0.0:
            raise ValueError(f"dt_s must be positive, got {dt_s}")
        self.gain = float(gain)
        self.use_lever_arm = bool(use_lever_arm)
        self.dt_s = None if dt_s is None else float(dt_s)
        if p0_ned_m is not None:
            self._p = _vec(p0_ned_m, 3, "p0_ned_m").copy()

    def initialize(self, pos_ned_m: np.ndarray, cov_ned_m2: np.ndarray | None = None) -> None:
        """Set ``p`` (NED m); the covariance is ignored in this mode."""
        self._p = _vec(pos_ned_m, 3, "pos_ned_m").copy()

    def predict(self, t_s: float, vel_ned_m_s, q_ned_frd) -> None:
        """Algorithm 1 line 1, ``p <- p + v dt``; stores the attitude for the next update."""
        s = self._check_predict(t_s, vel_ned_m_s, q_ned_frd)
        if s is None:
            return
        t, v, q = s
        if self.dt_s is not None:
            dt = self.dt_s
        else:
            dt = 0.0 if self._t is None else t - self._t
        if self._p is not None:
            self._p = self._p + np.array(v) * dt
        self._t, self._v, self._q = t, v, q

    def update(self, obs_t_image_s: float, t_cam_pad_m, R_b_c: np.ndarray,
               t_b_c_m: np.ndarray | None = None) -> bool:
        """Algorithm 1 lines 6-7 with the latest attitude; ``True`` unless the input is unusable."""
        o = self._check_obs(obs_t_image_s, t_cam_pad_m, R_b_c, t_b_c_m)
        if o is None:
            return False
        _, t_cam, R, tb = o
        y = vehicle_minus_pad_ned_m(t_cam, quat_to_dcm(self._q), R, tb if self.use_lever_arm else None)
        if self._p is None:
            self._p = y
        else:
            self._p = self._p + self.gain * (y - self._p)
        self._stats["accepted"] += 1
        return True


# --------------------------------------------------------------------------- Kalman filter

class KalmanEstimator(_Base):
    """Kalman filter on ``p`` (vehicle minus pad, NED m) with range-dependent noise, gating and latency compensation.

    Parameters
    ----------
    sigma0_m, sigma_per_m:
        measurement noise, one standard deviation per NED axis, ``sigma0_m + sigma_per_m *
        range_m``. Defaults 0.01 m and 0.006 (0.6 % of range): the measured marker-position
        error is 0.2-0.3 % of range at 3-5 m and 0.7 % at 10 m, i.e. it grows faster than
        linearly; this line passes through the 10 m point (0.07 m) and is a conservative
        envelope below it (0.03-0.04 m at 3-5 m against 0.01-0.015 m measured, because a
        straight line cannot follow the curvature with a non-negative floor); the 1 cm
        floor covers the pixel quantisation of the small inner marker at the last metre.
        The measurement also carries the flight computer's attitude error, ``range *
        angle`` horizontally: this project's simulated flight computer has 0.57 deg rms in
        total, about 0.33 % of range per horizontal axis. Combined in quadrature with the
        marker error that is 0.022 m at 5 m (0.04 m allowed) and 0.077 m at 10 m (0.07 m
        allowed): covered up to about 9 m, 10 % optimistic at 10 m. For a poorer attitude
        source add its error to ``sigma_per_m`` (0.5 deg per axis is 0.9 % of range).
    vel_sigma_m_s, vel_corr_time_s:
        velocity error model (Gauss-Markov, standard deviation m/s, correlation time s); the
        process noise is ``Q = 2 sigma^2 tau dt`` per axis (m^2). Defaults 0.05 m/s and 0.5 s:
        twice the flight computer's velocity error in this project's simulator (measured
        0.02-0.03 m/s with a correlation time of about 0.26 s in a hover and a 6 m
        translation, GNSS-RTK aided), for real vibration, gusts and GNSS. The position random
        walk is then 0.05 m after 1 s without the pad. A much worse velocity source (plain GPS,
        optical flow) needs a larger ``vel_sigma_m_s``.
    gate_chi2:
        chi-square threshold on the normalised innovation (3 degrees of freedom), default
        99.9 % (16.27): a correct measurement is rejected once in a thousand.
    reset_after:
        after this many consecutive rejections that agree with each other (each within the
        gate of the previous one, both measurement noises plus the process noise between
        them) the filter resets to the latest measurement with its measurement covariance.
        Default 5 (about 0.17 s of 30 Hz detections). A rejection that disagrees with the
        previous one restarts the count at 1, so scattered outliers never cause a reset.
        The observation that triggers a reset returns ``True`` (it set the state) and is
        counted in both ``rejected_outliers`` and ``resets``.
    history_s:
        how far back observations are accepted (s); older ones count as ``rejected_stale``.
    future_tolerance_s:
        an image time up to this much after the latest ``predict`` sample is taken as that
        sample's time; later ones count as ``rejected_future``.
    compensate_attitude, compensate_position:
        latency compensation: build ``y`` with the attitude at the image time (else the
        latest), and compare it with the state propagated back to the image time (else the
        current state). Both ``True`` by default; switch off only for comparisons.
    """

    def __init__(self, *, sigma0_m: float = 0.01, sigma_per_m: float = 0.006,
                 vel_sigma_m_s: float = 0.05, vel_corr_time_s: float = 0.5,
                 gate_chi2: float = CHI2_3DOF_999, reset_after: int = 5, history_s: float = 1.0,
                 future_tolerance_s: float = 1e-3, compensate_attitude: bool = True,
                 compensate_position: bool = True) -> None:
        super().__init__()
        if sigma0_m < 0 or sigma_per_m < 0 or sigma0_m + sigma_per_m <= 0:
            raise ValueError("measurement noise must be non-negative and not identically zero")
        if vel_sigma_m_s < 0 or vel_corr_time_s <= 0 or gate_chi2 <= 0 or reset_after < 1 or history_s <= 0 \
                or future_tolerance_s < 0:
            raise ValueError("invalid Kalman filter parameters")
        self.sigma0_m = float(sigma0_m)
        self.sigma_per_m = float(sigma_per_m)
        self.q_m2_s = 2.0 * vel_sigma_m_s ** 2 * vel_corr_time_s   # position diffusion, m^2/s
        self.gate_chi2 = float(gate_chi2)
        self.reset_after = int(reset_after)
        self.history_s = float(history_s)
        self.future_tolerance_s = float(future_tolerance_s)
        self.compensate_attitude = bool(compensate_attitude)
        self.compensate_position = bool(compensate_position)
        self._P: list[float] | None = None   # 3 x 3, row by row
        # history: time (s), attitude (unit q_ned_frd), odometer D(t) = int v dt (NED m, 3 floats)
        self._ht: list[float] = []
        self._hq: list[np.ndarray] = []
        self._hd: list[tuple] = []
        self._streak: list[tuple[float, np.ndarray, np.ndarray]] = []   # (t_img, y - D(t_img), R_meas)
        #: Kalman gain (3 x 3) of the latest accepted update, for diagnostics
        self.last_gain: np.ndarray | None = None
        #: normalised innovation squared of the latest gated observation
        self.last_nis: float | None = None

    # model ---------------------------------------------------------------------
    def measurement_sigma_m(self, range_m: float) -> float:
        """Standard deviation (m, per NED axis) of a measurement at ``range_m`` from the camera."""
        return self.sigma0_m + self.sigma_per_m * float(range_m)

    @property
    def covariance(self) -> np.ndarray | None:
        """Covariance of ``position_ned_m`` (3 x 3, m^2); ``None`` before the first accepted observation."""
        return None if self._P is None else np.array(self._P).reshape(3, 3)

    def initialize(self, pos_ned_m: np.ndarray, cov_ned_m2: np.ndarray) -> None:
        """Set the state (NED m) and its covariance (3 x 3, m^2) at the latest ``predict`` time."""
        P = np.asarray(cov_ned_m2, dtype=float)
        if P.shape != (3, 3):
            raise ValueError(f"cov_ned_m2 must be 3 x 3, got {P.shape}")
        self._p = _floats(pos_ned_m, 3, "pos_ned_m")
        self._P = (0.5 * (P + P.T)).ravel().tolist()
        self._streak.clear()

    # history -------------------------------------------------------------------
    def _interp(self, t: float) -> tuple[np.ndarray, tuple]:
        """Attitude (unit q) and odometer (NED m) at ``t`` within the history (linear in D, slerp in q)."""
        ht = self._ht
        if t >= ht[-1]:
            return self._hq[-1], self._hd[-1]
        lo, hi = 0, len(ht) - 1          # binary search: ht[lo] <= t < ht[hi]
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if ht[mid] <= t:
                lo = mid
            else:
                hi = mid
        f = (t - ht[lo]) / (ht[hi] - ht[lo])
        (a0, a1, a2), (b0, b1, b2) = self._hd[lo], self._hd[hi]
        d = (a0 + f * (b0 - a0), a1 + f * (b1 - a1), a2 + f * (b2 - a2))
        return quat_slerp(self._hq[lo], self._hq[hi], f), d

    # predict / update ----------------------------------------------------------------
    # The state, the odometer and the velocity are tuples of floats and the covariance a list of 9 (row by row):
    # elementwise float arithmetic is numpy's elementwise arithmetic, bit for bit, without its per-operation
    # overhead at every tick. The matrix products and the inverse of an update stay numpy's (BLAS and LAPACK
    # round their sums their own way, with fused multiply-adds).
    def predict(self, t_s: float, vel_ned_m_s, q_ned_frd) -> None:
        """Propagate ``p`` to ``t_s`` with the velocity (trapezoidal since the previous sample) and store the sample.

        ``t_s``: s, vehicle clock, strictly increasing (other samples are ignored and
        counted in ``bad_predict``); ``vel_ned_m_s``: NED m/s; ``q_ned_frd``: (w, x, y, z).
        """
        s = self._check_predict(t_s, vel_ned_m_s, q_ned_frd)
        if s is None:
            return
        t, v, q = s
        if self._t is None:
            d = (0.0, 0.0, 0.0)
        else:
            dt = t - self._t
            (u0, u1, u2), (v0, v1, v2) = self._v, v
            s0, s1, s2 = 0.5 * (u0 + v0) * dt, 0.5 * (u1 + v1) * dt, 0.5 * (u2 + v2) * dt
            d0, d1, d2 = self._hd[-1]
            d = (d0 + s0, d1 + s1, d2 + s2)
            if self._p is not None:
                p0, p1, p2 = self._p
                self._p = (p0 + s0, p1 + s1, p2 + s2)
                c = self.q_m2_s * dt    # P + c I: the off-diagonal terms plus c * 0.0 = 0.0
                P = self._P
                self._P = [P[0] + c, P[1] + 0.0, P[2] + 0.0, P[3] + 0.0, P[4] + c, P[5] + 0.0, P[6] + 0.0,
                           P[7] + 0.0, P[8] + c]
        self._t, self._v, self._q = t, v, q
        self._ht.append(t)
        self._hq.append(q)
        self._hd.append(d)
        # keep the newest sample at or before t - history_s (so that time can still be interpolated)
        cut = t - self.history_s
        ht = self._ht
        if len(ht) > 1 and ht[1] <= cut:
            n = 1
            while n + 1 < len(ht) and ht[n + 1] <= cut:
                n += 1
            del ht[:n], self._hq[:n], self._hd[:n]

    def update(self, obs_t_image_s: float, t_cam_pad_m, R_b_c: np.ndarray,
               t_b_c_m: np.ndarray | None = None) -> bool:
        """Fuse one detection: the pad's centre in the camera frame (m) seen on the image taken at ``obs_t_image_s``.

        ``R_b_c``: camera to body; ``t_b_c_m``: camera position in the body frame (m),
        ``None`` = zero. Returns ``True`` if the observation was used (accepted, first
        fix, or a reset), ``False`` if it was refused (counted in ``stats``).
        """
        o = self._check_obs(obs_t_image_s, t_cam_pad_m, R_b_c, t_b_c_m)
        if o is None:
            return False
        t_img, t_cam, R_bc, tb = o
        if t_img > self._t + self.future_tolerance_s:
            self._stats["rejected_future"] += 1
            return False
        t_img = min(t_img, self._t)
        if t_img < self._t - self.history_s or t_img < self._ht[0]:
            self._stats["rejected_stale"] += 1
            return False
        q_img, d_img = self._interp(t_img)
        q_use = q_img if self.compensate_attitude else self._q
        y0, y1, y2 = vehicle_minus_pad_ned_m(t_cam, quat_to_dcm(q_use), R_bc, tb).tolist()
        # motion of the vehicle since the image was taken (NED m)
        if self.compensate_position:
            (e0, e1, e2), (i0, i1, i2) = self._hd[-1], d_img
            m0, m1, m2 = e0 - i0, e1 - i1, e2 - i2
        else:
            m0 = m1 = m2 = 0.0
        sig = self.measurement_sigma_m(vec_norm(t_cam))
        r = sig * sig                                    # Rm = r I

        if self._p is None:                              # first fix
            self._p = (y0 + m0, y1 + m1, y2 + m2)
            self._P = [r, 0.0, 0.0, 0.0, r, 0.0, 0.0, 0.0, r]
            self._stats["accepted"] += 1
            return True

        p0, p1, p2 = self._p
        nu = np.array((y0 - (p0 - m0), y1 - (p1 - m1), y2 - (p2 - m2)))   # innovation at the image time
        Pl = self._P
        S_inv = np.linalg.inv(np.array([Pl[0] + r, Pl[1] + 0.0, Pl[2] + 0.0, Pl[3] + 0.0, Pl[4] + r, Pl[5] + 0.0,
                                Pl[6] + 0.0, Pl[7] + 0.0, Pl[8] + r]).reshape(3, 3))
        nis = float(nu @ S_inv @ nu)
        self.last_nis = nis
        if nis > self.gate_chi2:
            self._stats["rejected_outliers"] += 1
            return self._rejected(t_img, (y0, y1, y2), d_img, (m0, m1, m2), r * _EYE3)

        P0 = np.array(Pl).reshape(3, 3)
        Rm = r * _EYE3
        K = P0 @ S_inv
        I_K = _EYE3 - K
        k0, k1, k2 = (K @ nu).tolist()
        self._p = (p0 + k0, p1 + k1, p2 + k2)
        P = I_K @ P0 @ I_K.T + K @ Rm @ K.T              # Joseph form
        self._P = (0.5 * (P + P.T)).ravel().tolist()
        self.last_gain = K
        self._streak.clear()
        self._stats["accepted"] += 1
        return True

    def _rejected(self, t_img: float, y: tuple, d_img: tuple, moved: tuple, Rm: np.ndarray) -> bool:
        """Count a gated-out observation toward a reset; reset when ``reset_after`` agree in a row."""
        anchor = np.array(y) - np.array(d_img)   # p(t) = anchor + D(t) if this measurement is right (pad-fixed, NED m)
        if self._streak:
            t0, a0, R0 = self._streak[-1]
            e = anchor - a0
            C = R0 + Rm + (self.q_m2_s * abs(t_img - t0)) * _EYE3
            if float(e @ np.linalg.solve(C, e)) > self.gate_chi2:
                self._streak.clear()
        self._streak.append((t_img, anchor, Rm))
        if len(self._streak) < self.reset_after:
            return False
        self._p = tuple((np.array(y) + np.array(moved)).tolist())
        self._P = Rm.ravel().tolist()
        self._streak.clear()
        self._stats["resets"] += 1
        return True
