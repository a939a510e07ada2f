"""What the observer bank needs of a vehicle, fitted from a nominal stretch of its flight log.

The bank predicts the angular acceleration from the motor outputs. Of that model a user rarely knows
exactly: each motor's effect on the angular acceleration, the output at hover, and how fast a motor's
thrust follows its output. :func:`fit_airframe` estimates them from the gyro and the outputs of a log
(read by :func:`ftground.fdireplay.read_flight`, on the bank's grid), airborne and before any known failure:

- the thrust ``T_i`` of rotor ``i`` follows its relative thrust command with a first-order lag of time
  constant ``tau`` (the bank's own discretisation: exact lag, the mean of a period's start and end);
- over each period ``omega_k - omega_{k-1} = dt (b + sum_i E_i (T_i - h)) - dt J^-1 (omega x J omega)``,
  with ``E_i`` (rad/s^2 at full relative thrust, per axis) and the bias ``b`` (rad/s^2 at the hover thrust
  ``h``, the stretch's mean) found by least squares per axis, and ``tau`` by the smallest residual over a
  grid of time constants refined by a parabola (the inertia ``J`` of the template file only scales the small
  gyroscopic term);
- the hover output is the stretch's mean relative output (0..1 of the PWM range), also in microseconds.

It warns when the stretch is too short (:data:`MIN_STRETCH_S`) or too calm: a rotor's effect with a
standard error above :data:`MAX_REL_ERROR` of its size, or a time constant the residual hardly tells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ftground.fdireplay import FlightData, ReplayError, on_grid
from onboard.params import ParamSet

__all__ = ["FitResult", "fit_airframe", "write_fitted", "MIN_STRETCH_S", "MAX_REL_ERROR"]

#: a stretch shorter than this (s of airborne, nominal flight) is too short to fit
MIN_STRETCH_S = 10.0
#: a rotor's roll/pitch effect with a larger relative standard error is "not identified"
MAX_REL_ERROR = 0.05
#: time constants (s) searched
TAU_RANGE_S = (0.005, 0.3)
#: time left out before a known failure (s)
BEFORE_FAILURE_S = 0.5


@dataclass
class FitResult:
    rate_hz: float
    stretch_s: tuple[float, float]
    samples: int
    effect_rad_s2: np.ndarray  # (n, 3) at full relative thrust
    effect_se_rad_s2: np.ndarray  # (n, 3) standard errors
    bias_rad_s2: np.ndarray  # (3,) at hover
    tau_s: float
    tau_interval_s: tuple[float, float]
    hover_thrust: float
    hover_output: float | None  # 0..1 of the PWM range (None where the log had relative thrust only)
    hover_output_us: float | None
    residual_rms_rad_s2: np.ndarray  # (3,)
    explained: np.ndarray  # (3,) fraction of the angular acceleration's variance explained
    warnings: list[str] = field(default_factory=list)

    def summary(self) -> dict:
        return {"rate_hz": round(self.rate_hz, 3), "stretch_s": [round(v, 3) for v in self.stretch_s],
                "samples": self.samples, "output_time_constant_s": round(self.tau_s, 5),
                "output_time_constant_interval_s": [round(v, 5) for v in self.tau_interval_s],
                "hover_thrust": round(self.hover_thrust, 5),
                "hover_output": None if self.hover_output is None else round(self.hover_output, 5),
                "hover_output_us": None if self.hover_output_us is None else round(self.hover_output_us, 1),
                "rate_effect_rad_s2": np.round(self.effect_rad_s2, 4).tolist(),
                "rate_effect_se_rad_s2": np.round(self.effect_se_rad_s2, 4).tolist(),
                "rate_bias_rad_s2": np.round(self.bias_rad_s2, 5).tolist(),
                "residual_rms_rad_s2": np.round(self.residual_rms_rad_s2, 5).tolist(),
                "explained_variance": np.round(self.explained, 5).tolist(), "warnings": self.warnings}


def _lagged(u: np.ndarray, alpha: float) -> np.ndarray:
    """Mean thrust over each period (rows 1..): first-order lag of the commands held from the period before."""
    from scipy.signal import lfilter

    T = np.empty_like(u)
    T[0] = u[0]  # T_k = (1 - alpha) T_{k-1} + alpha u_{k-1}, as a linear filter
    T[1:] = lfilter([alpha], [1.0, alpha - 1.0], u[:-1], axis=0, zi=((1.0 - alpha) * u[0])[None, :])[0]
    mid = 0.5 * (T[:-1] + T[1:])
    return mid


def _solve(mid: np.ndarray, y: np.ndarray, h: float, dt: float):
    X = np.hstack([dt * (mid - h), np.full((len(mid), 1), dt)])
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    resid = y - X @ beta
    return X, beta, resid


def fit_airframe(data: FlightData, airframe: ParamSet, *, rate_hz: float | None = None,
                 t0_s: float | None = None, t1_s: float | None = None, min_altitude_m: float = 0.5) -> FitResult:
    """Fit rotor effects, bias, output time constant and hover output from the nominal airborne stretch."""
    grid = on_grid(data, rate_hz)
    dt = 1.0 / grid.rate_hz
    sel = grid.airborne & (grid.altitude_m >= min_altitude_m)
    if t0_s is not None:
        sel &= grid.t_s >= t0_s
    if t1_s is not None:
        sel &= grid.t_s <= t1_s
    if data.failures:
        sel &= grid.t_s < min(f.t_s for f in data.failures) - BEFORE_FAILURE_S
    idx = np.flatnonzero(sel)
    if len(idx) < 20 * (grid.thrust_rel.shape[1] + 1):
        raise ReplayError(f"{data.source}: only {len(idx)} airborne samples before any failure"
                          + (f" between {t0_s} and {t1_s} s" if t0_s is not None or t1_s is not None else "")
                          + ": too few to fit")
    # contiguous runs of the selection; each period inside a run is one row
    breaks = np.flatnonzero(np.diff(idx) != 1)
    runs = np.split(idx, breaks + 1)
    J = np.array(airframe["inertia_kg_m2"], dtype=float)
    u = grid.thrust_rel
    w = grid.gyro
    h = float(u[idx].mean())
    ys, gy = [], []
    for r in runs:
        if len(r) < 3:
            continue
        om = w[r]
        g = np.cross(om[1:], om[1:] * J) / J  # the gyroscopic part, moved to the measured side
        ys.append(om[1:] - om[:-1] + dt * g)
    y = np.vstack(ys)

    def rss(tau: float):
        alpha = 1.0 - math.exp(-dt / tau)
        mids = [_lagged(u[r], alpha) for r in runs if len(r) >= 3]
        mid = np.vstack(mids)
        X, beta, resid = _solve(mid, y, h, dt)
        return float(np.sum((resid / np.std(y, axis=0)) ** 2)), X, beta, resid

    taus = np.geomspace(*TAU_RANGE_S, 41)
    scores = np.array([rss(t)[0] for t in taus])
    k = int(np.argmin(scores))
    tau = float(taus[k])
    if 0 < k < len(taus) - 1:  # parabola in log(tau) through the best grid point and its neighbours
        x = np.log(taus[k - 1:k + 2])
        a, b, _ = np.polyfit(x, scores[k - 1:k + 2], 2)
        if a > 0:
            tau = float(np.exp(np.clip(-b / (2 * a), x[0], x[2])))
    best, X, beta, resid = rss(tau)
    m, p = X.shape
    # time-constant interval: where the normalised residual rises by what chance would allow (chi^2(1) 95%)
    sigma2 = best / max(m * 3 - 3 * p, 1)
    limit = best + 3.84 * sigma2
    fine = np.geomspace(*TAU_RANGE_S, 61)
    ok = [t for t in fine if rss(t)[0] <= limit] or [tau]
    interval = (float(min(ok)), float(max(ok)))
    # standard errors of the effects, per axis
    cov = np.linalg.pinv(X.T @ X)
    s2 = np.sum(resid ** 2, axis=0) / max(m - p, 1)
    se = np.sqrt(np.outer(np.diag(cov), s2))
    effect, bias = beta[:-1], beta[-1]
    effect_se = se[:-1]
    stretch = float(len(idx) * dt)
    warn: list[str] = []
    if stretch < MIN_STRETCH_S:
        warn.append(f"the stretch is too short: {stretch:.1f} s of nominal airborne flight (at least "
                    f"{MIN_STRETCH_S:g} s)")
    rp = np.hypot(effect[:, 0], effect[:, 1])
    rp_se = np.hypot(effect_se[:, 0], effect_se[:, 1])
    bad = [i + 1 for i in range(len(rp)) if rp_se[i] > MAX_REL_ERROR * max(rp[i], 1e-9)]
    if bad:
        warn.append("the stretch is too calm to identify the effect of rotor(s) "
                    + ", ".join(map(str, bad)) + f" (standard error above {MAX_REL_ERROR:.0%} of the effect): "
                    "fly a stretch with roll, pitch and yaw manoeuvres")
    yaw_bad = [i + 1 for i in range(len(rp)) if effect_se[i, 2] > 0.25 * max(abs(effect[i, 2]), 1e-9)]
    if yaw_bad and not bad:
        warn.append("the yaw effect of rotor(s) " + ", ".join(map(str, yaw_bad)) + " is poorly identified "
                    "(standard error above 25%): yaw the vehicle during the stretch")
    if interval[1] > 2.0 * interval[0]:
        warn.append(f"the output time constant is poorly identified ({interval[0] * 1e3:.0f}..{interval[1] * 1e3:.0f} "
                    "ms): the stretch is too calm, or the log too slow for it")
    if tau < 0.5 * dt or interval[0] <= TAU_RANGE_S[0] * 1.001:
        warn.append(f"the log's period ({dt * 1e3:.0f} ms) is long against the output time constant "
                    f"({tau * 1e3:.0f} ms fitted): the time constant is not resolved at this rate")
    rms = np.sqrt(np.mean(resid ** 2, axis=0)) / dt
    explained = 1.0 - np.var(resid, axis=0) / np.maximum(np.var(y, axis=0), 1e-30)
    hover_out = hover_us = None
    if grid.output_rel is not None:
        hover_out = float(grid.output_rel[idx].mean())
    return FitResult(grid.rate_hz, (float(grid.t_s[idx[0]]), float(grid.t_s[idx[-1]])), int(m), effect, effect_se,
                     bias, tau, interval, h, hover_out, hover_us, rms, explained, warn)


def write_fitted(template: ParamSet, result: FitResult, out: str | Path, *, log_name: str,
                 pwm_range_us: tuple[float, float] | None = None) -> Path:
    """The template airframe file with the fitted output time constant and a ``fitted`` section, atomically."""
    import yaml

    from onboard.files import load_yaml, read_input_text, write_atomic
    from onboard.flight.airframe import load_multirotor

    raw = load_yaml(read_input_text(template.path, 1024 * 1024, "airframe file"), template.path, "airframe file")
    spec = template.specs["motor_time_constant_s"]
    raw["params"]["motor_time_constant_s"]["value"] = float(round(min(max(result.tau_s, spec.min), spec.max), 5))
    if result.hover_output is not None and pwm_range_us is not None:
        result.hover_output_us = pwm_range_us[0] + result.hover_output * (pwm_range_us[1] - pwm_range_us[0])
    s = result.summary()
    raw["fitted"] = {
        "from_log": log_name, "stretch_s": s["stretch_s"], "rate_hz": s["rate_hz"],
        "rate_effect_rad_s2": s["rate_effect_rad_s2"], "rate_bias_rad_s2": s["rate_bias_rad_s2"],
        "hover_thrust": s["hover_thrust"], "hover_output": s["hover_output"], "hover_output_us": s["hover_output_us"],
        "output_time_constant_s": s["output_time_constant_s"],
        "output_time_constant_interval_s": s["output_time_constant_interval_s"],
        "rate_effect_se_rad_s2": s["rate_effect_se_rad_s2"], "residual_rms_rad_s2": s["residual_rms_rad_s2"],
        "warnings": s["warnings"],
    }
    head = (f"# Fitted by `ftground airframe fit` from {log_name} on the template {template.path.name}:\n"
            "# params.motor_time_constant_s is the fitted output time constant; the `fitted` section holds each\n"
            "# rotor's angular acceleration at full relative thrust (roll, pitch, yaw; rad/s^2, body FRD), the bias\n"
            "# at hover (rad/s^2) and the hover output. `ftground fdi replay` uses them instead of the geometry.\n")
    text = head + yaml.safe_dump(raw, sort_keys=False, default_flow_style=None, width=110)
    out = Path(out)
    write_atomic(out, text)
    load_multirotor(out)  # what was written loads as what it claims
    return out
